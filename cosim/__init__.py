"""Generic FMI co-simulation master (Gauss-Seidel / Jacobi, multi-rate), as a library; the
``cosim`` command line is the application on top of it (:mod:`cosim.app`).

The master library knows nothing of the Biglide: it runs any FMI 2.0 (and 3.0) co-simulation
FMUs::

    import cosim
    s = cosim.prepare("system.toml", sets=["plant.m=2"])  # load, edit, build, validate
    cosim.check(s)                                         # what a run refuses, before it
    result = cosim.run(s)
    result.status, result["plant.x"]

The packages, by role:

* :mod:`cosim.scenario` -- the scenario: its model, reading it (TOML), its checks, edits and
  validation against the FMUs, preparing it for a run (:mod:`cosim.scenario.prepare`);
* :mod:`cosim.algorithm` -- a run (:mod:`cosim.algorithm.execution`), the schedule, the
  connections, Gauss-Seidel and Jacobi, the C loop, adaptive steps, pacing, signals;
* :mod:`cosim.observer` -- what watches a run: recording, streaming, results, post-processing
  and plots, one writer per output directory;
* :mod:`cosim.fmi` -- status codes, one FMU instance, unzipped FMUs, what an FMU offers;
* :mod:`cosim.ssp` -- SSP reading and writing, and running a system in other importers;
* :mod:`cosim.sweep` -- studies of many runs on Dask;
* :mod:`cosim.build` -- building and compiling FMUs;
* :mod:`cosim.app` -- the command line (nothing else imports it);
* :mod:`cosim.config` -- the environment variables read, each documented.

The names below are imported when first used, so that ``import cosim`` stays cheap.
"""

from __future__ import annotations

import importlib

from .config import VERSION as __version__

#: public name -> the module that defines it
_WHERE = {
    "load": "cosim.scenario",
    "validate": "cosim.scenario",
    "Scenario": "cosim.scenario",
    "ScenarioError": "cosim.scenario",
    "prepare": "cosim.scenario.prepare",
    "check": "cosim.scenario.prepare",
    "run": "cosim.algorithm.execution",
    "RunResult": "cosim.algorithm.execution",
    "ProgressCallback": "cosim.algorithm.execution",
    "connection_delays": "cosim.algorithm.delays",
    "schedule_summary": "cosim.algorithm.delays",
    "ConnectionDelay": "cosim.algorithm.delays",
    "exit_process": "cosim.fmi.files",
    "fmu_libraries_loaded": "cosim.fmi.files",
    "unzip_fmu": "cosim.fmi.files",
    "remove_unzipped": "cosim.fmi.files",
    "Instance": "cosim.fmi.instance",
    "LogMessage": "cosim.fmi.instance",
    "OK": "cosim.fmi.status",
    "DIVERGED": "cosim.fmi.status",
    "ERROR": "cosim.fmi.status",
    "StopCondition": "cosim.observer.recorder",
}

__all__ = ["__version__", *_WHERE]


def __getattr__(name: str):
    """The public names of :data:`_WHERE`, imported on first use (PEP 562)."""
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'cosim' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE))
