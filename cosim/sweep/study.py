"""Study files: a base scenario and the runs to make of it (``cosim sweep``).

A study is a TOML file (schema in ``docs/sweep.md``)::

    [study]
    scenario = "../scenarios/paper.toml"   # relative to the study file
    name = "eps"                           # default: the file name

    [base]                                 # overrides applied to every run
    "simulation.duration" = 0.2

    [grid]                                 # Cartesian product of these values
    "options.eps" = [1e-5, 1e-4, 1e-3]
    "plant.delta_m" = [0.0, 0.816, 1.632]

    [[cases]]                              # optional explicit list, crossed with the grid
    "options.controller" = "pdc"

    [random]                               # optional random samples, crossed with the rest
    samples = 8
    seed = 1
    parameters = { "plant.k_t" = { loguniform = [1e4, 1e6] } }

Override keys (the same everywhere):

* ``simulation.FIELD`` -- ``start_time``, ``stop_time``, ``duration``, ``base_step``,
  ``algorithm``, ``record_interval``, ``tolerance``; and ``simulation.macro_step``, which sets
  the base step *and* every instance's communication step (the macro step H);
* ``fmus.INST.step`` -- an instance's communication step;
* ``fmus.INST.parameters.VAR`` / ``fmus.INST.inputs.VAR``, or the short form ``INST.VAR``
  (as ``cosim run --set``: a constant input if the scenario gives one, else a parameter);
* ``options.NAME`` -- a preset of the scenario's ``[options]`` table (payload, eps,
  controller, ...), applied as ``cosim run --NAME VALUE``.

One run = (base scenario, override dict). :func:`apply_overrides` turns it into a
:class:`~cosim.scenario.Scenario` with the scenario module's own mechanisms (``apply_option``,
``set_value``, ``check``); :func:`load_study` checks the whole study, every run included,
against the FMUs' model descriptions before anything runs, and raises :class:`StudyError`
(the CLI's exit status 2) naming the field, the value and what is allowed.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import scenario as sc
from ..scenario import Scenario, ScenarioError
from ..scenario.schema import (
    VALUE_TYPES as _VALUE_TYPES,
    Checker,
    fmt as _fmt,
    suggest as _suggest,
    type_name as _tname,
)

__all__ = [
    "StudyError",
    "Study",
    "Run",
    "load_study",
    "study_from_dict",
    "apply_overrides",
    "run_id",
    "classify_key",
    "SIM_FIELDS",
    "ISOLATIONS",
]

SIM_FIELDS = (
    "start_time",
    "stop_time",
    "duration",
    "base_step",
    "algorithm",
    "record_interval",
    "tolerance",
    "macro_step",
)
ISOLATIONS = ("auto", "subprocess", "worker")
DISTRIBUTIONS = ("uniform", "loguniform", "normal", "choice", "integers", "relative_uniform")
RELATIVE_DISTRIBUTIONS = ("relative_uniform",)
"""distributions about the run's own (nominal) value: ``relative_uniform = r`` samples
``nominal * (1 + U(-r, r))``, 0 < r < 1"""
EXPRESSION_FUNCTIONS = ("abs", "min", "max")
"""the functions an ``{expr = "..."}`` value may call"""

_TOP_KEYS = ("study", "base", "grid", "cases", "random", "metrics", "plots", "convergence")
SIGNAL_METRICS = {
    "rms": 1,
    "max_abs": 1,
    "mean": 1,
    "final": 1,
    "integral_abs": 1,
    "rms_increment": 1,
    "max_abs_increment": 1,
    "rms_diff": 2,
    "max_abs_diff": 2,
}
"""[metrics] operations on recorded signals and how many signals each takes"""
_STUDY_KEYS = ("scenario", "name", "description", "isolation", "timeout", "retries", "save")
_RANDOM_KEYS = ("samples", "seed", "parameters")
_PLOTS_KEYS = ("metrics", "x", "lines", "logx", "logy")
_CONV_KEYS = ("parameter", "signals", "group", "reference", "metric")


class StudyError(ValueError):
    """The study file is invalid. ``cosim sweep`` maps it to exit status 2."""


# --------------------------------------------------------------------------------------
# data model


@dataclass
class Run:
    """One co-simulation of the study."""

    index: int
    """position in the study (rows of sweep.csv are in this order)"""
    overrides: dict[str, Any]
    """the full override dict: [base] merged with this run's values"""
    varied: dict[str, Any]
    """only the values that vary across the study (grid, cases, random)"""
    id: str = ""

    def __post_init__(self):
        if not self.id:
            self.id = run_id(self.overrides)


@dataclass
class Study:
    path: Path
    name: str
    scenario_path: Path
    description: str = ""
    isolation: str = "auto"
    timeout: float | None = 1800.0
    retries: int = 2
    save: list[str] = field(default_factory=list)
    base: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, list] = field(default_factory=dict)
    cases: list[dict[str, Any]] = field(default_factory=list)
    random: dict[str, Any] = field(default_factory=dict)
    plots: dict[str, Any] = field(default_factory=dict)
    convergence: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, dict] = field(default_factory=dict)
    """name -> {"op": ..., "signals": [...], "after": seconds}"""
    runs: list[Run] = field(default_factory=list)
    duplicates: int = 0
    parameter_sets: list[list] = field(default_factory=list)
    """``cosim sweep --parameters``: ``[instance or None, file, sha256 of its content]``,
    applied to every run"""
    designs: dict[str, list[dict]] = field(default_factory=dict)
    """the instances designed in every run, with their providers
    (:func:`cosim.sweep.designs.designed_instances`)"""
    raw: dict = field(default_factory=dict, repr=False)

    @property
    def parameters(self) -> list[str]:
        """Every override key, in a stable order: base first, then the varied ones."""
        keys: list[str] = []
        for r in self.runs:
            for k in r.overrides:
                if k not in keys:
                    keys.append(k)
        return keys

    @property
    def derived(self) -> list[str]:
        """The keys given as ``{expr = "..."}``: they follow other keys, they are no axis."""
        out = [k for k, v in self.base.items() if isinstance(v, dict)]
        for case in self.cases:
            out += [k for k, v in case.items() if isinstance(v, dict) and k not in out]
        return out

    @property
    def sampled(self) -> list[str]:
        """The ``[random]`` keys (one value per sample: no line or facet of the plots)."""
        return list((self.random or {}).get("parameters", {}))

    @property
    def swept(self) -> list[str]:
        """The keys whose value differs between runs."""
        out = []
        for k in self.parameters:
            values = {_canon(r.overrides.get(k)) for r in self.runs}
            if len(values) > 1:
                out.append(k)
        return out

    def scenario_sha256(self) -> str:
        return hashlib.sha256(self.scenario_path.read_bytes()).hexdigest()

    def fingerprint(self) -> dict:
        """What defines the results: the scenario file's content, every run, what is saved.

        Execution settings (isolation, timeout, retries, plots) are left out: changing them
        does not change a run's result."""
        return {
            "scenario": str(self.scenario_path.resolve()),
            "scenario_sha256": self.scenario_sha256(),
            "runs": sorted(r.id for r in self.runs),
            "save": sorted(set(self.save) | set(self.convergence.get("signals", []))),
            "metrics": {k: self.metrics[k] for k in sorted(self.metrics)},
            # the command line's parameter sets, by content (none: the key is absent, so the
            # fingerprints of studies without sets stay what they were)
            **({"parameter_sets": self.parameter_sets} if self.parameter_sets else {}),
        }

    def hash(self) -> str:
        text = json.dumps(self.fingerprint(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @property
    def signals(self) -> list[str]:
        """Recorded signals to keep per run (``[study] save`` and the convergence signals)."""
        out = list(self.save)
        for s in self.convergence.get("signals", []):
            if s not in out:
                out.append(s)
        return out


# --------------------------------------------------------------------------------------
# hashing


def _canon(value: Any) -> Any:
    """Canonical form for hashing: integers and floats with the same value hash equally."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, (int, float)):
        return float(value)
    return value


def run_id(overrides: dict[str, Any]) -> str:
    """A stable id of a run: a hash of its override dict (key order does not matter)."""
    text = json.dumps({k: _canon(v) for k, v in sorted(overrides.items())}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


# --------------------------------------------------------------------------------------
# override keys


def classify_key(key: str, s: Scenario | None = None) -> tuple:
    """``("simulation", field)``, ``("option", name)``, ``("step", inst)``,
    ``("parameter", inst, var)``, ``("input", inst, var)`` or ``("set", inst, var)``.

    Raises :class:`ScenarioError` for a malformed key (or an unknown instance when ``s`` is
    given)."""
    if key == CASE_KEY:
        return ("case",)
    if not isinstance(key, str) or "." not in key:
        raise ScenarioError(
            f"{key!r} is not an override key; expected simulation.FIELD, "
            f"coupling.FIELD, options.NAME, fmus.INST.step, "
            f"fmus.INST.parameters.VAR or INST.VAR"
        )
    head, _, rest = key.partition(".")
    if head == "coupling":
        if rest not in STUDY_COUPLING_FIELDS:
            raise ScenarioError(
                f"unknown coupling field {rest!r}"
                f"{_suggest(rest, STUDY_COUPLING_FIELDS)} (allowed: "
                f"{', '.join(STUDY_COUPLING_FIELDS)})"
            )
        return ("coupling", rest)
    if head == "simulation":
        if rest not in SIM_FIELDS:
            raise ScenarioError(
                f"unknown simulation field {rest!r}{_suggest(rest, SIM_FIELDS)}"
                f" (allowed: {', '.join(SIM_FIELDS)})"
            )
        return ("simulation", rest)
    if head == "options":
        if s is not None and rest not in s.options:
            avail = ", ".join(s.options) or "none"
            raise ScenarioError(
                f"the scenario {s.source} has no [options.{rest}]"
                f"{_suggest(rest, s.options)} (options: {avail})"
            )
        return ("option", rest)
    if head == "fmus":
        inst, _, tail = rest.partition(".")
        if not inst or not tail:
            raise ScenarioError(
                f"{key!r}: expected fmus.INST.step, fmus.INST.parameters.VAR "
                f"or fmus.INST.inputs.VAR"
            )
        _check_instance(inst, s)
        if tail == "step":
            return ("step", inst)
        kind, _, var = tail.partition(".")
        if kind in ("parameters", "inputs") and var:
            return ("parameter" if kind == "parameters" else "input", inst, var)
        raise ScenarioError(
            f"{key!r}: after fmus.{inst}. expected 'step', 'parameters.VAR' "
            f"or 'inputs.VAR'{_suggest(tail.split('.')[0], ('step', 'parameters', 'inputs'))}"
        )
    inst, var = head, rest
    _check_instance(inst, s)
    return ("set", inst, var)


def _check_instance(inst: str, s: Scenario | None) -> None:
    if s is not None and inst not in s.fmus:
        raise ScenarioError(
            f"unknown instance {inst!r}{_suggest(inst, s.fmus)} (instances: "
            f"{', '.join(s.fmus)}; or simulation.FIELD, options.NAME)"
        )


#: ``[[cases]] case = "name"``: a case's label, a column of the tables and a line of the plots;
#: not applied to the scenario
CASE_KEY = "case"

_PHASE = {
    "option_variant": 0,
    "option_edit": 0.5,
    "simulation": 1,
    "coupling": 1,
    "option": 2,
    "step": 3,
    "parameter": 4,
    "input": 4,
    "set": 4,
    "case": 5,
}
#: ``coupling.FIELD`` override keys: the scenario's [coupling] (docs/master.md), e.g. an axis
#: ``"coupling.algebraic_loops" = ["delay", "iterate"]``
STUDY_COUPLING_FIELDS = (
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
)


def apply_overrides(base: Scenario, overrides: dict[str, Any]) -> Scenario:
    """A copy of ``base`` with the overrides applied (the base is not modified).

    Order: variant presets (those that choose a scenario file first, as they replace the
    scenario; then those whose choice is a table of edits), simulation fields, other presets,
    communication steps, then parameter and input values; then the structural check of
    :func:`cosim.scenario.check`. Raises :class:`ScenarioError` naming the key."""
    s = base.copy()
    items = []
    for key, value in overrides.items():
        kind = classify_key(key)
        phase = kind[0]
        if phase == "option":
            rank = sc.variant_rank(s, kind[1], value)
            if rank is not None:  # a variant: a scenario file first, a table of edits after
                phase = "option_edit" if rank else "option_variant"
        items.append((_PHASE[phase], key, kind, value))
    items.sort(key=lambda t: t[0])
    for _, key, kind, value in items:
        try:
            s = _apply_one(s, kind, value)
        except ScenarioError as e:
            raise ScenarioError(f"{key} = {_fmt(value)}: {e}") from None
    try:
        sc.check(s)
    except ScenarioError as e:
        raise ScenarioError(f"with {_describe(overrides)}: {e}") from None
    return s


def _describe(overrides: dict) -> str:
    return ", ".join(f"{k} = {_fmt(v)}" for k, v in overrides.items()) or "no overrides"


def _number(value: Any, what: str, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{_fmt(value)} is a {_tname(value)}; expected {what}")
    value = float(value)
    if not math.isfinite(value) or (positive and not value > 0):
        raise ScenarioError(f"{_fmt(value)}: expected {what}")
    return value


def _apply_coupling(s: Scenario, field: str, value: Any) -> Scenario:
    """``[coupling] FIELD = value``, checked as in a scenario file (the same reader)."""
    from ..scenario.coupling import read_coupling
    from ..scenario.schema import Checker

    table = {k: v for k, v in s.coupling.as_dict().items() if v is not None}
    table[field] = value
    c = Checker("override")
    coupling = read_coupling(c, {"coupling": table})
    if c.problems:
        raise ScenarioError(
            "; ".join(
                p.split(": ", 1)[-1] if p.startswith(f"coupling.{field}") else p for p in c.problems
            )
        )
    s.coupling = coupling
    return s


def _apply_one(s: Scenario, kind: tuple, value: Any) -> Scenario:
    what = kind[0]
    if what == "case":
        if not isinstance(value, str) or not value:
            raise ScenarioError(f"{_fmt(value)}: a case's label is a non-empty string")
        return s
    if what == "coupling":
        return _apply_coupling(s, kind[1], value)
    if what == "simulation":
        f = kind[1]
        if f == "algorithm":
            if value not in sc.ALGORITHMS:
                raise ScenarioError(
                    f"{_fmt(value)} is not allowed"
                    f"{_suggest(str(value), sc.ALGORITHMS)} (allowed: "
                    f"{', '.join(sc.ALGORITHMS)})"
                )
            s.algorithm = value
        elif f == "duration":
            s.stop_time = s.start_time + _number(value, "a positive number of seconds")
        elif f == "start_time":
            length = s.stop_time - s.start_time
            s.start_time = _number(value, "a number of seconds", positive=False)
            s.stop_time = s.start_time + length
        elif f == "stop_time":
            s.stop_time = _number(value, "a number of seconds", positive=False)
        elif f == "base_step":
            s.base_step = _number(value, "a positive number of seconds")
        elif f == "macro_step":
            h = _number(value, "a positive number of seconds")
            s.base_step = h
            for fc in s.fmus.values():
                fc.step = h
        elif f == "record_interval":
            s.record_interval = _number(value, "a positive number of seconds")
        elif f == "tolerance":
            s.tolerance = _number(value, "a positive number")
        return s
    if what == "option":
        return sc.apply_option(s, kind[1], value)
    if what == "step":
        inst = kind[1]
        if inst not in s.fmus:
            _check_instance(inst, s)
        s.fmus[inst].step = _number(value, "a positive number of seconds")
        return s
    inst, var = kind[1], kind[2]
    _check_instance(inst, s)
    if not isinstance(value, _VALUE_TYPES):
        raise ScenarioError(
            f"{_fmt(value)} is a {_tname(value)}; expected a number, a boolean or a string"
        )
    f = s.fmus[inst]
    if what == "parameter":
        f.parameters[var] = value
        f.edited.add(var)  # a run's own value: stronger than any parameter set
    elif what == "input":
        f.inputs[var] = value
    else:
        sc.set_value(s, inst, var, value)
    return s


# --------------------------------------------------------------------------------------
# loading


class _Checker(Checker):
    """The scenario checker, raising StudyError, with the study file's table helpers."""

    error = StudyError
    kind = "study"

    def table(self, data: dict, key: str, where: str = "") -> dict:
        value = data.get(key, {})
        if not isinstance(value, dict):
            self.add(
                f"{where}{key}",
                f"{_fmt(value)} is a {_tname(value)}; expected a table [{where}{key}]",
            )
            return {}
        return value

    def str_list(
        self, table: dict, key: str, where: str, what: str = "a list of strings"
    ) -> list[str]:
        value = table.get(key, [])
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            self.add(f"{where}.{key}", f"{_fmt(value)}: expected {what}")
            return []
        return list(value)


def _check_value(
    c: _Checker,
    where: str,
    value: Any,
    expr_ok: bool = False,
    key: str = "",
    scenario: Scenario | None = None,
) -> bool:
    if expr_ok and isinstance(value, dict):
        return _check_expression(c, where, value, key, scenario)
    if not isinstance(value, _VALUE_TYPES):
        c.add(
            where, f"{_fmt(value)} is a {_tname(value)}; expected a number, a boolean or a string"
        )
        return False
    if isinstance(value, float) and not math.isfinite(value):
        c.add(where, f"{_fmt(value)} is not finite")
        return False
    return True


def _check_key(
    c: _Checker, where: str, key: str, s: Scenario | None, case_ok: bool = False
) -> bool:
    if key == CASE_KEY and not case_ok:
        c.add(where, f'{key!r} is a case\'s label; give it in [[cases]] (case = "name")')
        return False
    try:
        classify_key(key, s)
    except ScenarioError as e:
        c.add(where, str(e))
        return False
    return True


def load_study(path: str | Path, validate: bool = True, parameter_sets=()) -> Study:
    """Read a study file, expand its runs and (by default) validate every run against the base
    scenario and its FMUs. Raises :class:`StudyError`."""
    path = Path(path)
    if not path.exists():
        raise StudyError(f"study file not found: {path}")
    if path.is_dir():
        raise StudyError(f"study path is a directory, not a file: {path}")
    try:
        data = sc.read_toml(path, "study")
    except ScenarioError as e:
        raise StudyError(str(e)) from None
    return study_from_dict(data, path, validate=validate, parameter_sets=parameter_sets)


def study_from_dict(
    data: dict, path: str | Path, validate: bool = True, parameter_sets=()
) -> Study:
    """Build a :class:`Study` from a dictionary shaped like the study file: every problem is
    collected (one :class:`StudyError` lists them all); the runs are expanded and, with
    ``validate``, checked against the FMUs. ``parameter_sets``: ``[INSTANCE=]FILE.ssv``
    (``cosim sweep --parameters``), applied to every run."""
    path = Path(path)
    c = _Checker(str(path))
    c.keys(data, "", _TOP_KEYS)
    head = _read_study(c, data, path)
    scen = head.pop("scen")
    scenario_path = (path.resolve().parent / scen) if scen else Path()
    base_scenario = None
    if scen:
        try:
            base_scenario = sc.load(scenario_path)
        except ScenarioError as e:
            c.add("study.scenario", f"{scen!r}: {e}")
    sets = _read_parameter_sets(c, base_scenario, parameter_sets)
    base = c.table(data, "base")
    for k, v in base.items():
        if _check_value(c, f"base.{k!r}", v, expr_ok=True, key=k, scenario=base_scenario):
            _check_key(c, f"base.{k!r}", k, base_scenario)
    grid_raw, grid = _read_grid(c, data, base, base_scenario)
    cases_raw, cases = _read_cases(c, data, grid_raw, base_scenario)
    rnd, random_spec = _read_random(c, data, base, grid_raw, cases_raw, base_scenario)
    if not grid_raw and not cases_raw and not rnd and "grid" not in data:
        c.add("grid", "the study defines no runs; give [grid], [[cases]] or [random]")
    _check_run_count(c, grid_raw, cases_raw, rnd)

    metrics = _read_metrics(c, data)
    plots = _read_plots(c, data)
    conv = _read_convergence(c, data, grid_raw)
    _check_metric_names(c, metrics, base, grid_raw, cases_raw, rnd)
    c.raise_if_any()

    timeout = head.pop("timeout")
    study = Study(
        path=path,
        scenario_path=scenario_path,
        timeout=float(timeout) if timeout else None,
        base=dict(base),
        grid=grid,
        cases=cases,
        random=random_spec,
        plots=plots,
        convergence=conv,
        metrics=metrics,
        raw=copy.deepcopy(data),
        **head,
    )
    study.parameter_sets = sets
    study.runs, study.duplicates = expand(study, base_scenario)
    if base_scenario is not None:
        from .designs import designed_instances

        study.designs = designed_instances(
            classify_key(k, base_scenario) for k in study.parameters if k != CASE_KEY
        )
    _check_after_expansion(study)
    if validate:
        validate_runs(study, base_scenario)
    return study


def _read_parameter_sets(c: _Checker, base: Scenario | None, arguments) -> list[list]:
    """``--parameters [INSTANCE=]FILE`` read (a problem naming the file otherwise);
    ``[instance, file, sha256]`` each (every run adds them to its scenario, after its
    overrides: :func:`with_parameter_sets`)."""
    from ..scenario.parametersets import (
        COMMAND_LINE_LEVEL,
        parse_parameters_argument,
        read_parameter_set,
    )

    out: list[list] = []
    for text in arguments if base is not None else ():
        try:
            instance, path = parse_parameters_argument(text)
            ps = read_parameter_set(path.resolve(), "--parameters", instance, COMMAND_LINE_LEVEL)
        except ScenarioError as e:
            c.add("", str(e))
            continue
        digest = hashlib.sha256(ps.path.read_bytes()).hexdigest()
        out.append([instance, str(ps.path), digest])
    return out


def with_parameter_sets(s: Scenario, sets: list | None) -> Scenario:
    """``s`` with the study's command-line parameter sets (``Study.parameter_sets``: ``[instance,
    file, sha256]``) added, read again here (ScenarioError if a file changed since the study
    was checked: the runs would not be those checked)."""
    from ..scenario.parametersets import COMMAND_LINE_LEVEL, read_parameter_set

    for instance, path, digest in sets or ():
        ps = read_parameter_set(path, "--parameters", instance, COMMAND_LINE_LEVEL)
        if hashlib.sha256(Path(path).read_bytes()).hexdigest() != digest:
            raise ScenarioError(
                f"--parameters {path}: changed since the study was checked; allowed: the "
                f"file as it was when the sweep started"
            )
        s.parameter_sets.append(ps)
    return s


def _plain_name(c: _Checker, where: str, value: str) -> bool:
    """Whether ``value`` can be one component of a path (:func:`cosim.scenario.datafiles.
    check_path_name`); if not, the problem is added to ``c``."""
    from ..scenario.datafiles import check_path_name

    try:
        check_path_name(value, where)
    except ScenarioError as e:
        c.add(where, str(e).partition(" = ")[2] or str(e))
        return False
    return True


def _read_study(c: _Checker, data: dict, path: Path) -> dict:
    """``[study]``: the base scenario (``scen``, as written), name, description, isolation,
    timeout, retries, saved signals."""
    st = c.table(data, "study")
    if "study" not in data:
        c.add("study", 'missing; expected a table [study] with at least scenario = "FILE"')
    c.keys(st, "study", _STUDY_KEYS)
    scen = st.get("scenario")
    if "study" in data and scen is None:
        c.add(
            "study.scenario",
            "missing; expected the path of the base scenario (TOML), relative to the study file",
        )
    elif scen is not None and not isinstance(scen, str):
        c.add("study.scenario", f"{_fmt(scen)} is a {_tname(scen)}; expected a file path")
        scen = None
    name = st.get("name", path.stem)
    if not isinstance(name, str) or not name:
        c.add("study.name", f"{_fmt(name)}: expected a non-empty string")
        name = path.stem
    elif not _plain_name(c, "study.name", name):  # out/sweeps/NAME: never outside it
        name = path.stem
    description = st.get("description", "")
    if not isinstance(description, str):
        c.add("study.description", f"{_fmt(description)}: expected a string")
        description = ""
    isolation = st.get("isolation", "auto")
    if isolation not in ISOLATIONS:
        c.add(
            "study.isolation",
            f"{_fmt(isolation)} is not allowed"
            f"{_suggest(str(isolation), ISOLATIONS)} (allowed: "
            f"{', '.join(ISOLATIONS)})",
        )
        isolation = "auto"
    timeout = st.get("timeout", 1800.0)
    if (
        isinstance(timeout, bool)
        or not isinstance(timeout, (int, float))
        or timeout < 0
        or not math.isfinite(timeout)
    ):
        c.add("study.timeout", f"{_fmt(timeout)}: expected a number of seconds >= 0 (0: none)")
        timeout = 1800.0
    retries = st.get("retries", 2)
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        c.add("study.retries", f"{_fmt(retries)}: expected an integer >= 0")
        retries = 2
    save = c.str_list(st, "save", "study")
    return {
        "scen": scen,
        "name": name,
        "description": description,
        "isolation": isolation,
        "timeout": timeout,
        "retries": retries,
        "save": save,
    }


def _read_grid(c: _Checker, data: dict, base: dict, base_scenario) -> tuple[dict, dict]:
    """``[grid]``: (the table as written, the keys whose values are valid)."""
    grid_raw = c.table(data, "grid")
    grid: dict[str, list] = {}
    if "grid" in data and isinstance(data["grid"], dict) and not grid_raw:
        c.add("grid", "empty grid; give at least one key = [values] (or remove [grid])")
    for k, values in grid_raw.items():
        where = f"grid.{k!r}"
        if not isinstance(values, list):
            c.add(
                where,
                f"{_fmt(values)} is a {_tname(values)}; expected a non-empty array of "
                f"values (a single value belongs in [base])",
            )
            continue
        if not values:
            c.add(where, "empty list of values; give at least one value")
            continue
        ok = all(_check_value(c, f"{where}[{i}]", v) for i, v in enumerate(values))
        if len({json.dumps(_canon(v)) for v in values}) != len(values):
            c.add(where, f"{_fmt(values)}: the same value appears twice")
            ok = False
        if _check_key(c, where, k, base_scenario) and ok:
            grid[k] = values
        if k in base:
            c.add(where, f"{k!r} is also given in [base]; give it in one place")
    return grid_raw, grid


def _read_cases(c: _Checker, data: dict, grid_raw: dict, base_scenario) -> tuple[list, list[dict]]:
    """``[[cases]]``: (the list as written, the valid cases)."""
    cases_raw = data.get("cases", [])
    cases: list[dict] = []
    if not isinstance(cases_raw, list) or not all(isinstance(x, dict) for x in cases_raw):
        c.add("cases", "expected an array of tables [[cases]]")
        cases_raw = []
    if "cases" in data and isinstance(cases_raw, list) and not cases_raw:
        c.add("cases", "empty list of cases")
    for i, case in enumerate(cases_raw):
        if not case:
            c.add(f"cases[{i}]", "empty case; give at least one key = value")
        good = True
        for k, v in case.items():
            where = f"cases[{i}].{k!r}"
            if k == CASE_KEY and (not isinstance(v, str) or not v):
                c.add(where, f"{_fmt(v)}: a case's label is a non-empty string")
                good = False
                continue
            if k == CASE_KEY and not _plain_name(c, where, v):  # a label names plot files
                good = False
                continue
            good &= _check_value(
                c, where, v, expr_ok=True, key=k, scenario=base_scenario
            ) and _check_key(c, where, k, base_scenario, case_ok=True)
            if k in grid_raw:
                c.add(where, f"{k!r} is also a grid key; give it in one place")
                good = False
        if good:
            cases.append(dict(case))
    return cases_raw, cases


def _read_random(
    c: _Checker, data: dict, base: dict, grid_raw: dict, cases_raw: list, base_scenario
) -> tuple[dict, dict[str, Any]]:
    """``[random]``: (the table as written, {samples, seed, parameters} or {})."""
    rnd = c.table(data, "random")
    random_spec: dict[str, Any] = {}
    if rnd:
        c.keys(rnd, "random", _RANDOM_KEYS)
        n = rnd.get("samples")
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            c.add("random.samples", f"{_fmt(n)}: expected a positive integer (number of samples)")
            n = 0
        seed = rnd.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            c.add(
                "random.seed",
                f"{_fmt(seed)}: expected an integer >= 0 (numpy's "
                f"default_rng takes non-negative seeds)",
            )
            seed = 0
        params = rnd.get("parameters", {})
        if not isinstance(params, dict) or not params:
            c.add(
                "random.parameters",
                "expected a non-empty table KEY = {uniform = [lo, hi]}"
                f" ({', '.join(DISTRIBUTIONS)})",
            )
            params = {}
        good_params = {}
        for k, dist in params.items():
            where = f"random.parameters.{k!r}"
            if not _check_key(c, where, k, base_scenario):
                continue
            if k in grid_raw or k in base or any(k in cs for cs in cases_raw):
                c.add(where, f"{k!r} is also given elsewhere in the study; give it in one place")
                continue
            if _check_distribution(c, where, dist):
                good_params[k] = dist
        random_spec = {"samples": n, "seed": seed, "parameters": good_params}
    return rnd, random_spec


def _read_metrics(c: _Checker, data: dict) -> dict[str, dict]:
    """``[metrics]``: signal statistics computed per run, ``{name: {op, signals, after}}``."""
    mt = c.table(data, "metrics")
    metrics: dict[str, dict] = {}
    for mname, spec in mt.items():
        where = f"metrics.{mname}"
        if not isinstance(spec, dict):
            c.add(
                where,
                f'{_fmt(spec)}: expected a table such as {{ rms_diff = ["a.x", '
                f'"b.x"], after = 0.05 }} ({", ".join(SIGNAL_METRICS)})',
            )
            continue
        ops = [k for k in spec if k != "after"]
        after = spec.get("after", None)
        if after is not None and (isinstance(after, bool) or not isinstance(after, (int, float))):
            c.add(f"{where}.after", f"{_fmt(after)}: expected a number of seconds")
            after = None
        if len(ops) != 1 or ops[0] not in SIGNAL_METRICS:
            bad = ops[0] if ops else ""
            c.add(
                where,
                f"expected one operation{_suggest(bad, SIGNAL_METRICS)} (allowed: "
                f"{', '.join(SIGNAL_METRICS)}; and optionally after = SECONDS)",
            )
            continue
        op = ops[0]
        sig = spec[op]
        sig = [sig] if isinstance(sig, str) else sig
        if (
            not isinstance(sig, list)
            or len(sig) != SIGNAL_METRICS[op]
            or not all(isinstance(x, str) for x in sig)
        ):
            c.add(
                f"{where}.{op}",
                f"{_fmt(spec[op])}: expected {SIGNAL_METRICS[op]} recorded signal name(s)",
            )
            continue
        metrics[mname] = {"op": op, "signals": list(sig), "after": after}
    return metrics


def _read_plots(c: _Checker, data: dict) -> dict:
    plots = c.table(data, "plots")
    c.keys(plots, "plots", _PLOTS_KEYS)
    for key in ("metrics", "x", "lines"):
        if key in plots:
            plots[key] = c.str_list(plots, key, "plots")
    for key in ("logx", "logy"):
        if key in plots and not isinstance(plots[key], bool) and plots[key] != "auto":
            c.add(f"plots.{key}", f'{_fmt(plots[key])}: expected true, false or "auto"')
    return plots


def _read_convergence(c: _Checker, data: dict, grid_raw: dict) -> dict:
    conv = c.table(data, "convergence")
    if conv:
        c.keys(conv, "convergence", _CONV_KEYS)
        p = conv.get("parameter")
        if not isinstance(p, str):
            c.add(
                "convergence.parameter",
                f'{_fmt(p)}: expected the swept key of the step, e.g. "simulation.macro_step"',
            )
        elif p not in grid_raw:
            c.add(
                "convergence.parameter",
                f"{p!r} is not a grid key"
                f"{_suggest(p, grid_raw)} (grid keys: "
                f"{', '.join(grid_raw) or 'none'})",
            )
        conv["signals"] = c.str_list(conv, "signals", "convergence")
        if not conv["signals"]:
            c.add(
                "convergence.signals",
                'expected a non-empty list of recorded signals, e.g. ["plant.x", "plant.y"]',
            )
        if "group" in conv:
            conv["group"] = c.str_list(conv, "group", "convergence")
        ref = conv.get("reference", "finest")
        if ref != "finest" and (isinstance(ref, bool) or not isinstance(ref, (int, float))):
            c.add(
                "convergence.reference",
                f'{_fmt(ref)}: expected "finest" or a value of the parameter',
            )
    return conv


#: the sweep table's first and last columns (the parameters and metrics between them)
FIRST_COLUMNS = ("run_id", "index")
LAST_COLUMNS = (
    "status",
    "message",
    "failed_instance",
    "stop_time",
    "steps",
    "sim_wall_time_s",
    "wall_time_s",
    "worker",
    "host",
    "pid",
    "finished_at",
)
#: columns every row of the sweep table has besides its parameters (docs/sweep.md, docs/interface.md):
#: a ``[metrics]`` entry may not take one of these names (it would replace the run's own value)
RUN_COLUMNS = (
    *FIRST_COLUMNS,
    *LAST_COLUMNS,
    "IAE",
    "ISV",
    "max_radial_error",
    "start_time",
    "algorithm",
    "coupling",
    "isolation",
    "batch",
    CASE_KEY,
)


def _check_metric_names(
    c: _Checker, metrics: dict, base: dict, grid_raw: dict, cases_raw: list, rnd: dict
) -> None:
    """``[metrics]`` names that are a run's own column or an override key are refused."""
    keys = set(base) | set(grid_raw) | {k for cs in cases_raw for k in cs}
    params = rnd.get("parameters") if isinstance(rnd, dict) else None
    keys |= set(params) if isinstance(params, dict) else set()
    for name in metrics:
        if name in RUN_COLUMNS:
            c.add(
                f"metrics.{name}",
                f"{name!r} is a column every run already has (the run's "
                f"own metric or record: {', '.join(RUN_COLUMNS)}); "
                f"choose another name",
            )
        elif name in keys:
            c.add(
                f"metrics.{name}", f"{name!r} is an override key of the study; choose another name"
            )


def _check_run_count(c: _Checker, grid_raw: dict, cases_raw: Any, rnd: dict) -> None:
    """Refuse a study of more than :data:`MAX_RUNS` runs from the product of its sizes, before
    anything is expanded."""
    sizes = [(f"grid {k!r}", len(v)) for k, v in grid_raw.items() if isinstance(v, list) and v]
    if isinstance(cases_raw, list) and cases_raw:
        sizes.append(("cases", len(cases_raw)))
    n = rnd.get("samples") if isinstance(rnd, dict) else None
    if isinstance(n, int) and not isinstance(n, bool) and n > 0:
        sizes.append(("random samples", n))
    total = math.prod(v for _, v in sizes)
    if total > MAX_RUNS:
        biggest = max(sizes, key=lambda wv: wv[1])[0]  # the field to shrink first
        c.add(
            "random.samples"
            if biggest == "random samples"
            else "cases"
            if biggest == "cases"
            else "grid",
            f"the study makes {' x '.join(str(v) for _, v in sizes)} = {total} runs "
            f"({', '.join(f'{w}: {v}' for w, v in sizes)}); at most {MAX_RUNS} runs in a "
            f"study (grid points x cases x random samples): split it into several studies, "
            f"each with its own --output-dir",
        )


def _check_after_expansion(study: Study) -> None:
    """``[convergence]`` and ``[plots]`` against the study's runs (their keys must be swept,
    the reference a value of the parameter). Raises StudyError."""
    c = _Checker(str(study.path))
    conv = study.convergence
    plots = study.plots
    if not conv and not plots.get("x") and not plots.get("lines"):
        return
    swept = study.swept
    if conv:
        p = conv["parameter"]
        values = study.grid.get(p, [])
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            c.add(
                "convergence.parameter",
                f"{p!r} takes the values {_fmt(values)}; expected numbers (a step)",
            )
        ref = conv.get("reference", "finest")
        if (
            ref != "finest"
            and values
            and not any(
                isinstance(v, (int, float)) and math.isclose(float(v), float(ref), rel_tol=1e-9)
                for v in values
            )
        ):
            c.add(
                "convergence.reference",
                f"{_fmt(ref)} is not a value of {p} (its grid "
                f'values: {_fmt(values)}); allowed: "finest" or '
                f"one of them",
            )
        for g in conv.get("group", []):
            if g == p or g not in study.parameters:
                c.add(
                    "convergence.group",
                    f"{g!r} is not a key of the study other than {p}"
                    f"{_suggest(g, swept)} (swept keys: "
                    f"{', '.join(k for k in swept if k != p) or 'none'})",
                )
    nolines = set(study.derived) | set(study.sampled)
    for key in ("x", "lines"):
        for k in plots.get(key, []):
            ok = k in swept and not (key == "lines" and k in nolines)
            if not ok:
                allowed = [x for x in swept if key == "x" or x not in nolines]
                c.add(
                    f"plots.{key}",
                    f"{k!r} is not a swept key{_suggest(k, allowed)} "
                    f"(allowed: {', '.join(allowed) or 'none'})",
                )
    c.raise_if_any()


def _check_distribution(c: _Checker, where: str, dist: Any) -> bool:
    if not isinstance(dist, dict) or len(dist) != 1:
        c.add(
            where,
            f"{_fmt(dist)}: expected a table with one distribution, e.g. "
            f"{{uniform = [lo, hi]}} ({', '.join(DISTRIBUTIONS)})",
        )
        return False
    ((kind, args),) = dist.items()
    if kind not in DISTRIBUTIONS:
        c.add(
            where,
            f"unknown distribution {kind!r}{_suggest(kind, DISTRIBUTIONS)} "
            f"(allowed: {', '.join(DISTRIBUTIONS)})",
        )
        return False
    if kind in RELATIVE_DISTRIBUTIONS:
        if (
            isinstance(args, bool)
            or not isinstance(args, (int, float))
            or not math.isfinite(args)
            or not 0 < args < 1
        ):
            c.add(
                where,
                f"{kind} = {_fmt(args)}: expected a number r with 0 < r < 1 (the "
                f"value is nominal * (1 + U(-r, r)), e.g. {kind} = 0.1 for +-10 %)",
            )
            return False
        return True
    if not isinstance(args, list) or not args:
        c.add(where, f"{kind} = {_fmt(args)}: expected an array")
        return False
    if kind == "choice":
        return all(_check_value(c, f"{where}.choice[{i}]", v) for i, v in enumerate(args))
    nums = [a for a in args if isinstance(a, (int, float)) and not isinstance(a, bool)]
    if len(args) != 2 or len(nums) != 2:
        c.add(where, f"{kind} = {_fmt(args)}: expected two numbers")
        return False
    lo, hi = nums
    if kind == "normal":
        if not hi > 0:
            c.add(where, f"normal = [mean, std]: std {_fmt(hi)} must be positive")
            return False
    elif not hi > lo:
        c.add(where, f"{kind} = [{lo!r}, {hi!r}]: expected lo < hi")
        return False
    if kind == "loguniform" and not lo > 0:
        c.add(where, f"loguniform = [{lo!r}, {hi!r}]: expected 0 < lo < hi")
        return False
    if kind == "integers" and not (isinstance(lo, int) and isinstance(hi, int)):
        c.add(where, f"integers = [{lo!r}, {hi!r}]: expected two integers (hi included)")
        return False
    return True


def _samples(spec: dict) -> list[dict]:
    import numpy as np

    if not spec:
        return [{}]
    rng = np.random.default_rng(spec["seed"])
    out = []
    for _ in range(spec["samples"]):
        sample: dict[str, Any] = {}
        for key, dist in spec["parameters"].items():
            ((kind, args),) = dist.items()
            if kind == "uniform":
                v = float(rng.uniform(args[0], args[1]))
            elif kind == "loguniform":
                v = float(math.exp(rng.uniform(math.log(args[0]), math.log(args[1]))))
            elif kind == "normal":
                v = float(rng.normal(args[0], args[1]))
            elif kind == "integers":
                v = int(rng.integers(args[0], args[1] + 1))
            elif kind == "relative_uniform":  # the factor; times the run's nominal later
                sample[key] = Relative(float(rng.uniform(-args, args)), kind, args)
                continue
            else:
                v = args[int(rng.integers(0, len(args)))]
            if isinstance(v, float):
                v = float(f"{v:.12g}")  # stable text, stable run id
            sample[key] = v
        out.append(sample)
    return out


def expand(study: Study, base: Scenario | None = None) -> tuple[list[Run], int]:
    """The study's runs: cases x grid x random samples, [base] under each; duplicates
    dropped (their count is returned).

    Relative samples and ``{expr = "..."}`` values are resolved here (:func:`resolve_values`)
    against ``base`` (loaded from the study's scenario if needed): a run's overrides are plain
    values, its id their hash."""
    keys = list(study.grid)
    grid_points = (
        [dict(zip(keys, combo)) for combo in itertools.product(*(study.grid[k] for k in keys))]
        if keys
        else [{}]
    )
    cases = study.cases or [{}]
    samples = _samples(study.random)
    runs: list[Run] = []
    seen: set[str] = set()
    dup = 0
    resolver = _Resolver(study, base)
    for case in cases:
        for point in grid_points:
            for sample in samples:
                varied = {**case, **point, **sample}
                overrides = {**study.base, **varied}
                if resolver.needed(overrides):
                    resolved = resolver.resolve(overrides, varied)
                    if resolved is None:  # reported by resolver.raise_if_any()
                        continue
                    overrides = resolved
                    varied = {k: overrides[k] for k in varied}
                r = Run(index=len(runs), overrides=overrides, varied=varied)
                if r.id in seen:
                    dup += 1
                    continue
                seen.add(r.id)
                runs.append(r)
    resolver.raise_if_any()
    return runs, dup


# --------------------------------------------------------------------------------------
# values resolved per run: relative samples and expressions


@dataclass(frozen=True)
class Relative:
    """A relative sample: the run's value is ``nominal * (1 + offset)``."""

    offset: float
    kind: str = "relative_uniform"
    spread: float = 0.0


@dataclass(frozen=True)
class Expr:
    """An ``{expr = "..."}`` value: computed per run from its other values."""

    text: str
    names: tuple[str, ...]
    tree: Any = field(compare=False, repr=False)


def _is_marker(v: Any) -> bool:
    return isinstance(v, (Relative, Expr))


def _dotted(node) -> str | None:
    import ast

    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
        return ".".join(reversed(parts))
    return None


def parse_expression(text: str) -> Expr:
    """Parse an expression of override keys (``plant.m_a + plant.m_L1``, ``0.034 +
    options.payload``): numbers, keys, ``+ - * / **``, parentheses and
    :data:`EXPRESSION_FUNCTIONS`. Raises :class:`ScenarioError` saying what is allowed."""
    import ast

    from ..scenario.limits import MAX_EXPRESSION_CHARS, check_expression_length

    allowed = (
        "numbers, override keys (INST.VAR, options.NAME, ...), + - * / **, "
        "parentheses, " + ", ".join(f"{f}()" for f in EXPRESSION_FUNCTIONS)
    )
    # Python's parser and the walks below recurse once per term: bounded before parsing
    check_expression_length(text, "expr", MAX_EXPRESSION_CHARS)
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except (RecursionError, MemoryError):  # deeper than the parser allows within the limit
        raise ScenarioError(
            f"expr = {text[:60]!r}...: nested too deep for the parser; "
            f"allowed: fewer parentheses or terms"
        ) from None
    except SyntaxError as e:
        raise ScenarioError(
            f"expr = {text!r}: not an expression ({e.msg}); allowed: {allowed}"
        ) from None
    names: list[str] = []

    def walk(node):
        if isinstance(node, ast.Expression):
            return walk(node.body)
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
                raise ScenarioError(
                    f"expr = {text!r}: {node.value!r} is not a number; allowed: {allowed}"
                )
            return
        if isinstance(node, ast.BinOp) and isinstance(
            node.op, (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow)
        ):
            walk(node.left)
            walk(node.right)
            return
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.UAdd, ast.USub)):
            return walk(node.operand)
        if isinstance(node, ast.Call):
            fname = node.func.id if isinstance(node.func, ast.Name) else None
            if fname not in EXPRESSION_FUNCTIONS or node.keywords or not node.args:
                raise ScenarioError(
                    f"expr = {text!r}: {ast.unparse(node)!r}: allowed "
                    f"functions: {', '.join(EXPRESSION_FUNCTIONS)}"
                )
            for a in node.args:
                walk(a)
            return
        name = _dotted(node)
        if name is not None and "." in name:
            if name not in names:
                names.append(name)
            return
        raise ScenarioError(
            f"expr = {text!r}: {ast.unparse(node)!r} is not allowed; allowed: {allowed}"
        )

    walk(tree)
    return Expr(text, tuple(names), tree)


def _evaluate(e: Expr, values: dict[str, float]) -> float:
    import ast

    def ev(node):
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant):
            return float(node.value)
        if isinstance(node, ast.BinOp):
            a, b = ev(node.left), ev(node.right)
            op = type(node.op)
            if op is ast.Add:
                return a + b
            if op is ast.Sub:
                return a - b
            if op is ast.Mult:
                return a * b
            if op is ast.Div:
                return a / b
            v = a**b
            if isinstance(v, complex):  # a negative number to a fractional power
                raise ValueError(
                    f"({a!r}) ** {b!r} is not a real number (a negative base "
                    f"to a fractional power); allowed: real results only"
                )
            return v
        if isinstance(node, ast.UnaryOp):
            v = ev(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.Call):
            args = [ev(a) for a in node.args]
            return {
                "abs": lambda: abs(args[0]) if len(args) == 1 else None,
                "min": lambda: min(args),
                "max": lambda: max(args),
            }[node.func.id]()
        return values[_dotted(node)]

    v = ev(e.tree)
    if v is None:
        raise ScenarioError(f"expr = {e.text!r}: abs() takes one argument")
    return float(v)


def _check_expression(
    c: _Checker, where: str, value: dict, key: str, scenario: Scenario | None
) -> bool:
    if set(value) != {"expr"} or not isinstance(value["expr"], str):
        c.add(
            where,
            f'{_fmt(value)}: a table value must be {{expr = "..."}} (an expression '
            f'of other keys, e.g. {{expr = "plant.m_a + plant.m_L1"}}); otherwise '
            f"expected a number, a boolean or a string",
        )
        return False
    try:
        e = parse_expression(value["expr"])
    except ScenarioError as err:
        c.add(where, str(err))
        return False
    good = True
    for name in e.names:
        if name == key:
            c.add(where, f"expr = {e.text!r}: the key {key!r} refers to itself")
            good = False
        elif not _check_key(c, where, name, scenario):
            good = False
    return good


def _round(v: float) -> float:
    return float(f"{v:.12g}")  # stable text, stable run id


class _Resolver:
    """Resolves the relative samples and expressions of each run; collects the problems."""

    def __init__(self, study: Study, base: Scenario | None):
        self.study = study
        self.base = base
        self.problems: list[str] = []
        self._seen: set[str] = set()
        self._bad = 0
        self._scenarios: dict[str, Scenario] = {}
        self._models: dict[str, dict] = {}

    @staticmethod
    def needed(overrides: dict) -> bool:
        return any(_is_marker(v) or isinstance(v, dict) for v in overrides.values())

    def _problem(self, varied: dict, msg: str) -> None:
        self._bad += 1
        if msg in self._seen:
            return
        self._seen.add(msg)
        if len(self.problems) < MAX_PROBLEMS:
            shown = {
                k: v for k, v in varied.items() if not _is_marker(v) and not isinstance(v, dict)
            }
            self.problems.append(f"({_describe(shown)}): {msg}")

    def raise_if_any(self) -> None:
        if self.problems:
            head = (
                f"invalid study {self.study.path}: {self._bad} run(s) cannot be made "
                f"(nothing was run):"
            )
            if len(self.problems) == 1:
                raise StudyError(f"{head} run {self.problems[0]}")
            raise StudyError(head + "\n  run " + "\n  run ".join(self.problems))

    def _scenario(self, plain: dict) -> Scenario:
        """The run's scenario before its relative and expression values (cached)."""
        key = run_id(plain)
        if key not in self._scenarios:
            if self.base is None:
                self.base = sc.load(self.study.scenario_path)
            self._scenarios[key] = apply_overrides(self.base, plain)
        return self._scenarios[key]

    def _start_value(self, s: Scenario, inst: str, var: str):
        f = s.fmus[inst]
        path = str(f.path)
        if path not in self._models:
            _build_missing(s)
            self._models[path] = sc.variables_of(sc.read_model(f.path, f"fmus.{inst}.path"))
        v = self._models[path].get(var)
        if v is None:
            raise ScenarioError(
                f"{inst!r} ({f.path.name}) has no variable {var!r}"
                f"{_suggest(var, self._models[path])}"
            )
        return v.start

    def value_in(self, s: Scenario, key: str) -> Any:
        """The value ``key`` has in the scenario ``s`` (a parameter or input set by the
        scenario, else the FMU's start value; an option: the first variable or field it
        sets; a simulation field; a step)."""
        kind = classify_key(key, s)
        what = kind[0]
        if what == "simulation":
            f = kind[1]
            if f == "duration":
                return s.stop_time - s.start_time
            if f == "macro_step":
                return s.base_step
            return getattr(s, f)
        if what == "coupling":
            return getattr(s.coupling, kind[1])
        if what == "step":
            return s.step_of(kind[1])
        if what == "option":
            opt = s.options[kind[1]]
            if opt.set:
                inst, var = sc.split_name(opt.set[0])
                return self.value_in(s, f"{inst}.{var}")
            if opt.simulation:
                return self.value_in(s, f"simulation.{opt.simulation[0]}")
            if opt.step:
                return s.step_of(opt.step[0])
            raise ScenarioError(f"[options.{kind[1]}] chooses a variant; it has no value")
        inst, var = kind[1], kind[2]
        f = s.fmus[inst]
        if what == "input" or (what == "set" and var in f.inputs):
            if var in f.inputs:
                return f.inputs[var]
        elif var in f.parameters:
            return f.parameters[var]
        start = self._start_value(s, inst, var)
        if start is None:
            raise ScenarioError(f"{key}: the FMU gives no start value and the scenario sets none")
        return start

    def _number_in(self, s: Scenario, key: str, what: str) -> float:
        v = self.value_in(s, key)
        if isinstance(v, str):
            try:
                v = float(v)
            except ValueError:
                pass
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ScenarioError(
                f"{what}: {key} is {_fmt(v)} in the run's scenario; expected a finite number"
            )
        return float(v)

    def resolve(self, overrides: dict, varied: dict) -> dict | None:
        plain = {
            k: v for k, v in overrides.items() if not _is_marker(v) and not isinstance(v, dict)
        }
        out = dict(overrides)
        try:
            for k, v in overrides.items():  # relative samples: the nominal is the run's value
                if isinstance(v, Relative):
                    where = f"random.parameters.{k!r} ({v.kind} = {v.spread:g})"
                    nominal = self._number_in(self._scenario(plain), k, where)
                    if nominal == 0.0:
                        raise ScenarioError(
                            f"{where}: the nominal value of {k} is 0, a "
                            f"relative perturbation of it is 0; give "
                            f"uniform = [lo, hi] instead"
                        )
                    x = nominal * (1.0 + v.offset)
                    if not math.isfinite(x):  # a finite nominal near the largest float
                        raise ScenarioError(
                            f"{where}: {nominal!r} x (1 + {v.offset!r}) is "
                            f"not finite (beyond about 1.8e308); allowed: a "
                            f"finite result"
                        )
                    out[k] = _round(x)
            for k, v in overrides.items():  # expressions, from the values above
                if isinstance(v, dict):
                    v = parse_expression(v["expr"])
                if not isinstance(v, Expr):
                    continue
                where = f"{k!r} = {{expr = {v.text!r}}}"
                values = {}
                for name in v.names:
                    if name in out and isinstance(overrides[name], dict):
                        raise ScenarioError(
                            f"{where}: {name!r} is an expression too; an "
                            f"expression may use values, not other "
                            f"expressions"
                        )
                    if name in out:
                        x = out[name]
                        if isinstance(x, bool) or not isinstance(x, (int, float)):
                            raise ScenarioError(f"{where}: {name} = {_fmt(x)} is not a number")
                        values[name] = float(x)
                    else:
                        values[name] = self._number_in(self._scenario(plain), name, where)
                try:
                    x = _evaluate(v, values)
                except OverflowError:
                    raise ScenarioError(
                        f"{where}: overflow with {_describe(values)}: the "
                        f"result is beyond the range of a float (about "
                        f"1.8e308)"
                    ) from None
                except (ZeroDivisionError, ValueError) as e:
                    raise ScenarioError(
                        f"{where}: cannot be computed with {_describe(values)}: {e}"
                    ) from None
                if not math.isfinite(x):
                    raise ScenarioError(f"{where} = {x!r} with {_describe(values)}: not finite")
                out[k] = _round(x)
        except ScenarioError as e:
            self._problem(varied, str(e))
            return None
        return out


# --------------------------------------------------------------------------------------
# validation of every run


MAX_PROBLEMS = 20

MAX_RUNS = 1_000_000
"""the most runs a study may make: grid points x cases x random samples, checked before the
runs are expanded (docs/sweep.md, "Validation"): a study's runs are made and validated in
memory, and the journal and tables hold one row per run"""
MAX_RANDOM_SAMPLES = MAX_RUNS
"""the largest ``[random] samples``: the same limit, on the product (kept for callers of the
old name)"""


def validate_runs(study: Study, base: Scenario | None = None) -> None:
    """Build every run's scenario and validate it against the FMUs (names, types, steps).

    Model descriptions are read once per FMU file. Raises :class:`StudyError` listing the
    problems (at most :data:`MAX_PROBLEMS`), each with the run's overrides."""
    from ..scenario.checks import check_result_size, check_time_resolution

    if base is None:
        try:
            base = sc.load(study.scenario_path)
        except ScenarioError as e:
            raise StudyError(f"invalid study {study.path}: study.scenario: {e}") from None
    _build_missing(base)
    problems: list[str] = []
    recorded: list[set] = []
    seen_messages: set[str] = set()
    bad_runs = 0
    for r in study.runs:
        try:
            s = with_parameter_sets(apply_overrides(base, r.overrides), study.parameter_sets)
            _build_missing(s)
            sc.validate(s)
            check_time_resolution(s)
            check_result_size(s)
            _check_signals(study, s)
            recorded.append(set(s.record))
        except ScenarioError as e:
            bad_runs += 1
            msg = str(e)
            if msg in seen_messages:
                continue
            seen_messages.add(msg)
            if len(problems) < MAX_PROBLEMS:
                problems.append(f"run {r.index} ({_describe(r.varied)}): {msg}")
    if not problems and study.metrics:
        for mname, m in study.metrics.items():
            for sig in m["signals"]:
                if not any(sig in rec for rec in recorded):
                    problems.append(
                        f"metrics.{mname}: signal {sig!r} is recorded by no run "
                        f"of the study; add it to the scenario's [record]"
                    )
    if problems:
        bad_runs = max(bad_runs, 1)
        head = (
            f"invalid study {study.path}: {bad_runs} of {len(study.runs)} runs are invalid "
            f"(nothing was run):"
        )
        if len(problems) == 1 and "\n" not in problems[0]:  # one problem, one line
            raise StudyError(f"{head} {problems[0]}")
        raise StudyError(head + "\n  " + "\n  ".join(p.replace("\n", "\n    ") for p in problems))


def _check_signals(study: Study, s: Scenario) -> None:
    for name in study.signals:
        if name not in s.record:
            raise ScenarioError(
                f"signal {name!r} (study.save / convergence.signals) is not "
                f"recorded by the scenario{_suggest(name, s.record)}; "
                f"add it to [record] variables"
            )


def _build_missing(s: Scenario) -> None:
    """Build the scenario's FMUs with its [build] hook if some are missing."""
    if not sc.missing_fmus(s) or not s.build_hook:
        return
    from ..scenario.prepare import build_missing

    build_missing(s)
