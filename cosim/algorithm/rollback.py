"""Step rejection (``[coupling] on_discard = "retry"``): when an FMU answers a step with
fmi2Discard, every FMU is rolled back to the communication point (fmi2SetFMUstate), the step
is halved and the interval retried in sub-steps, each halved again on a new discard, down to
``min_step``; the next base step is taken at the nominal step again.

Needs FMUs that can get and set their state (``canGetAndSetFMUstate``); refused clearly
otherwise, before any FMU is loaded. Single-rate systems only (every instance steps at the
base step), and not with iterated algebraic loops. Sub-steps follow the same algorithm
(Gauss-Seidel or Jacobi) as the base steps; rows are recorded on the base-step grid, as
without rejection.
"""

from __future__ import annotations

from collections.abc import Callable
from ctypes import byref, c_void_p
from dataclasses import dataclass

from ..fmi.status import DIVERGED, FMI2_DISCARD, FMI2_WARNING, Stop, failure, step_failure
from ..scenario import Scenario, ScenarioError
from .connections import put, read
from .timegrid import clean_time

__all__ = ["RollbackStats", "check_rollback", "with_rollback"]


@dataclass
class RollbackStats:
    rejected: int = 0
    """base steps with at least one fmi2Discard"""
    substeps: int = 0
    """sub-steps taken in their place"""
    min_step: float = 0.0
    """the smallest step that succeeded (0: none needed)"""

    def as_dict(self) -> dict:
        return {
            "rejected_steps": self.rejected,
            "substeps": self.substeps,
            "min_step": self.min_step,
        }


def check_rollback(s: Scenario) -> None:
    """ScenarioError unless "retry" can work with this scenario."""
    if s.coupling.on_discard != "retry":
        return
    problems = []
    cannot = [
        f"{n} ({s.fmus[n].path.name})"
        for n in s.fmus
        if not getattr(s._models[n].coSimulation, "canGetAndSetFMUstate", False)
    ]
    if cannot:
        problems.append(
            'coupling.on_discard = "retry" rolls every FMU back with '
            "fmi2SetFMUstate; these cannot get and set their state "
            f"(canGetAndSetFMUstate): {', '.join(cannot)}"
        )
    multi = [n for n in s.fmus if s.steps_multiple(n) != 1]
    if multi:
        problems.append(
            'coupling.on_discard = "retry" needs every instance to step at the '
            f"base step; these do not: {', '.join(multi)}"
        )
    if s.coupling.iterate:
        problems.append(
            'coupling.on_discard = "retry" cannot be combined with algebraic_loops = "iterate" yet'
        )
    if problems:
        raise ScenarioError("; ".join(problems))


def _states(insts, order: list[int]):
    """``(save, restore)``: every instance's state to one fmi2FMUstate each (reused), and back."""
    states = [c_void_p() for _ in insts]
    get_state, set_state = [], []
    for inst in insts:
        g, st_ = inst.state_functions()
        get_state.append(g)
        set_state.append(st_)
    comps = [inst.component for inst in insts]

    def save() -> None:
        for i in order:
            st = get_state[i](comps[i], byref(states[i]))
            if st > FMI2_WARNING:
                raise failure(st, i, "fmi2GetFMUstate (step rejection)")

    def restore() -> None:
        for i in order:
            st = set_state[i](comps[i], states[i])
            if st > FMI2_WARNING:
                raise failure(st, i, "fmi2SetFMUstate (step rejection)")
            insts[i].state_restored()

    return save, restore


def _substepper(conns, algorithm, order: list[int]) -> Callable[[float, float], None]:
    """``substep(t, h)``: every instance one step of h from t, with the algorithm's transfers."""
    insts = conns.insts
    comps = [inst.component for inst in insts]
    dostep = [inst.raw("fmi2DoStep") for inst in insts]
    before_all, before_step, inputs = algorithm.before_all, algorithm.before_step, conns.inputs
    nonfinite_input = conns.nonfinite_input

    def substep(t: float, h: float) -> None:
        for i in order:
            read(before_all[i])
        for i in order:
            read(before_step[i])
            put(inputs[i], i, nonfinite_input)
            st = dostep[i](comps[i], t, h, 0)
            if st > FMI2_WARNING:
                raise step_failure(st, i, t, h)

    return substep


def with_rollback(
    nominal: Callable, s: Scenario, conns, algorithm, stats: RollbackStats
) -> Callable[[int, float, tuple[int, ...]], None]:
    """Wrap ``nominal(n, t, due)`` (the algorithm's step): save every FMU's state before it,
    and on fmi2Discard from a doStep roll back and cover the base step in halved sub-steps."""
    order = [conns.idx[n] for n in s.effective_order]
    save, restore = _states(conns.insts, order)
    substep = _substepper(conns, algorithm, order)
    base, min_step = s.base_step, s.coupling.min_step

    def cover(t: float, span: float, h: float) -> None:
        """Cover [t, t + span] in steps of h, halving on a discard (state saved at t)."""
        k, n_sub = 0, max(1, round(span / h))
        while k < n_sub:
            ts = t + k * h
            save()
            try:
                substep(ts, h)
                stats.substeps += 1
                if stats.min_step == 0.0 or h < stats.min_step:
                    stats.min_step = h
                k += 1
            except Stop as stop:
                if stop.fmi_status != FMI2_DISCARD:
                    raise
                restore()
                if h / 2 < min_step:
                    raise Stop(
                        DIVERGED,
                        stop.instance,
                        f"step rejected at t = {clean_time(ts)!r} down to the minimum "
                        f"step {min_step!r} s (coupling.min_step): {stop.message}",
                        FMI2_DISCARD,
                    ) from None
                cover(ts, h, h / 2)
                k += 1

    def rolled(n: int, t: float, due: tuple[int, ...]) -> None:
        save()
        try:
            nominal(n, t, due)
        except Stop as stop:
            if stop.fmi_status != FMI2_DISCARD or not stop.message.startswith("fmi2DoStep"):
                raise
            restore()
            stats.rejected += 1
            if base / 2 < min_step:
                raise
            cover(t, base, base / 2)

    return rolled
