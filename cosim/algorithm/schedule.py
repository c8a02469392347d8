"""The schedule: every instance steps at multiples of the base step; over one period of the
multi-rate pattern, which instances are due at each base step and which must be read because
a record point falls inside their step.

Computed once per run from the scenario; the stepping loop only indexes it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

from .timegrid import lcm

__all__ = ["Phase", "Schedule", "schedule"]


class Phase(NamedTuple):
    """What happens at base step ``n`` (the pattern repeats every ``Schedule.period``)."""

    due: tuple[int, ...]
    """instances that start a step at n, in the order they step"""
    reads: tuple[int, ...]
    """due instances whose recorded outputs are read before they step: a record point falls
    at n or inside the step they start (zero-order hold between their steps)"""
    record: bool
    """n is a record point"""


class Schedule(NamedTuple):
    n_steps: int
    """N: base steps from the start to the stop time"""
    base_step: float
    """[s]"""
    multiples: list[int]
    """M[i]: instance i's communication step in base steps"""
    steps: list[float]
    """H[i] = M[i] * base_step [s]"""
    record_multiple: int
    """R: base steps between record points"""
    order: list[int]
    """instances in stepping order"""
    period: int
    """P: base steps after which ``phases`` repeats (<= N)"""
    phases: list[Phase]
    """phases[n % P]"""
    n_rows: int
    """rows recorded from the start to the stop time, both included"""


def schedule(s, index: dict[str, int], recorded: Sequence[int] = ()) -> Schedule:
    """The schedule of scenario ``s``; ``index`` maps instance names to indices,
    ``recorded`` lists the instances with recorded variables."""
    names = sorted(index, key=index.__getitem__)
    N, R = s.n_steps, s.record_multiple
    M = [s.steps_multiple(name) for name in names]
    order = [index[n] for n in s.effective_order]
    P = min(lcm(M + [R]), N) if N > 0 else 1
    is_recorded = set(recorded)
    cache: dict[Phase, Phase] = {}
    phases = []
    for n in range(P):
        due = tuple(i for i in order if n % M[i] == 0)
        reads = tuple(
            i for i in due if i in is_recorded and any((n + j) % R == 0 for j in range(M[i]))
        )
        phase = Phase(due, reads, n % R == 0)
        phases.append(cache.setdefault(phase, phase))
    return Schedule(
        N,
        s.base_step,
        M,
        [m * s.base_step for m in M],
        R,
        order,
        P,
        phases,
        N // R + 1 + (1 if N % R else 0),
    )
