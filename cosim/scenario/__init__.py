"""Scenario files: what to co-simulate, how, and what to record.

A scenario is a TOML file (see ``docs/master.md`` for the full schema)::

    [simulation]
    stop_time = 1.0
    base_step = 1e-3
    algorithm = "gauss-seidel"

    [fmus.a]
    path = "A.fmu"          # relative to the scenario file
    step = 1e-3

    [[connections]]
    from = "a.y"
    to = "b.u"

:func:`load` reads and checks the structure (no FMU is opened); :func:`validate` then checks
every variable name against the FMUs' modelDescription.xml. Both raise :class:`ScenarioError`,
whose message names the field, the value and what is allowed.
"""

from __future__ import annotations

import copy
import functools
import importlib
import importlib.util
import math
import pickle
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from .coupling import Coupling, read_coupling
from .schema import (ALGORITHMS, ALL_OUTPUTS, BUILD_KEYS, CONN_KEYS, FMU_KEYS, INSTANCE_RE,
                     OPTION_KEYS, OPTION_SIMULATION_FIELDS, POST_KEYS, RECORD_KEYS, SIM_KEYS,
                     STEP_RTOL, TOP_KEYS, VALUE_TYPES, Checker, ScenarioError)
from .schema import fmt as _fmt, repeated, suggest as _suggest, type_name as _type_name
from ..ssp.read import read_system

__all__ = ["ALGORITHMS", "ALL_OUTPUTS", "STEP_RTOL", "OPTION_SIMULATION_FIELDS", "ScenarioError",
           "FmuConfig", "Connection", "OptionSpec", "Scenario", "is_multiple", "split_name",
           "load", "read_toml", "from_dict", "check", "parse_value", "apply_set", "set_value",
           "set_step", "option_names", "apply_option", "variant_rank", "set_times", "set_algorithm",
           "load_hook", "read_model", "check_binary", "missing_fmus", "variables_of",
           "validate", "allow_data_file_hooks", "data_file_hooks_allowed",
           "check_data_file_hooks", "hook_fields", "parse_toml"]


# --------------------------------------------------------------------------------------
# data model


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
    start_time: float
    stop_time: float
    base_step: float
    fmus: dict[str, FmuConfig]
    connections: list[Connection] = field(default_factory=list)
    algorithm: str = "gauss-seidel"
    order: list[str] = field(default_factory=list)
    record_interval: float | None = None
    """``None`` means every base step"""
    tolerance: float | None = None
    record: list[str] = field(default_factory=list)
    """``instance.variable`` names; the special entries ``"all outputs"`` and ``"inst.*"``
    are expanded by :func:`validate`"""
    stop_condition: str | None = None
    """``"module:function"`` hook, see :mod:`cosim`"""
    postprocess: list[str] = field(default_factory=list)
    plots: list[str] = field(default_factory=list)
    options: dict[str, OptionSpec] = field(default_factory=dict)
    build_hook: str | None = None
    build_dir: Path | None = None
    build_dir_fmi3: Path | None = None
    """``[build] output_dir_fmi3``: where the hook writes the FMI 3.0 builds of the same FMUs"""
    build_fmi_version: int = 2
    """the FMI version the build hook is asked for (:func:`use_fmi_version`)"""
    description: str = ""
    source: str = "<scenario>"
    """where the scenario came from (for messages)"""
    base_dir: Path = field(default_factory=Path.cwd)
    raw: dict = field(default_factory=dict, repr=False)
    """the dictionary it was read from (for variants)"""
    _models: dict = field(default_factory=dict, repr=False, compare=False)
    """instance -> fmpy ModelDescription, filled by :func:`validate`"""
    coupling: Coupling = field(default_factory=Coupling)
    """``[coupling]``: how algebraic loops are treated (:mod:`cosim.scenario.coupling`)"""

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

    def copy(self) -> "Scenario":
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


# --------------------------------------------------------------------------------------
# loading


def load(path: str | Path) -> Scenario:
    """Read a scenario file (``.toml``, or an SSP ``.ssp``/``.ssd``) and check its structure.

    No FMU is opened; call :func:`validate` for the variable-level checks.
    """
    path = Path(path)
    if not path.exists():
        raise ScenarioError(f"scenario file not found: {path}")
    if path.is_dir():
        raise ScenarioError(f"scenario path is a directory, not a file: {path}")
    if path.suffix.lower() in (".ssp", ".ssd"):
        data, root_dir = read_system(path)
        s = from_dict(data, base_dir=root_dir, source=str(path))
        check_data_file_hooks(s)  # a data file: its hooks run only if allowed
        return s
    return from_dict(read_toml(path), base_dir=path.resolve().parent, source=str(path))


def read_toml(path: Path) -> dict:
    """A scenario TOML file's tables (:func:`parse_toml`); ScenarioError for a file that is
    not a regular file (a FIFO would block the reader), not UTF-8 or not valid TOML."""
    from .datafiles import open_regular

    try:
        with open_regular(path, "scenario file") as f:
            return parse_toml(f.read().decode("utf-8"), str(path))
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: not valid TOML: {e}") from None
    except UnicodeDecodeError as e:
        raise ScenarioError(f"{path}: not UTF-8 text (byte {e.start}: {e.reason}); a "
                            f"scenario is a TOML file in UTF-8") from None
    except OSError as e:
        raise ScenarioError(f"cannot read scenario {path}: {e}") from None


def parse_toml(text: str, source: str) -> dict:
    """``tomllib.loads(text)``, its nesting checked first (:func:`cosim.scenario.limits.check_toml_nesting`:
    the reader recurses once per level, a file nested thousands deep would end in a
    RecursionError). Raises ScenarioError naming ``source`` and the limit, or
    ``tomllib.TOMLDecodeError``."""
    from .limits import MAX_NESTING, check_toml_nesting

    check_toml_nesting(text, source)
    try:
        return tomllib.loads(text)
    except RecursionError:  # deeper than the interpreter allows in a way the scan missed
        raise ScenarioError(f"{source}: nested too deep for the TOML reader; allowed: at most "
                            f"{MAX_NESTING} levels of arrays and inline tables") from None


def from_dict(data: dict, base_dir: str | Path = ".", source: str = "<dict>") -> Scenario:
    """Build a :class:`Scenario` from a dictionary shaped like the TOML file.

    Every problem of the file is collected (one :class:`ScenarioError` lists them all), then
    the structure is checked (:func:`check`)."""
    base_dir = Path(base_dir)
    c = Checker(source)
    if not isinstance(data, dict):
        raise ScenarioError(f"invalid scenario {source}: expected a table at the top level")
    c.keys(data, "", TOP_KEYS)
    description = c.get(data, "description", "", (str,), "a string", default="")
    sim = _read_simulation(c, data)
    fmus = _read_fmus(c, data, base_dir)
    conns = _read_connections(c, data)
    record = _read_record(c, data)
    post = c.get(data, "postprocess", "", (dict,), "a table [postprocess]", default={})
    c.keys(post, "postprocess", POST_KEYS)
    hooks = c.str_list(post, "hooks", "postprocess", "a list of 'module:function' strings")
    plots = c.str_list(post, "plots", "postprocess", "a list of 'module:function' strings")
    build = c.get(data, "build", "", (dict,), "a table [build]", default={})
    c.keys(build, "build", BUILD_KEYS)
    build_hook = c.get(build, "hook", "build", (str,), "a 'module:function' string")
    build_dir = c.get(build, "output_dir", "build", (str,), "a directory path")
    build_dir3 = c.get(build, "output_dir_fmi3", "build", (str,), "a directory path")
    options = _read_options(c, data)
    coupling = read_coupling(c, data)
    c.raise_if_any()

    for key in ("start_time", "stop_time", "base_step"):  # numbers now (checked above)
        sim[key] = float(sim[key])
    scenario = Scenario(
        fmus=fmus, connections=conns, record=record, postprocess=hooks, plots=plots,
        options=options, build_hook=build_hook,
        build_dir=_resolve(base_dir, build_dir) if build_dir else None,
        build_dir_fmi3=_resolve(base_dir, build_dir3) if build_dir3 else None,
        description=description, source=source, base_dir=base_dir, raw=copy.deepcopy(data),
        coupling=coupling, **sim)
    check(scenario)
    return scenario


def _read_simulation(c: Checker, data: dict) -> dict:
    """``[simulation]`` -> the Scenario's time and algorithm fields."""
    sim = c.get(data, "simulation", "", (dict,), "a table [simulation]", default={},
                required=True)
    c.keys(sim, "simulation", SIM_KEYS)
    start = c.get(sim, "start_time", "simulation", (int, float), "a number of seconds",
                  default=0.0)
    stop = c.get(sim, "stop_time", "simulation", (int, float), "a number of seconds")
    duration = c.get(sim, "duration", "simulation", (int, float),
                     "a positive number of seconds")
    if stop is not None and duration is not None:
        c.add("simulation.duration", "give either stop_time or duration, not both")
    elif stop is None and duration is None and "stop_time" not in sim and "duration" not in sim:
        c.add("simulation.stop_time", "missing; expected a number of seconds "
                                      "(or give simulation.duration)")
    if duration is not None and start is not None:
        stop = start + duration
    base = c.get(sim, "base_step", "simulation", (int, float),
                 "a positive number of seconds", required=True)
    algorithm = c.get(sim, "algorithm", "simulation", (str,),
                      f"one of {', '.join(ALGORITHMS)}", default="gauss-seidel")
    order = c.str_list(sim, "order", "simulation", "a list of instance names")
    record_interval = c.get(sim, "record_interval", "simulation", (int, float),
                            "a positive number of seconds (a multiple of base_step)")
    tolerance = c.get(sim, "tolerance", "simulation", (int, float), "a positive number")
    stop_condition = c.get(sim, "stop_condition", "simulation", (str,),
                           "a 'module:function' string")
    return {"start_time": start, "stop_time": stop, "base_step": base, "algorithm": algorithm,
            "order": order, "record_interval": record_interval, "tolerance": tolerance,
            "stop_condition": stop_condition}


def _read_fmus(c: Checker, data: dict, base_dir: Path) -> dict[str, FmuConfig]:
    """``[fmus.NAME]`` -> one FmuConfig per instance (paths relative to ``base_dir``)."""
    fmus_table = c.get(data, "fmus", "", (dict,), "a table of FMU instances [fmus.NAME]",
                       default={}, required=True)
    fmus: dict[str, FmuConfig] = {}
    if isinstance(fmus_table, dict) and not fmus_table and "fmus" in data:
        c.add("fmus", "no FMU instance given; expected at least one [fmus.NAME] table")
    for name, spec in fmus_table.items():
        where = f"fmus.{name}"
        if not INSTANCE_RE.match(name):
            c.add(where, f"instance name {name!r} is not allowed; use letters, digits and _ "
                         f"(no dots), starting with a letter or _")
        if not isinstance(spec, dict):
            c.add(where, f"{_fmt(spec)} is a {_type_name(spec)}; expected a table")
            continue
        c.keys(spec, where, FMU_KEYS)
        fpath = c.get(spec, "path", where, (str,), "the path of an .fmu file", required=True)
        step = c.get(spec, "step", where, (int, float), "a positive number of seconds")
        params = c.get(spec, "parameters", where, (dict,), "a table of values", default={})
        inputs = c.get(spec, "inputs", where, (dict,), "a table of values", default={})
        for tname, table in (("parameters", params), ("inputs", inputs)):
            for var, value in table.items():
                if not isinstance(value, VALUE_TYPES):
                    c.add(f"{where}.{tname}.{var}",
                          f"{_fmt(value)} is a {_type_name(value)}; expected a number, "
                          f"boolean or string")
        fmus[name] = FmuConfig(name=name, path=_resolve(base_dir, fpath) if fpath else Path(),
                               step=step, parameters=dict(params), inputs=dict(inputs))
    return fmus


def _read_connections(c: Checker, data: dict) -> list[Connection]:
    """``[[connections]]`` -> Connection list (names checked against the FMUs later)."""
    conns: list[Connection] = []
    raw_conns = c.get(data, "connections", "", (list,),
                      "an array of tables [[connections]] with 'from' and 'to'", default=[])
    for i, item in enumerate(raw_conns):
        where = f"connections[{i}]"
        if not isinstance(item, dict):
            c.add(where, f"{_fmt(item)} is a {_type_name(item)}; expected a table with "
                         f"'from' and 'to'")
            continue
        c.keys(item, where, CONN_KEYS)
        src = c.get(item, "from", where, (str,), "'instance.variable'", required=True)
        dst = c.get(item, "to", where, (str,), "'instance.variable'", required=True)
        if src is None or dst is None:
            continue
        try:
            si, sv = split_name(src)
            di, dv = split_name(dst)
        except ValueError as e:
            c.add(where, f"{_fmt(e.args[0])} is not of the form 'instance.variable'")
            continue
        conns.append(Connection(si, sv, di, dv))
    return conns


def _read_record(c: Checker, data: dict) -> list[str]:
    """``[record] variables``: a list of names, or "all outputs"."""
    record_table = c.get(data, "record", "", (dict,), "a table [record]", default={})
    c.keys(record_table, "record", RECORD_KEYS)
    record: list[str] = []
    if "variables" in record_table:
        rv = record_table["variables"]
        if isinstance(rv, str):
            if rv != ALL_OUTPUTS:
                c.add("record.variables", f"{_fmt(rv)}: expected a list of "
                                          f"'instance.variable' names or {ALL_OUTPUTS!r}")
            else:
                record = [ALL_OUTPUTS]
        else:
            record = c.str_list(record_table, "variables", "record",
                                f"a list of 'instance.variable' names or {ALL_OUTPUTS!r}")
            twice = repeated(record)
            if twice:  # a second column of the same values would be dropped without a word
                c.add("record.variables", f"{', '.join(map(repr, twice))} listed twice; allowed: "
                                          f"each variable once")
    return record


def _read_options(c: Checker, data: dict) -> dict[str, OptionSpec]:
    """``[options.NAME]``: the presets the command line can apply."""
    options: dict[str, OptionSpec] = {}
    opt_table = c.get(data, "options", "", (dict,), "a table of options [options.NAME]",
                      default={})
    for oname, spec in opt_table.items():
        where = f"options.{oname}"
        if not isinstance(spec, dict):
            c.add(where, f"{_fmt(spec)} is a {_type_name(spec)}; expected a table")
            continue
        c.keys(spec, where, OPTION_KEYS)
        opt = OptionSpec(
            name=oname,
            help=c.get(spec, "help", where, (str,), "a string", default=""),
            set=c.str_list(spec, "set", where, "a list of 'instance.variable' names"),
            step=c.str_list(spec, "step", where, "a list of instance names"),
            simulation=c.str_list(spec, "simulation", where,
                                  "a list of [simulation] fields ("
                                  + ", ".join(OPTION_SIMULATION_FIELDS) + ")"),
            variants=c.get(spec, "variants", where, (dict,),
                           "a table: choice = scenario file or table of edits", default={}),
            default=spec.get("default"),
        )
        for choice, v in opt.variants.items():
            if not isinstance(v, (str, dict)):
                c.add(f"{where}.variants.{choice}", f"{_fmt(v)} is a {_type_name(v)}; expected"
                                                    f" a scenario file name or a table")
        for i, fname in enumerate(opt.simulation):
            if fname not in OPTION_SIMULATION_FIELDS:
                c.add(f"{where}.simulation[{i}]",
                      f"{_fmt(fname)} is not a settable [simulation] field"
                      f"{_suggest(fname, OPTION_SIMULATION_FIELDS)} (allowed: "
                      f"{', '.join(OPTION_SIMULATION_FIELDS)})")
        kinds = sum(bool(x) for x in (opt.set, opt.step, opt.simulation, opt.variants))
        if kinds == 0:
            c.add(where, "the option does nothing; give 'set', 'step', 'simulation' or "
                         "'variants'")
        if opt.variants and (opt.set or opt.step or opt.simulation):
            c.add(where, "'variants' cannot be combined with 'set', 'step' or 'simulation'")
        options[oname] = opt
    return options


def _resolve(base_dir: Path, p: str) -> Path:
    path = Path(p).expanduser()
    return path if path.is_absolute() else (base_dir / path)


# --------------------------------------------------------------------------------------
# structural checks (no FMU opened)


def check(s: Scenario) -> None:
    """Check times, steps, names and the order (everything that needs no modelDescription)."""
    c = Checker(s.source)
    base_ok = _check_times(c, s)
    _check_steps(c, s, base_ok)
    _check_names(c, s)
    _check_hooks(c, s)
    c.raise_if_any()


def _check_times(c: Checker, s: Scenario) -> bool:
    """Base step, algorithm, start/stop, tolerance, record interval; whether the base step
    is usable for the checks that divide by it."""
    base_ok = s.base_step > 0
    if not base_ok:
        c.add("simulation.base_step", f"{_fmt(s.base_step)}: must be a positive number of "
                                      f"seconds")
    if s.algorithm not in ALGORITHMS:
        c.add("simulation.algorithm", f"{_fmt(s.algorithm)} is not allowed"
                                      f"{_suggest(s.algorithm, ALGORITHMS)} (allowed: "
                                      f"{', '.join(ALGORITHMS)})")
    if not s.stop_time > s.start_time:
        c.add("simulation.stop_time", f"{_fmt(s.stop_time)}: must be greater than start_time "
                                      f"({_fmt(s.start_time)})")
    elif base_ok and not is_multiple(s.stop_time - s.start_time, s.base_step):
        c.add("simulation.stop_time",
              f"the duration stop_time - start_time = {_fmt(s.stop_time - s.start_time)} "
              f"is not an integer multiple of base_step = {_fmt(s.base_step)}")
    if s.tolerance is not None and not s.tolerance > 0:
        c.add("simulation.tolerance", f"{_fmt(s.tolerance)}: must be positive")
    if s.record_interval is not None:
        if not s.record_interval > 0:
            c.add("simulation.record_interval", f"{_fmt(s.record_interval)}: must be a "
                                                f"positive number of seconds")
        elif base_ok and not is_multiple(s.record_interval, s.base_step):
            c.add("simulation.record_interval",
                  f"{_fmt(s.record_interval)} is not an integer multiple of base_step = "
                  f"{_fmt(s.base_step)}")
    return base_ok


def _check_steps(c: Checker, s: Scenario, base_ok: bool) -> None:
    """Each instance's step: positive, a multiple of the base step."""
    for name, f in s.fmus.items():
        if f.step is None:
            continue
        if not f.step > 0:
            c.add(f"fmus.{name}.step", f"{_fmt(f.step)}: must be a positive number of seconds")
        elif base_ok and not is_multiple(f.step, s.base_step):
            c.add(f"fmus.{name}.step",
                  f"{_fmt(f.step)} is not an integer multiple of base_step = "
                  f"{_fmt(s.base_step)} (ratio {f.step / s.base_step:.6g})")


def _check_names(c: Checker, s: Scenario) -> None:
    """The instances named by the order, the connections, the record list and the options
    exist; an input takes one connection."""
    names = list(s.fmus)
    if s.order:
        seen = set()
        for i, inst in enumerate(s.order):
            if inst not in s.fmus:
                c.add(f"simulation.order[{i}]", f"unknown instance {inst!r}"
                                                f"{_suggest(inst, names)} (instances: "
                                                f"{', '.join(names)})")
            elif inst in seen:
                c.add(f"simulation.order[{i}]", f"instance {inst!r} appears twice")
            seen.add(inst)
        missing = [n for n in names if n not in seen]
        if missing:
            c.add("simulation.order", f"must list every instance once; missing: "
                                      f"{', '.join(missing)}")
    targets: dict[str, int] = {}
    for i, conn in enumerate(s.connections):
        for end, inst in (("from", conn.source), ("to", conn.target)):
            if inst not in s.fmus:
                c.add(f"connections[{i}].{end}",
                      f"unknown instance {inst!r} in "
                      f"{_fmt(conn.source_name if end == 'from' else conn.target_name)}"
                      f"{_suggest(inst, names)} (instances: {', '.join(names)})")
        if conn.target_name in targets:
            c.add(f"connections[{i}].to", f"{conn.target_name!r} is already connected "
                                          f"(connections[{targets[conn.target_name]}]); an "
                                          f"input takes one connection")
        targets.setdefault(conn.target_name, i)
    for i, rname in enumerate(s.record):
        if rname == ALL_OUTPUTS:
            continue
        try:
            inst, _ = split_name(rname)
        except ValueError:
            c.add(f"record.variables[{i}]", f"{_fmt(rname)} is not of the form "
                                            f"'instance.variable' (or 'instance.*')")
            continue
        if inst not in s.fmus:
            c.add(f"record.variables[{i}]", f"unknown instance {inst!r} in {_fmt(rname)}"
                                            f"{_suggest(inst, names)}")
    for oname, opt in s.options.items():
        for i, inst in enumerate(opt.step):
            if inst not in s.fmus:
                c.add(f"options.{oname}.step[{i}]", f"unknown instance {inst!r}"
                                                    f"{_suggest(inst, names)}")
        for i, vname in enumerate(opt.set):
            try:
                inst, _ = split_name(vname)
            except ValueError:
                c.add(f"options.{oname}.set[{i}]", f"{_fmt(vname)} is not of the form "
                                                   f"'instance.variable'")
                continue
            if inst not in s.fmus:
                c.add(f"options.{oname}.set[{i}]", f"unknown instance {inst!r}"
                                                   f"{_suggest(inst, names)}")


def _check_hooks(c: Checker, s: Scenario) -> None:
    """Every hook is a ``module:function`` string (whether it imports: :func:`load_hook`)."""
    for field_name, hooks in (
            ("simulation.stop_condition", [s.stop_condition] if s.stop_condition else []),
            ("postprocess.hooks", s.postprocess), ("postprocess.plots", s.plots),
            ("build.hook", [s.build_hook] if s.build_hook else [])):
        for h in hooks:
            if ":" not in h or not h.partition(":")[0] or not h.rpartition(":")[2]:
                c.add(field_name, f"{_fmt(h)} is not of the form 'module:function'")


# --------------------------------------------------------------------------------------
# overrides and options


def parse_value(text: str) -> Any:
    """Parse a command-line value: TOML literal syntax (``1e-3``, ``true``, ``"s"``), else a
    bare string."""
    text = text.strip()
    try:
        return parse_toml(f"v = {text}", "the value")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_set(s: Scenario, assignment: str) -> None:
    """Apply ``instance.variable=value`` (a ``--set`` option) as a parameter value.

    If the variable is an unconnected input with a constant value, that value is replaced.
    The variable name is checked by :func:`validate`.
    """
    name, sep, text = assignment.partition("=")
    name = name.strip()
    if not sep:
        raise ScenarioError(f"--set {assignment!r}: expected instance.variable=value")
    try:
        inst, var = split_name(name)
    except ValueError:
        raise ScenarioError(f"--set {assignment!r}: {name!r} is not of the form "
                            f"instance.variable") from None
    if inst not in s.fmus:
        raise ScenarioError(f"--set {assignment!r}: unknown instance {inst!r}"
                            f"{_suggest(inst, s.fmus)} (instances: {', '.join(s.fmus)})")
    try:
        value = parse_value(text)
    except ScenarioError as e:  # nested too deep: the assignment, cut short, and why
        shown = assignment if len(assignment) <= 60 else assignment[:60] + "..."
        raise ScenarioError(f"--set {shown}: {e}") from None
    if not isinstance(value, VALUE_TYPES):
        raise ScenarioError(f"--set {assignment!r}: the value must be a number, a boolean or "
                            f"a string")
    set_value(s, inst, var, value)


def set_value(s: Scenario, inst: str, var: str, value: Any) -> None:
    f = s.fmus[inst]
    if var in f.inputs:
        f.inputs[var] = value
    else:
        f.parameters[var] = value


def set_step(s: Scenario, inst: str, step: float, origin: str = "step") -> None:
    if inst not in s.fmus:
        raise ScenarioError(f"{origin}: unknown instance {inst!r}{_suggest(inst, s.fmus)}")
    s.fmus[inst].step = float(step)
    check(s)


def option_names(s: Scenario) -> list[str]:
    return list(s.options)


def apply_option(s: Scenario, name: str, value: Any) -> Scenario:
    """Apply the preset ``[options.NAME]`` with ``value``; returns the (possibly new) scenario.

    - ``set = ["inst.var", ...]``: each variable receives ``value`` as a parameter;
    - ``step = ["inst", ...]``: each instance's communication step becomes ``value`` seconds;
    - ``variants = {choice = "file.toml" | {edits}}``: ``value`` selects a scenario file
      (relative to this one) or a table deep-merged into this scenario.
    """
    opt = s.options.get(name)
    if opt is None:
        avail = ", ".join(s.options) or "none"
        raise ScenarioError(f"option --{name}: the scenario {s.source} does not define "
                            f"[options.{name}]{_suggest(name, s.options)} "
                            f"(options it defines: {avail})")
    label = f"--{name} {value}"
    if opt.variants:
        choice = str(value)
        if choice not in opt.variants:
            raise ScenarioError(f"{label}: {choice!r} is not a choice of [options.{name}]"
                                f"{_suggest(choice, opt.variants)} (choices: "
                                f"{', '.join(opt.variants)})")
        target = opt.variants[choice]
        if isinstance(target, str):
            try:
                new = load(_resolve(s.base_dir, target))
            except ScenarioError as e:  # name where the file is named, for its author
                raise ScenarioError(f"{label}: options.{name}.variants.{choice} = {target!r} in "
                                    f"{s.source}: {e}") from None
        else:
            merged = _deep_merge(copy.deepcopy(s.raw), target)
            new = from_dict(merged, base_dir=s.base_dir, source=f"{s.source} ({label})")
        return new
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        try:
            value = parse_value(str(value))
        except ScenarioError as e:  # nested too deep: the option, cut short, and why
            raise ScenarioError(f"{label[:60]}{'...' if len(label) > 60 else ''}: {e}") \
                from None
    if opt.step or opt.simulation:
        # simulation fields first (the base step), then the instances' steps, then one check:
        # a new base step and steps that are multiples of it are applied together
        if not isinstance(value, (int, float)) or isinstance(value, bool) \
                or not math.isfinite(value) or not value > 0:
            raise ScenarioError(f"{label}: expected a positive number of seconds")
        for fname in opt.simulation:
            if fname == "base_step":
                s.base_step = float(value)
            elif fname == "record_interval":
                s.record_interval = float(value)
            elif fname == "tolerance":
                s.tolerance = float(value)
            elif fname == "stop_time":
                s.stop_time = float(value)
            elif fname == "duration":
                s.stop_time = s.start_time + float(value)
        for inst in opt.step:
            if inst not in s.fmus:
                raise ScenarioError(f"{label}: unknown instance {inst!r}"
                                    f"{_suggest(inst, s.fmus)}")
            s.fmus[inst].step = float(value)
        what = [f"simulation.{f}" for f in opt.simulation] + \
               [f"the step of {i}" for i in opt.step]
        try:
            check(s)
        except ScenarioError as e:
            raise ScenarioError(f"{label} (sets {', '.join(what)}): {e}") from None
    for vname in opt.set:
        inst, var = split_name(vname)
        set_value(s, inst, var, value)
    return s


def variant_rank(s: Scenario, name: str, value: Any) -> int | None:
    """Where the preset ``[options.NAME] = value`` goes among the presets of one run:
    ``None`` if it is not a variant (a value preset, applied after every variant), ``0`` if
    the choice is a scenario file (it *replaces* the scenario: applied first), ``1`` if it is
    a table of edits (merged into the current scenario: applied after the file variants, so
    that ``--controller ctc -o preview=off`` and ``-o preview=off --controller ctc`` give the
    same scenario). Unknown options and choices rank 0; :func:`apply_option` refuses them."""
    opt = s.options.get(name)
    if opt is None or not opt.variants:
        return None if opt is not None else 0
    return 1 if isinstance(opt.variants.get(str(value)), dict) else 0


def _deep_merge(base: dict, edits: dict) -> dict:
    for k, v in edits.items():
        if isinstance(v, dict) and isinstance(base.get(k), dict):
            _deep_merge(base[k], v)
        else:
            base[k] = copy.deepcopy(v)
    return base


def set_times(s: Scenario, begin: float | None = None, duration: float | None = None) -> None:
    """Apply ``-b/--begin-time`` and ``-d/--duration``."""
    for option, value in (("--begin-time", begin), ("--duration", duration)):
        if value is not None and not math.isfinite(value):
            raise ScenarioError(f"{option} {value!r}: must be a finite number of seconds")
    if begin is not None:
        length = s.stop_time - s.start_time
        s.start_time = float(begin)
        if duration is None:
            s.stop_time = s.start_time + length
            if not s.stop_time > s.start_time:  # begin so large that the length is lost
                raise ScenarioError(f"--begin-time {begin!r}: the run's length {length!r} s is "
                                    f"lost at that time in double precision; allowed: a begin "
                                    f"time with begin + length > begin")
    if duration is not None:
        if not duration > 0:
            raise ScenarioError(f"--duration {duration!r}: must be a positive number of "
                                f"seconds")
        s.stop_time = s.start_time + float(duration)
    check(s)


def set_algorithm(s: Scenario, algorithm: str) -> None:
    s.algorithm = algorithm
    check(s)


# --------------------------------------------------------------------------------------
# hooks

#: whether the hooks a data file (an SSP or SSD) names may run: set from the command line's
#: ``--allow-hooks`` (:func:`allow_data_file_hooks`); a scenario TOML's hooks always run
_DATA_FILE_HOOKS = {"allowed": False}


def allow_data_file_hooks(allowed: bool = True) -> None:
    """Let the hooks named by data files (SSP, SSD) run in this process, or not (the default).

    Parameters
    ----------
    allowed
        True for ``--allow-hooks``: every hook an SSP names is imported and run, as a scenario
        TOML's are. False: only the hooks installed packages register
        (:func:`cosim.scenario.datafiles.registered_hooks`)."""
    _DATA_FILE_HOOKS["allowed"] = bool(allowed)


def data_file_hooks_allowed() -> bool:
    """Whether :func:`allow_data_file_hooks` allowed them (passed on to a sweep's workers)."""
    return _DATA_FILE_HOOKS["allowed"]


def hook_fields(s: Scenario) -> list[tuple[str, str]]:
    """``[(field, "module:function"), ...]``: every hook the scenario names."""
    return ([("simulation.stop_condition", s.stop_condition)] if s.stop_condition else []) + \
        [("postprocess.hooks", h) for h in s.postprocess] + \
        [("postprocess.plots", h) for h in s.plots] + \
        ([("build.hook", s.build_hook)] if s.build_hook else [])


def check_data_file_hooks(s: Scenario) -> None:
    """Refuse a scenario read from a data file (an SSP or SSD, which may come from anyone)
    that names a hook neither registered by an installed package nor allowed on the command
    line: importing it would run its code (docs/master.md, "What a data file may do").

    Raises
    ------
    ScenarioError
        Naming the hooks, where they are named and the option that allows them."""
    from .datafiles import ALLOW_HOOKS_OPTION, HOOK_GROUP, registered_hooks

    if _DATA_FILE_HOOKS["allowed"]:
        return
    hooks = hook_fields(s)
    if not hooks:
        return
    registered = registered_hooks()
    foreign = [(f, h) for f, h in hooks if h.replace(" ", "") not in registered]
    if foreign:
        named = ", ".join(f"{h!r} ({f})" for f, h in foreign)
        raise ScenarioError(
            f"{s.source} names the hook(s) {named}: a data file's hook runs code, so it runs "
            f"only with {ALLOW_HOOKS_OPTION} on the command line or if an installed package "
            f"registers it (entry points {HOOK_GROUP}: "
            f"{', '.join(sorted(registered)) or 'none'}); nothing was run")


def load_hook(spec: str, base_dir: Path | None = None) -> Callable:
    """Resolve ``"module:function"`` (or ``"path/to/file.py:function"``, relative to the
    scenario)."""
    mod_name, _, func_name = spec.rpartition(":")
    try:
        if mod_name.endswith(".py"):
            p = _resolve(base_dir or Path.cwd(), mod_name)
            key = f"_cosim_hook_{abs(hash(str(p.resolve())))}"
            module = sys.modules.get(key)
            if module is None:
                loader_spec = importlib.util.spec_from_file_location(key, p)
                if loader_spec is None:
                    raise ImportError(f"cannot load {p}")
                module = importlib.util.module_from_spec(loader_spec)
                sys.modules[key] = module
                loader_spec.loader.exec_module(module)
        else:
            module = importlib.import_module(mod_name)
    except Exception as e:  # noqa: BLE001 - reported to the user
        raise ScenarioError(f"hook {spec!r}: cannot import {mod_name!r}: {e}") from None
    func = getattr(module, func_name, None)
    if not callable(func):
        raise ScenarioError(f"hook {spec!r}: module {mod_name!r} has no function "
                            f"{func_name!r}")
    return func


# --------------------------------------------------------------------------------------
# validation against the FMUs


def _file_key(path: Path) -> tuple:
    """(path, size, mtime): what the caches of this process key an FMU file by (an FMU
    rebuilt in place has a new mtime)."""
    st = path.stat()
    return (str(path), st.st_size, st.st_mtime_ns)


@functools.lru_cache(maxsize=64)
def _model_description(key: tuple):
    from fmpy import read_model_description

    return read_model_description(key[0], validate=False)


def read_model(path: Path, origin: str):
    """Read an FMU's modelDescription.xml; any problem is a ScenarioError naming the file.

    Parsed once per file version and process (a sweep worker validates every run's
    scenario: the XML parse was a third of a short run); callers must not modify it."""
    import zipfile

    if not path.exists():
        raise ScenarioError(f"{origin}: FMU file not found: {path}")
    if not path.is_file():
        raise ScenarioError(f"{origin}: not a file: {path}")
    try:  # the archive's directory first: one FMU, that unpacks within bounds
        _zip_names(_file_key(path))
    except (OSError, zipfile.BadZipFile) as e:
        raise ScenarioError(f"{origin}: cannot read FMU {path} (corrupt or not an FMU): "
                            f"{type(e).__name__}: {e}") from None
    except ScenarioError as e:  # it names the file: the origin only if it says more
        raise ScenarioError(str(e) if origin == str(path) else f"{origin}: {e}") from None
    root, version = _description_root(_file_key(path))
    if root != "fmiModelDescription" or not version:  # fmpy: an AttributeError on None
        raise ScenarioError(f"{origin}: {path}: modelDescription.xml is not an FMI model "
                            f"description (root element <{root}>"
                            f"{'' if version else ' without fmiVersion'}); allowed: "
                            f"<fmiModelDescription fmiVersion=\"2.0\" or \"3.0\" ...>")
    try:
        md = _model_description(_file_key(path))
    except Exception as e:  # noqa: BLE001 - any failure means a corrupt FMU
        raise ScenarioError(f"{origin}: cannot read FMU {path} (corrupt or not an FMU): "
                            f"{type(e).__name__}: {e}") from None
    if not str(md.fmiVersion).startswith(("2.", "3.")):
        raise ScenarioError(f"{origin}: {path} is an FMI {md.fmiVersion} FMU; FMI 2.0 and 3.0 "
                            f"are supported")
    if md.coSimulation is None:
        raise ScenarioError(f"{origin}: {path} does not support co-simulation (FMI "
                            f"{md.fmiVersion} CoSimulation)")
    twice = repeated(v.name for v in md.modelVariables)
    if twice:  # a lookup by name would find one of them
        raise ScenarioError(f"{origin}: {path} declares the variable(s) {', '.join(twice)} more "
                            f"than once; FMI requires unique variable names")
    return md


def check_binary(path: Path, md, origin: str) -> None:
    """The FMU must contain a binary for this platform (its listing read once per unchanged
    file)."""
    import zipfile

    import fmpy

    ident = md.coSimulation.modelIdentifier
    platform = fmpy.platform_tuple if str(md.fmiVersion).startswith("3.") else fmpy.platform
    member = f"binaries/{platform}/{ident}{fmpy.sharedLibraryExtension}"
    try:
        names = _zip_names(_file_key(path))
    except (OSError, zipfile.BadZipFile) as e:
        raise ScenarioError(f"{origin}: cannot read FMU {path}: {e}") from None
    except ScenarioError as e:
        raise ScenarioError(f"{origin}: {e}") from None
    if member not in names:
        plats = sorted({n.split("/")[1] for n in names
                        if n.startswith("binaries/") and n.count("/") >= 2})
        raise ScenarioError(f"{origin}: {path} has no binary for this platform ({member}); "
                            f"platforms in the FMU: {', '.join(plats) or 'none'}")


@functools.lru_cache(maxsize=64)
def _description_root(key: tuple) -> tuple[str, str | None]:
    """(local name of the root element, its ``fmiVersion``) of an FMU's modelDescription.xml,
    read up to the root's start tag only (no entity in the content is expanded); ``("", None)``
    when it cannot be read that far (the full parse then says why)."""
    import xml.etree.ElementTree as ET
    import zipfile

    from .datafiles import open_regular

    try:
        with open_regular(key[0], "FMU") as f, zipfile.ZipFile(f) as z, \
                z.open("modelDescription.xml") as xml:
            for _, elem in ET.iterparse(xml, events=("start",)):
                return elem.tag.rsplit("}", 1)[-1], elem.get("fmiVersion")
    except Exception:  # noqa: BLE001 - a damaged XML: reported by the full parse
        return "fmiModelDescription", "?"
    return "", None


@functools.lru_cache(maxsize=64)
def _zip_names(key: tuple) -> frozenset:
    """The entry names of an FMU, once its directory is checked (one modelDescription.xml, no
    colliding entries, unpacks within the bounds of :func:`cosim.scenario.datafiles.check_zip`);
    ScenarioError otherwise (not cached: checked again next time)."""
    import tempfile
    import zipfile

    from .datafiles import check_zip, open_regular

    with open_regular(key[0], "FMU") as f, zipfile.ZipFile(f) as z:
        check_zip(key[0], z, "FMU", "modelDescription.xml", tempfile.gettempdir(),
                  size=key[1])
        return frozenset(z.namelist())


def missing_fmus(s: Scenario) -> list[Path]:
    return [f.path for f in s.fmus.values() if not f.path.exists()]


_SETTABLE_CAUSALITIES = ("parameter", "input")


def _is_settable(v) -> bool:
    if v.variability == "constant" or v.causality in ("independent", "calculatedParameter"):
        return False
    if v.causality in _SETTABLE_CAUSALITIES:
        return True
    return v.start is not None and v.initial in (None, "exact", "approx")


#: FMI 3.0's types as the FMI 2.0 ones the scenario checks (FMI 3.0 FMUs, docs/fmus.md)
_FMI2_TYPE = {"Float64": "Real", "Float32": "Real", "Int32": "Integer", "UInt32": "Integer",
              "Int16": "Integer", "UInt16": "Integer", "Int8": "Integer", "UInt8": "Integer"}


def use_fmi_version(s: "Scenario", version: int) -> None:
    """Run the FMI 3.0 builds of the scenario's FMUs (``version`` 3): every FMU path inside
    ``[build] output_dir`` moves to the same file name in ``[build] output_dir_fmi3``, and the
    build hook is asked for FMI 3.0 FMUs there. Raises ScenarioError."""
    if version == 2:
        return
    if version != 3:
        raise ScenarioError(f"--fmi-version {version!r}: allowed 2 or 3")
    if s.build_dir is None or s.build_dir_fmi3 is None:
        raise ScenarioError(f"--fmi-version 3: {s.source} names no FMI 3.0 build of its FMUs "
                            f"([build] output_dir and output_dir_fmi3)")
    moved = 0
    for f in s.fmus.values():
        if f.path.resolve().parent == s.build_dir.resolve():
            f.path = s.build_dir_fmi3 / f.path.name
            moved += 1
    if not moved:
        raise ScenarioError(f"--fmi-version 3: no FMU of {s.source} lies in [build] output_dir "
                            f"{s.build_dir}")
    s.build_dir, s.build_fmi_version = s.build_dir_fmi3, 3


def _coerce(v, value: Any, where: str) -> Any:
    t = _FMI2_TYPE.get(v.type, v.type)
    if t == "Real":
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif t in ("Integer", "Enumeration"):
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
    elif t == "Boolean":
        if isinstance(value, bool):
            return value
    elif t == "String":
        if isinstance(value, str):
            return value
    raise ScenarioError(f"{where} = {_fmt(value)}: {_type_name(value)} given, but "
                        f"{v.name!r} is of type {t}")


#: the C integer types' ranges (FMI 2.0's Integer is a C int: 32 bits), (lo, hi, bits)
_INTEGER_RANGE = {"Integer": (-2**31, 2**31 - 1, 32), "Int32": (-2**31, 2**31 - 1, 32),
                  "UInt32": (0, 2**32 - 1, 32), "Int16": (-2**15, 2**15 - 1, 16),
                  "UInt16": (0, 2**16 - 1, 16), "Int8": (-2**7, 2**7 - 1, 8),
                  "UInt8": (0, 2**8 - 1, 8)}


def _check_range(v, value: Any, where: str) -> None:
    """The modelDescription's ``min``/``max`` of a Real or Integer variable (inclusive)."""
    if _FMI2_TYPE.get(v.type, v.type) not in ("Real", "Integer") or isinstance(value, bool):
        return
    if isinstance(value, float) and not math.isfinite(value):
        # whatever the FMU declares: a parameter or an input start value NaN or inf is not a
        # value of the system (TOML and --set take nan and inf; SSP files are read as finite)
        raise ScenarioError(f"{where} = {_fmt(value)}: not finite; allowed: a finite number")
    if v.type == "UInt32" and int(value) != value or v.type == "UInt32" and value < 0:
        raise ScenarioError(f"{where} = {_fmt(value)}: {v.name!r} is a UInt32: allowed a "
                            f"whole number >= 0")
    width = _INTEGER_RANGE.get(v.type)
    if width is not None and not width[0] <= value <= width[1]:  # set as C ints: would wrap
        raise ScenarioError(f"{where} = {_fmt(value)}: {v.name!r} is of type {v.type} "
                            f"({width[2]} bits): allowed [{width[0]}, {width[1]}]")
    lo, hi = getattr(v, "min", None), getattr(v, "max", None)
    lo = None if lo in (None, "") else float(lo)
    hi = None if hi in (None, "") else float(hi)
    x = float(value)
    if x != x or (lo is not None and x < lo) or (hi is not None and x > hi):
        allowed = (f"[{lo:g}, {hi:g}]" if lo is not None and hi is not None
                   else f">= {lo:g}" if lo is not None else f"<= {hi:g}" if hi is not None
                   else "a number")
        unit = f" {v.unit}" if getattr(v, "unit", None) else ""
        raise ScenarioError(f"{where} = {_fmt(value)}{unit}: out of the range the FMU declares "
                            f"for {v.name!r}: allowed {allowed}")


def variables_of(md) -> dict:
    return {v.name: v for v in md.modelVariables}


def validate(s: Scenario) -> dict:
    """Check every name against the FMUs' model descriptions; expand the record list.

    Returns ``{instance: fmpy ModelDescription}``. Raises :class:`ScenarioError`.
    """
    check(s)
    models = {}
    for name, f in s.fmus.items():
        models[name] = read_model(f.path, f"fmus.{name}.path")
        check_binary(f.path, models[name], f"fmus.{name}.path")
    c = Checker(s.source)
    vars_ = {name: variables_of(md) for name, md in models.items()}

    def lookup(inst: str, var: str, where: str):
        table = vars_[inst]
        v = table.get(var)
        if v is None:
            c.add(where, f"{inst!r} ({s.fmus[inst].path.name}) has no variable {var!r}"
                         f"{_suggest(var, table)}")
        return v

    _validate_values(c, s, lookup)
    connected = _validate_connections(c, s, lookup)
    _validate_inputs_given(c, s, models, connected)
    expanded = _expand_record(c, s, models, lookup)
    for oname, opt in s.options.items():
        for i, vname in enumerate(opt.set):
            inst, var = split_name(vname)
            v = lookup(inst, var, f"options.{oname}.set[{i}]")
            if v is not None and not _is_settable(v):
                c.add(f"options.{oname}.set[{i}]", f"{vname} cannot be set "
                                                   f"(causality {v.causality})")
    c.raise_if_any()
    seen = set()
    s.record = [n for n in expanded if not (n in seen or seen.add(n))]
    s._models = dict(models)
    return models


def _validate_values(c: Checker, s: Scenario, lookup) -> None:
    """Parameter and input values: settable, of the variable's type, in its range (the
    values are coerced to the type in place)."""
    for name, f in s.fmus.items():
        for var, value in list(f.parameters.items()):
            where = f"fmus.{name}.parameters.{var}"
            v = lookup(name, var, where)
            if v is None:
                continue
            if not _is_settable(v):
                c.add(where, f"{name}.{var} cannot be set (causality {v.causality}, "
                             f"variability {v.variability}); settable: parameters, inputs and "
                             f"variables with an exact/approx start value")
                continue
            try:
                f.parameters[var] = _coerce(v, value, where)
                _check_range(v, f.parameters[var], where)
            except ScenarioError as e:
                c.add("", str(e))
        for var, value in list(f.inputs.items()):
            where = f"fmus.{name}.inputs.{var}"
            v = lookup(name, var, where)
            if v is None:
                continue
            if v.causality != "input":
                c.add(where, f"{name}.{var} is not an input (causality {v.causality}); put "
                             f"it in [fmus.{name}.parameters]")
                continue
            try:
                f.inputs[var] = _coerce(v, value, where)
                _check_range(v, f.inputs[var], where)
            except ScenarioError as e:
                c.add("", str(e))


def _validate_connections(c: Checker, s: Scenario, lookup) -> set[str]:
    """Output -> input of one type; returns the connected inputs (``inst.var``)."""
    connected: set[str] = set()
    for i, conn in enumerate(s.connections):
        sv = lookup(conn.source, conn.source_var, f"connections[{i}].from")
        tv = lookup(conn.target, conn.target_var, f"connections[{i}].to")
        if sv is not None and sv.causality != "output":
            c.add(f"connections[{i}].from", f"{conn.source_name} is not an output (causality "
                                            f"{sv.causality})")
        if tv is not None and tv.causality != "input":
            c.add(f"connections[{i}].to", f"{conn.target_name} is not an input (causality "
                                          f"{tv.causality})")
        if sv is not None and tv is not None:
            st, tt = _kind(sv.type), _kind(tv.type)
            if st != tt:
                c.add(f"connections[{i}]", f"type mismatch: {conn.source_name} is {sv.type}, "
                                           f"{conn.target_name} is {tv.type}")
            elif st == "String":
                c.add(f"connections[{i}]", "String connections are not supported")
        if tv is not None:
            if conn.target_var in s.fmus[conn.target].inputs:
                c.add(f"connections[{i}].to", f"{conn.target_name} is connected and also "
                                              f"given a constant in [fmus.{conn.target}.inputs]")
            connected.add(conn.target_name)
    return connected


def _validate_inputs_given(c: Checker, s: Scenario, models: dict, connected: set[str]) -> None:
    """Every input is connected or given a value."""
    for name, f in s.fmus.items():
        for v in models[name].modelVariables:
            if v.causality != "input":
                continue
            full = f"{name}.{v.name}"
            if full in connected or v.name in f.inputs or v.name in f.parameters:
                continue
            c.add(f"fmus.{name}", f"input {full} is not connected; connect it "
                                  f"([[connections]] to = {full!r}) or give it a constant "
                                  f"value in [fmus.{name}.inputs]")


def _expand_record(c: Checker, s: Scenario, models: dict, lookup) -> list[str]:
    """The record list with "all outputs" and ``inst.*`` expanded (numbers only)."""
    expanded: list[str] = []
    for i, rname in enumerate(s.record):
        if rname == ALL_OUTPUTS:
            for name, md in models.items():
                expanded += [f"{name}.{v.name}" for v in md.modelVariables
                             if v.causality == "output"]
            continue
        inst, var = split_name(rname)
        if var == "*":
            expanded += [f"{inst}.{v.name}" for v in models[inst].modelVariables
                         if v.causality == "output"]
            continue
        v = lookup(inst, var, f"record.variables[{i}]")
        if v is not None:
            if v.type == "String":
                c.add(f"record.variables[{i}]", f"{rname} is a String; only numbers can be "
                                                f"recorded")
            expanded.append(rname)
    return expanded


def _kind(t: str) -> str:
    t = _FMI2_TYPE.get(t, t)
    return "Integer" if t == "Enumeration" else t
