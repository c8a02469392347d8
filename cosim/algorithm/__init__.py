"""How the master steps a system: the schedule (:mod:`.schedule`: who steps when, over how
long, and which values are read for recording), the data paths between instances
(:mod:`.connections`), the fixed-step algorithms Gauss-Seidel and Jacobi
(:mod:`.fixed_step`), and the delays a configuration implies (:mod:`.delays`); the
algorithm interface and the run plan (:mod:`.algorithm`); a run (:mod:`.execution`) with
the algorithms (:mod:`.native`, :mod:`.adaptive`, :mod:`.rollback`,
:mod:`.loops`), its time grid (:mod:`.timegrid`), real-time pacing (:mod:`.pacing`), SIGINT
and SIGTERM (:mod:`.signals`) and which failures are divergence (:mod:`.outcomes`).

Nothing here knows what the FMUs model; :mod:`cosim.algorithm.execution` runs it all.
"""
