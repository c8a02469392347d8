"""SIGINT and SIGTERM: stop at the next communication point, keep what was done.

While :func:`deferred` is active, the first SIGINT or SIGTERM only sets :data:`STATE`; the run
loop looks at it once per communication point and stops there with status ``interrupted``
(the rows so far kept). Nothing is raised inside an FMU's callbacks, so a signal that arrives
while an FMU computes is never reported as that FMU's fault. A second signal raises
:class:`KeyboardInterrupt` at once (a way out of an FMU that never returns).

Exit status of an interrupted command: 128 + the signal number, as a shell reports it:
130 for SIGINT, 143 for SIGTERM (:func:`exit_status`; docs/master.md).
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

__all__ = ["INTERRUPTED", "STATE", "deferred", "exit_status", "signal_name"]

INTERRUPTED = "interrupted"
"""a run's status after SIGINT or SIGTERM (``RunResult.status``, metrics.json)"""

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class _State:
    """``signum``: the first signal received while :func:`deferred` was active (0: none)."""

    __slots__ = ("signum", "count", "depth")

    def __init__(self):
        self.signum = 0
        self.count = 0
        self.depth = 0


STATE = _State()


def _handler(signum, frame):
    STATE.count += 1
    if not STATE.signum:
        STATE.signum = signum
    if STATE.count > 1:
        raise KeyboardInterrupt


@contextmanager
def deferred():
    """Install the handlers (main thread only; elsewhere this does nothing) and clear
    :data:`STATE`; the previous handlers come back on exit. Nested uses (a ``cosim run``
    inside ``cosim table1``) share the outer one: a signal stops both."""
    if threading.current_thread() is not threading.main_thread() or STATE.depth:
        STATE.depth += 1
        try:
            yield STATE
        finally:
            STATE.depth -= 1
        return
    STATE.signum = STATE.count = 0
    old = {s: signal.signal(s, _handler) for s in SIGNALS}
    STATE.depth = 1
    try:
        yield STATE
    finally:
        STATE.depth = 0
        for s, h in old.items():
            signal.signal(s, h)


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def exit_status(signum: int) -> int:
    """128 + signum (SIGINT 130, SIGTERM 143); 130 when the signal is unknown."""
    return 128 + (signum or signal.SIGINT)
