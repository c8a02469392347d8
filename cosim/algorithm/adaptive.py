"""Adaptive macro step (``[coupling] step_control = "adaptive"``) by step doubling.

From the FMU states saved at ``t`` (``fmi2GetFMUstate``), every instance takes one macro step
``H`` (the outputs ``y_H`` are kept), is rolled back (``fmi2SetFMUstate``) and takes two steps
``H/2`` (outputs ``y_H/2``). The error estimate of each *estimated output* (every Real output
that is the source of a connection or is recorded) is ``|y_H - y_H/2|``, measured against
``atol + rtol * max(|y(t)|, |y_H/2|)``; the step is accepted when the largest ratio ``err``
is <= 1, and the run goes on from the two half steps' states (no Richardson extrapolation: an
FMU's state cannot be set to an extrapolated value, so the better of the two results is kept
as it is). The next step is ``H * min(FACTOR_MAX, max(FACTOR_MIN, SAFETY * err^(-1/2)))``
(the coupling error of a zero-order hold is first order: local error ~ H^2), at most
``max_step`` (default: the base step); after a rejection it does not grow. A step rejected at
``min_step`` stops the run, ``diverged`` (as step rejection does), naming the time, the
output and its error.

Rows stay on the record grid: a step never crosses the next record point (it lands on it,
and a remainder shorter than two steps is split evenly; such a step may be shorter than
``min_step``, which bounds the steps the controller chooses), so ``results.csv`` has the same
``time`` column as a fixed-step run and the stop time is reached exactly. An ``fmi2Discard``
from a trial step stops the run, or with ``on_discard = "retry"`` counts as a rejection and
halves the step.

Needs FMUs that can get and set their state, a single-rate system (every instance at the base
step), and neither iterated algebraic loops nor waveform iteration (refused before any FMU is
loaded).
"""

from __future__ import annotations

import math
from ctypes import c_double, c_uint
from dataclasses import dataclass

import numpy as np

from ..fmi.instance import KIND
from ..fmi.status import DIVERGED, FMI2_DISCARD, FMI2_WARNING, Stop, failure
from ..scenario import Scenario, ScenarioError
from .algorithm import Algorithm, RunControl
from .timegrid import clean_time

__all__ = [
    "AdaptiveStats",
    "check_adaptive",
    "estimated_outputs",
    "adaptive_loop",
    "AdaptiveLoop",
    "SAFETY",
    "FACTOR_MIN",
    "FACTOR_MAX",
]

SAFETY = 0.9
"""the step controller's safety factor"""
FACTOR_MIN, FACTOR_MAX = 0.2, 2.0
"""bounds of the change of the step from one step to the next"""


@dataclass
class AdaptiveStats:
    rtol: float = 0.0
    atol: float = 0.0
    accepted: int = 0
    rejected: int = 0
    min_step: float = math.inf
    max_step: float = 0.0
    total: float = 0.0
    outputs: int = 0
    """estimated outputs"""

    def accept(self, h: float) -> None:
        self.accepted += 1
        self.total += h
        self.min_step = min(self.min_step, h)
        self.max_step = max(self.max_step, h)

    def as_dict(self) -> dict:
        n = self.accepted
        return {
            "accepted_steps": n,
            "rejected_steps": self.rejected,
            "min_step": self.min_step if n else 0.0,
            "max_step": self.max_step,
            "mean_step": self.total / n if n else 0.0,
            "rtol": self.rtol,
            "atol": self.atol,
            "estimated_outputs": self.outputs,
        }


def _real_outputs(s: Scenario) -> list[str]:
    return [
        f"{name}.{v.name}"
        for name in s.fmus
        for v in s._models[name].modelVariables
        if v.causality == "output" and KIND.get(v.type) == "Real"
    ]


def _fed_through(s: Scenario) -> set[str]:
    """``instance.variable`` of the outputs that depend directly on an input (the
    modelDescription's output dependencies; FMI 2.0 without them: on every input)."""
    from .connections import feedthrough

    return {
        f"{name}.{out}"
        for name in s.fmus
        for out, deps in feedthrough(s._models[name]).items()
        if deps
    }


def estimated_outputs(s: Scenario) -> list[str]:
    """``instance.variable`` of the outputs whose error is estimated: ``coupling.error_outputs``,
    or every Real output that is a connection's source or recorded and does not depend
    directly on an input (in the order of the instances, then of the modelDescription).

    Why not the fed-through ones: after the two half steps such an output is computed from
    inputs that differ from the single step's by the coupling, not by the step; its
    difference does not shrink with H, and the step controller drives the step down without
    end (the paper's scenario with them: a mean step of 6e-6 s at 0.05 s, 5e-7 s at 0.2 s)."""
    if s.coupling.error_outputs:
        return list(dict.fromkeys(s.coupling.error_outputs))
    wanted = {c.source_name for c in s.connections} | set(s.record)
    through = _fed_through(s)
    return [full for full in _real_outputs(s) if full in wanted and full not in through]


def _error_output_problems(s: Scenario) -> list[str]:
    real = _real_outputs(s)
    allowed = ", ".join(real[:12]) + (", ..." if len(real) > 12 else "")
    return [
        f"coupling.error_outputs[{k}]: {name!r} is not a Real output of the scenario's "
        f"instances (allowed: {allowed})"
        for k, name in enumerate(s.coupling.error_outputs)
        if name not in set(real)
    ]


def check_adaptive(s: Scenario) -> None:
    """ScenarioError unless the adaptive step can run this scenario."""
    if not s.coupling.adaptive:
        return
    what = 'coupling.step_control = "adaptive"'
    problems = []
    cannot = [
        f"{n} ({s.fmus[n].path.name})"
        for n in s.fmus
        if not getattr(s._models[n].coSimulation, "canGetAndSetFMUstate", False)
    ]
    if cannot:
        problems.append(
            f"{what} repeats each step from the saved FMU states; these cannot get "
            f"and set their state (canGetAndSetFMUstate): {', '.join(cannot)}"
        )
    multi = [n for n in s.fmus if s.steps_multiple(n) != 1]
    if multi:
        problems.append(
            f"{what} needs every instance to step at the base step (single-rate); "
            f"these do not: {', '.join(multi)}"
        )
    if s.coupling.iterate or s.coupling.waveform:
        problems.append(
            f'{what} cannot be combined with algebraic_loops = "iterate" or '
            f'waveform = true (allowed: algebraic_loops = "delay", waveform = '
            f"false)"
        )
    problems += _error_output_problems(s)
    if not cannot and not estimated_outputs(s):
        problems.append(
            f"{what} estimates the error of the Real outputs that are connected or "
            f"recorded and do not depend directly on an input; this scenario has "
            f"none (name them in coupling.error_outputs)"
        )
    if problems:
        raise ScenarioError("; ".join(problems))


class _Outputs:
    """Reads the estimated outputs of the live instances into one array."""

    def __init__(self, names: list[str], insts):
        idx = {inst.name: inst.index for inst in insts}
        groups: dict[int, list[str]] = {}
        for full in names:
            iname, _, var = full.partition(".")
            groups.setdefault(idx[iname], []).append(var)
        self.names = [f"{insts[i].name}.{v}" for i, vs in groups.items() for v in vs]
        self.instance = [i for i, vs in groups.items() for _ in vs]
        self.reads = []
        for i, vs in groups.items():
            inst = insts[i]
            vrs = (c_uint * len(vs))(*[inst.variables[v].valueReference for v in vs])
            buf = (c_double * len(vs))()
            self.reads.append(
                (
                    inst.raw("fmi2GetReal"),
                    inst.component,
                    vrs,
                    len(vs),
                    buf,
                    i,
                    np.ctypeslib.as_array(buf),
                )
            )

    def values(self) -> np.ndarray:
        for get, comp, vrs, k, buf, i, _ in self.reads:
            st = get(comp, vrs, k, buf)
            if st > FMI2_WARNING:
                raise failure(st, i, "reading the estimated outputs (adaptive step)")
        return np.concatenate([view for *_, view in self.reads])


def _factor(err: float) -> float:
    if err == 0.0:
        return FACTOR_MAX
    return min(FACTOR_MAX, max(FACTOR_MIN, SAFETY * err**-0.5))


class _Controller:
    """One accepted step from ``t`` by step doubling (:meth:`take`)."""

    def __init__(self, s: Scenario, conns, algorithm, stats: AdaptiveStats):
        from .rollback import _states, _substepper

        order = [conns.idx[n] for n in s.effective_order]
        self.save, self.restore = _states(conns.insts, order)
        self.substep = _substepper(conns, algorithm, order)
        self.outputs = _Outputs(estimated_outputs(s), conns.insts)
        k = s.coupling
        self.rtol, self.atol, self.min_step = k.rtol, k.atol, k.min_step
        self.retry = k.on_discard == "retry"
        self.stats = stats
        stats.rtol, stats.atol, stats.outputs = k.rtol, k.atol, len(self.outputs.names)

    def _trial(self, t: float, h: float) -> tuple[float, int]:
        """The step doubling from the saved state at t: ``(err, worst output)``; the FMUs are
        left at the two half steps' end."""
        self.substep(t, h)
        y_full = self.outputs.values()
        self.restore()
        mid = t + 0.5 * h
        self.substep(t, 0.5 * h)
        self.substep(mid, (t + h) - mid)
        y_half = self.outputs.values()
        self.diff = np.abs(y_full - y_half)
        self.scale = self.atol + self.rtol * np.maximum(np.abs(self.y0), np.abs(y_half))
        ratio = self.diff / self.scale
        worst = int(np.argmax(ratio)) if len(ratio) else 0
        err = float(ratio[worst]) if len(ratio) else 0.0
        if not math.isfinite(err):
            err = math.inf
        return err, worst

    def take(self, t: float, h: float) -> tuple[float, float]:
        """Step from t with a first try of h: ``(the step done, the next step proposed)``."""
        self.y0 = self.outputs.values()
        self.save()
        rejected = False
        while True:
            try:
                err, worst = self._trial(t, h)
            except Stop as stop:
                if not (self.retry and stop.fmi_status == FMI2_DISCARD):
                    raise
                self.restore()
                err, worst = self._discarded(t, h, stop), -1
            if err <= 1.0:
                self.stats.accept(h)
                grow = min(1.0, _factor(err)) if rejected else _factor(err)
                return h, max(self.min_step, h * grow)
            self.stats.rejected += 1
            rejected = True
            if worst >= 0:
                self.restore()
            if h <= self.min_step:
                raise self._too_small(t, h, err, worst)
            h = max(self.min_step, h * (0.5 if worst < 0 else _factor(err)))

    def _discarded(self, t: float, h: float, stop: Stop) -> float:
        if h <= self.min_step:
            raise Stop(
                DIVERGED,
                stop.instance,
                f"step rejected at t = {clean_time(t)!r} down to the minimum step "
                f"{self.min_step!r} s (coupling.min_step): {stop.message}",
                FMI2_DISCARD,
            ) from None
        return math.inf

    def _too_small(self, t: float, h: float, err: float, worst: int) -> Stop:
        name = self.outputs.names[worst]
        y, e, tol = float(self.y0[worst]), float(self.diff[worst]), float(self.scale[worst])
        return Stop(
            DIVERGED,
            self.outputs.instance[worst],
            f"adaptive step: tolerance not met at t = {clean_time(t)!r} with the minimum "
            f"step {h!r} s (coupling.min_step): {name} = {y:.6g} has the error estimate "
            f"|y_H - y_H/2| = {e:.4g}, {err:.4g} times atol + rtol*|y| = {tol:.4g} "
            f"(rtol {self.rtol:g}, atol {self.atol:g})",
        )


def _next_step(h: float, t: float, t_rec: float) -> tuple[float, bool]:
    """The step to try from t towards the record point t_rec: ``(step, lands on t_rec)``."""
    rest = t_rec - t
    if h >= rest * (1 - 1e-12):
        return rest, True
    if h > 0.5 * rest:
        return 0.5 * rest, False  # split the remainder evenly: no sliver before the point
    return h, False


class AdaptiveLoop(Algorithm):
    """The adaptive step (:func:`adaptive_loop`): it chooses its own macro steps between the
    record points, so it drives them itself."""

    name = "adaptive"

    def run(self, control: RunControl) -> int:
        # new_stats(plan) gives an adaptive plan its AdaptiveStats
        assert self.stats is not None and isinstance(self.stats.adaptive, AdaptiveStats)
        return adaptive_loop(
            self.plan.scenario, self.conns, self.sched, self.recorder, control, self.stats.adaptive
        )


def adaptive_loop(
    s: Scenario, conns, sched, recorder, control: RunControl, stats: AdaptiveStats
) -> int:
    """The time loop with the adaptive step: rows at the record points of the fixed-step
    schedule. Returns the accepted steps; a :class:`Stop` leaves with ``steps``, ``time``
    and ``rows`` filled in."""
    from .fixed_step import ALGORITHMS

    ctl = _Controller(s, conns, ALGORITHMS[s.algorithm](conns), stats)
    N, R, base, t0 = sched.n_steps, sched.record_multiple, s.base_step, s.start_time
    h_max = s.coupling.max_step or base
    order = sched.order
    points = list(range(R, N, R)) + [N]
    t, h = t0, h_max
    try:
        recorder.sample(order)
        recorder.record(t0)
        for n_rec in points:
            t_rec = t0 + n_rec * base
            while t < t_rec:
                control.check_signal(t)
                h_try, lands = _next_step(h, t, t_rec)
                done, proposed = ctl.take(t, h_try)
                t = t_rec if lands and done == h_try else t + done
                # a step cut to land keeps the controller's proposal for the next interval
                h = min(h_max, proposed if done < h_try or not lands else max(proposed, h))
            recorder.sample(order)
            recorder.record(t_rec)
            control.report(t_rec)
    except Stop as stop:
        raise control.stopped(stop, stats.accepted, t) from None
    except KeyboardInterrupt:
        raise control.keyboard(stats.accepted, t) from None
    return stats.accepted
