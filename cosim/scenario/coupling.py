"""The ``[coupling]`` table of a scenario: how algebraic loops are treated.

```toml
[coupling]
algebraic_loops = "delay"     # or "iterate": solve every loop at each communication point
tolerance = 1e-8              # |G(u) - u| <= tolerance * (1 + |u|) (max norms)
max_iterations = 50           # loop evaluations (set/get rounds) per communication point
method = "auto"               # "fixed-point", "newton", or "auto": fixed point, then Newton
acceleration = "aitken"       # of the fixed-point iteration: "aitken" or "none"
on_discard = "stop"           # or "retry": roll every FMU back, halve the step, retry
min_step = 1e-9               # s: the smallest step "retry" (and the adaptive step) tries
step_control = "fixed"        # or "adaptive": the macro step from a step-doubling error estimate
rtol = 1e-4                   # adaptive step: relative tolerance ...
atol = 1e-6                   # ... and absolute tolerance of each estimated output
# max_step = 1e-3             # s: the largest adaptive step (default: the base step)
# error_outputs = ["plant.q1"]  # the outputs estimated (default: every connected or recorded
#                               #   Real output)
```

Only words and checks live here (imported by :mod:`cosim.scenario`); the loops are found and
solved by :mod:`cosim.algorithm.loops`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .schema import Checker, ScenarioError, fmt

__all__ = [
    "Coupling",
    "COUPLING_KEYS",
    "LOOP_TREATMENTS",
    "LOOP_METHODS",
    "ACCELERATIONS",
    "STEP_CONTROLS",
    "read_coupling",
    "check_coupling",
    "set_coupling",
]

COUPLING_KEYS = (
    "algebraic_loops",
    "tolerance",
    "max_iterations",
    "method",
    "acceleration",
    "on_discard",
    "min_step",
    "waveform",
    "step_control",
    "rtol",
    "atol",
    "max_step",
    "error_outputs",
)
ON_DISCARD = ("stop", "retry")
LOOP_TREATMENTS = ("delay", "iterate")
LOOP_METHODS = ("auto", "fixed-point", "newton")
ACCELERATIONS = ("aitken", "none")
STEP_CONTROLS = ("fixed", "adaptive")


@dataclass
class Coupling:
    algebraic_loops: str = "delay"
    """``"delay"``: a loop is broken by the algorithm's delay (one communication step on the
    feedback connection); ``"iterate"``: solved at every communication point"""
    tolerance: float = 1e-8
    max_iterations: int = 50
    method: str = "auto"
    acceleration: str = "aitken"
    on_discard: str = "stop"
    """``"stop"``: fmi2Discard from a step stops the run; ``"retry"``: every FMU is rolled back
    (fmi2SetFMUstate), the step halved and retried down to ``min_step``, then the nominal
    step resumes (:mod:`cosim.algorithm.rollback`)"""
    min_step: float = 1e-9
    waveform: bool = False
    """repeat each Jacobi macro step from the saved states until its inputs agree with the
    outputs it produced (:mod:`cosim.algorithm.waveform`)"""
    step_control: str = "fixed"
    """``"fixed"``: every macro step is the base step; ``"adaptive"``: the macro step follows a
    step-doubling error estimate (:mod:`cosim.algorithm.adaptive`)"""
    rtol: float = 1e-4
    atol: float = 1e-6
    max_step: float | None = None
    """the largest adaptive step [s]; None: the base step"""
    error_outputs: list[str] = field(default_factory=list)
    """``instance.variable`` of the Real outputs whose error the adaptive step estimates;
    empty: every Real output that is connected or recorded"""

    @property
    def adaptive(self) -> bool:
        return self.step_control == "adaptive"

    @property
    def iterate(self) -> bool:
        return self.algebraic_loops == "iterate"

    def as_dict(self) -> dict:
        return {
            "algebraic_loops": self.algebraic_loops,
            "tolerance": self.tolerance,
            "max_iterations": self.max_iterations,
            "method": self.method,
            "acceleration": self.acceleration,
            "on_discard": self.on_discard,
            "min_step": self.min_step,
            "waveform": self.waveform,
            "step_control": self.step_control,
            "rtol": self.rtol,
            "atol": self.atol,
            "max_step": self.max_step,
            "error_outputs": list(self.error_outputs),
        }


def read_coupling(c: Checker, data: dict) -> Coupling:
    """``[coupling]`` of a scenario file (problems go to ``c``)."""
    table = c.get(data, "coupling", "", (dict,), "a table [coupling]", default={})
    c.keys(table, "coupling", COUPLING_KEYS)
    d = Coupling()
    loops = c.get(
        table,
        "algebraic_loops",
        "coupling",
        (str,),
        f"one of {', '.join(LOOP_TREATMENTS)}",
        default=d.algebraic_loops,
    )
    tol = c.get(
        table, "tolerance", "coupling", (int, float), "a positive number", default=d.tolerance
    )
    cap = c.get(
        table, "max_iterations", "coupling", (int,), "a positive integer", default=d.max_iterations
    )
    method = c.get(
        table, "method", "coupling", (str,), f"one of {', '.join(LOOP_METHODS)}", default=d.method
    )
    acc = c.get(
        table,
        "acceleration",
        "coupling",
        (str,),
        f"one of {', '.join(ACCELERATIONS)}",
        default=d.acceleration,
    )
    on_discard = c.get(
        table,
        "on_discard",
        "coupling",
        (str,),
        f"one of {', '.join(ON_DISCARD)}",
        default=d.on_discard,
    )
    min_step = c.get(
        table,
        "min_step",
        "coupling",
        (int, float),
        "a positive number of seconds",
        default=d.min_step,
    )
    waveform = c.get(table, "waveform", "coupling", (bool,), "true or false", default=d.waveform)
    control = c.get(
        table,
        "step_control",
        "coupling",
        (str,),
        f"one of {', '.join(STEP_CONTROLS)}",
        default=d.step_control,
    )
    rtol = c.get(table, "rtol", "coupling", (int, float), "a number in [0, 1)", default=d.rtol)
    atol = c.get(table, "atol", "coupling", (int, float), "a number >= 0", default=d.atol)
    max_step = c.get(
        table, "max_step", "coupling", (int, float), "a positive number of seconds", default=None
    )
    error_outputs = c.str_list(
        table, "error_outputs", "coupling", 'a list of "instance.variable" (Real outputs)'
    )
    out = Coupling(
        loops,
        float(tol),
        int(cap),
        method,
        acc,
        on_discard,
        float(min_step),
        bool(waveform),
        control,
        float(rtol),
        float(atol),
        None if max_step is None else float(max_step),
        error_outputs,
    )
    for problem in _problems(out):
        c.add(*problem)
    return out


def _problems(k: Coupling) -> list[tuple[str, str]]:
    out = []
    if k.algebraic_loops not in LOOP_TREATMENTS:
        out.append(
            (
                "coupling.algebraic_loops",
                f"{fmt(k.algebraic_loops)} is not allowed (allowed: {', '.join(LOOP_TREATMENTS)})",
            )
        )
    if not k.tolerance > 0:
        out.append(("coupling.tolerance", f"{fmt(k.tolerance)}: must be positive"))
    if not k.max_iterations >= 1:
        out.append(("coupling.max_iterations", f"{fmt(k.max_iterations)}: must be >= 1"))
    if k.method not in LOOP_METHODS:
        out.append(
            (
                "coupling.method",
                f"{fmt(k.method)} is not allowed (allowed: {', '.join(LOOP_METHODS)})",
            )
        )
    if k.acceleration not in ACCELERATIONS:
        out.append(
            (
                "coupling.acceleration",
                f"{fmt(k.acceleration)} is not allowed (allowed: {', '.join(ACCELERATIONS)})",
            )
        )
    if k.on_discard not in ON_DISCARD:
        out.append(
            (
                "coupling.on_discard",
                f"{fmt(k.on_discard)} is not allowed (allowed: {', '.join(ON_DISCARD)})",
            )
        )
    if not k.min_step > 0:
        out.append(("coupling.min_step", f"{fmt(k.min_step)}: must be positive"))
    return out + _step_control_problems(k)


def _step_control_problems(k: Coupling) -> list[tuple[str, str]]:
    out = []
    if k.step_control not in STEP_CONTROLS:
        out.append(
            (
                "coupling.step_control",
                f"{fmt(k.step_control)} is not allowed (allowed: {', '.join(STEP_CONTROLS)})",
            )
        )
    if not 0 <= k.rtol < 1:
        out.append(("coupling.rtol", f"{fmt(k.rtol)}: must be in [0, 1)"))
    if not k.atol >= 0:
        out.append(("coupling.atol", f"{fmt(k.atol)}: must be >= 0"))
    if k.rtol == 0 and k.atol == 0:
        out.append(
            (
                "coupling.atol",
                "0 with rtol = 0: no error would be accepted; give rtol > 0 or atol > 0",
            )
        )
    if k.max_step is not None and not k.max_step > 0:
        out.append(
            ("coupling.max_step", f"{fmt(k.max_step)}: must be a positive number of seconds")
        )
    elif k.max_step is not None and k.min_step > 0 and k.max_step < k.min_step:
        out.append(
            (
                "coupling.max_step",
                f"{fmt(k.max_step)} is below coupling.min_step = "
                f"{fmt(k.min_step)}; allowed: max_step >= min_step",
            )
        )
    return out


def check_coupling(k: Coupling) -> None:
    problems = _problems(k)
    if problems:
        raise ScenarioError("; ".join(f"{w}: {m}" for w, m in problems))


def set_coupling(
    s,
    algebraic_loops: str | None = None,
    *,
    tolerance: float | None = None,
    max_iterations: int | None = None,
    method: str | None = None,
    step_control: str | None = None,
) -> None:
    """Like ``--coupling`` (and ``--step-control``): change the scenario's treatment of
    algebraic loops (or its step control); checked."""
    k = s.coupling
    if step_control is not None:
        k.step_control = step_control
    if algebraic_loops is not None:
        k.algebraic_loops = algebraic_loops
    if tolerance is not None:
        k.tolerance = float(tolerance)
    if max_iterations is not None:
        k.max_iterations = int(max_iterations)
    if method is not None:
        k.method = method
    check_coupling(k)
