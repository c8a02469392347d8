"""Export a scenario as an SSP 1.0 archive for other FMI tools (``cosim export-ssp``), and run
an SSP in two other importers, OSP libcosim and fmpy, for cross-checks.

``cosim export-ssp SYSTEM --output system.ssp`` writes::

    system.ssp (zip)
      SystemStructure.ssd        the system: components, connectors, connections, units,
                                 default experiment
      resources/<Model>.fmu      every FMU the scenario uses (once per file)
      resources/<instance>.ssv   the parameter values of each instance (or inline, see
                                 ``--parameters inline``)

What goes where (SSP 1.0, ``ssd``/``ssc``/``ssv`` namespaces, valid against the SSP 1.0 XSD):

* ``ssd:Component name=<instance> source="resources/<Model>.fmu"``; ``ssd:Connectors`` declare,
  with their type and unit, every input that is connected and every output that is connected
  or recorded (fmpy's ``simulate_ssp`` sets *every* declared input from its connection at
  every step, so unconnected inputs are not declared: their constant values are parameter
  bindings);
* ``ssd:Connection startElement/startConnector -> endElement/endConnector``, one per
  scenario connection;
* ``ssd:ParameterBinding``: one parameter set per instance with the scenario's
  ``parameters`` and the constant values of its unconnected ``inputs``; names are relative
  to the component (``delta_m``), values exact (``repr`` of the float);
* ``ssd:DefaultExperiment startTime stopTime`` with two annotations:
  ``com.opensimulationplatform`` (``osp:FixedStepAlgorithm baseStepSize``, read by libcosim)
  and ``org.biglide-cosim`` (``cosim:Experiment``: what SSP cannot say but a round trip
  through ``cosim run system.ssp`` needs: the algorithm, the order, the record list and
  interval, the tolerance, the post-processing hooks);
* a communication step other than the base step: ``osp:StepSizeHint value`` in the
  component's annotations (libcosim's multi-rate) and ``cosim:Step value`` (ours).

Other importers run the exported system with *their* algorithm: libcosim's fixed-step
algorithm and fmpy's ``simulate_ssp`` are both Jacobi (every FMU steps from the inputs of the
previous communication point). The same results as ``cosim run`` need ``algorithm =
"jacobi"`` in the scenario (or ``--master jacobi``); see docs/using-the-fmus.md for the
tolerances reached and why.

:func:`run_libcosim` and :func:`run_fmpy` run an SSP in those importers and return the same
shape of result (time, names, values), so that tests and benchmarks compare them with ours.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import shutil
import sys
import tempfile
import time as _time
import zipfile
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterable, Sequence
from xml.etree import ElementTree as ET

import numpy as np

from . import __version__

__all__ = ["NS", "SSD_NAME", "ANNOTATION_TYPE", "OSP_ANNOTATION_TYPE", "ExportError",
           "ImporterError", "ImporterResult", "export", "build_ssd", "add_arguments", "main",
           "read_parameter_bindings", "fmpy_parameter_set", "run_fmpy", "run_libcosim"]

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "cosim": "urn:biglide-cosim:ssp-annotations:1",
}
"""The prefixes are part of the format: libcosim's parser (boost property_tree) matches the
qualified names ``ssd:...``, ``ssc:...``, ``ssv:...``, ``osp:...`` literally."""

SSD_NAME = "SystemStructure.ssd"
ANNOTATION_TYPE = "org.biglide-cosim"
OSP_ANNOTATION_TYPE = "com.opensimulationplatform"
FMU_TYPE = "application/x-fmu-sharedlibrary"
NANO = 1_000_000_000

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class ExportError(ValueError):
    """The scenario cannot be written as SSP (the CLI maps it to exit status 2)."""


def _q(tag: str) -> str:
    prefix, _, local = tag.partition(":")
    return f"{{{NS[prefix]}}}{local}"


def _register_namespaces() -> None:
    for prefix, uri in NS.items():
        ET.register_namespace(prefix, uri)


def _sub(parent: ET.Element, tag: str, **attrib: Any) -> ET.Element:
    return ET.SubElement(parent, _q(tag), {k: _text(v) for k, v in attrib.items()
                                           if v is not None})


def _text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


# --------------------------------------------------------------------------------------
# export


_TYPE_ELEMENT = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer",
                 "Boolean": "Boolean", "String": "String"}


def _unit_of(v) -> str | None:
    unit = getattr(v, "unit", None)
    if not unit and getattr(v, "declaredType", None) is not None:
        unit = getattr(v.declaredType, "unit", None)
    return unit or None


def _fmu_resources(s) -> dict[str, str]:
    """instance -> archive member of its FMU; one member per FMU file (same file, same
    member), unique names."""
    by_path: dict[Path, str] = {}
    used: set[str] = set()
    out = {}
    for name, f in s.fmus.items():
        path = f.path.resolve()
        if path not in by_path:
            stem, k = path.stem, 1
            member = f"resources/{stem}.fmu"
            while member in used:
                k += 1
                member = f"resources/{stem}_{k}.fmu"
            used.add(member)
            by_path[path] = member
        out[name] = by_path[path]
    return out


def _parameter_set(parent: ET.Element, name: str, values: dict, variables: dict) -> ET.Element:
    pset = ET.SubElement(parent, _q("ssv:ParameterSet"), {"version": "1.0", "name": name})
    params = _sub(pset, "ssv:Parameters")
    for var, value in values.items():
        v = variables[var]
        p = _sub(params, "ssv:Parameter", name=var)
        kind = _TYPE_ELEMENT.get(v.type)
        if kind is None:
            raise ExportError(f"{name}.{var}: type {v.type} cannot be written as an SSP "
                              f"parameter")
        if kind == "Real":
            value = float(value)
            if not math.isfinite(value):
                raise ExportError(f"{name}.{var} = {value!r}: not finite; SSV values must be "
                                  f"finite numbers")
        elif kind == "Integer":
            value = int(value)
        elif kind == "Boolean":
            value = bool(value)
        _sub(p, f"ssv:{kind}", value=value)
    return pset


def _instance_values(f) -> dict:
    values = dict(f.parameters)
    values.update(f.inputs)
    return values


def build_ssd(s, *, parameters: str = "ssv", name: str | None = None
              ) -> tuple[ET.ElementTree, dict[str, ET.ElementTree], dict[str, str]]:
    """The SSD of a validated scenario, its SSV files and the FMU members.

    Returns ``(ssd tree, {archive member: ssv tree}, {instance: FMU member})``.
    ``parameters``: ``"ssv"`` (one ``resources/<instance>.ssv`` per instance) or ``"inline"``
    (``ssd:ParameterValues`` in the SSD).
    """
    from .scenario import variables_of

    if parameters not in ("ssv", "inline"):
        raise ExportError(f"parameters={parameters!r}: expected 'ssv' or 'inline'")
    if not s._models:
        raise ExportError("the scenario must be validated first (cosim.scenario.validate)")
    _register_namespaces()
    models = s._models
    variables = {inst: variables_of(md) for inst, md in models.items()}
    members = _fmu_resources(s)
    system_name = name or _system_name(s)

    root = ET.Element(_q("ssd:SystemStructureDescription"), {
        "version": "1.0", "name": system_name,
        "generationTool": f"biglide-cosim {__version__} (cosim export-ssp)",
        "generationDateAndTime": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
    })
    system = _sub(root, "ssd:System", name=system_name, description=s.description or None)
    elements = _sub(system, "ssd:Elements")

    connected_inputs = {(c.target, c.target_var) for c in s.connections}
    exposed_outputs = {(c.source, c.source_var) for c in s.connections}
    for rname in s.record:
        inst, _, var = rname.partition(".")
        v = variables[inst].get(var)
        if v is not None and v.causality == "output":
            exposed_outputs.add((inst, var))

    units_used: dict[str, Any] = {}
    ssv_files: dict[str, ET.ElementTree] = {}
    for inst, f in s.fmus.items():
        comp = _sub(elements, "ssd:Component", name=inst, type=FMU_TYPE, source=members[inst])
        md = models[inst]
        conns = [v for v in md.modelVariables
                 if (v.causality == "input" and (inst, v.name) in connected_inputs)
                 or (v.causality == "output" and (inst, v.name) in exposed_outputs)]
        for v in conns:
            if v.type == "String":
                raise ExportError(f"{inst}.{v.name}: String connectors are not supported")
        if conns:
            connectors = _sub(comp, "ssd:Connectors")
            for v in conns:
                c = _sub(connectors, "ssd:Connector", name=v.name, kind=v.causality,
                         description=v.description or None)
                unit = _unit_of(v) if v.type == "Real" else None
                _sub(c, f"ssc:{_TYPE_ELEMENT[v.type]}", unit=unit)
                if unit:
                    units_used[unit] = md
        values = _instance_values(f)
        if values:
            bindings = _sub(comp, "ssd:ParameterBindings")
            if parameters == "ssv":
                member = f"resources/{inst}.ssv"
                _sub(bindings, "ssd:ParameterBinding", type="application/x-ssp-parameter-set",
                     source=member)
                ssv_root = _parameter_set(ET.Element("holder"), inst, values, variables[inst])
                ssv_files[member] = ET.ElementTree(ssv_root)
            else:
                binding = _sub(bindings, "ssd:ParameterBinding",
                               type="application/x-ssp-parameter-set")
                pv = _sub(binding, "ssd:ParameterValues")
                _parameter_set(pv, inst, values, variables[inst])
        annotations = []
        if f.step is not None and not math.isclose(f.step, s.base_step, rel_tol=1e-12):
            annotations.append(("osp", f.step))
        if annotations:
            ann = _sub(comp, "ssd:Annotations")
            a = _sub(ann, "ssc:Annotation", type=OSP_ANNOTATION_TYPE)
            _sub(a, "osp:StepSizeHint", value=float(f.step))
            a = _sub(ann, "ssc:Annotation", type=ANNOTATION_TYPE)
            _sub(a, "cosim:Step", value=float(f.step))

    if s.connections:
        connections = _sub(system, "ssd:Connections")
        for c in s.connections:
            _sub(connections, "ssd:Connection", startElement=c.source,
                 startConnector=c.source_var, endElement=c.target, endConnector=c.target_var)

    if units_used:
        units = _sub(root, "ssd:Units")
        for unit in sorted(units_used):
            u = _sub(units, "ssc:Unit", name=unit)
            _sub(u, "ssc:BaseUnit", **_base_unit(units_used[unit], unit))

    de = _sub(root, "ssd:DefaultExperiment", startTime=float(s.start_time),
              stopTime=float(s.stop_time))
    ann = _sub(de, "ssd:Annotations")
    a = _sub(ann, "ssc:Annotation", type=OSP_ANNOTATION_TYPE)
    alg = _sub(a, "osp:Algorithm")
    _sub(alg, "osp:FixedStepAlgorithm", baseStepSize=float(s.base_step))
    a = _sub(ann, "ssc:Annotation", type=ANNOTATION_TYPE)
    exp = _sub(a, "cosim:Experiment", algorithm=s.algorithm, baseStep=float(s.base_step),
               order=" ".join(s.order) if s.order else None,
               recordInterval=None if s.record_interval is None else float(s.record_interval),
               tolerance=None if s.tolerance is None else float(s.tolerance),
               stopCondition=s.stop_condition)
    for rname in s.record:
        _sub(exp, "cosim:Record", variable=rname)
    for hook in s.postprocess:
        if _portable_hook(hook):
            _sub(exp, "cosim:Postprocess", hook=hook)
    for hook in s.plots:
        if _portable_hook(hook):
            _sub(exp, "cosim:Plot", hook=hook)
    tree = ET.ElementTree(root)
    ET.indent(tree, space="  ")
    for t in ssv_files.values():
        ET.indent(t, space="  ")
    return tree, ssv_files, members


def _portable_hook(hook: str) -> bool:
    """Module hooks (``package.module:function``) travel; file hooks (``x.py:f``, relative to
    the scenario) do not."""
    return not hook.rpartition(":")[0].endswith(".py")


def _base_unit(md, unit: str) -> dict:
    for u in getattr(md, "unitDefinitions", None) or []:
        if u.name == unit and u.baseUnit is not None:
            bu = u.baseUnit
            out = {}
            for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
                e = getattr(bu, k, 0) or 0
                if e:
                    out[k] = int(e)
            factor = getattr(bu, "factor", 1.0)
            offset = getattr(bu, "offset", 0.0)
            if factor not in (None, 1.0):
                out["factor"] = float(factor)
            if offset not in (None, 0.0):
                out["offset"] = float(offset)
            return out
    return {}


def _system_name(s) -> str:
    src = Path(str(s.source))
    stem = src.stem if src.suffix else "system"
    return re.sub(r"[^A-Za-z0-9_.-]", "_", stem) or "system"


def _xml_bytes(tree: ET.ElementTree) -> bytes:
    return ET.tostring(tree.getroot(), encoding="utf-8", xml_declaration=True) + b"\n"


def export(s, output: str | Path, *, parameters: str = "ssv", name: str | None = None) -> Path:
    """Write the (validated) scenario ``s`` as an SSP archive at ``output``; return the path.

    The archive is written to a temporary file next to ``output`` and renamed into place.
    Raises :class:`ExportError` for what SSP (or this exporter) cannot express.
    """
    output = Path(output)
    tree, ssv_files, members = build_ssd(s, parameters=parameters, name=name)
    output.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=output.name + ".", suffix=".tmp", dir=output.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as z:
            z.writestr(SSD_NAME, _xml_bytes(tree))
            for member, t in ssv_files.items():
                z.writestr(member, _xml_bytes(t))
            written = set()
            for inst, member in members.items():
                if member in written:
                    continue
                written.add(member)
                # FMUs are zip files already: store them uncompressed
                z.write(s.fmus[inst].path, member, compress_type=zipfile.ZIP_STORED)
        os.replace(tmp, output)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return output


# --------------------------------------------------------------------------------------
# command line: cosim export-ssp SYSTEM --output FILE.ssp


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add ``export-ssp``'s arguments: SYSTEM and the same presets as ``cosim run``."""
    from .cli import _add_system_options

    _add_system_options(parser)
    parser.add_argument("--output", "-O", required=True, metavar="FILE.ssp",
                        help="the SSP archive to write")
    parser.add_argument("--parameters", choices=("ssv", "inline"), default="ssv",
                        help="parameter values as resources/<instance>.ssv files (default) or "
                             "inline in the SSD")
    parser.add_argument("--name", metavar="NAME",
                        help="system name in the SSD (default: the scenario file's stem)")
    parser.add_argument("-q", "--quiet", action="store_true", help="no summary")
    return parser


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cosim export-ssp",
        description="Write a scenario (TOML, with the presets and edits of 'cosim run') as an "
                    "SSP 1.0 archive: the FMUs in resources/, the connections, the parameter "
                    "values and the default experiment. Exit status: 0 written, 2 bad input.")
    return add_arguments(parser)


def main(args: Sequence[str] | argparse.Namespace | None = None) -> int:
    """``cosim export-ssp``: ``args`` is an argv list (or a namespace already parsed with
    :func:`add_arguments`). Returns the exit status."""
    from .cli import prepare
    from .scenario import ScenarioError

    if not isinstance(args, argparse.Namespace):
        args = build_parser().parse_args(list(sys.argv[1:] if args is None else args))
    try:
        s = prepare(args)
        path = export(s, args.output, parameters=args.parameters, name=args.name)
    except (ScenarioError, ExportError) as e:
        print(f"cosim export-ssp: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as e:
        print(f"cosim export-ssp: error: cannot write {args.output}: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if not args.quiet:
        n_conn = len(s.connections)
        print(f"wrote {path}: {len(s.fmus)} components, {n_conn} connections, "
              f"t = {s.start_time:g} .. {s.stop_time:g} s, base step {s.base_step:g} s, "
              f"{s.algorithm}")
    if s.algorithm != "jacobi":
        print(f"cosim export-ssp: note: the system is {s.algorithm}; libcosim and fmpy run an "
              f"SSP with a Jacobi fixed-step algorithm: for their results to equal those of "
              f"'cosim run', export with --master jacobi", file=sys.stderr)
    return EXIT_OK


# --------------------------------------------------------------------------------------
# reading back what other importers need


@dataclass
class Binding:
    component: str
    name: str
    type: str
    value: Any


def _ssd_root(ssp: str | Path) -> tuple[ET.Element, zipfile.ZipFile | None, Path]:
    ssp = Path(ssp)
    if ssp.suffix.lower() == ".ssd":
        return ET.parse(ssp).getroot(), None, ssp.parent
    z = zipfile.ZipFile(ssp)
    with z.open(SSD_NAME) as f:
        return ET.parse(f).getroot(), z, ssp


def _convert(kind: str, text: str) -> Any:
    if kind == "Real":
        return float(text)
    if kind in ("Integer", "Enumeration"):
        return int(text)
    if kind == "Boolean":
        return text.strip().lower() in ("true", "1")
    return text


def _read_pset(pset: ET.Element, component: str) -> list[Binding]:
    out = []
    for p in pset.iter(_q("ssv:Parameter")):
        for kind in ("Real", "Integer", "Boolean", "String", "Enumeration"):
            e = p.find(_q(f"ssv:{kind}"))
            if e is not None:
                out.append(Binding(component, p.get("name"), kind, _convert(kind, e.get("value"))))
                break
    return out


def read_parameter_bindings(ssp: str | Path) -> list[Binding]:
    """The parameter values bound to the top-level components of an SSP (SSV files and
    inline values), in file order."""
    root, z, base = _ssd_root(ssp)
    out: list[Binding] = []
    try:
        system = root.find(_q("ssd:System"))
        for comp in system.iterfind(f"{_q('ssd:Elements')}/{_q('ssd:Component')}"):
            name = comp.get("name")
            for b in comp.iterfind(f"{_q('ssd:ParameterBindings')}/{_q('ssd:ParameterBinding')}"):
                src = b.get("source")
                if src:
                    if z is not None:
                        with z.open(src) as f:
                            pset = ET.parse(f).getroot()
                    else:
                        pset = ET.parse(base / src).getroot()
                    out += _read_pset(pset, name)
                for pset in b.iterfind(f"{_q('ssd:ParameterValues')}/{_q('ssv:ParameterSet')}"):
                    out += _read_pset(pset, name)
    finally:
        if z is not None:
            z.close()
    return out


def fmpy_parameter_set(ssp: str | Path):
    """The SSP's parameter bindings as one fmpy ``ParameterSet`` with ``component.name``
    names: fmpy's ``simulate_ssp`` does not apply the SSD's bindings itself, it takes them as
    its ``parameter_set`` argument.

    Booleans are given as numbers (fmpy sets ``value != 0.0``, so the text ``"false"`` would
    read as true)."""
    from fmpy.ssp.ssd import Parameter, ParameterSet

    pset = ParameterSet(name="bindings")
    for b in read_parameter_bindings(ssp):
        p = Parameter(name=f"{b.component}.{b.name}")
        p.type = b.type
        p.value = (1.0 if b.value else 0.0) if b.type == "Boolean" else b.value
        pset.parameters.append(p)
    return pset


def default_experiment(ssp: str | Path) -> dict:
    """``{"start_time", "stop_time", "base_step", "algorithm"}`` from the SSD (None where
    absent)."""
    root, z, _ = _ssd_root(ssp)
    if z is not None:
        z.close()
    out = {"start_time": 0.0, "stop_time": None, "base_step": None, "algorithm": None}
    de = root.find(_q("ssd:DefaultExperiment"))
    if de is None:
        return out
    if de.get("startTime") is not None:
        out["start_time"] = float(de.get("startTime"))
    if de.get("stopTime") is not None:
        out["stop_time"] = float(de.get("stopTime"))
    fs = de.find(f".//{_q('osp:FixedStepAlgorithm')}")
    if fs is not None and fs.get("baseStepSize"):
        out["base_step"] = float(fs.get("baseStepSize"))
    exp = de.find(f".//{_q('cosim:Experiment')}")
    if exp is not None:
        out["algorithm"] = exp.get("algorithm")
        if out["base_step"] is None and exp.get("baseStep"):
            out["base_step"] = float(exp.get("baseStep"))
    return out


# --------------------------------------------------------------------------------------
# running an SSP in other importers


@dataclass
class ImporterResult:
    """What another importer computed: ``values[k, j]`` is ``names[j]`` at ``time[k]``
    (communication points from the start time to the stop time, both included)."""

    importer: str
    time: np.ndarray
    names: list[str]
    values: np.ndarray
    wall_time_s: float = 0.0
    messages: list[str] = field(default_factory=list)
    step_time_s: float | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        return self.values[:, self.names.index(name)]


class ImporterError(RuntimeError):
    """Another importer reported a failure; the message carries what it and the FMUs said."""

    def __init__(self, message: str, time: float | None = None,
                 messages: Sequence[str] = ()):
        super().__init__(message)
        self.time = time
        self.messages = list(messages)


def run_fmpy(ssp: str | Path, names: Iterable[str], *, start_time: float | None = None,
             stop_time: float | None = None, step_size: float | None = None) -> ImporterResult:
    """Run an SSP with ``fmpy.ssp.simulation.simulate_ssp`` (Jacobi, fixed step).

    The default experiment and the parameter bindings are read from the SSP (fmpy itself does
    neither). fmpy records, at the start time ``t`` of each step, the connector values *after*
    the step (``t + h``) and starts every connector at 0.0 (it does not read the FMUs'
    initial outputs): this function returns the values at ``t + h`` and the initial values are
    not available (row 0 is NaN). ``names`` are ``component.connector`` of declared
    connectors."""
    from fmpy.ssp.simulation import simulate_ssp

    de = default_experiment(ssp)
    t0 = de["start_time"] if start_time is None else start_time
    t1 = de["stop_time"] if stop_time is None else stop_time
    h = de["base_step"] if step_size is None else step_size
    if t1 is None or h is None:
        raise ValueError(f"{ssp}: no stop time or step size (give them)")
    names = list(names)
    wall = _time.perf_counter()
    try:
        rows = simulate_ssp(str(ssp), start_time=t0, stop_time=t1, step_size=h,
                            parameter_set=fmpy_parameter_set(ssp))
    except Exception as e:  # noqa: BLE001 - fmpy raises FMICallException, KeyError, ...
        raise ImporterError(f"fmpy simulate_ssp failed: {type(e).__name__}: {e}") from None
    wall = _time.perf_counter() - wall
    cols = []
    for n in names:
        key = n
        if key not in rows.dtype.names:
            raise KeyError(f"{n}: not a connector of the SSP (fmpy columns: "
                           f"{', '.join(rows.dtype.names[1:])})")
        cols.append(np.asarray(rows[key], dtype=float))
    n_steps = round((t1 - t0) / h)
    # fmpy loops "while time < stop_time" with an accumulated time: one step too many when the
    # sum of the steps falls short of the stop time by rounding
    rows = rows[:n_steps]
    cols = [c[:n_steps] for c in cols]
    n_rows = len(rows)
    values = np.full((n_rows + 1, len(names)), np.nan)
    if cols:
        values[1:] = np.column_stack(cols)
    time = np.empty(n_rows + 1)
    time[0] = t0
    time[1:] = np.asarray(rows["time"], dtype=float) + h
    return ImporterResult("fmpy", time, names, values, wall)


_LIBCOSIM_LEVELS = ("trace", "debug", "info", "warning", "error", "fatal")


def _libcosim_variables(execution, index: int) -> dict[str, tuple[int, int]]:
    """name -> (value reference, CosimVariableType value)"""
    out = {}
    for v in execution.slave_variables(index):
        name = v.name.decode() if isinstance(v.name, bytes) else v.name
        out[name] = (int(v.reference), int(v.type))
    return out


class _OutputCapture:
    """Redirect file descriptors 1 and 2 to a temporary file while libcosim runs (its log,
    FMU messages included, goes to stdout; FMI Library's to stderr) and keep the text."""

    def __init__(self):
        self.text = ""

    def __enter__(self):
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except Exception:  # noqa: BLE001
                pass
        self._file = tempfile.TemporaryFile(mode="w+b")
        self._saved = [os.dup(1), os.dup(2)]
        os.dup2(self._file.fileno(), 1)
        os.dup2(self._file.fileno(), 2)
        return self

    def __exit__(self, *exc):
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except Exception:  # noqa: BLE001
                pass
        for fd, saved in zip((1, 2), self._saved):
            os.dup2(saved, fd)
            os.close(saved)
        self._file.seek(0)
        self.text = self._file.read().decode("utf-8", "replace")
        self._file.close()
        return False


def run_libcosim(system, names: Iterable[str], *, stop_time: float | None = None,
                 step_size: float | None = None, log_level: str = "warning",
                 capture_log: bool = True, echo_log: bool = False) -> ImporterResult:
    """Run a system in OSP libcosim (libcosimpy) with its fixed-step algorithm (Jacobi: every
    FMU steps from the values transferred at the end of the previous step), in one
    ``simulate_until`` call; the variables ``names`` (``instance.variable``, Real or Integer)
    are recorded at every base step by a time-series observer.

    ``system``: the path of an SSP archive (``.ssp``) or SSD (``.ssd``), loaded by libcosim's
    SSP loader; or a validated :class:`~cosim.scenario.Scenario`, built through libcosim's API
    (``add_local_slave``, ``*_initial_value``, ``connect_*_variables``; one step for all: the
    C API has no multi-rate, and the start time is 0).

    A failure (an FMU's step fails, a variable cannot be read) raises :class:`ImporterError`
    whose message holds libcosim's error and the last messages the FMUs logged: libcosim
    writes its log, FMU messages included, to stdout; it is captured while libcosim runs
    (``capture_log``) and kept in ``ImporterResult.messages``.

    ``wall_time_s`` covers loading, initialisation, stepping and teardown (like
    ``RunResult.wall_time_s`` of our master); ``step_time_s`` the ``simulate_until`` call."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy._internal import get_last_error_message

    from .scenario import Scenario

    if isinstance(system, Scenario):
        t0, t1, h = system.start_time, system.stop_time, system.base_step
        if stop_time is not None:
            t1 = stop_time
        if step_size is not None:
            raise ValueError("step_size: give it in the scenario")
        origin = system.source
    else:
        de = default_experiment(system)
        t0 = de["start_time"] or 0.0
        t1 = de["stop_time"] if stop_time is None else stop_time
        h = de["base_step"] if step_size is None else step_size
        origin = str(system)
    if t1 is None or h is None:
        raise ValueError(f"{origin}: no stop time or step size (give them)")
    names = list(names)
    log_output_level(CosimLogLevel[log_level.upper()])
    capture = _OutputCapture() if capture_log else None
    wall = _time.perf_counter()
    error = None
    t_reached = None
    step_time = 0.0
    try:
        if capture is not None:
            capture.__enter__()
        if isinstance(system, Scenario):
            execution = _libcosim_execution_from_scenario(system)
        else:
            execution = _libcosim_execution_from_ssp(system, None if step_size is None else h)
        observer = CosimObserver.create_time_series()
        execution.add_observer(observer)
        index = {}
        refs = []
        for n in names:
            inst, _, var = n.partition(".")
            if inst not in index:
                i = execution.slave_index_from_instance_name(inst)
                if i is None:
                    raise KeyError(f"{n}: libcosim has no instance {inst!r}")
                index[inst] = (i, _libcosim_variables(execution, i))
            i, table = index[inst]
            if var not in table:
                raise KeyError(f"{n}: {inst!r} has no variable {var!r} in libcosim")
            vr, vtype = table[var]
            refs.append((i, vr, vtype))
            observer.start_time_series(i, vr, CosimVariableType(vtype))
        n_steps = round((t1 - t0) / h)
        step_time = _time.perf_counter()
        ok = execution.simulate_until(target_time=_ns(t0) + n_steps * _ns(h))
        step_time = _time.perf_counter() - step_time
        status = execution.status()
        t_reached = status.current_time / NANO
        if not ok or status.error_code != 0:
            error = get_last_error_message()
        time, values = _libcosim_samples(observer, refs, n_steps + 1)
        del observer
        del execution
    finally:
        if capture is not None:
            capture.__exit__(None, None, None)
            if echo_log and capture.text:
                sys.stderr.write(capture.text)
    wall = _time.perf_counter() - wall
    log = capture.text.splitlines() if capture is not None else []
    if error is not None:
        fmu_lines = [line for line in log if "[FMI status=" in line]
        message = f"libcosim: simulation failed at t = {t_reached:g} s: {error.strip()}"
        if fmu_lines:
            message += "; FMU said: " + " | ".join(_strip_log(line) for line in fmu_lines[-3:])
        raise ImporterError(message, time=t_reached, messages=log)
    result = ImporterResult("libcosim", time, names, values, wall, log)
    result.step_time_s = step_time
    return result


def _libcosim_execution_from_ssp(ssp, step_size: float | None):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy._internal import get_last_error_message

    try:
        if step_size is None:
            return CosimExecution.from_ssp_file(str(ssp))
        return CosimExecution.from_ssp_file(str(ssp), step_size=_ns(step_size))
    except AssertionError:
        raise ImporterError(f"libcosim cannot load {ssp}: {get_last_error_message()}") from None


def _libcosim_execution_from_scenario(s):
    """The scenario built with libcosim's API: slaves, initial values, connections."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimSlave import CosimLocalSlave
    from libcosimpy._internal import get_last_error_message

    if not s._models:
        raise ValueError("the scenario must be validated first (cosim.scenario.validate)")
    if s.start_time != 0.0:
        raise ValueError("libcosim's API path starts at t = 0 (use an SSP for another start)")
    for name in s.fmus:
        if not math.isclose(s.step_of(name), s.base_step, rel_tol=1e-12):
            raise ValueError(f"{name}: libcosim's C API has no per-slave step (multi-rate); "
                             f"use an SSP (osp:StepSizeHint)")
    execution = CosimExecution.from_step_size(step_size=_ns(s.base_step))
    index = {}
    for name, f in s.fmus.items():
        i = execution.add_local_slave(CosimLocalSlave(fmu_path=str(f.path.resolve()),
                                                      instance_name=name))
        if i < 0:
            raise ImporterError(f"libcosim cannot add {name} ({f.path}): "
                                f"{get_last_error_message()}")
        index[name] = i
    for name, f in s.fmus.items():
        variables = {v.name: v for v in s._models[name].modelVariables}
        for var, value in {**f.parameters, **f.inputs}.items():
            v = variables[var]
            i, vr = index[name], v.valueReference
            if v.type == "Real":
                ok = execution.real_initial_value(i, vr, float(value))
            elif v.type in ("Integer", "Enumeration"):
                ok = execution.integer_initial_value(i, vr, int(value))
            elif v.type == "Boolean":
                ok = execution.boolean_initial_value(i, vr, bool(value))
            else:
                ok = execution.string_initial_value(i, vr, str(value))
            if not ok:
                raise ImporterError(f"libcosim: cannot set {name}.{var} = {value!r}: "
                                    f"{get_last_error_message()}")
    connect = {"Real": execution.connect_real_variables,
               "Integer": execution.connect_integer_variables,
               "Boolean": execution.connect_boolean_variables}
    for c in s.connections:
        src = {v.name: v for v in s._models[c.source].modelVariables}[c.source_var]
        dst = {v.name: v for v in s._models[c.target].modelVariables}[c.target_var]
        kind = "Integer" if src.type == "Enumeration" else src.type
        rc = connect[kind](index[c.source], src.valueReference, index[c.target],
                           dst.valueReference)
        if rc != 0:
            raise ImporterError(f"libcosim: cannot connect {c}: {get_last_error_message()}")
    return execution


def _strip_log(line: str) -> str:
    k = line.find("[FMI status=")
    return line[k:].split("] ", 1)[-1] if k >= 0 else line


def _ns(seconds: float) -> int:
    return int(round(seconds * NANO))


def _libcosim_samples(observer, refs, n: int) -> tuple[np.ndarray, np.ndarray]:
    """All samples of the started time series, one row per base step ``0 .. n-1``.

    A slave with a longer step (``osp:StepSizeHint``) is sampled at its own steps only: its
    values are held in between (as ``cosim run`` records them). The C function is called
    directly: libcosimpy's wrapper trims the arrays by counting step numbers equal to 0,
    which drops a sample."""
    from ctypes import POINTER, c_double, c_int, c_int64, c_size_t, c_uint32

    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy._internal import libcosimc, wrap_function

    values = np.full((n, len(refs)), np.nan)
    times = np.full(n, -1, dtype=np.int64)
    last = -1
    for j, (i, vr, vtype) in enumerate(refs):
        if vtype not in (0, 1):
            raise TypeError("only Real and Integer variables can be recorded from libcosim "
                            "time series")
        real = vtype == 0
        ctype = c_double if real else c_int
        fname = ("cosim_observer_slave_get_real_samples" if real else
                 "cosim_observer_slave_get_integer_samples")
        f = wrap_function(lib=libcosimc(), funcname=fname, restype=c_int64,
                          argtypes=[POINTER(CosimObserver), c_int, c_uint32, c_int64, c_size_t,
                                    ctype * n, c_int64 * n, c_int64 * n])
        samples, steps, tps = (ctype * n)(), (c_int64 * n)(), (c_int64 * n)()
        got = f(observer.ptr(), i, vr, 0, n, samples, steps, tps)
        if got < 0:
            raise ImporterError(f"libcosim: cannot read the samples of slave {i} vr {vr}")
        step_no = np.frombuffer(steps, dtype=np.int64, count=got)
        vals = np.frombuffer(samples, dtype=np.float64 if real else np.int32, count=got)
        ok = (step_no >= 0) & (step_no < n)
        step_no, vals = step_no[ok], vals[ok]
        tp = np.frombuffer(tps, dtype=np.int64, count=got)[ok]
        times[step_no] = tp
        # hold each sample until the next one
        col = np.full(n, np.nan)
        col[step_no] = vals
        have = np.zeros(n, dtype=bool)
        have[step_no] = True
        idx = np.where(have, np.arange(n), 0)
        np.maximum.accumulate(idx, out=idx)
        filled = col[idx]
        filled[: step_no.min() if len(step_no) else n] = np.nan
        values[:, j] = filled
        if len(step_no):
            last = max(last, int(step_no.max()))
    k = last + 1
    return times[:k] / NANO, values[:k]


# --------------------------------------------------------------------------------------
# one importer in a fresh process

_ISOLATED = r"""
import json, sys, time
import numpy as np
sys.path[:0] = {path!r}
from cosim import ssp_export as se
importer, ssp, names, out = {importer!r}, {ssp!r}, {names!r}, {out!r}
report = {{"importer": importer}}
t = time.perf_counter()
try:
    if importer == "cosim":
        from cosim import master, scenario
        s = scenario.load(ssp)
        s.record = list(names)  # what the other importers record
        scenario.validate(s)
        r = master.run(s)
        if not r.ok:
            raise se.ImporterError(f"cosim: {{r.status}} at t = {{r.stop_time}}: {{r.message}}")
        cols = [r.names.index(n) for n in names]
        time_, values, wall, step = r.time, r.values[:, cols], r.wall_time_s, None
    elif importer == "libcosim":
        r = se.run_libcosim(ssp, names)
        time_, values, wall, step = r.time, r.values, r.wall_time_s, r.step_time_s
    elif importer == "fmpy":
        r = se.run_fmpy(ssp, names)
        time_, values, wall, step = r.time, r.values, r.wall_time_s, None
    else:
        raise ValueError(importer)
    np.savez(out, time=time_, values=values)
    report.update(ok=True, wall_time_s=wall, step_time_s=step)
except se.ImporterError as e:
    report.update(ok=False, message=str(e))
report["process_time_s"] = time.perf_counter() - t
print(json.dumps(report))
"""


def run_isolated(importer: str, ssp: str | Path, names: Sequence[str], *,
                 timeout: float = 600) -> ImporterResult:
    """Run ``ssp`` with one importer (``"cosim"``: our master on the SSP, ``"libcosim"``,
    ``"fmpy"``) in a fresh Python process and return its result.

    Why a fresh process: pythonfmu FMUs share the host's interpreter, so the packages an FMU
    bundles (``biglide``) are imported once per process, from the directory of the first
    FMU instantiated; an importer that deletes its extracted FMUs after a run leaves later
    runs in the same process with modules whose files are gone. A fresh process per run also
    makes wall times comparable. Raises :class:`ImporterError` if the run fails."""
    import json
    import subprocess

    names = list(names)
    with tempfile.TemporaryDirectory(prefix="cosim-isolated-") as tmp:
        out = str(Path(tmp) / "result.npz")
        root = str(Path(__file__).resolve().parents[1])
        code = _ISOLATED.format(path=[root], importer=importer, ssp=str(ssp), names=names,
                                out=out)
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=timeout)
        lines = proc.stdout.strip().splitlines()
        if proc.returncode != 0 or not lines:
            raise ImporterError(f"{importer}: the process exited with {proc.returncode}: "
                                f"{proc.stderr.strip()[-2000:]}")
        report = json.loads(lines[-1])
        if not report.get("ok"):
            raise ImporterError(report.get("message", f"{importer} failed"))
        data = np.load(out)
        result = ImporterResult(importer, data["time"], names, data["values"],
                                report["wall_time_s"])
        result.step_time_s = report.get("step_time_s")
        result.process_time_s = report.get("process_time_s")
    return result
