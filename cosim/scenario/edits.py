"""Editing a scenario: ``--set`` assignments, steps, the ``[options]`` presets and variants, times
and the algorithm.

Part of :mod:`cosim.scenario`, which gathers the public names.
"""

from __future__ import annotations

import copy
import math
import tomllib
from typing import Any

from .model import Scenario, _resolve, split_name
from .read import from_dict, load, parse_toml
from .schema import VALUE_TYPES, ScenarioError, suggest as _suggest
from .structure import check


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
        raise ScenarioError(
            f"--set {assignment!r}: {name!r} is not of the form instance.variable"
        ) from None
    if inst not in s.fmus:
        raise ScenarioError(
            f"--set {assignment!r}: unknown instance {inst!r}"
            f"{_suggest(inst, s.fmus)} (instances: {', '.join(s.fmus)})"
        )
    try:
        value = parse_value(text)
    except ScenarioError as e:  # nested too deep: the assignment, cut short, and why
        shown = assignment if len(assignment) <= 60 else assignment[:60] + "..."
        raise ScenarioError(f"--set {shown}: {e}") from None
    if not isinstance(value, VALUE_TYPES):
        raise ScenarioError(
            f"--set {assignment!r}: the value must be a number, a boolean or a string"
        )
    set_value(s, inst, var, value)


def set_value(s: Scenario, inst: str, var: str, value: Any) -> None:
    f = s.fmus[inst]
    f.edited.add(var)  # an edit of the scenario: stronger than any parameter set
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
        raise ScenarioError(
            f"option --{name}: the scenario {s.source} does not define "
            f"[options.{name}]{_suggest(name, s.options)} "
            f"(options it defines: {avail})"
        )
    label = f"--{name} {value}"
    if opt.variants:
        choice = str(value)
        if choice not in opt.variants:
            raise ScenarioError(
                f"{label}: {choice!r} is not a choice of [options.{name}]"
                f"{_suggest(choice, opt.variants)} (choices: "
                f"{', '.join(opt.variants)})"
            )
        target = opt.variants[choice]
        if isinstance(target, str):
            try:
                new = load(_resolve(s.base_dir, target))
            except ScenarioError as e:  # name where the file is named, for its author
                raise ScenarioError(
                    f"{label}: options.{name}.variants.{choice} = {target!r} in {s.source}: {e}"
                ) from None
        else:
            merged = _deep_merge(copy.deepcopy(s.raw), target)
            new = from_dict(merged, base_dir=s.base_dir, source=f"{s.source} ({label})")
        return new
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        try:
            value = parse_value(str(value))
        except ScenarioError as e:  # nested too deep: the option, cut short, and why
            raise ScenarioError(f"{label[:60]}{'...' if len(label) > 60 else ''}: {e}") from None
    if opt.step or opt.simulation:
        # simulation fields first (the base step), then the instances' steps, then one check:
        # a new base step and steps that are multiples of it are applied together
        if (
            not isinstance(value, (int, float))
            or isinstance(value, bool)
            or not math.isfinite(value)
            or not value > 0
        ):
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
                raise ScenarioError(f"{label}: unknown instance {inst!r}{_suggest(inst, s.fmus)}")
            s.fmus[inst].step = float(value)
        what = [f"simulation.{f}" for f in opt.simulation] + [f"the step of {i}" for i in opt.step]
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
                raise ScenarioError(
                    f"--begin-time {begin!r}: the run's length {length!r} s is "
                    f"lost at that time in double precision; allowed: a begin "
                    f"time with begin + length > begin"
                )
    if duration is not None:
        if not duration > 0:
            raise ScenarioError(f"--duration {duration!r}: must be a positive number of seconds")
        s.stop_time = s.start_time + float(duration)
    check(s)


def set_algorithm(s: Scenario, algorithm: str) -> None:
    s.algorithm = algorithm
    check(s)
