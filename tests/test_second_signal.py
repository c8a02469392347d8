"""The second SIGINT or SIGTERM of a run stops it at once (docs/master.md, "Signals"): the
first only records the signal for the loop to see at the next communication point, the second
raises KeyboardInterrupt where the process is (a way out of an FMU that never returns)."""

from __future__ import annotations

import os
import signal

import pytest

from cosim.algorithm import signals


@pytest.mark.rule("master-second-signal")
@pytest.mark.parametrize("first, second", [("SIGINT", "SIGTERM"), ("SIGTERM", "SIGTERM")])
def test_the_first_signal_is_recorded_and_the_second_raises(first, second):
    with signals.deferred() as state:
        os.kill(os.getpid(), getattr(signal, first))
        assert (state.signum, state.count) == (getattr(signal, first), 1)
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), getattr(signal, second))
        # the first signal decides the exit status, not the second
        assert state.signum == getattr(signal, first)
        assert signals.exit_status(state.signum) == 128 + getattr(signal, first)


@pytest.mark.rule("master-second-signal")
def test_the_previous_handlers_come_back():
    before = signal.getsignal(signal.SIGINT)
    with signals.deferred():
        assert signal.getsignal(signal.SIGINT) is not before
    assert signal.getsignal(signal.SIGINT) is before
