"""What a study's keys and metrics are, in words and units, for its figures and summary table.

A swept key is labelled from where its value goes: ``options.NAME`` from the option's ``help``
(up to its unit in brackets: "payload added to the end effector [kg]"), ``simulation.*`` and
``fmus.INSTANCE.step`` from the master's own settings, ``INSTANCE.PARAMETER`` from the FMU's
modelDescription (its description and unit). A metric is labelled with its unit: the units a
post-processing hook declares (``hook.units``, the ``units`` of the metrics it returns), a
``[metrics]`` entry's unit from its signal's unit (times s for ``integral_abs``). What has no
known unit says so (``[unit unknown]``) rather than showing a bare name.
"""

from __future__ import annotations

import re
from typing import Any

__all__ = ["UNKNOWN", "axis_labels", "base_scenario", "fmu_variables", "hook_units", "unit_of"]

UNKNOWN = "unit unknown"
"""what a label says in place of a unit nobody declared"""

#: the master's own settings: key after ``simulation.`` -> (words, unit)
SIMULATION = {
    "duration": ("duration", "s"),
    "start_time": ("start time", "s"),
    "stop_time": ("stop time", "s"),
    "base_step": ("base step", "s"),
    "macro_step": ("macro step", "s"),
    "record_interval": ("record interval", "s"),
    "tolerance": ("tolerance", "1"),
}

#: columns every run row has: name -> (words, unit)
RUN_COLUMNS = {
    "wall_time_s": ("wall time", "s"),
    "sim_wall_time_s": ("simulation wall time", "s"),
    "steps": ("steps", "1"),
}

_UNIT_IN_HELP = re.compile(r"^(.*?\[[^\]]+\])")


def fmu_variables(scenario) -> dict[str, dict[str, tuple[str, str]]]:
    """instance -> {variable: (description, unit)} from the scenario's FMUs (those that can be
    read; a missing FMU gives nothing)."""
    from ..scenario.modeldesc import read_model

    out: dict[str, dict[str, tuple[str, str]]] = {}
    for name, cfg in getattr(scenario, "fmus", {}).items():
        try:
            md = read_model(cfg.path, str(cfg.path))
        except Exception:  # noqa: BLE001 - labels only: an unreadable FMU gives no unit
            continue
        units = {}
        for v in md.modelVariables:
            declared = getattr(v, "declaredType", None)
            unit = getattr(v, "unit", None) or getattr(declared, "unit", None) or ""
            units[v.name] = ((v.description or v.name).strip(), unit)
        out[name] = units
    return out


def hook_units(scenario) -> dict[str, str]:
    """metric -> unit declared by the scenario's post-processing hooks (``hook.units``)."""
    from ..scenario.hooks import load_hook

    units: dict[str, str] = {}
    for spec in getattr(scenario, "postprocess", []):
        try:
            hook = load_hook(spec, scenario.base_dir)
        except Exception:  # noqa: BLE001 - the run already loaded it; a label never fails
            continue
        declared = getattr(hook, "units", None)
        if isinstance(declared, dict):
            units.update({str(k): str(v) for k, v in declared.items()})
    return units


def unit_of(name: str, study, scenario, variables=None, hooks=None) -> str | None:
    """The unit of a metric column ``name`` of the study's table, or None if none is known.

    Parameters
    ----------
    name : str
        A column of sweep.csv: a hook's metric, a ``[metrics]`` entry of the study, or a run
        column such as ``wall_time_s``.
    study : cosim.sweep.Study
        The study (its ``metrics`` table).
    scenario : cosim.scenario.Scenario
        The study's base scenario (its FMUs and post-processing hooks).
    variables, hooks : dict, optional
        :func:`fmu_variables` and :func:`hook_units` of the scenario, when already read.

    Returns
    -------
    str or None
        The unit as the FMUs and hooks write it (``"m*s"``, ``"N"``, ``"1"``).
    """
    hooks = hook_units(scenario) if hooks is None else hooks
    if name in hooks:
        return hooks[name]
    if name in RUN_COLUMNS:
        return RUN_COLUMNS[name][1]
    spec = getattr(study, "metrics", {}).get(name)
    if spec:
        variables = fmu_variables(scenario) if variables is None else variables
        op = spec.get("op")
        signal = (spec.get("signals") or [""])[0]
        inst, _, var = signal.partition(".")
        unit = variables.get(inst, {}).get(var, ("", ""))[1]
        if not unit:
            return None
        return f"{unit}*s" if op == "integral_abs" else unit
    return None


def _key_label(key: str, scenario, variables) -> str:
    head, _, rest = key.partition(".")
    if head == "options":
        spec = getattr(scenario, "options", {}).get(rest)
        text = (getattr(spec, "help", "") or "").strip()
        m = _UNIT_IN_HELP.match(text)
        if m:
            return m.group(1)
        return f"{rest} [{UNKNOWN}]"
    if head == "simulation" and rest in SIMULATION:
        words, unit = SIMULATION[rest]
        return f"{words} [{unit}]"
    if head == "fmus" and rest.endswith(".step"):
        return f"{rest[: -len('.step')]} communication step [s]"
    if head in variables and rest in variables[head]:
        description, unit = variables[head][rest]
        return f"{head}.{rest} ({_short(description)}) [{unit or UNKNOWN}]"
    return f"{key} [{UNKNOWN}]"


def _short(text: str, width: int = 40) -> str:
    """The description's first clause without its prefix ("controller's nominal model: end-
    effector mass" -> "end-effector mass"), at most ``width`` characters."""
    text = re.split(r"[;(]", text, maxsplit=1)[0].rsplit(": ", 1)[-1].strip()
    return text if len(text) <= width else text[: width - 3].rstrip() + "..."


def axis_labels(study, keys, metrics, scenario=None, categorical=()) -> dict[str, str]:
    """A label with words and unit for each swept key and each metric of a study's figures.

    Parameters
    ----------
    study : cosim.sweep.Study
        The study (its scenario path, ``metrics`` table).
    keys : iterable of str
        Swept keys (``options.eps``, ``controller.omega``, ``fmus.controller.step``, ...).
    metrics : iterable of str
        Metric columns of the study's table.
    scenario : cosim.scenario.Scenario, optional
        The base scenario, when already loaded (else read from ``study.scenario_path``).
    categorical : iterable of str, optional
        Keys whose values are names, not quantities (``simulation.algorithm``,
        ``options.controller``): labelled by the key alone, without a unit.

    Returns
    -------
    dict of str to str
        ``{key or metric: "words [unit]"}``; a metric without a known unit is
        ``"NAME [unit unknown]"``.
    """
    if scenario is None:
        scenario = base_scenario(study)
    variables = fmu_variables(scenario) if scenario is not None else {}
    hooks = hook_units(scenario) if scenario is not None else {}
    labels: dict[str, str] = {}
    categorical = set(categorical)
    for k in keys:
        labels[k] = k if k in categorical else _key_label(k, scenario, variables)
    for m in metrics:
        unit = unit_of(m, study, scenario, variables, hooks) if scenario is not None else None
        words = RUN_COLUMNS.get(m, (m, ""))[0]
        labels[m] = f"{words} [{unit or UNKNOWN}]"
    return labels


def base_scenario(study) -> Any:
    """The study's base scenario as read from its file (None if it cannot be read: labels
    never stop a study's figures)."""
    from .. import scenario as sc

    try:
        return sc.load(study.scenario_path)
    except Exception:  # noqa: BLE001 - labels only
        return None
