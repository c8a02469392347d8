"""FMI 2.0 status codes, and :class:`Stop`, the failure that ends a run.

Every call into an FMU is checked the same way::

    st = fmi2DoStep(...)
    if st > FMI2_WARNING:
        raise failure(st, instance, "fmi2DoStep(...)")

The comparison stays inline (the hot loop pays one integer comparison per call);
:func:`failure` builds the one message and status for every kind of call.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from ..algorithm.timegrid import clean_time

__all__ = [
    "Fmi2Status",
    "FMI2_OK",
    "FMI2_WARNING",
    "FMI2_DISCARD",
    "FMI2_ERROR",
    "FMI2_FATAL",
    "FMI2_PENDING",
    "STATUS_LABELS",
    "OK",
    "DIVERGED",
    "ERROR",
    "Stop",
    "failure",
    "step_failure",
    "label",
    "run_status",
]


class Fmi2Status(IntEnum):
    """``fmi2Status``"""

    OK = 0
    WARNING = 1
    DISCARD = 2
    ERROR = 3
    FATAL = 4
    PENDING = 5


# Plain ints for the hot loop: an IntEnum compares as fast, but reads as its name in messages.
FMI2_OK, FMI2_WARNING, FMI2_DISCARD, FMI2_ERROR, FMI2_FATAL, FMI2_PENDING = map(int, Fmi2Status)
STATUS_LABELS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")

OK, DIVERGED, ERROR = "ok", "diverged", "error"
"""a run's status (``RunResult.status``)"""


@dataclass
class Stop(Exception):
    """Raised inside a run to stop it (never escapes :func:`cosim.algorithm.execution.run`).

    ``instance`` is the index of the instance at fault (None: none in particular); the loop
    fills ``steps`` (base steps done), ``time`` (the communication point reached) and
    ``rows`` (rows recorded). ``keep_row``: the row being recorded is kept (it shows the bad
    value).

    Parameters
    ----------
    status : str
        The run's status: ``"diverged"``, ``"error"`` or ``"interrupted"``.
    instance : int or None
        Index of the instance at fault.
    message : str
        What happened.
    fmi_status : int, optional
        The FMI status of the call that failed (fmi2OK: no call failed).
    keep_row : bool, optional
        Keep the row being recorded.
    steps : int, optional
        Base steps done (filled by the loop).
    rows : int, optional
        Rows recorded (filled by the loop).
    time : float, optional
        The communication point reached [s] (None: before the first step).
    """

    status: str
    instance: int | None
    message: str
    fmi_status: int = FMI2_OK
    keep_row: bool = False
    steps: int = 0
    rows: int = 0
    time: float | None = None

    def __str__(self) -> str:
        return self.message


def run_status(fmi_status: int) -> str:
    """The run's status after a failed call: fmi2Discard diverges, the rest are errors.

    Parameters
    ----------
    fmi_status : int
        An FMI 2.0 status code (fmi2OK = 0 ... fmi2Pending = 5).

    Returns
    -------
    str
        ``"diverged"`` or ``"error"``.
    """
    return DIVERGED if fmi_status == FMI2_DISCARD else ERROR


def label(fmi_status: int) -> str:
    """The name of an FMI status code (``"OK"``, ``"Error"``, ...), or says it is illegal.

    Parameters
    ----------
    fmi_status : int
        An FMI 2.0 status code (fmi2OK = 0 ... fmi2Pending = 5).

    Returns
    -------
    str
    """
    if 0 <= fmi_status < len(STATUS_LABELS):
        return STATUS_LABELS[fmi_status]
    return f"illegal status {fmi_status}"


def failure(fmi_status: int, instance: int | None, what: str) -> Stop:
    """The :class:`Stop` for a call ``what`` that returned ``fmi_status`` (> fmi2Warning).

    Parameters
    ----------
    fmi_status : int
        An FMI 2.0 status code (fmi2OK = 0 ... fmi2Pending = 5).
    instance : int or None
        Index of the instance called.
    what : str
        The call, as the message names it.

    Returns
    -------
    Stop
    """
    return Stop(
        run_status(fmi_status), instance, f"{what} returned {label(fmi_status)}", fmi_status
    )


def step_failure(fmi_status: int, instance: int, t: float, h: float) -> Stop:
    """The :class:`Stop` for ``fmi2DoStep(t, h)``; fmi2Pending is an error of its own (this
    master steps synchronously).

    Parameters
    ----------
    fmi_status : int
        An FMI 2.0 status code (fmi2OK = 0 ... fmi2Pending = 5).
    instance : int
        Index of the instance stepped.
    t : float
        Communication point the step started from [s].
    h : float
        Its step [s].

    Returns
    -------
    Stop
    """
    if fmi_status == FMI2_PENDING:
        return Stop(
            ERROR,
            instance,
            "fmi2DoStep returned Pending (asynchronous stepping is not supported)",
            FMI2_ERROR,
        )
    return failure(fmi_status, instance, f"fmi2DoStep(t={clean_time(t)!r}, h={h!r})")
