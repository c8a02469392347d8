"""Designs in studies: a study that varies a design input of an instance gets, for each run, the
parameter set a *design provider* computes for that run's specification (docs/sweep.md,
"Design inputs in a grid").

A provider is registered by the application (the robot's: :mod:`cosim.app.robot`) or by an
installed package (entry-point group :data:`DESIGN_GROUP`, the entry point's object a
:class:`DesignProvider`); the master knows none of them. It names:

* ``model``: the FMUs it designs for (their ``modelName``);
* ``inputs``: the parameters of that FMU that make a specification (``omega``, ...): a study
  key ``INST.VAR`` (or ``fmus.INST.parameters.VAR``) with ``VAR`` among them makes ``INST``
  designed in every run of the study;
* ``plant`` (optional): parameters of that FMU that describe the plant a design is for (a
  controller's nominal model), given with the inputs but not making an instance designed;
* ``function``: ``"module:function"``, called as ``function(spec)`` with ``spec`` the run's
  values of the inputs and of ``plant`` (those the run's scenario gives: ``{name: value}``); it returns the
  parameter set (``{name: value}``), or ``(label, {name: value})``, and raises for an infeasible
  specification (the run is then a row with status ``error`` and the reason, not a crash).

Each distinct specification is designed once per worker process (:func:`design`: cached by
the function and the specification's content, the failures too), in the process that takes
the run (a Dask worker, or the driver with ``--serial``), before the run is handed to a child
process; the run applies the set as a command-line parameter set (stronger than the base
scenario's values, weaker than the run's own overrides: :mod:`cosim.scenario.parametersets`),
and its row names the design (column ``design.INST``).
"""

from __future__ import annotations

import hashlib
import importlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = [
    "DESIGN_GROUP",
    "DesignProvider",
    "register",
    "unregister",
    "providers",
    "designed_instances",
    "design",
    "clear",
    "designs_for_task",
    "apply_designs",
    "COMPUTED",
]

DESIGN_GROUP = "cosim.designs"
"""the entry-point group in which an installed package registers a :class:`DesignProvider`"""


@dataclass(frozen=True)
class DesignProvider:
    """What computes the parameter set of a design from its specification."""

    name: str
    """short name, in the rows' ``design.INST`` column (``pdc``)"""
    model: str
    """the ``modelName`` of the FMUs it designs for"""
    inputs: tuple[str, ...]
    """the FMU's parameters that make a specification"""
    function: str
    """``"module:function"``: ``function(spec: dict) -> dict | (label, dict)``"""
    plant: tuple[str, ...] = ()
    """the FMU's parameters that describe the plant a design is for (a controller's nominal
    model): given to ``function`` with the inputs when the run sets them, but, unlike the
    inputs, a study key naming one does not make the instance designed"""


_REGISTERED: dict[str, DesignProvider] = {}

COMPUTED: dict[str, int] = {}
"""designs computed in this process, by provider function (a cached one is not counted)"""

_CACHE: dict[tuple[str, str], tuple[str, Any]] = {}


def register(provider: DesignProvider) -> None:
    """Register ``provider`` in this process (replacing one of the same name).

    Parameters
    ----------
    provider : DesignProvider
        The provider; its ``function`` is imported only when a design is asked for.
    """
    _REGISTERED[provider.name] = provider


def unregister(name: str) -> None:
    """Remove the provider registered as ``name`` (nothing if there is none).

    Parameters
    ----------
    name : str
        Its name.
    """
    _REGISTERED.pop(name, None)


def providers() -> list[DesignProvider]:
    """The registered providers, then those of the entry-point group :data:`DESIGN_GROUP`.

    Returns
    -------
    list of DesignProvider
        One per name (a registered one wins over an entry point of the same name).
    """
    from importlib.metadata import entry_points

    out = dict(_REGISTERED)
    try:
        eps = list(entry_points(group=DESIGN_GROUP))
    except Exception:  # noqa: BLE001 - a broken installed distribution: nothing from it
        eps = []
    for ep in eps:
        if ep.name in out:
            continue
        try:
            obj = ep.load()
        except Exception:  # noqa: BLE001 - a provider that cannot load is not offered
            continue
        if isinstance(obj, DesignProvider):
            out[obj.name] = obj
    return list(out.values())


def designed_instances(kinds) -> dict[str, list[dict]]:
    """The instances a study designs: those one of its keys names a design input of.

    Parameters
    ----------
    kinds : iterable of tuple
        The study's override keys as :func:`cosim.sweep.study.classify_key` gives them
        (``("set", inst, var)``, ``("parameter", inst, var)``, ...).

    Returns
    -------
    dict
        ``{instance: [provider as a dict]}`` (the providers whose inputs the keys name; the
        run takes the one whose ``model`` is its FMU's).
    """
    named: dict[str, set[str]] = {}
    for kind in kinds:
        if kind[0] in ("set", "parameter"):
            named.setdefault(kind[1], set()).add(kind[2])
    out: dict[str, list[dict]] = {}
    for inst, names in named.items():
        for p in providers():
            if names & set(p.inputs):
                out.setdefault(inst, []).append(
                    {
                        "name": p.name,
                        "model": p.model,
                        "inputs": list(p.inputs),
                        "plant": list(p.plant),
                        "function": p.function,
                    }
                )
    return out


def clear() -> None:
    """Forget the designs computed in this process (and their count, :data:`COMPUTED`)."""
    _CACHE.clear()
    COMPUTED.clear()


def _call(function: str, spec: dict) -> Any:
    module, _, name = function.partition(":")
    func = getattr(importlib.import_module(module), name)
    return func(dict(spec))


def design(function: str, spec: dict) -> tuple[str, dict]:
    """The parameter set ``function`` computes for ``spec``, once per process and content.

    Parameters
    ----------
    function : str
        ``"module:function"`` of a provider.
    spec : dict
        The specification: ``{input name: value}``.

    Returns
    -------
    tuple
        ``(label, {name: value})``; the label names the design (the provider's own, else a
        hash of the specification).

    Raises
    ------
    RuntimeError
        The provider failed (an infeasible specification): ``"TYPE: message"``; the failure
        is cached as well (asked again, it fails again without a second computation).
    """
    text = json.dumps(spec, sort_keys=True, default=str)
    key = (function, text)
    if key not in _CACHE:
        COMPUTED[function] = COMPUTED.get(function, 0) + 1
        try:
            answer = _call(function, spec)
            label, values = answer if isinstance(answer, tuple) else ("", answer)
            if not isinstance(values, dict):
                raise TypeError(f"the provider returned {type(values).__name__}, not a dict")
            digest = hashlib.sha256(text.encode()).hexdigest()[:8]
            _CACHE[key] = ("ok", (str(label) or digest, dict(values)))
        except Exception as e:  # noqa: BLE001 - an infeasible design is a row, not a crash
            _CACHE[key] = ("error", f"{type(e).__name__}: {e}")
    status, value = _CACHE[key]
    if status == "error":
        raise RuntimeError(value)
    return value[0], dict(value[1])


def _spec(s, inst: str, inputs: list[str]) -> dict:
    """The run's values of the design inputs (those its scenario gives)."""
    f = s.fmus[inst]
    return {n: f.parameters[n] for n in inputs if n in f.parameters}


def designs_for_task(task: dict, s) -> dict:
    """The designs of one run, computed here (in the process that takes the run).

    Parameters
    ----------
    task : dict
        The run's task (:func:`cosim.sweep.task.make_task`); its ``designs`` name the
        designed instances and their providers.
    s : Scenario
        The run's scenario (its overrides applied).

    Returns
    -------
    dict
        ``{"values": {instance: {"label", "provider", "spec", "values"}}, "error": message or
        None}``: what :func:`apply_designs` applies in the run's process.
    """
    from ..scenario import read_model

    out: dict[str, Any] = {"values": {}, "error": None}
    if not task.get("designs"):
        return out
    for inst, candidates in task["designs"].items():
        if inst not in s.fmus:
            continue
        try:
            model = read_model(s.fmus[inst].path, f"fmus.{inst}.path").modelName
        except Exception:  # noqa: BLE001 - the run reports it itself
            continue
        for p in candidates:
            if p["model"] != model:
                continue  # e.g. a variant that puts another controller there
            spec = _spec(s, inst, [*p["inputs"], *p.get("plant", [])])
            try:
                label, values = design(p["function"], spec)
            except RuntimeError as e:
                shown = ", ".join(f"{k}={v!r}" for k, v in spec.items())
                out["error"] = f"design {p['name']} of {inst} ({shown}) failed: {e}"
                out["failed"] = {inst: f"{p['name']}: failed"}
                return out
            out["values"][inst] = {
                "label": f"{p['name']}:{label}",
                "provider": p["name"],
                "spec": spec,
                "values": values,
            }
            break
    return out


def apply_designs(s, designs: dict, row: dict) -> None:
    """Add a run's designs to its scenario as command-line parameter sets, and name them in
    its row.

    Parameters
    ----------
    s : Scenario
        The run's scenario (overrides applied, not validated yet).
    designs : dict
        ``{instance: {"label", "values", ...}}`` (:func:`designs_for_task`).
    row : dict
        The run's row: ``design.INST`` = the design's label.
    """
    from ..scenario.parametersets import COMMAND_LINE_LEVEL, ParameterSet

    for inst, d in designs.items():
        row[f"design.{inst}"] = d["label"]
        if not d["values"]:
            continue
        s.parameter_sets.append(
            ParameterSet(
                path=Path(d["label"]),
                origin="design",
                values=dict(d["values"]),
                instance=inst,
                level=COMMAND_LINE_LEVEL,
                name=d["label"],
            )
        )
