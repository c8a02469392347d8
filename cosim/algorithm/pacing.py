"""Real-time pacing (``cosim run --real-time [FACTOR]``): the run is held back so that the
simulated time never runs ahead of the wall clock times FACTOR; when the stepping is slower,
the lag (wall time behind the simulated time / FACTOR) is recorded, and the run's status
message says it could not keep up.

The clock starts at the first base step (after instantiation and initialisation); each base
step is paced at its end, so the stop time is reached no earlier than
``(stop_time - start_time) / FACTOR`` seconds of wall time after it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

__all__ = ["Pacing", "paced"]

#: a lag below this is not a failure to keep up (sleep and clock granularity)
LAG_TOLERANCE_S = 0.01


@dataclass
class Pacing:
    factor: float = 1.0
    """simulated seconds per wall-clock second"""
    max_lag_s: float = 0.0
    final_lag_s: float = 0.0
    slept_s: float = 0.0
    _t0_wall: float | None = field(default=None, repr=False)

    @property
    def kept_up(self) -> bool:
        return self.max_lag_s <= LAG_TOLERANCE_S

    def as_dict(self) -> dict:
        return {
            "factor": self.factor,
            "max_lag_s": self.max_lag_s,
            "final_lag_s": self.final_lag_s,
            "kept_up": self.kept_up,
            "slept_s": self.slept_s,
        }

    def message(self) -> str:
        if self.kept_up:
            return ""
        return (
            f"real time x{self.factor:g}: could not keep up (lag max {self.max_lag_s:.3g} s, "
            f"final {self.final_lag_s:.3g} s)"
        )


def paced(
    step: Callable, pacing: Pacing, t0: float, base: float
) -> Callable[[int, float, tuple[int, ...]], None]:
    """``step(n, t, due)`` held back to the wall clock."""
    factor = pacing.factor
    clock, sleep = time.perf_counter, time.sleep

    def run(n: int, t: float, due: tuple[int, ...]) -> None:
        if pacing._t0_wall is None:
            pacing._t0_wall = clock()
        step(n, t, due)
        target = pacing._t0_wall + (n + 1) * base / factor
        now = clock()
        if now < target:
            sleep(target - now)
            pacing.slept_s += target - now
            pacing.final_lag_s = 0.0
        else:
            lag = now - target
            pacing.final_lag_s = lag
            if lag > pacing.max_lag_s:
                pacing.max_lag_s = lag

    return run
