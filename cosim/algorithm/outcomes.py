"""One event, one status: a stop condition may also say which FMU failures are divergence.

The run's stop condition (``[simulation] stop_condition``) catches a system leaving its domain
at a record point. The same event may first happen inside a step, where the FMU reports it
as fmi2Error; the stop condition then classifies that failure when it has an attribute
``failure_status(message) -> "diverged" | None`` (``message``: the master's message and the
FMU's last logged ones). ``biglide.metrics.left_workspace`` answers "diverged" for the plant's
WorkspaceError, so a robot leaving its rails is ``diverged`` either way (docs/master.md).
"""

from __future__ import annotations

from ..fmi.status import DIVERGED, ERROR

__all__ = ["failure_status"]


def failure_status(stop_condition, status: str, message: str) -> str:
    """The run's status after an FMU failure ``message`` that gave ``status``."""
    classify = getattr(stop_condition, "failure_status", None)
    if classify is None or status != ERROR:
        return status
    try:
        answer = classify(message)
    except Exception:  # noqa: BLE001 - a faulty classifier keeps the failure an error
        return status
    return DIVERGED if answer == DIVERGED else status
