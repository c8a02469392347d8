"""A fake FMU instance for the master's algorithm tests, in the manner of a mock slave: no FMU
is built or loaded, each output is a Python function of time and the inputs.

The stepping loop (:mod:`cosim.algorithm.fixed_step`) and the data paths
(:mod:`cosim.algorithm.connections`) reach an instance through its attributes ``name``,
``index``, ``variables`` (name -> variable with ``type``, ``valueReference``, ``causality``)
and ``component``, and through the C entry points ``raw(name)`` / ``raw_untyped(name)`` of
:class:`cosim.fmi.instance.Instance`, called with ctypes arrays. :class:`FakeInstance`
provides the same, the entry points being Python functions that read and write those arrays,
so the real loop, the real connection tables and the real schedule run over it unchanged.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import SimpleNamespace

__all__ = ["FakeInstance", "FakeScenario"]

OK, ERROR = 0, 3


@dataclass
class FakeVariable:
    name: str
    valueReference: int
    causality: str
    type: str = "Real"


class FakeInstance:
    """An instance with Real inputs and outputs; ``outputs[name](t, inputs) -> value``.

    Parameters
    ----------
    name : str
        The instance name.
    index : int
        Its index in the run (the order of the instance list).
    inputs : sequence of str
        Real input names (start value 0.0).
    outputs : mapping of str to callable
        ``f(t, u)`` with ``t`` [s] the time the value belongs to and ``u`` a dict of the
        current inputs: evaluated at the start time and at the end of every step, as an FMU
        whose outputs are a function of its state at its communication points.
    t0 : float
        Start time [s].
    fail_at : float or None
        A ``fmi2DoStep`` that starts at this time [s] returns fmi2Error.

    Attributes
    ----------
    steps : list of (float, float, dict)
        ``(t, h, inputs)`` for every ``fmi2DoStep``: the start [s], the step size [s] and the
        inputs the step saw.
    """

    def __init__(
        self,
        name: str,
        index: int,
        inputs=(),
        outputs: Mapping[str, Callable] = (),
        t0: float = 0.0,
        fail_at: float | None = None,
    ):
        self.name, self.index = name, index
        self.component = object()
        self.state = "initialized"
        self.fail_at = fail_at
        self.steps: list[tuple[float, float, dict]] = []
        self._functions = dict(outputs)
        names = [*inputs, *self._functions]
        self.variables = {
            n: FakeVariable(n, vr, "input" if n in inputs else "output")
            for vr, n in enumerate(names)
        }
        self._by_vr = {v.valueReference: v.name for v in self.variables.values()}
        self.values = {n: 0.0 for n in names}
        self._update(t0)

    def _inputs(self) -> dict:
        return {n: self.values[n] for n, v in self.variables.items() if v.causality == "input"}

    def _update(self, t: float) -> None:
        u = self._inputs()
        for n, f in self._functions.items():
            self.values[n] = float(f(t, u))

    # -- the Instance interface the loop uses ---------------------------------------------
    def set_values(self, values: Mapping[str, float]) -> None:
        for n, x in values.items():
            self.values[n] = float(x)

    def do_step(self, t: float, h: float) -> int:
        if self.fail_at is not None and t == self.fail_at:
            return ERROR
        self.steps.append((t, h, self._inputs()))
        self._update(t + h)
        return OK

    def get_real(self, vrs) -> list[float]:
        return [self.values[self._by_vr[vr]] for vr in vrs]

    def set_real(self, vrs, values) -> None:
        for vr, x in zip(vrs, values):
            self.values[self._by_vr[vr]] = float(x)

    def raw(self, fname: str) -> Callable:
        if fname == "fmi2DoStep":
            return lambda comp, t, h, no_set_prior: self.do_step(t, h)
        raise KeyError(fname)

    def raw_untyped(self, fname: str) -> Callable:
        def get(comp, vrs, n, out):
            for k, x in enumerate(self.get_real(vrs[k] for k in range(n.value))):
                out[k] = x
            return OK

        def set_(comp, vrs, n, buf):
            self.set_real([vrs[k] for k in range(n.value)], [buf[k] for k in range(n.value)])
            return OK

        return {"fmi2GetReal": get, "fmi2SetReal": set_}[fname]


@dataclass
class FakeScenario:
    """The fields of a scenario the schedule, the connection tables and the delay calculation
    read; ``multiples[name]``: the instance's step in base steps."""

    multiples: dict[str, int]
    connections: list
    algorithm: str = "gauss-seidel"
    order: list[str] | None = None
    base_step: float = 0.25
    """[s] (a binary fraction: times are exact)"""
    n_steps: int = 8
    record_multiple: int = 1
    fmus: dict = field(default_factory=dict)

    def __post_init__(self):
        self.fmus = {n: SimpleNamespace(name=n) for n in self.multiples}

    @property
    def effective_order(self) -> list[str]:
        return list(self.order or self.multiples)

    def steps_multiple(self, name: str) -> int:
        return self.multiples[name]

    def step_of(self, name: str) -> float:
        return self.multiples[name] * self.base_step
