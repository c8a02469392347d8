"""Reading a scenario: TOML (or a dict, or an SSP through :mod:`cosim.ssp.read`) into a checked
:class:`~cosim.scenario.model.Scenario`; no FMU is opened.

Part of :mod:`cosim.scenario`, which gathers the public names.
"""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

from ..ssp.read import read_system
from .coupling import read_coupling
from .hooks import check_data_file_hooks
from .model import Connection, FmuConfig, OptionSpec, Scenario, _resolve, split_name
from .schema import (
    ALGORITHMS,
    ALL_OUTPUTS,
    BUILD_KEYS,
    CONN_KEYS,
    FMU_KEYS,
    INSTANCE_RE,
    OPTION_KEYS,
    OPTION_SIMULATION_FIELDS,
    POST_KEYS,
    RECORD_KEYS,
    SIM_KEYS,
    TOP_KEYS,
    VALUE_TYPES,
    Checker,
    ScenarioError,
    fmt as _fmt,
    repeated,
    suggest as _suggest,
    type_name as _type_name,
)
from .structure import check


def load(path: str | Path) -> Scenario:
    """Read a scenario file (``.toml``, or an SSP ``.ssp``/``.ssd``) and check its structure.

    No FMU is opened; call :func:`validate` for the variable-level checks.

    Parameters
    ----------
    path : path
        The scenario file.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        The file is missing, unreadable or not a valid scenario.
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


def read_toml(path: Path, kind: str = "scenario") -> dict:
    """A TOML file's tables (:func:`parse_toml`).

    Parameters
    ----------
    path : Path
        The file (a scenario, or a study: ``kind``).
    kind : str
        What the messages call it: ``"scenario"`` or ``"study"``.

    Raises
    ------
    ScenarioError
        The file is not a regular file (a FIFO would block the reader), is nested past the
        limit, is not UTF-8 or not valid TOML.
    """
    from .datafiles import open_regular

    try:
        with open_regular(path, f"{kind} file") as f:
            return parse_toml(f.read().decode("utf-8"), str(path))
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: not valid TOML: {e}") from None
    except UnicodeDecodeError as e:
        raise ScenarioError(
            f"{path}: not UTF-8 text (byte {e.start}: {e.reason}); a {kind} is a TOML file in UTF-8"
        ) from None
    except OSError as e:
        raise ScenarioError(f"cannot read {kind} {path}: {e}") from None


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
        raise ScenarioError(
            f"{source}: nested too deep for the TOML reader; allowed: at most "
            f"{MAX_NESTING} levels of arrays and inline tables"
        ) from None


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
    parameter_sets = _read_parameter_sets(c, data, base_dir)
    c.raise_if_any()

    for key in ("start_time", "stop_time", "base_step"):  # numbers now (checked above)
        sim[key] = float(sim[key])
    scenario = Scenario(
        fmus=fmus,
        connections=conns,
        record=record,
        postprocess=hooks,
        plots=plots,
        options=options,
        build_hook=build_hook,
        build_dir=_resolve(base_dir, build_dir) if build_dir else None,
        build_dir_fmi3=_resolve(base_dir, build_dir3) if build_dir3 else None,
        description=description,
        source=source,
        base_dir=base_dir,
        raw=copy.deepcopy(data),
        coupling=coupling,
        parameter_sets=parameter_sets,
        **sim,
    )
    check(scenario)
    return scenario


def _read_simulation(c: Checker, data: dict) -> dict:
    """``[simulation]`` -> the Scenario's time and algorithm fields."""
    sim = c.get(data, "simulation", "", (dict,), "a table [simulation]", default={}, required=True)
    c.keys(sim, "simulation", SIM_KEYS)
    start = c.get(sim, "start_time", "simulation", (int, float), "a number of seconds", default=0.0)
    stop = c.get(sim, "stop_time", "simulation", (int, float), "a number of seconds")
    duration = c.get(sim, "duration", "simulation", (int, float), "a positive number of seconds")
    if stop is not None and duration is not None:
        c.add("simulation.duration", "give either stop_time or duration, not both")
    elif stop is None and duration is None and "stop_time" not in sim and "duration" not in sim:
        c.add(
            "simulation.stop_time",
            "missing; expected a number of seconds (or give simulation.duration)",
        )
    if duration is not None and start is not None:
        stop = start + duration
    base = c.get(
        sim, "base_step", "simulation", (int, float), "a positive number of seconds", required=True
    )
    algorithm = c.get(
        sim,
        "algorithm",
        "simulation",
        (str,),
        f"one of {', '.join(ALGORITHMS)}",
        default="gauss-seidel",
    )
    order = c.str_list(sim, "order", "simulation", "a list of instance names")
    record_interval = c.get(
        sim,
        "record_interval",
        "simulation",
        (int, float),
        "a positive number of seconds (a multiple of base_step)",
    )
    tolerance = c.get(sim, "tolerance", "simulation", (int, float), "a positive number")
    stop_condition = c.get(
        sim, "stop_condition", "simulation", (str,), "a 'module:function' string"
    )
    return {
        "start_time": start,
        "stop_time": stop,
        "base_step": base,
        "algorithm": algorithm,
        "order": order,
        "record_interval": record_interval,
        "tolerance": tolerance,
        "stop_condition": stop_condition,
    }


def _read_fmus(c: Checker, data: dict, base_dir: Path) -> dict[str, FmuConfig]:
    """``[fmus.NAME]`` -> one FmuConfig per instance (paths relative to ``base_dir``)."""
    fmus_table = c.get(
        data, "fmus", "", (dict,), "a table of FMU instances [fmus.NAME]", default={}, required=True
    )
    fmus: dict[str, FmuConfig] = {}
    if isinstance(fmus_table, dict) and not fmus_table and "fmus" in data:
        c.add("fmus", "no FMU instance given; expected at least one [fmus.NAME] table")
    for name, spec in fmus_table.items():
        where = f"fmus.{name}"
        if not INSTANCE_RE.match(name):
            c.add(
                where,
                f"instance name {name!r} is not allowed; use letters, digits and _ "
                f"(no dots), starting with a letter or _",
            )
        if not isinstance(spec, dict):
            c.add(where, f"{_fmt(spec)} is a {_type_name(spec)}; expected a table")
            continue
        c.keys(spec, where, FMU_KEYS)
        fpath = c.get(spec, "path", where, (str,), "the path of an .fmu file", required=True)
        step = c.get(spec, "step", where, (int, float), "a positive number of seconds")
        params = spec.get("parameters", {})
        if isinstance(params, (str, list)):  # parameter files: read by _read_parameter_sets
            params = {}
        else:
            params = c.get(
                spec,
                "parameters",
                where,
                (dict,),
                "a table of values, or parameter files (a path or a list of paths)",
                default={},
            )
        inputs = c.get(spec, "inputs", where, (dict,), "a table of values", default={})
        for tname, table in (("parameters", params), ("inputs", inputs)):
            for var, value in table.items():
                if not isinstance(value, VALUE_TYPES):
                    c.add(
                        f"{where}.{tname}.{var}",
                        f"{_fmt(value)} is a {_type_name(value)}; expected a number, "
                        f"boolean or string",
                    )
        fmus[name] = FmuConfig(
            name=name,
            path=_resolve(base_dir, fpath) if fpath else Path(),
            step=step,
            parameters=dict(params),
            inputs=dict(inputs),
        )
    return fmus


def _read_parameter_sets(c: Checker, data: dict, base_dir: Path) -> list:
    """``[fmus.NAME] parameters = "FILE.ssv"`` (or a list), and ``parameter_sets`` (the same,
    beside a ``[fmus.NAME.parameters]`` table): the parameter files, read now (paths relative
    to ``base_dir``), each bound to its instance."""
    from .parametersets import read_parameter_set

    out: list = []
    fmus_table = data.get("fmus")
    for name, spec in fmus_table.items() if isinstance(fmus_table, dict) else ():
        if not isinstance(spec, dict):
            continue
        keys = [k for k in ("parameters", "parameter_sets") if isinstance(spec.get(k), (str, list))]
        if "parameter_sets" in spec and "parameter_sets" not in keys:
            value = spec["parameter_sets"]
            c.add(
                f"fmus.{name}.parameter_sets",
                f"{_fmt(value)} is a {_type_name(value)}; expected a parameter file (.ssv) "
                f"or a list of them",
            )
        for key in keys:
            where = f"fmus.{name}.{key}"
            files = spec[key] if isinstance(spec[key], list) else [spec[key]]
            if not files:
                c.add(where, "an empty list; expected one or more parameter files (.ssv)")
            for i, item in enumerate(files):
                at = f"{where}[{i}]" if isinstance(spec[key], list) else where
                if not isinstance(item, str) or not item.strip():
                    c.add(at, f"{_fmt(item)}: expected the path of a parameter file (.ssv)")
                    continue
                try:
                    out.append(read_parameter_set(_resolve(base_dir, item), at, instance=name))
                except ScenarioError as e:
                    c.add("", str(e))
    return out


def _read_connections(c: Checker, data: dict) -> list[Connection]:
    """``[[connections]]`` -> Connection list (names checked against the FMUs later)."""
    conns: list[Connection] = []
    raw_conns = c.get(
        data,
        "connections",
        "",
        (list,),
        "an array of tables [[connections]] with 'from' and 'to'",
        default=[],
    )
    for i, item in enumerate(raw_conns):
        where = f"connections[{i}]"
        if not isinstance(item, dict):
            c.add(
                where,
                f"{_fmt(item)} is a {_type_name(item)}; expected a table with 'from' and 'to'",
            )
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
                c.add(
                    "record.variables",
                    f"{_fmt(rv)}: expected a list of 'instance.variable' names or {ALL_OUTPUTS!r}",
                )
            else:
                record = [ALL_OUTPUTS]
        else:
            record = c.str_list(
                record_table,
                "variables",
                "record",
                f"a list of 'instance.variable' names or {ALL_OUTPUTS!r}",
            )
            twice = repeated(record)
            if twice:  # a second column of the same values would be dropped without a word
                c.add(
                    "record.variables",
                    f"{', '.join(map(repr, twice))} listed twice; allowed: each variable once",
                )
    return record


def _read_options(c: Checker, data: dict) -> dict[str, OptionSpec]:
    """``[options.NAME]``: the presets the command line can apply."""
    options: dict[str, OptionSpec] = {}
    opt_table = c.get(data, "options", "", (dict,), "a table of options [options.NAME]", default={})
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
            simulation=c.str_list(
                spec,
                "simulation",
                where,
                "a list of [simulation] fields (" + ", ".join(OPTION_SIMULATION_FIELDS) + ")",
            ),
            variants=c.get(
                spec,
                "variants",
                where,
                (dict,),
                "a table: choice = scenario file or table of edits",
                default={},
            ),
            default=spec.get("default"),
        )
        for choice, v in opt.variants.items():
            if not isinstance(v, (str, dict)):
                c.add(
                    f"{where}.variants.{choice}",
                    f"{_fmt(v)} is a {_type_name(v)}; expected a scenario file name or a table",
                )
        for i, fname in enumerate(opt.simulation):
            if fname not in OPTION_SIMULATION_FIELDS:
                c.add(
                    f"{where}.simulation[{i}]",
                    f"{_fmt(fname)} is not a settable [simulation] field"
                    f"{_suggest(fname, OPTION_SIMULATION_FIELDS)} (allowed: "
                    f"{', '.join(OPTION_SIMULATION_FIELDS)})",
                )
        kinds = sum(bool(x) for x in (opt.set, opt.step, opt.simulation, opt.variants))
        if kinds == 0:
            c.add(where, "the option does nothing; give 'set', 'step', 'simulation' or 'variants'")
        if opt.variants and (opt.set or opt.step or opt.simulation):
            c.add(where, "'variants' cannot be combined with 'set', 'step' or 'simulation'")
        options[oname] = opt
    return options
