"""The algorithm interface, the run plan, and the one place a run's time loop meets the world.

A run (:func:`cosim.algorithm.execution.run`) goes through three steps, whichever algorithm
steps the system:

``setup(plan, stats)``
    Before any FMU is loaded: the :class:`RunPlan` says what to run (the scenario: its
    instances, connections, record points, coupling; which algebraic loops are iterated;
    step rejection, waveform iteration, the adaptive step; real-time pacing). The
    algorithm keeps its statistics (:attr:`Algorithm.stats`), which are not the plan.
``initialize(conns, sched, recorder)``
    After the FMUs are initialized: the live data paths, the schedule and the recorder; the
    algorithm builds its stepping function from them.
``run(control)``
    Step to the stop time. A base-step algorithm only gives ``do_step(n, t, due)``, one base
    step at communication point t (s) of the due instances, and the execution's
    :meth:`RunControl.base_steps` drives it; an algorithm that chooses its own steps (the
    adaptive step) or runs them elsewhere (the C loop) drives them itself, asking the
    :class:`RunControl` for signals, progress and stops.

The :class:`RunControl` is the one place for SIGINT/SIGTERM, progress reports, how a stopped
run says where it stopped, and real-time pacing.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ..fmi.status import Stop
from .signals import INTERRUPTED, STATE as _SIGNALS, signal_name
from .timegrid import clean_time

if TYPE_CHECKING:
    from ..scenario import Scenario
    from .loops import AlgebraicLoop, LoopStats
    from .pacing import Pacing

__all__ = ["RunPlan", "Algorithm", "RunControl"]

Step = Callable[[int, float, tuple], None]
"""``do_step(n, t, due)``: base step n from communication point t (s) of the instances
``due`` (indices in the scenario's order)"""


@dataclass(frozen=True)
class RunPlan:
    """What a run does, decided from the scenario before any FMU is loaded."""

    scenario: Scenario
    """the system (instances, connections, record points) and the experiment"""
    loops: tuple[AlgebraicLoop, ...] = ()
    """the algebraic loops solved at every communication point (``algebraic_loops =
    "iterate"``; empty in delay mode)"""
    rollback: bool = False
    """a rejected step is retried from saved states (``on_discard = "retry"``)"""
    waveform: bool = False
    """waveform iteration (``coupling.waveform = true``)"""
    adaptive: bool = False
    """the adaptive step (``coupling.step_control = "adaptive"``)"""
    real_time: float | None = None
    """real-time factor (simulated s per wall-clock s), None: not paced"""

    @property
    def plain(self) -> bool:
        """A fixed-step run with none of the coupling options (what the C loop runs)."""
        return not (
            self.loops
            or self.rollback
            or self.waveform
            or self.adaptive
            or self.real_time is not None
        )


class Algorithm:
    """The interface every algorithm of a run implements (see the module's docstring)."""

    name = ""
    stats: LoopStats | None = None
    """the statistics the run fills (None: none kept)"""

    def setup(self, plan: RunPlan, stats: LoopStats | None = None) -> None:
        """Keep the plan and the statistics to fill (before any FMU is loaded)."""
        self.plan, self.stats = plan, stats

    def initialize(self, conns, sched, recorder) -> None:
        """Bind to the initialized instances' data paths, the schedule and the recorder."""
        self.conns, self.sched, self.recorder = conns, sched, recorder

    def do_step(self, n: int, t: float, due: tuple[int, ...]) -> None:
        """Base step n from communication point t (s) of the instances ``due``; raises
        :class:`~cosim.fmi.status.Stop`."""
        raise NotImplementedError

    def run(self, control: RunControl) -> int:
        """Step to the stop time; returns the base steps done (raises :class:`Stop` with
        ``steps``, ``time`` and ``rows`` filled in)."""
        return control.base_steps(self.do_step)


class RunControl:
    """What the execution owns in every time loop: signals, progress, stops, pacing."""

    def __init__(
        self,
        s: Scenario,
        sched,
        recorder,
        progress=None,
        progress_every: int | None = None,
        pacing: Pacing | None = None,
    ):
        self.scenario, self.sched, self.recorder = s, sched, recorder
        self.progress, self.pacing = progress, pacing
        n = sched.n_steps
        if progress is not None:
            self.every, self.next_progress = progress_every or max(1, n // 200), 0
        else:  # never due
            self.every, self.next_progress = 0, n + 1

    # -- signals, progress, stops ------------------------------------------------------------
    @staticmethod
    def signalled() -> bool:
        """SIGINT or SIGTERM arrived (:mod:`cosim.algorithm.signals`)."""
        return bool(_SIGNALS.signum)

    @staticmethod
    def interrupted(t: float) -> Stop:
        """The stop for a signal at communication point t (s): this point's row is kept."""
        return Stop(
            INTERRUPTED,
            None,
            f"interrupted by {signal_name(_SIGNALS.signum)} at t = {clean_time(t)!r}",
        )

    def check_signal(self, t: float) -> None:
        """Raise :meth:`interrupted` when a signal arrived."""
        if _SIGNALS.signum:
            raise self.interrupted(t)

    def report(self, t: float) -> None:
        """Tell the progress callback the run is at t (s)."""
        if self.progress is not None:
            self.progress(clean_time(t), self.scenario.start_time, self.scenario.stop_time)

    def progress_due(self, n: int) -> bool:
        """Base step n is one to report (then the next due one is counted on)."""
        if n == self.next_progress:
            self.next_progress += self.every
            return True
        return False

    def finished(self) -> None:
        """The stop time reached: the last progress report."""
        self.report(self.scenario.stop_time)

    def stopped(self, stop: Stop, steps: int, t: float) -> Stop:
        """``stop`` filled in with where the run stopped (base steps, time t in s, rows)."""
        stop.steps, stop.time = steps, clean_time(t)
        stop.rows = self.recorder.rows + (1 if stop.keep_row else 0)
        return stop

    def keyboard(self, steps: int, t: float) -> Stop:
        """The stop for a KeyboardInterrupt (no handler installed) at time t (s)."""
        return Stop(
            INTERRUPTED,
            None,
            f"interrupted at t = {clean_time(t)!r}",
            steps=steps,
            rows=self.recorder.rows,
            time=clean_time(t),
        )

    # -- the base-step time loop -------------------------------------------------------------
    def base_steps(self, step: Step) -> int:
        """The time loop: at each base step, sample and record what the schedule says, then
        step the due instances (``step``, paced when the run is). Returns the base steps
        done; a :class:`Stop` leaves with ``steps``, ``time`` and ``rows`` filled in."""
        s, sched, recorder = self.scenario, self.sched, self.recorder
        if self.pacing is not None:
            from .pacing import paced

            step = paced(step, self.pacing, s.start_time, s.base_step)
        N, P, base, t0 = sched.n_steps, sched.period, s.base_step, s.start_time
        phases, order = sched.phases, sched.order
        sample, record = recorder.sample, recorder.record
        progress = self.progress
        every, next_progress = self.every, self.next_progress
        n = 0
        t = t0
        try:
            for n in range(N + 1):
                t = t0 + n * base
                if n == N:
                    # final communication point: every instance is at the stop time
                    sample(order)
                    record(t)
                    break
                due, reads, is_rec = phases[n % P]
                if reads:
                    sample(reads)
                if is_rec:
                    record(t)
                if _SIGNALS.signum:  # stop here, this point's row kept
                    raise self.interrupted(t)
                if n == next_progress:
                    progress(clean_time(t), t0, s.stop_time)
                    next_progress += every
                step(n, t, due)
        except Stop as stop:
            raise self.stopped(stop, n, t) from None
        except KeyboardInterrupt:
            raise self.keyboard(n, t) from None
        self.finished()
        return N
