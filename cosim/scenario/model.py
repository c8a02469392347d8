"""The scenario's data model: its FMU instances, connections, options and the Scenario itself.

Part of :mod:`cosim.scenario`, which gathers the public names.
"""

from __future__ import annotations

import copy
import pickle
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .coupling import Coupling
from .schema import STEP_RTOL


@dataclass
class FmuConfig:
    """One FMU instance of the scenario."""

    name: str
    path: Path
    step: float | None = None
    """Communication step (s); ``None`` means the base step."""
    parameters: dict[str, Any] = field(default_factory=dict)
    """Values set before initialization (parameters, or any variable with a start value)."""
    inputs: dict[str, Any] = field(default_factory=dict)
    """Constant values of inputs that are not connected."""
    edited: set[str] = field(default_factory=set)
    """The variables given a value on the command line (``--set``, a preset, a study's
    override): they win over every parameter set (:mod:`cosim.scenario.parametersets`)."""


@dataclass(frozen=True)
class Connection:
    source: str
    """source instance name"""
    source_var: str
    target: str
    target_var: str

    @property
    def source_name(self) -> str:
        return f"{self.source}.{self.source_var}"

    @property
    def target_name(self) -> str:
        return f"{self.target}.{self.target_var}"

    def __str__(self) -> str:
        return f"{self.source_name} -> {self.target_name}"


@dataclass
class OptionSpec:
    """A scenario preset reachable from the command line (``[options.NAME]``)."""

    name: str
    help: str = ""
    set: list[str] = field(default_factory=list)
    """``instance.variable`` names that receive the option's value"""
    step: list[str] = field(default_factory=list)
    """instances whose communication step becomes the option's value"""
    simulation: list[str] = field(default_factory=list)
    """``[simulation]`` fields (of :data:`OPTION_SIMULATION_FIELDS`) that become the value"""
    variants: dict[str, Any] = field(default_factory=dict)
    """choice -> scenario file (str, relative) or table of scenario edits"""
    default: Any = None


@dataclass
class Scenario:
    """A co-simulation: the system (instances, connections), the experiment (times, algorithm,
    coupling), what is recorded, the hooks and the build. Read by :func:`cosim.load`, checked
    against the FMUs by :func:`cosim.validate`, run by :func:`cosim.run`; each field is
    documented where it is declared."""

    start_time: float
    """``[simulation] start_time`` [s]"""
    stop_time: float
    """``[simulation] stop_time`` [s]"""
    base_step: float
    """``[simulation] base_step`` [s]: every instance's step is a multiple of it"""
    fmus: dict[str, FmuConfig]
    """instance name -> its FMU, step and values (``[fmus.NAME]``)"""
    connections: list[Connection] = field(default_factory=list)
    """output -> input connections (``[[connections]]``)"""
    algorithm: str = "gauss-seidel"
    """``"gauss-seidel"`` or ``"jacobi"``"""
    order: list[str] = field(default_factory=list)
    """the instances' stepping order (empty: as listed in ``fmus``)"""
    record_interval: float | None = None
    """``None`` means every base step"""
    tolerance: float | None = None
    """the FMUs' relative tolerance for fmi2SetupExperiment (None: their own)"""
    record: list[str] = field(default_factory=list)
    """``instance.variable`` names; the special entries ``"all outputs"`` and ``"inst.*"``
    are expanded by :func:`validate`"""
    stop_condition: str | None = None
    """``"module:function"`` hook, see :mod:`cosim`"""
    postprocess: list[str] = field(default_factory=list)
    """``"module:function"`` hooks run on the result (``[postprocess] hooks``)"""
    plots: list[str] = field(default_factory=list)
    """``"module:function"`` hooks that draw figures (``[postprocess] plots``)"""
    options: dict[str, OptionSpec] = field(default_factory=dict)
    """``[options.NAME]``: the presets the command line can apply"""
    build_hook: str | None = None
    """``[build] hook``: what builds missing FMUs (``"module:function"``)"""
    build_dir: Path | None = None
    """``[build] output_dir``: where the hook writes the FMUs"""
    build_dir_fmi3: Path | None = None
    """``[build] output_dir_fmi3``: where the hook writes the FMI 3.0 builds of the same FMUs"""
    build_fmi_version: int = 2
    """the FMI version the build hook is asked for (:func:`use_fmi_version`)"""
    description: str = ""
    """free text about the scenario"""
    source: str = "<scenario>"
    """where the scenario came from (for messages)"""
    base_dir: Path = field(default_factory=Path.cwd)
    """the directory relative paths are resolved from (the file's)"""
    raw: dict = field(default_factory=dict, repr=False)
    """the dictionary it was read from (for variants)"""
    _models: dict = field(default_factory=dict, repr=False, compare=False)
    """instance -> fmpy ModelDescription, filled by :func:`validate`"""
    coupling: Coupling = field(default_factory=Coupling)
    """``[coupling]``: how algebraic loops are treated (:mod:`cosim.scenario.coupling`)"""
    parameter_sets: list = field(default_factory=list)
    """the :class:`~cosim.scenario.parametersets.ParameterSet` files applied to the instances
    (the scenario file's, then the command line's), merged into their parameters by
    :func:`validate`"""

    # -- derived quantities ----------------------------------------------------------
    def step_of(self, name: str) -> float:
        step = self.fmus[name].step
        return self.base_step if step is None else step

    def steps_multiple(self, name: str) -> int:
        """Communication step of an instance in base steps."""
        return _multiple(self.step_of(name), self.base_step)

    @property
    def n_steps(self) -> int:
        """Number of base steps from start to stop."""
        return _multiple(self.stop_time - self.start_time, self.base_step)

    @property
    def record_multiple(self) -> int:
        if self.record_interval is None:
            return 1
        return _multiple(self.record_interval, self.base_step)

    @property
    def effective_order(self) -> list[str]:
        return list(self.order) if self.order else list(self.fmus)

    def copy(self) -> Scenario:
        """A deep copy. Through pickle, 2.5x faster than copy.deepcopy on this plain data (a
        sweep copies the base scenario once per run); deepcopy if something is unpicklable."""
        try:
            return pickle.loads(pickle.dumps(self, protocol=pickle.HIGHEST_PROTOCOL))
        except Exception:  # noqa: BLE001 - e.g. a callable put in by an API user
            return copy.deepcopy(self)


def _multiple(value: float, base: float) -> int:
    m = round(value / base)
    return int(m)


def is_multiple(value: float, base: float, rtol: float = STEP_RTOL) -> bool:
    """Whether ``value`` is a positive integer multiple of ``base`` (relative tolerance)."""
    if not (value > 0 and base > 0):
        return False
    m = round(value / base)
    return m >= 1 and abs(value - m * base) <= rtol * max(abs(value), base)


def split_name(name: str) -> tuple[str, str]:
    """``"inst.var.with.dots"`` -> ``("inst", "var.with.dots")``; raises ValueError."""
    inst, sep, var = name.partition(".")
    if not sep or not inst or not var:
        raise ValueError(name)
    return inst, var


def _resolve(base_dir: Path, p: str) -> Path:
    path = Path(p).expanduser()
    return path if path.is_absolute() else (base_dir / path)
