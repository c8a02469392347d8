"""Reading SSP 1.0 systems (``.ssp`` archives or bare ``.ssd`` files) into a Scenario.

Supported: one ``ssd:System`` whose elements are FMU components, connections between
component connectors, parameter bindings (inline ``ssd:ParameterValues`` or ``.ssv`` files,
with ``prefix``), and ``ssd:DefaultExperiment`` (start and stop time). What SSP 1.0 does not
say is read from the annotations ``cosim export-ssp`` writes (see ``docs/master.md``)::

    <ssd:DefaultExperiment startTime="0" stopTime="0.5">
      <ssd:Annotations>
        <ssc:Annotation type="org.biglide-cosim">
          <cosim:Experiment algorithm="jacobi" baseStep="1e-3" order="a b"
                            recordInterval="1e-3" tolerance="1e-8" stopCondition="m:f">
            <cosim:Record variable="a.x"/>
            <cosim:Postprocess hook="m:metrics"/>
            <cosim:Plot hook="m:plots"/>
          </cosim:Experiment>
    ...
    <ssd:Component name="b" ...>
      <ssd:Annotations>
        <ssc:Annotation type="org.biglide-cosim"><cosim:Step value="2e-3"/></ssc:Annotation>

(``org.cosim.master`` with ``cosim:Master`` is accepted as well, and so are the OSP
annotations ``osp:FixedStepAlgorithm baseStepSize`` and ``osp:StepSizeHint value``.)
Without them the base step is the smallest ``stepSize`` of the FMUs' default experiments and
every output is recorded.
"""

from __future__ import annotations

import hashlib
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from .scenario import ALL_OUTPUTS, Scenario, ScenarioError, from_dict

SSD_NAME = "SystemStructure.ssd"
ANNOTATION_TYPE = "org.biglide-cosim"
"""the annotation written by ``cosim export-ssp`` (``cosim:Experiment``, ``cosim:Step``)"""
ANNOTATION_TYPES = (ANNOTATION_TYPE, "org.cosim.master")
OSP_ANNOTATION_TYPE = "com.opensimulationplatform"
FMU_TYPES = ("application/x-fmu-sharedlibrary", None, "")


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _children(elem, name: str):
    return [c for c in elem if _local(c.tag) == name]


def _child(elem, name: str):
    found = _children(elem, name)
    return found[0] if found else None


def _float(text: str | None, where: str) -> float | None:
    if text is None:
        return None
    try:
        return float(text)
    except ValueError:
        raise ScenarioError(f"{where}: {text!r} is not a number") from None


def extract_ssp(path: Path) -> Path:
    """Unpack an .ssp once into a content-addressed directory; returns that directory."""
    data = path.read_bytes()
    digest = hashlib.sha1(data).hexdigest()[:16]
    target = Path(tempfile.gettempdir()) / f"cosim-ssp-{digest}"
    if (target / SSD_NAME).exists():
        return target
    try:
        with zipfile.ZipFile(path) as z:
            if SSD_NAME not in z.namelist():
                raise ScenarioError(f"{path}: not an SSP archive (no {SSD_NAME} inside)")
            tmp = Path(tempfile.mkdtemp(prefix="cosim-ssp-", dir=target.parent))
            z.extractall(tmp)
    except zipfile.BadZipFile as e:
        raise ScenarioError(f"{path}: not an SSP archive ({e})") from None
    try:
        tmp.rename(target)
    except OSError:  # another process was quicker
        pass
    return target if (target / SSD_NAME).exists() else tmp


def load(path: str | Path) -> Scenario:
    path = Path(path)
    if path.suffix.lower() == ".ssp":
        root_dir = extract_ssp(path)
        ssd = root_dir / SSD_NAME
    else:
        root_dir = path.resolve().parent
        ssd = path
    try:
        tree = ET.parse(ssd)
    except (ET.ParseError, OSError) as e:
        raise ScenarioError(f"{path}: cannot read the system structure: {e}") from None
    data = to_dict(tree.getroot(), root_dir, str(path))
    s = from_dict(data, base_dir=root_dir, source=str(path))
    return s


def _parameter_set(elem, where: str) -> dict:
    """``ssv:ParameterSet`` -> {name: value}"""
    out = {}
    params = _child(elem, "Parameters")
    for p in [] if params is None else _children(params, "Parameter"):
        name = p.get("name")
        value = None
        for typed in p:
            kind = _local(typed.tag)
            raw = typed.get("value")
            if kind == "Real":
                value = _float(raw, f"{where}: parameter {name}")
            elif kind in ("Integer", "Enumeration"):
                try:
                    value = int(raw)
                except (TypeError, ValueError):
                    raise ScenarioError(f"{where}: parameter {name}: {raw!r} is not an "
                                        f"integer") from None
            elif kind == "Boolean":
                value = str(raw).strip().lower() in ("true", "1")
            elif kind == "String":
                value = raw or ""
            else:
                continue
        if name and value is not None:
            out[name] = value
    return out


def to_dict(root, root_dir: Path, source: str) -> dict:
    if _local(root.tag) != "SystemStructureDescription":
        raise ScenarioError(f"{source}: the root element is {_local(root.tag)}, not "
                            f"SystemStructureDescription")
    system = _child(root, "System")
    if system is None:
        raise ScenarioError(f"{source}: no ssd:System")
    fmus: dict = {}
    elements = _child(system, "Elements")
    for comp in [] if elements is None else list(elements):
        kind = _local(comp.tag)
        name = comp.get("name")
        where = f"{source}: component {name!r}"
        if kind != "Component":
            raise ScenarioError(f"{where}: ssd:{kind} elements are not supported (only FMU "
                                f"components, no nested systems)")
        if comp.get("type") not in FMU_TYPES:
            raise ScenarioError(f"{where}: type {comp.get('type')!r} is not supported "
                                f"(only application/x-fmu-sharedlibrary)")
        src = comp.get("source")
        if not src:
            raise ScenarioError(f"{where}: no source attribute")
        params: dict = {}
        bindings = _child(comp, "ParameterBindings")
        for b in [] if bindings is None else _children(bindings, "ParameterBinding"):
            if _child(b, "ParameterMapping") is not None:
                raise ScenarioError(f"{where}: ssd:ParameterMapping is not supported")
            prefix = b.get("prefix", "")
            if b.get("source"):
                ssv_path = root_dir / b.get("source")
                try:
                    ps = ET.parse(ssv_path).getroot()
                except (ET.ParseError, OSError) as e:
                    raise ScenarioError(f"{where}: cannot read {ssv_path}: {e}") from None
            else:
                values = _child(b, "ParameterValues")
                ps = None if values is None else _child(values, "ParameterSet")
            if ps is None:
                continue
            for k, v in _parameter_set(ps, where).items():
                if prefix and k.startswith(prefix):
                    k = k[len(prefix):]
                params[k] = v
        fmus[name] = {"path": src}
        if params:
            fmus[name]["parameters"] = params
        step = _component_step(comp, where)
        if step is not None:
            fmus[name]["step"] = step
    conns = []
    connections = _child(system, "Connections")
    for c in [] if connections is None else _children(connections, "Connection"):
        if not c.get("startElement") or not c.get("endElement"):
            raise ScenarioError(f"{source}: connections to the system's own connectors are "
                                f"not supported ({c.get('startConnector')} -> "
                                f"{c.get('endConnector')})")
        conns.append({"from": f"{c.get('startElement')}.{c.get('startConnector')}",
                      "to": f"{c.get('endElement')}.{c.get('endConnector')}"})

    sim: dict = {}
    de = _child(root, "DefaultExperiment")
    if de is not None:
        start = _float(de.get("startTime"), f"{source}: DefaultExperiment startTime")
        stop = _float(de.get("stopTime"), f"{source}: DefaultExperiment stopTime")
        if start is not None:
            sim["start_time"] = start
        if stop is not None:
            sim["stop_time"] = stop
    record = [ALL_OUTPUTS]
    post: dict = {}
    master = None
    osp_base = None
    if de is not None:
        for ann in _annotations(de):
            if ann.get("type") in ANNOTATION_TYPES:
                master = next((m for m in ann.iter() if _local(m.tag) in ("Experiment",
                                                                          "Master")), master)
            elif ann.get("type") == OSP_ANNOTATION_TYPE:
                fixed = next((m for m in ann.iter() if _local(m.tag) == "FixedStepAlgorithm"),
                             None)
                if fixed is not None and fixed.get("baseStepSize"):
                    osp_base = _float(fixed.get("baseStepSize"),
                                      f"{source}: osp:FixedStepAlgorithm baseStepSize")
    if master is None:  # also accepted on the system or the root
        for elem in root.iter():
            if _local(elem.tag) == "Annotation" and elem.get("type") in ANNOTATION_TYPES:
                master = next((m for m in elem.iter() if _local(m.tag) in ("Experiment",
                                                                           "Master")), None)
                if master is not None:
                    break
    if master is not None:
        where = f"{source}: annotation {ANNOTATION_TYPE}"
        if master.get("algorithm"):
            sim["algorithm"] = master.get("algorithm")
        if master.get("baseStep"):
            sim["base_step"] = _float(master.get("baseStep"), f"{where} baseStep")
        if master.get("recordInterval"):
            sim["record_interval"] = _float(master.get("recordInterval"),
                                            f"{where} recordInterval")
        if master.get("tolerance"):
            sim["tolerance"] = _float(master.get("tolerance"), f"{where} tolerance")
        if master.get("stopCondition"):
            sim["stop_condition"] = master.get("stopCondition")
        if master.get("order"):
            sim["order"] = master.get("order").split()
        for step in _children(master, "Step"):
            comp = step.get("component")
            if comp not in fmus:
                raise ScenarioError(f"{where}: Step for unknown component {comp!r}")
            fmus[comp]["step"] = _float(step.get("value"), f"{where} Step {comp}")
        recs = [r.get("variable") for r in _children(master, "Record") if r.get("variable")]
        if recs:
            record = recs
        hooks = [h.get("hook") for h in _children(master, "Postprocess") if h.get("hook")]
        plots = [h.get("hook") for h in _children(master, "Plot") if h.get("hook")]
        if hooks:
            post["hooks"] = hooks
        if plots:
            post["plots"] = plots
    if "base_step" not in sim and osp_base is not None:
        sim["base_step"] = osp_base
    if "base_step" not in sim:
        sim["base_step"] = _default_base_step(fmus, root_dir, source)
    if "stop_time" not in sim:
        raise ScenarioError(f"{source}: no stop time (ssd:DefaultExperiment stopTime)")
    out = {"simulation": sim, "fmus": fmus, "connections": conns,
           "record": {"variables": record if record != [ALL_OUTPUTS] else ALL_OUTPUTS}}
    if post:
        out["postprocess"] = post
    return out


def _annotations(elem):
    anns = _child(elem, "Annotations")
    return [] if anns is None else _children(anns, "Annotation")


def _component_step(comp, where: str) -> float | None:
    """``cosim:Step value`` (ours) or ``osp:StepSizeHint value`` in a component's
    annotations."""
    ours = hint = None
    for ann in _annotations(comp):
        for m in ann.iter():
            if ann.get("type") in ANNOTATION_TYPES and _local(m.tag) == "Step":
                ours = _float(m.get("value"), f"{where}: cosim:Step value")
            elif ann.get("type") == OSP_ANNOTATION_TYPE and _local(m.tag) == "StepSizeHint":
                hint = _float(m.get("value"), f"{where}: osp:StepSizeHint value")
    return ours if ours is not None else hint


def _default_base_step(fmus: dict, root_dir: Path, source: str) -> float:
    from fmpy import read_model_description

    steps = []
    for name, spec in fmus.items():
        try:
            md = read_model_description(str(root_dir / spec["path"]), validate=False)
        except Exception:  # noqa: BLE001 - reported later by validation
            continue
        if md.defaultExperiment is not None and md.defaultExperiment.stepSize:
            steps.append(float(md.defaultExperiment.stepSize))
    if not steps:
        raise ScenarioError(f"{source}: no base step: give an {ANNOTATION_TYPE} annotation "
                            f"with baseStep, or FMUs with a default experiment stepSize")
    return min(steps)
