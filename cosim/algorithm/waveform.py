"""Waveform iteration of a macro step (``[coupling] waveform = true``, Jacobi).

Jacobi gives every connection the value of its source at the start of the macro step: one step
of delay everywhere. Waveform iteration repeats each macro step from the saved FMU states
(``fmi2GetFMUstate``/``fmi2SetFMUstate``): every instance steps with its inputs held at a guess
of its sources' outputs, the outputs at the end of the step become the next guess, until two
guesses agree within ``coupling.tolerance`` (relative to max(1, |value|)), at most
``coupling.max_iterations`` times. The first guess is Jacobi's (the outputs at the start of the
step); the step that is kept is the one whose inputs agree with the outputs it produced.

So along a chain (no feedback) the result is Gauss-Seidel's: each target sees its source's
output at the end of the step, whatever the order; around a feedback loop the inputs are the
loop's end-of-step values in both directions. Single-rate systems, FMUs that can get and set
their state, Jacobi; not combined with iterated algebraic loops or step rejection (refused
before any FMU is loaded). A step that does not converge stops the run with status error,
naming the time, the residual and the iterations.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..fmi.status import ERROR, FMI2_WARNING, Stop, step_failure
from ..scenario import Scenario, ScenarioError
from .connections import Connections, put, read
from .schedule import Schedule
from .timegrid import clean_time

__all__ = ["WaveformStats", "check_waveform", "waveform_stepper"]


@dataclass
class WaveformStats:
    steps: int = 0
    total: int = 0
    max: int = 0

    def add(self, n: int) -> None:
        self.steps += 1
        self.total += n
        self.max = max(self.max, n)

    def as_dict(self) -> dict:
        return {
            "mean": self.total / self.steps if self.steps else 0.0,
            "max": self.max,
            "steps": self.steps,
        }


def check_waveform(s: Scenario) -> None:
    """ScenarioError unless waveform iteration can run this scenario."""
    if not s.coupling.waveform:
        return
    problems = []
    if s.algorithm != "jacobi":
        problems.append(
            f"coupling.waveform iterates Jacobi macro steps; simulation.algorithm is "
            f'{s.algorithm!r} (set it to "jacobi")'
        )
    cannot = [
        f"{n} ({s.fmus[n].path.name})"
        for n in s.fmus
        if not getattr(s._models[n].coSimulation, "canGetAndSetFMUstate", False)
    ]
    if cannot:
        problems.append(
            "coupling.waveform repeats each step from the saved FMU states; these "
            f"cannot get and set their state (canGetAndSetFMUstate): "
            f"{', '.join(cannot)}"
        )
    multi = [n for n in s.fmus if s.steps_multiple(n) != 1]
    if multi:
        problems.append(
            "coupling.waveform needs every instance to step at the base step; these "
            f"do not: {', '.join(multi)}"
        )
    if s.coupling.iterate or s.coupling.on_discard == "retry":
        problems.append(
            'coupling.waveform cannot be combined with algebraic_loops = "iterate" '
            'or on_discard = "retry"'
        )
    if problems:
        raise ScenarioError("; ".join(problems))


def waveform_stepper(
    s: Scenario, conns: Connections, sched: Schedule, algorithm, stats: WaveformStats
) -> Callable[[int, float, tuple[int, ...]], None]:
    """``step(n, t, due)``: one macro step by waveform iteration (see the module docstring)."""
    from .rollback import _states

    insts = conns.insts
    order = list(range(len(insts)))
    save, restore = _states(insts, order)
    comps = [inst.component for inst in insts]
    dostep = [inst.raw("fmi2DoStep") for inst in insts]
    reads = algorithm.before_all  # Jacobi: every source's outputs into its targets' buffers
    inputs = conns.inputs
    buffers = [sets.buffer for per in inputs for sets in per]
    N, base = sched.n_steps, sched.base_step
    tol, cap = s.coupling.tolerance, s.coupling.max_iterations
    nonfinite_input = conns.nonfinite_input

    def guess() -> list[float]:
        return [v for buf in buffers for v in buf]

    def step(n: int, t: float, due: tuple[int, ...]) -> None:
        h = base if n + 1 <= N else (N - n) * base
        for i in due:
            read(reads[i])
        u = guess()
        save()
        residual = 0.0
        for k in range(1, cap + 1):
            for i in due:
                put(inputs[i], i, nonfinite_input)
                st = dostep[i](comps[i], t, h, 0)
                if st > FMI2_WARNING:
                    raise step_failure(st, i, t, h)
            for i in due:
                read(reads[i])
            new = guess()
            residual = max((abs(a - b) / max(1.0, abs(b)) for a, b in zip(new, u)), default=0.0)
            if residual <= tol:
                stats.add(k)
                return
            restore()
            u = new
        raise Stop(
            ERROR,
            None,
            f"waveform iteration did not converge at t = {clean_time(t)!r}: "
            f"residual {residual:.3g} after {cap} iterations (coupling.max_iterations; "
            f"tolerance {tol:g}; a smaller macro step contracts more)",
        )

    return step
