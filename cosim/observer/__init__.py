"""What watches a run and what it writes: :mod:`.recorder` (the recorded rows, the NaN/inf
check and the stop condition), :mod:`.stream` (rows written as the run goes, and their writer
processes), :mod:`.results` (``results.csv``, ``metrics.json``), :mod:`.postprocess` and
:mod:`.plotting` (the hooks), :mod:`.locks` (one writer per output directory). Observers read
the instances; they never change them."""
