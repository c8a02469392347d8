"""Reading SSP 1.0 systems (``.ssp`` archives or bare ``.ssd`` files) into a Scenario.

Supported: one ``ssd:System`` whose elements are FMU components, connections between
component connectors, parameter bindings (inline ``ssd:ParameterValues`` or ``.ssv`` files,
with ``prefix``), and ``ssd:DefaultExperiment`` (start and stop time). What SSP 1.0 does not
say (base step, algorithm, order, steps, recorded variables) may be given by an annotation of
type ``org.cosim.master`` (see ``docs/master.md``)::

    <ssc:Annotation type="org.cosim.master">
      <cosim:Master xmlns:cosim="urn:cosim:master" algorithm="jacobi" baseStep="1e-3"
                    recordInterval="1e-3" order="a b">
        <cosim:Step component="b" value="2e-3"/>
        <cosim:Record variable="a.x"/>
      </cosim:Master>
    </ssc:Annotation>

Without it the base step is the smallest ``stepSize`` of the FMUs' default experiments and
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
ANNOTATION_TYPE = "org.cosim.master"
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
    master = None
    for elem in root.iter():
        if _local(elem.tag) == "Annotation" and elem.get("type") == ANNOTATION_TYPE:
            master = next((m for m in elem.iter() if _local(m.tag) == "Master"), None)
    if master is not None:
        where = f"{source}: annotation {ANNOTATION_TYPE}"
        if master.get("algorithm"):
            sim["algorithm"] = master.get("algorithm")
        if master.get("baseStep"):
            sim["base_step"] = _float(master.get("baseStep"), f"{where} baseStep")
        if master.get("recordInterval"):
            sim["record_interval"] = _float(master.get("recordInterval"),
                                            f"{where} recordInterval")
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
    if "base_step" not in sim:
        sim["base_step"] = _default_base_step(fmus, root_dir, source)
    if "stop_time" not in sim:
        raise ScenarioError(f"{source}: no stop time (ssd:DefaultExperiment stopTime)")
    return {"simulation": sim, "fmus": fmus, "connections": conns,
            "record": {"variables": record if record != [ALL_OUTPUTS] else ALL_OUTPUTS}}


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
