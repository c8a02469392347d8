"""The fixed-step algorithm a base step at a time in Python (:class:`PythonLoop`), with the
coupling options the plan asks for: algebraic loops solved (:mod:`.loops`), waveform
iteration (:mod:`.waveform`), step rejection (:mod:`.rollback`)."""

from __future__ import annotations

from collections.abc import Callable

from .algorithm import Algorithm, RunPlan
from .connections import Connections
from .fixed_step import ALGORITHMS, stepper
from .loops import LoopSolver, LoopStats, loop_stepper
from .schedule import Schedule

__all__ = ["PythonLoop", "make_stepper"]


class PythonLoop(Algorithm):
    """The fixed-step algorithm (Gauss-Seidel or Jacobi) a base step at a time in Python:
    with the plan's algebraic loops solved, waveform iteration, or step rejection."""

    name = "python"

    def initialize(self, conns: Connections, sched: Schedule, recorder) -> None:
        super().initialize(conns, sched, recorder)
        # the stepping closure itself replaces the method (not a method that calls it): one
        # Python call less per base step
        self.do_step = make_stepper(  # type: ignore[method-assign,assignment]
            self.plan, conns, sched, self.stats
        )


def make_stepper(
    plan: RunPlan, conns: Connections, sched: Schedule, stats: LoopStats | None
) -> Callable[[int, float, tuple[int, ...]], None]:
    """The stepping function of the run: the fixed-step algorithm's own (:func:`stepper`),
    or with the plan's loops solved, waveform iteration, step rejection."""
    s = plan.scenario
    algorithm = ALGORITHMS[s.algorithm](conns)
    if plan.waveform:
        from .waveform import waveform_stepper

        # new_stats(plan) gives a waveform plan its WaveformStats (a loop plan its LoopStats,
        # a rollback plan its RollbackStats)
        assert stats is not None and stats.waveform is not None
        step = waveform_stepper(s, conns, sched, algorithm, stats.waveform)
    elif plan.loops:
        assert stats is not None
        solvers = [LoopSolver(lp, conns, s.coupling, stats) for lp in plan.loops]
        step = loop_stepper(algorithm, sched, conns, solvers)
    else:
        step = stepper(algorithm, sched, conns)
    if plan.rollback:
        from .rollback import with_rollback

        assert stats is not None and stats.rollback is not None
        step = with_rollback(step, s, conns, algorithm, stats.rollback)
    return step
