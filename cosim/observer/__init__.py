"""What watches a run: :mod:`.recorder` (the recorded rows, the NaN/inf check and the stop
condition). Observers read the instances; they never change them."""
