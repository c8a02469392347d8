"""Writing a scenario as an SSP 1.0 archive for other FMI tools (``cosim export-ssp``).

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
  to the component (``delta_m``), values exact (``repr`` of the float); every set of the
  archive carries one name, the system's (:func:`parameter_set_name`), so that a tool that
  applies one named set per run (Ecos: ``--parameterSet paper``) applies every instance's;
* ``ssd:System`` annotation ``org.openmodelica`` (``oms:SimulationInformation`` with
  ``oms:FixedStepMaster stepSize relativeTolerance``): OMSimulator's own description of its
  master, without which its command line refuses the system;
* ``ssd:DefaultExperiment startTime stopTime`` with two annotations:
  ``com.opensimulationplatform`` (``osp:FixedStepAlgorithm baseStepSize``, read by libcosim)
  and ``org.biglide-cosim`` (``cosim:Experiment``: what SSP cannot say but a round trip
  through ``cosim run system.ssp`` needs: the algorithm, the order, the record list and
  interval, the tolerance, the post-processing hooks);
* a communication step other than the base step: ``osp:StepSizeHint value`` in the
  component's annotations (libcosim's multi-rate) and ``cosim:Step value`` (ours).

Other importers (libcosim, fmpy, Ecos, OMSimulator) run the exported system with *their*
algorithm, Jacobi (OMSimulator solving the algebraic loops at every step):
:mod:`cosim.ssp.importers` runs them; the same results as ``cosim run`` need ``algorithm =
"jacobi"`` in the scenario (or ``--master jacobi``).
"""

from __future__ import annotations

import math
import os
import re
import tempfile
import zipfile
from datetime import UTC, datetime
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from ..config import VERSION
from ..scenario import variables_of
from . import (
    ANNOTATION_TYPE,
    FMU_TYPE,
    NS,
    OMS_ANNOTATION_TYPE,
    OSP_ANNOTATION_TYPE,
    SSD_NAME,
    qualified as _q,
)

__all__ = ["ExportError", "export", "build_ssd", "parameter_set_name", "write_parameter_set"]


class ExportError(ValueError):
    """The scenario cannot be written as SSP (the CLI maps it to exit status 2)."""


def _register_namespaces() -> None:
    for prefix, uri in NS.items():
        ET.register_namespace(prefix, uri)


def _sub(parent: ET.Element, tag: str, **attrib: Any) -> ET.Element:
    return ET.SubElement(parent, _q(tag), {k: _text(v) for k, v in attrib.items() if v is not None})


def _text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


# --------------------------------------------------------------------------------------
# export


_TYPE_ELEMENT = {
    "Real": "Real",
    "Integer": "Integer",
    "Enumeration": "Integer",
    "Boolean": "Boolean",
    "String": "String",
    # FMI 3.0 FMUs: their types as SSP 1.0 connector types
    "Float64": "Real",
    "Int32": "Integer",
    "UInt32": "Integer",
}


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
            raise ExportError(f"{name}.{var}: type {v.type} cannot be written as an SSP parameter")
        if kind == "Real":
            value = float(value)
            if not math.isfinite(value):
                raise ExportError(
                    f"{name}.{var} = {value!r}: not finite; SSV values must be finite numbers"
                )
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


def build_ssd(
    s, *, parameters: str = "ssv", name: str | None = None
) -> tuple[ET.ElementTree, dict[str, ET.ElementTree], dict[str, str]]:
    """The SSD of a validated scenario, its SSV files and the FMU members.

    Returns ``(ssd tree, {archive member: ssv tree}, {instance: FMU member})``.
    ``parameters``: ``"ssv"`` (one ``resources/<instance>.ssv`` per instance) or ``"inline"``
    (``ssd:ParameterValues`` in the SSD).
    """
    if parameters not in ("ssv", "inline"):
        raise ExportError(f"parameters={parameters!r}: expected 'ssv' or 'inline'")
    if not s._models:
        raise ExportError("the scenario must be validated first (cosim.scenario.validate)")
    _register_namespaces()
    members = _fmu_resources(s)
    system_name = name or _system_name(s)

    root = ET.Element(
        _q("ssd:SystemStructureDescription"),
        {
            "version": "1.0",
            "name": system_name,
            "generationTool": f"biglide-cosim {VERSION} (cosim export-ssp)",
            "generationDateAndTime": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        },
    )
    system = _sub(root, "ssd:System", name=system_name, description=s.description or None)
    units_used, ssv_files = _components(_sub(system, "ssd:Elements"), s, members, parameters)
    if s.connections:
        connections = _sub(system, "ssd:Connections")
        for c in s.connections:
            _sub(
                connections,
                "ssd:Connection",
                startElement=c.source,
                startConnector=c.source_var,
                endElement=c.target,
                endConnector=c.target_var,
            )
    _omsimulator_annotation(system, s)
    _name_parameter_sets(root, ssv_files, parameter_set_name(system_name))
    if units_used:
        units = _sub(root, "ssd:Units")
        for unit in sorted(units_used):
            u = _sub(units, "ssc:Unit", name=unit)
            _sub(u, "ssc:BaseUnit", **_base_unit(units_used[unit], unit))
    _default_experiment(root, s)
    tree = ET.ElementTree(root)
    ET.indent(tree, space="  ")
    for t in ssv_files.values():
        ET.indent(t, space="  ")
    return tree, ssv_files, members


def _exposed(s, variables: dict) -> tuple[set, set]:
    """``(connected inputs, exposed outputs)`` as (instance, variable) pairs: the connectors.
    An output is exposed when it is connected or recorded."""
    connected_inputs = {(c.target, c.target_var) for c in s.connections}
    exposed_outputs = {(c.source, c.source_var) for c in s.connections}
    for rname in s.record:
        inst, _, var = rname.partition(".")
        v = variables[inst].get(var)
        if v is not None and v.causality == "output":
            exposed_outputs.add((inst, var))
    return connected_inputs, exposed_outputs


def _components(
    elements: ET.Element, s, members: dict, parameters: str
) -> tuple[dict[str, Any], dict[str, ET.ElementTree]]:
    """One ``ssd:Component`` per instance: connectors, parameter bindings, step annotations.
    Returns ``(units used: {unit: model description}, {archive member: SSV tree})``."""
    models = s._models
    variables = {inst: variables_of(md) for inst, md in models.items()}
    connected_inputs, exposed_outputs = _exposed(s, variables)
    units_used: dict[str, Any] = {}
    ssv_files: dict[str, ET.ElementTree] = {}
    for inst, f in s.fmus.items():
        comp = _sub(elements, "ssd:Component", name=inst, type=FMU_TYPE, source=members[inst])
        md = models[inst]
        conns = [
            v
            for v in md.modelVariables
            if (v.causality == "input" and (inst, v.name) in connected_inputs)
            or (v.causality == "output" and (inst, v.name) in exposed_outputs)
        ]
        for v in conns:
            if v.type == "String":
                raise ExportError(f"{inst}.{v.name}: String connectors are not supported")
        if conns:
            connectors = _sub(comp, "ssd:Connectors")
            for v in conns:
                c = _sub(
                    connectors,
                    "ssd:Connector",
                    name=v.name,
                    kind=v.causality,
                    description=v.description or None,
                )
                unit = _unit_of(v) if _TYPE_ELEMENT.get(v.type) == "Real" else None
                _sub(c, f"ssc:{_TYPE_ELEMENT[v.type]}", unit=unit)
                if unit:
                    units_used[unit] = md
        sets, values = _split_sets(s, inst, _instance_values(f))
        if values:
            ssv_files.update(_bindings(comp, inst, values, variables[inst], parameters))
        ssv_files.update(_set_bindings(comp, inst, sets, variables[inst], parameters))
        if f.step is not None and not math.isclose(f.step, s.base_step, rel_tol=1e-12):
            ann = _sub(comp, "ssd:Annotations")
            a = _sub(ann, "ssc:Annotation", type=OSP_ANNOTATION_TYPE)
            _sub(a, "osp:StepSizeHint", value=float(f.step))
            a = _sub(ann, "ssc:Annotation", type=ANNOTATION_TYPE)
            _sub(a, "cosim:Step", value=float(f.step))
    return units_used, ssv_files


def _bindings(
    comp: ET.Element, inst: str, values: dict, variables: dict, parameters: str
) -> dict[str, ET.ElementTree]:
    """The component's ``ssd:ParameterBindings``: an SSV file (returned as ``{member: tree}``)
    or inline values."""
    bindings = _sub(comp, "ssd:ParameterBindings")
    if parameters == "ssv":
        member = f"resources/{inst}.ssv"
        _sub(
            bindings, "ssd:ParameterBinding", type="application/x-ssp-parameter-set", source=member
        )
        ssv_root = _parameter_set(ET.Element("holder"), inst, values, variables)
        return {member: ET.ElementTree(ssv_root)}
    binding = _sub(bindings, "ssd:ParameterBinding", type="application/x-ssp-parameter-set")
    _parameter_set(_sub(binding, "ssd:ParameterValues"), inst, values, variables)
    return {}


def _split_sets(s, inst: str, values: dict) -> tuple[list[tuple[str, dict]], dict]:
    """``([(file stem, values)], values)``: the instance's values that come from its parameter
    sets (``s.parameter_sets``: each value where the set's value is the one in effect), and
    every value in effect. The instance's own set (its last binding) repeats the sets' values:
    an importer that applies one named set per run (Ecos) keeps only the last set of that name
    on a component, and every set of the archive has one name (:func:`parameter_set_name`);
    importers that apply every binding set the same value twice."""
    sets = []
    for ps in s.parameter_sets:
        if ps.instance != inst:
            continue
        mine = {
            n: v
            for n, v in ps.values.items()
            if n in values and n not in s.fmus[inst].inputs and values[n] == v
        }
        if mine:
            sets.append((Path(ps.path).stem, mine))
    return sets, values


def _set_bindings(
    comp: ET.Element, inst: str, sets: list, variables: dict, parameters: str
) -> dict[str, ET.ElementTree]:
    """One ``ssd:ParameterBinding`` per parameter set of the instance, before its own values:
    ``resources/parameter-sets/<instance>/<file stem>.ssv`` (or inline values)."""
    if not sets:
        return {}
    bindings = comp.find(_q("ssd:ParameterBindings"))
    if bindings is None:
        bindings = _sub(comp, "ssd:ParameterBindings")
    out: dict[str, ET.ElementTree] = {}
    for k, (stem, values) in enumerate(sets):
        binding = ET.Element(_q("ssd:ParameterBinding"), type="application/x-ssp-parameter-set")
        bindings.insert(k, binding)
        if parameters == "inline":
            _parameter_set(_sub(binding, "ssd:ParameterValues"), stem, values, variables)
            continue
        safe = re.sub(r"[^A-Za-z0-9_.-]", "_", stem) or "set"
        member, n = f"resources/parameter-sets/{inst}/{safe}.ssv", 1
        while member in out:
            n += 1
            member = f"resources/parameter-sets/{inst}/{safe}_{n}.ssv"
        binding.set("source", member)
        out[member] = ET.ElementTree(_parameter_set(ET.Element("holder"), stem, values, variables))
    return out


def parameter_set_name(system_name: str) -> str:
    """The name of every parameter set (``ssv:ParameterSet name``) an exported archive holds.

    One name for all, the system's: an importer that applies one named set per run (Ecos:
    ``init(parameter_set=...)``, ``ecos simulate --parameterSet``) then applies every
    instance's values; importers that apply every binding (libcosim, fmpy, OMSimulator, ours)
    do not read the name. Named after the instance, each set would reach one instance only.

    Parameters
    ----------
    system_name : str
        The SSD's system name (``--name``, default the scenario file's stem).

    Returns
    -------
    str
        The set name.
    """
    return system_name


def _name_parameter_sets(root: ET.Element, ssv_files: dict, set_name: str) -> None:
    """Give every parameter set of the archive (SSV files and inline values) ``set_name``."""
    sets = [t.getroot() for t in ssv_files.values()]
    sets += list(root.iter(_q("ssv:ParameterSet")))
    for pset in sets:
        pset.set("name", set_name)


def _omsimulator_annotation(system: ET.Element, s) -> None:
    """OMSimulator's master on the root system: ``oms:FixedStepMaster`` (``oms-ma``) with the
    base step and, as ``relativeTolerance``, the tolerance of the algebraic-loop solution
    (OMSimulator always solves the loops, KINSOL's ``fnormtol``): the scenario's
    ``[coupling] tolerance``. Its command line refuses an SSP whose root system lacks it;
    it reads the step from here (its ``--stepSize`` is ignored for an SSP)."""
    ann = _sub(system, "ssd:Annotations")
    a = _sub(ann, "ssc:Annotation", type=OMS_ANNOTATION_TYPE)
    info = _sub(_sub(a, "oms:Annotations"), "oms:SimulationInformation")
    _sub(
        info,
        "oms:FixedStepMaster",
        description="oms-ma",
        stepSize=float(s.base_step),
        relativeTolerance=float(s.coupling.tolerance),
    )


def _default_experiment(root: ET.Element, s) -> None:
    """``ssd:DefaultExperiment`` with the OSP base step and our annotation (what SSP cannot
    say: the algorithm, the order, the record list and interval, tolerance, hooks)."""
    de = _sub(
        root, "ssd:DefaultExperiment", startTime=float(s.start_time), stopTime=float(s.stop_time)
    )
    ann = _sub(de, "ssd:Annotations")
    a = _sub(ann, "ssc:Annotation", type=OSP_ANNOTATION_TYPE)
    alg = _sub(a, "osp:Algorithm")
    _sub(alg, "osp:FixedStepAlgorithm", baseStepSize=float(s.base_step))
    a = _sub(ann, "ssc:Annotation", type=ANNOTATION_TYPE)
    exp = _sub(
        a,
        "cosim:Experiment",
        algorithm=s.algorithm,
        baseStep=float(s.base_step),
        order=" ".join(s.order) if s.order else None,
        recordInterval=None if s.record_interval is None else float(s.record_interval),
        tolerance=None if s.tolerance is None else float(s.tolerance),
        stopCondition=s.stop_condition,
    )
    for rname in s.record:
        _sub(exp, "cosim:Record", variable=rname)
    for hook in s.postprocess:
        if _portable_hook(hook):
            _sub(exp, "cosim:Postprocess", hook=hook)
    for hook in s.plots:
        if _portable_hook(hook):
            _sub(exp, "cosim:Plot", hook=hook)


def _portable_hook(hook: str) -> bool:
    """Module hooks (``package.module:function``) travel; file hooks (``x.py:f``, relative to
    the scenario) do not."""
    return not hook.rpartition(":")[0].endswith(".py")


def _base_unit(md, unit: str) -> dict:
    for u in getattr(md, "unitDefinitions", None) or []:
        if u.name == unit and u.baseUnit is not None:
            bu = u.baseUnit
            out: dict[str, int | float] = {}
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
    root = tree.getroot()
    assert root is not None  # (every tree written here is built around its root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"


def export(s, output: str | Path, *, parameters: str = "ssv", name: str | None = None) -> Path:
    """Write the (validated) scenario ``s`` as an SSP archive at ``output``; return the path.

    The archive is written to a temporary file next to ``output`` and renamed into place;
    ``output`` must be a new path or a regular file (a FIFO, a device, a symbolic link are
    refused: :func:`cosim.scenario.datafiles.check_output_file`). Raises :class:`ExportError` for what
    SSP (or this exporter) cannot express, ScenarioError for such an output.
    """
    from ..scenario.datafiles import check_output_file

    output = Path(output)
    check_output_file(output, "output")  # os.replace would put the archive in its place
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
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 otherwise: as any file the user writes
        os.replace(tmp, output)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return output


# --------------------------------------------------------------------------------------
# a parameter set on its own


def write_parameter_set(path: str | Path, name: str, values: dict) -> Path:
    """Write ``values`` as an SSP 1.0 parameter set file (``.ssv``); return the path.

    Parameters
    ----------
    path : str or Path
        The file to write (replaced atomically: written beside it, then renamed).
    name : str
        The parameter set's name (the instance it is meant for).
    values : dict of str to int or float
        Variable name -> value: an ``int`` becomes ``ssv:Integer``, a ``float`` ``ssv:Real``
        (written with ``repr``: it reads back bit for bit), a ``bool`` ``ssv:Boolean``.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ExportError
        A value that is not finite or of another type (the message names it).
    """
    _register_namespaces()
    pset = ET.Element(_q("ssv:ParameterSet"), {"version": "1.0", "name": name})
    params = _sub(pset, "ssv:Parameters")
    for var, value in values.items():
        if isinstance(value, bool):
            kind = "Boolean"
        elif isinstance(value, int):
            kind = "Integer"
        elif isinstance(value, float) and math.isfinite(value):
            kind = "Real"
        else:
            raise ExportError(
                f"{name}.{var} = {value!r}: allowed: a finite float, an int or a bool"
            )
        _sub(_sub(params, "ssv:Parameter", name=var), f"ssv:{kind}", value=value)
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    ET.indent(pset)  # one parameter a line: a file a user reads and edits
    tmp.write_bytes(_xml_bytes(ET.ElementTree(pset)))
    os.replace(tmp, path)
    return path
