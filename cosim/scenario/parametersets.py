"""Parameter sets: SSP 1.0 parameter files (``.ssv``) applied to the instances of a scenario.

A set comes from the scenario file (``[fmus.NAME] parameters = "FILE.ssv"`` or a list, or
``parameter_sets = [...]`` beside a ``[fmus.NAME.parameters]`` table) or from the command line
(``--parameters [INSTANCE=]FILE.ssv``, repeatable). It is read when it is given (a regular file,
at most :data:`MAX_SSV_BYTES`, XML only: nothing in it runs), and checked against the instance's
model description by :func:`apply_sets` (from :func:`cosim.scenario.validate`) before anything
runs: every name declared and settable, every value of the declared type and within the
declared ``min``/``max``. A command-line set without ``INSTANCE=`` goes to the one instance whose
FMU declares every name of the set (refused when none or several do).

Precedence (docs/master.md, "Parameter sets"), from weakest to strongest: the FMU's start
values; the scenario file's sets; the scenario file's ``[fmus.NAME.parameters]``; the
command line's sets (``--parameters``); the values the command line names (``--set``, a
preset such as ``--payload``, a study's override). Two sets of the same level that give one
variable different values are refused; a value replaced by a stronger level is listed in
:attr:`ParameterSet.replaced` (``cosim check`` shows it, ``cosim run`` says it on stderr).

It imports :mod:`cosim.scenario.schema`, :mod:`cosim.scenario.datafiles` and
:mod:`cosim.ssp.read`; the validation gives it its value checks (no import cycle).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .schema import INSTANCE_RE, ScenarioError, fmt as _fmt, suggest as _suggest

__all__ = [
    "MAX_SSV_BYTES",
    "SCENARIO_LEVEL",
    "COMMAND_LINE_LEVEL",
    "ParameterSet",
    "read_parameter_set",
    "parse_parameters_argument",
    "apply_sets",
    "describe_sets",
]

MAX_SSV_BYTES = 16 << 20
"""the largest parameter file read, in bytes (16 MiB: a PDC design of a few hundred values is
about 30 kB; a larger file is refused before it is parsed)"""

SCENARIO_LEVEL = 0
"""a set given by the scenario file"""
COMMAND_LINE_LEVEL = 1
"""a set given on the command line (``--parameters``) or by a study's design"""


@dataclass
class ParameterSet:
    """One parameter file applied to one instance."""

    path: Path
    """the file (absolute, or as given)"""
    origin: str
    """where it is named, for messages: ``--parameters`` or ``fmus.NAME.parameters``"""
    values: dict[str, Any]
    """parameter name -> value (float, int, bool or str), in file order"""
    types: dict[str, str] = field(default_factory=dict)
    """parameter name -> its SSV element (Real, Integer, Boolean, String, Enumeration)"""
    instance: str | None = None
    """the instance it applies to; None: the one whose FMU declares every name (resolved by
    :func:`apply_sets`)"""
    level: int = SCENARIO_LEVEL
    """:data:`SCENARIO_LEVEL` or :data:`COMMAND_LINE_LEVEL`"""
    name: str = ""
    """the ``ssv:ParameterSet name`` attribute"""
    replaced: dict[str, str] = field(default_factory=dict)
    """the values of this set that a stronger level replaced: name -> by what (filled by
    :func:`apply_sets`)"""
    replaces: dict[str, Any] = field(default_factory=dict)
    """the scenario file's own values (``[fmus.NAME.parameters]``) this command-line set
    replaced: name -> that value"""
    defaults: dict[str, Any] = field(default_factory=dict)
    """the FMU's start values of the set's names (filled by :func:`apply_sets`; None where the
    FMU declares none)"""

    @property
    def label(self) -> str:
        """``--parameters FILE`` or ``fmus.NAME.parameters FILE`` (for messages)."""
        return f"{self.origin} {self.path}"


def read_parameter_set(
    path: str | Path, origin: str, instance: str | None = None, level: int = SCENARIO_LEVEL
) -> ParameterSet:
    """Read an SSP 1.0 parameter file (root ``ssv:ParameterSet``).

    Parameters
    ----------
    path : str or Path
        The ``.ssv`` file.
    origin : str
        Where it is named (``--parameters``, ``fmus.controller.parameters``), for messages.
    instance : str, optional
        The instance it applies to (None: resolved against the FMUs later).
    level : int
        :data:`SCENARIO_LEVEL` or :data:`COMMAND_LINE_LEVEL`.

    Returns
    -------
    ParameterSet
        Its values in file order.

    Raises
    ------
    ScenarioError
        Not a regular file, larger than :data:`MAX_SSV_BYTES`, not XML, not an
        ``ssv:ParameterSet``, a parameter without a typed value or given twice, a value not of
        its type (naming the file and the parameter).
    """
    import xml.etree.ElementTree as ET

    from ..ssp.read import _local, parameter_set_bindings
    from .datafiles import open_regular

    path = Path(path)
    where = f"{origin} {path}"
    try:
        with open_regular(path, origin) as f:
            size = os.fstat(f.fileno()).st_size
            if size > MAX_SSV_BYTES:
                raise ScenarioError(
                    f"{where}: {size} bytes; allowed: a parameter file of at most "
                    f"{MAX_SSV_BYTES} bytes"
                )
            root = ET.fromstring(f.read(MAX_SSV_BYTES + 1))
    except ET.ParseError as e:
        raise ScenarioError(f"{where}: not an SSP parameter file (XML: {e})") from None
    except OSError as e:
        raise ScenarioError(f"{where}: cannot read it: {e.strerror or e}") from None
    if _local(root.tag) != "ParameterSet":
        raise ScenarioError(
            f"{where}: the root element is <{_local(root.tag)}>; allowed: an SSP 1.0 "
            f"parameter set <ssv:ParameterSet>"
        )
    bindings = parameter_set_bindings(root, instance or "", "", where)
    if not bindings:
        raise ScenarioError(f"{where}: no ssv:Parameter in it; allowed: a set of one or more")
    return ParameterSet(
        path=path,
        origin=origin,
        values={b.name: b.value for b in bindings},
        types={b.name: b.type for b in bindings},
        instance=instance,
        level=level,
        name=root.get("name", ""),
    )


def parse_parameters_argument(text: str, base_dir: Path | None = None) -> tuple[str | None, Path]:
    """``[INSTANCE=]FILE`` (``--parameters``) -> ``(instance or None, file)``.

    The text before the first ``=`` is the instance when it is an instance name (letters,
    digits, ``_``); a file whose name holds ``=`` is given with a directory (``./a=b.ssv``).

    Raises
    ------
    ScenarioError
        An empty file name.
    """
    head, sep, tail = text.partition("=")
    instance, name = (head, tail) if sep and INSTANCE_RE.match(head) else (None, text)
    if not name.strip():
        raise ScenarioError(
            f"--parameters {text!r}: no file; allowed: FILE.ssv or INSTANCE=FILE.ssv"
        )
    path = Path(name).expanduser()
    if base_dir is not None and not path.is_absolute():
        path = base_dir / path
    return instance, path


# --------------------------------------------------------------------------------------
# against the FMUs


def _resolve_instance(ps: ParameterSet, s, variables: dict) -> str:
    """The instance a set applies to: the one named, or the only one whose FMU declares every
    name of the set."""
    if ps.instance is not None:
        if ps.instance not in s.fmus:
            raise ScenarioError(
                f"{ps.label}: unknown instance {ps.instance!r}{_suggest(ps.instance, s.fmus)}"
                f" (instances: {', '.join(s.fmus)})"
            )
        return ps.instance
    names = set(ps.values)
    fits = [inst for inst in s.fmus if names <= set(variables[inst])]
    if len(fits) == 1:
        return fits[0]
    if not fits:
        best = max(s.fmus, key=lambda inst: len(names & set(variables[inst])))
        if not names & set(variables[best]):
            raise ScenarioError(
                f"{ps.label}: no instance declares any parameter of the set "
                f"({', '.join(sorted(names)[:5])}{', ...' if len(names) > 5 else ''}); "
                f"allowed: a set of one instance's parameters (instances: {', '.join(s.fmus)})"
            )
        missing = sorted(names - set(variables[best]))
        shown = ", ".join(missing[:5]) + (
            f" and {len(missing) - 5} more" if len(missing) > 5 else ""
        )
        raise ScenarioError(
            f"{ps.label}: no instance declares every parameter of the set (closest: {best!r}, "
            f"{s.fmus[best].path.name}, lacks {shown}); allowed: a set of one instance's "
            f"parameters, or INSTANCE=FILE to name it"
        )
    raise ScenarioError(
        f"{ps.label}: the instances {', '.join(map(repr, fits))} all declare every parameter "
        f"of the set; give the one it is for: --parameters INSTANCE={ps.path}"
    )


def _check_values(ps: ParameterSet, inst: str, s, variables: dict, checks) -> list[str]:
    """Every value of the set against the instance's variables (coerced in place); the
    problems, each naming the file, the parameter, the value and what is allowed."""
    _checked, _is_settable = checks
    problems = []
    table = variables[inst]
    for name, value in list(ps.values.items()):
        where = f"{ps.label}: {inst}.{name}"
        v = table.get(name)
        if v is None:
            problems.append(
                f"{where}: {inst!r} ({s.fmus[inst].path.name}) has no variable {name!r}"
                f"{_suggest(name, table)}"
            )
            continue
        if not _is_settable(v) or v.causality == "input":
            problems.append(
                f"{where} = {_fmt(value)}: {name!r} cannot be given by a parameter set "
                f"(causality {v.causality}, variability {v.variability}); allowed: "
                f"parameters and variables with an exact/approx start value"
            )
            continue
        try:
            ps.values[name] = _checked(v, value, where)
        except ScenarioError as e:
            problems.append(str(e))
        ps.defaults[name] = v.start
    return problems


def apply_sets(s, variables: dict, checked, settable) -> None:
    """Check the scenario's parameter sets against the FMUs and merge them into the instances'
    parameters by the precedence of this module's docstring.

    Parameters
    ----------
    s : Scenario
        The scenario; ``s.parameter_sets`` are resolved (their ``instance``, ``replaced`` and
        ``defaults`` filled), and ``s.fmus[...].parameters`` receive the values that win.
    variables : dict
        ``{instance: {name: fmpy ScalarVariable}}``.
    checked : callable
        ``checked(variable, value, where)``: the value coerced to the variable's type and
        checked against its range (ScenarioError otherwise); the validation's own.
    settable : callable
        ``settable(variable)``: whether a value may be given to it before initialization.

    Raises
    ------
    ScenarioError
        An unknown instance, a set no instance or several instances fit, a name the FMU does
        not declare or cannot take, a value of another type or out of range, two sets of one
        level giving one variable different values: every problem, one per line.
    """
    if not s.parameter_sets:
        return
    problems: list[str] = []
    for ps in s.parameter_sets:
        try:
            ps.instance = _resolve_instance(ps, s, variables)
        except ScenarioError as e:
            problems.append(str(e))
            continue
        problems += _check_values(ps, ps.instance, s, variables, (checked, settable))
    if not problems:
        problems += _merge(s)
    if problems:
        head = f"invalid parameter set{'s' if len(problems) > 1 else ''}:"
        if len(problems) == 1:
            raise ScenarioError(f"{head} {problems[0]}")
        raise ScenarioError(head + "\n  " + "\n  ".join(problems))


def _merge(s) -> list[str]:
    """The values that win, into the instances' parameters; the contradictions of one level."""
    problems = []
    # what the sets give, the strongest level last: (instance, name) -> (value, set)
    given: dict[tuple[str, str], tuple[Any, ParameterSet]] = {}
    for ps in sorted(s.parameter_sets, key=lambda p: p.level):
        assert ps.instance is not None
        for name, value in ps.values.items():
            key = (ps.instance, name)
            if key in given:
                old, other = given[key]
                if other.level == ps.level and old != value:
                    problems.append(
                        f"{other.label} and {ps.label}: both give {ps.instance}.{name} "
                        f"({_fmt(old)}, {_fmt(value)}); allowed: one value (sets of one "
                        f"level must agree; a command-line set replaces a scenario's)"
                    )
                    continue
                if other.level < ps.level and old != value:
                    other.replaced[name] = f"{ps.label} ({_fmt(value)})"
            given[key] = (value, ps)
    for (inst, name), (value, ps) in given.items():
        f = s.fmus[inst]
        current = f.parameters.get(name)
        if name in f.parameters and current != value:
            if name in f.edited or ps.level == SCENARIO_LEVEL:  # a named value is stronger
                by = "the command line" if name in f.edited else f"fmus.{inst}.parameters"
                ps.replaced[name] = f"{by} ({_fmt(current)})"
                continue
            ps.replaces[name] = current  # a command-line set over the scenario's value
        f.parameters[name] = value
    return problems


def describe_sets(s) -> list[dict]:
    """The scenario's parameter sets as ``cosim check`` shows them.

    Returns
    -------
    list of dict
        One per set: ``file``, ``origin``, ``instance``, ``values`` (how many), ``changed``
        (``{name: [FMU start value, set value]}`` for the values that differ from the FMU's
        start values), ``replaced`` (``{name: by what}``).
    """
    out = []
    for ps in s.parameter_sets:
        changed = {
            n: [ps.defaults.get(n), v]
            for n, v in ps.values.items()
            if not _same(ps.defaults.get(n), v)
        }
        out.append(
            {
                "file": str(ps.path),
                "origin": ps.origin,
                "instance": ps.instance,
                "name": ps.name,
                "values": len(ps.values),
                "changed": changed,
                "replaced": dict(ps.replaced),
                "replaces": dict(ps.replaces),
            }
        )
    return out


def _same(start: Any, value: Any) -> bool:
    """Whether a set's value equals the FMU's start value (given as text by fmpy)."""
    if start is None:
        return False
    if isinstance(value, bool):
        return str(start).strip().lower() in (("true", "1") if value else ("false", "0"))
    if isinstance(value, (int, float)):
        try:
            return float(start) == float(value)
        except (TypeError, ValueError):
            return False
    return str(start) == str(value)
