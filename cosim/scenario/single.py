"""``cosim run MODEL.fmu``: one FMU on its own, as ``fmpy simulate`` and cosim-cli's
``run-single`` do (docs/master.md, "One FMU on its own").

The scenario is made from the FMU's modelDescription: one instance (named after the model),
its default experiment (start, stop and step; without a step, 1/500 of the duration), its
inputs at their start values (``--set NAME.VAR=VALUE`` sets parameters and inputs), every
output recorded into results.csv.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from . import ALL_OUTPUTS, Scenario, ScenarioError, from_dict, read_model

__all__ = ["DEFAULT_STEPS", "scenario_for_fmu", "instance_name"]

DEFAULT_STEPS = 500
"""communication steps in the default experiment when the FMU gives no step size"""


def instance_name(model_name: str) -> str:
    """The model's name as an instance name (letters, digits and _)."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", model_name or "model")
    return name if re.match(r"^[A-Za-z_]", name) else f"m_{name}"


def scenario_for_fmu(path: str | Path, input_csv: str | Path | None = None) -> Scenario:
    """The scenario of one FMU; with ``input_csv`` its inputs follow the file's columns
    (:mod:`cosim.build.csvsource`; the FMUs then step together, Jacobi: a step from t uses the
    inputs at t)."""
    path = Path(path)
    md = read_model(path, str(path))
    de = md.defaultExperiment
    start = float(de.startTime) if de is not None and de.startTime is not None else 0.0
    stop = float(de.stopTime) if de is not None and de.stopTime is not None else start + 1.0
    if not stop > start:
        raise ScenarioError(
            f"{path}: DefaultExperiment stopTime = {stop!r} s is not after startTime = {start!r} s"
        )
    step = float(de.stepSize) if de is not None and de.stepSize else (stop - start) / DEFAULT_STEPS
    name = instance_name(md.modelName)
    inputs = {}
    for v in md.modelVariables:
        if v.causality == "input":
            if v.start is None:
                raise ScenarioError(
                    f"{path}: input {v.name!r} has no start value; run it in a "
                    f"scenario that connects it"
                )
            inputs[v.name] = _start(v)
    data: dict[str, Any] = {
        "simulation": {"start_time": start, "stop_time": stop, "base_step": step},
        "fmus": {name: {"path": str(path.resolve()), "inputs": inputs}},
        "record": {"variables": ALL_OUTPUTS},
    }
    if input_csv is not None:
        from ..build.csvsource import SOURCE_INSTANCE, build_source_fmu, read_input_csv

        time, columns = read_input_csv(input_csv, list(inputs))
        source = build_source_fmu(time, columns)
        data["simulation"]["algorithm"] = "jacobi"
        data["fmus"] = {SOURCE_INSTANCE: {"path": str(source)}, **data["fmus"]}
        data["connections"] = [
            {"from": f"{SOURCE_INSTANCE}.c{k}", "to": f"{name}.{n}"}
            for k, (n, _) in enumerate(columns)
        ]
        for n, _ in columns:
            inputs.pop(n)
        data["record"] = {
            "variables": [f"{name}.{v.name}" for v in md.modelVariables if v.causality == "output"]
        }
    return from_dict(data, base_dir=path.resolve().parent, source=str(path))


def _start(v):
    """A variable's start value as the scenario file would give it."""
    text = str(v.start)
    if v.type in ("Boolean",):
        return text.lower() in ("true", "1")
    if v.type in ("String",):
        return text
    if v.type in ("Integer", "Enumeration") or v.type.startswith(("Int", "UInt")):
        return int(text)
    return float(text)
