"""The paper's experiments, run through the master: :mod:`.table1` (``cosim table1``).

They are not part of the model (``biglide/``): each is a set of ``cosim run`` runs of a
scenario and a report that compares them with the paper.
"""
