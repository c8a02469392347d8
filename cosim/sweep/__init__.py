"""``cosim sweep``: run a study (many co-simulations) on Dask, resumably.

    cosim sweep studies/smoke.toml                               # a LocalCluster on this machine
    cosim sweep studies/eps.toml --scheduler tcp://10.0.0.5:8786 # an existing cluster
    cosim sweep studies/eps.toml --output-dir out/eps --force     # a changed study, start over

One run = (base scenario, override dict) -> :func:`~.isolation.execute_run`, a pure function
executed in a Dask worker process, that returns one flat row: the run's id and parameters, the master's and
the scenario's post-processing metrics (no plots), the status, the wall time and the worker.

The client appends every finished row to ``runs.jsonl`` (the journal, fsync'ed) and rewrites
``sweep.csv`` and ``sweep.parquet`` from it, so an interrupted sweep loses no finished run;
re-running the same study into the same directory skips the runs already in the journal.
``study.json`` holds the study's hash: a changed study is refused (exit 2) unless ``--force``,
which moves the old results aside to ``previous-<time>/``.

Isolation: by default (``isolation = "auto"``) every run executes in the worker process, with
a watchdog at its timeout; a run that crashes or hangs its worker is run again in a child
process, where it fails alone (``"subprocess"``: a child process per run, always; ``"worker"``:
in the worker, no fallback; see docs/sweep.md). Killed workers are handled by Dask: their
tasks are rescheduled; the client keeps one row per run id.

Exit status: 0 every run finished ``ok`` or ``diverged`` (divergence is a result of a study);
1 some run ended in ``error``/``crashed``/``timeout``, or the sweep was interrupted; 2 bad
input (study, scenario, output directory, scheduler address).

The package, one module per job:

* :mod:`.study` -- the study file: its schema, the runs it expands to, overrides;
* :mod:`.task` -- one run as a worker executes it, and its row;
* :mod:`.designs` -- design providers: the parameter set of each run's design specification;
* :mod:`.isolation` -- a child process per run, forked by a per-worker fork server;
* :mod:`.execution` -- Dask (or serial) execution of the tasks, and :func:`sweep`;
* :mod:`.journal` -- the journal, the tables, the manifest: results and resume;
* :mod:`.analysis` -- the plots and the convergence analysis.

The command line ``cosim sweep`` is the application's (:mod:`cosim.app.sweep`).
"""

from .analysis import convergence_analysis, make_plots  # noqa: F401
from .execution import sweep  # noqa: F401
from .isolation import execute_run  # noqa: F401
from .journal import (  # noqa: F401
    JOURNAL,
    OUTPUT_FILES,
    PLOTS_DIR,
    SIGNALS_DIR,
    SWEEP_CSV,
    SWEEP_PARQUET,
    finished_rows,
    read_journal,
    write_tables,
)
from .task import make_task, run_in_process, signal_metric  # noqa: F401

__all__ = [
    "execute_run",
    "run_in_process",
    "sweep",
    "read_journal",
    "finished_rows",
    "write_tables",
    "make_plots",
    "convergence_analysis",
    "OUTPUT_FILES",
]
