"""Validating a scenario against its FMUs' model descriptions: every name, type, range and
connection; the FMI version of its builds.

Part of :mod:`cosim.scenario`, which gathers the public names.
"""

from __future__ import annotations

import math
from typing import Any

from .model import Scenario, split_name
from .modeldesc import check_binary, read_model
from .schema import (
    ALL_OUTPUTS,
    Checker,
    ScenarioError,
    fmt as _fmt,
    suggest as _suggest,
    type_name as _type_name,
)
from .structure import check

_SETTABLE_CAUSALITIES = ("parameter", "input")


def _is_settable(v) -> bool:
    if v.variability == "constant" or v.causality in ("independent", "calculatedParameter"):
        return False
    if v.causality in _SETTABLE_CAUSALITIES:
        return True
    return v.start is not None and v.initial in (None, "exact", "approx")


#: FMI 3.0's types as the FMI 2.0 ones the scenario checks (FMI 3.0 FMUs, docs/fmus.md)
_FMI2_TYPE = {
    "Float64": "Real",
    "Float32": "Real",
    "Int32": "Integer",
    "UInt32": "Integer",
    "Int16": "Integer",
    "UInt16": "Integer",
    "Int8": "Integer",
    "UInt8": "Integer",
}


def use_fmi_version(s: Scenario, version: int) -> None:
    """Run the FMI 3.0 builds of the scenario's FMUs (``version`` 3): every FMU path inside
    ``[build] output_dir`` moves to the same file name in ``[build] output_dir_fmi3``, and the
    build hook is asked for FMI 3.0 FMUs there. Raises ScenarioError."""
    if version == 2:
        return
    if version != 3:
        raise ScenarioError(f"--fmi-version {version!r}: allowed 2 or 3")
    if s.build_dir is None or s.build_dir_fmi3 is None:
        raise ScenarioError(
            f"--fmi-version 3: {s.source} names no FMI 3.0 build of its FMUs "
            f"([build] output_dir and output_dir_fmi3)"
        )
    moved = 0
    for f in s.fmus.values():
        if f.path.resolve().parent == s.build_dir.resolve():
            f.path = s.build_dir_fmi3 / f.path.name
            moved += 1
    if not moved:
        raise ScenarioError(
            f"--fmi-version 3: no FMU of {s.source} lies in [build] output_dir {s.build_dir}"
        )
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
    raise ScenarioError(
        f"{where} = {_fmt(value)}: {_type_name(value)} given, but {v.name!r} is of type {t}"
    )


#: the C integer types' ranges (FMI 2.0's Integer is a C int: 32 bits), (lo, hi, bits)
_INTEGER_RANGE = {
    "Integer": (-(2**31), 2**31 - 1, 32),
    "Int32": (-(2**31), 2**31 - 1, 32),
    "UInt32": (0, 2**32 - 1, 32),
    "Int16": (-(2**15), 2**15 - 1, 16),
    "UInt16": (0, 2**16 - 1, 16),
    "Int8": (-(2**7), 2**7 - 1, 8),
    "UInt8": (0, 2**8 - 1, 8),
}


def _check_range(v, value: Any, where: str) -> None:
    """The modelDescription's ``min``/``max`` of a Real or Integer variable (inclusive)."""
    if _FMI2_TYPE.get(v.type, v.type) not in ("Real", "Integer") or isinstance(value, bool):
        return
    if isinstance(value, float) and not math.isfinite(value):
        # whatever the FMU declares: a parameter or an input start value NaN or inf is not a
        # value of the system (TOML and --set take nan and inf; SSP files are read as finite)
        raise ScenarioError(f"{where} = {_fmt(value)}: not finite; allowed: a finite number")
    if v.type == "UInt32" and int(value) != value or v.type == "UInt32" and value < 0:
        raise ScenarioError(
            f"{where} = {_fmt(value)}: {v.name!r} is a UInt32: allowed a whole number >= 0"
        )
    width = _INTEGER_RANGE.get(v.type)
    if width is not None and not width[0] <= value <= width[1]:  # set as C ints: would wrap
        raise ScenarioError(
            f"{where} = {_fmt(value)}: {v.name!r} is of type {v.type} "
            f"({width[2]} bits): allowed [{width[0]}, {width[1]}]"
        )
    lo, hi = getattr(v, "min", None), getattr(v, "max", None)
    lo = None if lo in (None, "") else float(lo)
    hi = None if hi in (None, "") else float(hi)
    x = float(value)
    if x != x or (lo is not None and x < lo) or (hi is not None and x > hi):
        allowed = (
            f"[{lo:g}, {hi:g}]"
            if lo is not None and hi is not None
            else f">= {lo:g}"
            if lo is not None
            else f"<= {hi:g}"
            if hi is not None
            else "a number"
        )
        unit = f" {v.unit}" if getattr(v, "unit", None) else ""
        raise ScenarioError(
            f"{where} = {_fmt(value)}{unit}: out of the range the FMU declares "
            f"for {v.name!r}: allowed {allowed}"
        )


def _checked_value(v, value: Any, where: str) -> Any:
    """``value`` coerced to the type of ``v`` and within its range (ScenarioError naming
    ``where`` otherwise)."""
    value = _coerce(v, value, where)
    _check_range(v, value, where)
    return value


def variables_of(md) -> dict:
    return {v.name: v for v in md.modelVariables}


def validate(s: Scenario) -> dict:
    """Check every name against the FMUs' model descriptions; expand the record list.

    Parameters
    ----------
    s : Scenario
        The scenario (its record list is expanded in place).

    Returns
    -------
    dict
        ``{instance: fmpy ModelDescription}``.

    Raises
    ------
    ScenarioError
        A name the FMUs do not have, or a value they cannot take.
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
            c.add(
                where,
                f"{inst!r} ({s.fmus[inst].path.name}) has no variable {var!r}"
                f"{_suggest(var, table)}",
            )
        return v

    from .parametersets import apply_sets

    # the parameter files first: merged into the parameters by precedence
    apply_sets(s, vars_, _checked_value, _is_settable)
    _validate_values(c, s, lookup)
    connected = _validate_connections(c, s, lookup)
    _validate_inputs_given(c, s, models, connected)
    expanded = _expand_record(c, s, models, lookup)
    for oname, opt in s.options.items():
        for i, vname in enumerate(opt.set):
            inst, var = split_name(vname)
            v = lookup(inst, var, f"options.{oname}.set[{i}]")
            if v is not None and not _is_settable(v):
                c.add(
                    f"options.{oname}.set[{i}]", f"{vname} cannot be set (causality {v.causality})"
                )
    c.raise_if_any()
    s.record = list(dict.fromkeys(expanded))  # the first of each name, in order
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
                c.add(
                    where,
                    f"{name}.{var} cannot be set (causality {v.causality}, "
                    f"variability {v.variability}); settable: parameters, inputs and "
                    f"variables with an exact/approx start value",
                )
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
                c.add(
                    where,
                    f"{name}.{var} is not an input (causality {v.causality}); put "
                    f"it in [fmus.{name}.parameters]",
                )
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
            c.add(
                f"connections[{i}].from",
                f"{conn.source_name} is not an output (causality {sv.causality})",
            )
        if tv is not None and tv.causality != "input":
            c.add(
                f"connections[{i}].to",
                f"{conn.target_name} is not an input (causality {tv.causality})",
            )
        if sv is not None and tv is not None:
            st, tt = _kind(sv.type), _kind(tv.type)
            if st != tt:
                c.add(
                    f"connections[{i}]",
                    f"type mismatch: {conn.source_name} is {sv.type}, "
                    f"{conn.target_name} is {tv.type}",
                )
            elif st == "String":
                c.add(f"connections[{i}]", "String connections are not supported")
        if tv is not None:
            if conn.target_var in s.fmus[conn.target].inputs:
                c.add(
                    f"connections[{i}].to",
                    f"{conn.target_name} is connected and also "
                    f"given a constant in [fmus.{conn.target}.inputs]",
                )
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
            c.add(
                f"fmus.{name}",
                f"input {full} is not connected; connect it "
                f"([[connections]] to = {full!r}) or give it a constant "
                f"value in [fmus.{name}.inputs]",
            )


def _expand_record(c: Checker, s: Scenario, models: dict, lookup) -> list[str]:
    """The record list with "all outputs" and ``inst.*`` expanded (numbers only)."""
    expanded: list[str] = []
    for i, rname in enumerate(s.record):
        if rname == ALL_OUTPUTS:
            for name, md in models.items():
                expanded += [
                    f"{name}.{v.name}" for v in md.modelVariables if v.causality == "output"
                ]
            continue
        inst, var = split_name(rname)
        if var == "*":
            expanded += [
                f"{inst}.{v.name}" for v in models[inst].modelVariables if v.causality == "output"
            ]
            continue
        v = lookup(inst, var, f"record.variables[{i}]")
        if v is not None:
            if v.type == "String":
                c.add(
                    f"record.variables[{i}]", f"{rname} is a String; only numbers can be recorded"
                )
            expanded.append(rname)
    return expanded


def _kind(t: str) -> str:
    t = _FMI2_TYPE.get(t, t)
    return "Integer" if t == "Enumeration" else t
