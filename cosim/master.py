"""The co-simulation master: load FMI 2.0 co-simulation FMUs, initialize them, step them
(Gauss-Seidel or Jacobi, multi-rate with zero-order hold) and record variables.

The one entry function is :func:`run`::

    from cosim import scenario, master
    result = master.run(scenario.load("system.toml"))
    result.status, result["plant.x"]

:func:`connection_delays` reports, for each connection, the delay the configuration implies
(see ``docs/master.md``). The master knows nothing of what the FMUs model.

This module gathers the master's public names; the code lives where libcosim puts it:

* :mod:`cosim.execution` -- a run: set-up, the time loop, the result;
* :mod:`cosim.algorithm` -- the schedule, the connections, Gauss-Seidel and Jacobi, delays;
* :mod:`cosim.observer` -- the recorder (rows, NaN/inf check, stop condition);
* :mod:`cosim.fmi` -- status codes, one FMU instance, unzipped FMUs and the process exit.
"""

from .algorithm.delays import ConnectionDelay, connection_delays, schedule_summary  # noqa: F401
from .execution import ProgressCallback, RunResult, run  # noqa: F401
from .fmi.files import exit_process, fmu_libraries_loaded, remove_unzipped, unzip_fmu  # noqa: F401
from .fmi.instance import MAX_MESSAGES, Instance, LogMessage  # noqa: F401
from .fmi.status import (DIVERGED, ERROR, FMI2_DISCARD, FMI2_ERROR, FMI2_FATAL,  # noqa: F401
                         FMI2_OK, FMI2_PENDING, FMI2_WARNING, OK, STATUS_LABELS, Stop)
from .observer.recorder import StopCondition  # noqa: F401

__all__ = ["run", "RunResult", "connection_delays", "schedule_summary", "ConnectionDelay",
           "exit_process", "fmu_libraries_loaded", "unzip_fmu", "remove_unzipped", "Instance",
           "LogMessage", "OK", "DIVERGED", "ERROR", "ProgressCallback", "StopCondition"]
