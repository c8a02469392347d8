"""Reading SSP 1.0 systems (``.ssp`` archives or bare ``.ssd`` files).

:func:`read_system` turns a system into the dictionary a scenario file would give
(:func:`cosim.scenario.load` builds the Scenario from it); :func:`read_parameter_bindings` and
:func:`default_experiment` give other importers (fmpy, libcosim) what they do not read
themselves. One parser serves all three.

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
import math
import tempfile
import xml.etree.ElementTree as ET
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..scenario.datafiles import check_zip, open_regular
from ..scenario.limits import xml_double, xml_integer
from ..scenario.schema import ALL_OUTPUTS, ScenarioError
from . import (
    ANNOTATION_TYPE,
    ANNOTATION_TYPES,
    FMU_TYPES,
    OSP_ANNOTATION_TYPE,
    PARAMETER_TYPES,
    SSD_NAME,
)

__all__ = [
    "Binding",
    "extract_ssp",
    "read_ssd",
    "read_system",
    "to_dict",
    "read_parameter_bindings",
    "parameter_set_bindings",
    "default_experiment",
]


@dataclass
class Binding:
    """A parameter value bound to a component: ``component.name = value`` (``type`` is the
    SSV element: Real, Integer, Boolean, String or Enumeration)."""

    component: str
    name: str
    type: str
    value: Any


# --------------------------------------------------------------------------------------
# XML helpers: match local names, so that any namespace prefix is read


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _children(elem, name: str):
    return [c for c in elem if _local(c.tag) == name]


def _child(elem, name: str):
    found = _children(elem, name)
    return found[0] if found else None


def _annotations(elem):
    anns = _child(elem, "Annotations")
    return [] if anns is None else _children(anns, "Annotation")


def _float(text: str | None, where: str) -> float | None:
    """An ``xs:double`` attribute that must be finite (every Real of an SSP the master reads:
    times, steps, parameter values); float() would also take ``1_000`` or ``infinity``."""
    if text is None:
        return None
    value = xml_double(text)
    if value is None:
        raise ScenarioError(
            f"{where}: {text!r} is not a number; allowed: an xs:double such as 1, -0.5, 2.5e-3"
        )
    if not math.isfinite(value):
        raise ScenarioError(f"{where}: {text!r} is not finite; allowed: a finite number")
    return value


# --------------------------------------------------------------------------------------
# files


def extract_ssp(path: Path) -> Path:
    """Unpack an .ssp once per process and content into the process's temporary directory
    (:func:`cosim.fmi.files.process_tmp_dir`, removed with it); returns that directory.

    The archive is read only if it is a regular file (a FIFO would block) and unpacked only if
    its directory passes :func:`cosim.scenario.datafiles.check_zip` (nothing is written otherwise)."""
    import io

    from ..fmi.files import process_tmp_dir

    with open_regular(path, "SSP file") as f:
        data = f.read()
    digest = hashlib.sha1(data).hexdigest()[:16]
    target = process_tmp_dir() / f"ssp-{digest}"
    if (target / SSD_NAME).exists():
        return target
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as z:
            check_zip(path, z, "SSP", SSD_NAME, target.parent, size=len(data))
            tmp = Path(tempfile.mkdtemp(prefix="ssp-", dir=target.parent))
            z.extractall(tmp)
    except zipfile.BadZipFile as e:
        raise ScenarioError(f"{path}: not an SSP archive ({e})") from None
    except (zlib.error, EOFError, RuntimeError, NotImplementedError, ValueError) as e:
        if isinstance(e, ScenarioError):
            raise
        # a damaged entry (a bad deflate stream, a CRC), an encrypted or unsupported one
        raise ScenarioError(f"{path}: a damaged SSP archive: {type(e).__name__}: {e}") from None
    try:
        tmp.rename(target)
    except OSError:  # another process was quicker
        pass
    return target if (target / SSD_NAME).exists() else tmp


def _reference(root_dir: Path, ref: str, where: str, contained: bool) -> str:
    """A ``source`` of the SSD: in an archive, a path inside it (never an absolute path, a
    ``..`` out of it, or a URI: they would be read from anywhere on the machine)."""
    if contained:
        target = (root_dir / ref).resolve()
        if (
            Path(ref).is_absolute()
            or ":" in ref.split("/")[0]
            or not target.is_relative_to(root_dir.resolve())
        ):
            raise ScenarioError(
                f"{where}: source {ref!r} points outside the archive; allowed: "
                f"a relative path inside the .ssp (e.g. resources/model.fmu)"
            )
    return ref


def read_ssd(path: str | Path) -> tuple[ET.Element, Path]:
    """The root element of a system's SSD and the directory its references are relative to
    (an archive is extracted first, :func:`extract_ssp`)."""
    path = Path(path)
    if path.suffix.lower() == ".ssp":
        root_dir = extract_ssp(path)
        ssd = root_dir / SSD_NAME
    else:
        root_dir = path.resolve().parent
        ssd = path
    try:
        with open_regular(ssd, "system structure") as f:  # a FIFO would block the parser
            return ET.parse(f).getroot(), root_dir
    except (ET.ParseError, OSError) as e:
        raise ScenarioError(f"{path}: cannot read the system structure: {e}") from None


def read_system(path: str | Path) -> tuple[dict, Path]:
    """``(scenario dictionary, base directory)`` of an ``.ssp`` or ``.ssd`` file."""
    root, root_dir = read_ssd(path)
    return to_dict(root, root_dir, str(path), contained=_is_archive(path)), root_dir


def _is_archive(path: str | Path) -> bool:
    return Path(path).suffix.lower() == ".ssp"


# --------------------------------------------------------------------------------------
# parameter values


def _value(kind: str, raw: str | None, where: str) -> Any:
    if kind == "Real":
        return _float(raw, where)
    if kind in ("Integer", "Enumeration"):
        value = None if raw is None else xml_integer(raw)  # int() takes "1_0" too
        if value is None:
            raise ScenarioError(f"{where}: {raw!r} is not an integer")
        return value
    if kind == "Boolean":
        text = str(raw).strip().lower()
        if text not in ("true", "1", "false", "0"):
            raise ScenarioError(f"{where}: {raw!r} is not a Boolean; allowed: true, false, 1, 0")
        return text in ("true", "1")
    return raw or ""


def _parameter_set(pset, component: str, prefix: str, where: str) -> list[Binding]:
    """``ssv:ParameterSet`` -> bindings, in file order, with ``prefix`` removed from names."""
    out: list[Binding] = []
    params = _child(pset, "Parameters")
    for p in [] if params is None else _children(params, "Parameter"):
        name = p.get("name")
        typed = next((t for t in p if _local(t.tag) in PARAMETER_TYPES), None)
        if not name or typed is None:
            continue
        kind = _local(typed.tag)
        if typed.get("value") is None and kind != "String":
            raise ScenarioError(f"{where}: parameter {name}: ssv:{kind} without a value")
        value = _value(kind, typed.get("value"), f"{where}: parameter {name}")
        if value is None:
            continue
        if prefix and name.startswith(prefix):
            name = name[len(prefix) :]
        if any(b.name == name for b in out):  # the last would win without a word
            raise ScenarioError(f"{where}: parameter {name} given twice; allowed: once")
        out.append(Binding(component, name, kind, value))
    return out


def parameter_set_bindings(pset, component: str, prefix: str, where: str) -> list[Binding]:
    """The bindings of an ``ssv:ParameterSet`` element, in file order, ``prefix`` removed from
    the names (ScenarioError naming ``where`` and the parameter for a value not of its type,
    a typed element without a value, a name given twice)."""
    return _parameter_set(pset, component, prefix, where)


def _component_bindings(comp, root_dir: Path, where: str, contained: bool = False) -> list[Binding]:
    """Every value bound to a component: SSV files (``source``) and inline values."""
    out: list[Binding] = []
    bindings = _child(comp, "ParameterBindings")
    for b in [] if bindings is None else _children(bindings, "ParameterBinding"):
        if _child(b, "ParameterMapping") is not None:
            raise ScenarioError(f"{where}: ssd:ParameterMapping is not supported")
        ps: ET.Element | None
        if b.get("source"):
            ssv_path = root_dir / _reference(root_dir, b.get("source"), where, contained)
            try:
                with open_regular(ssv_path, f"{where}: parameter file") as f:
                    ps = ET.parse(f).getroot()
            except (ET.ParseError, OSError) as e:
                raise ScenarioError(f"{where}: cannot read {ssv_path}: {e}") from None
        else:
            values = _child(b, "ParameterValues")
            ps = None if values is None else _child(values, "ParameterSet")
        if ps is not None:
            out += _parameter_set(ps, comp.get("name"), b.get("prefix", ""), where)
    return out


def _components(root, root_dir: Path, source: str) -> list:
    system = _child(root, "System")
    if system is None:
        raise ScenarioError(f"{source}: no ssd:System")
    elements = _child(system, "Elements")
    return [] if elements is None else list(elements)


def read_parameter_bindings(ssp: str | Path) -> list[Binding]:
    """The parameter values bound to the top-level components of an SSP (SSV files and
    inline values), in file order."""
    root, root_dir = read_ssd(ssp)
    out: list[Binding] = []
    for comp in _components(root, root_dir, str(ssp)):
        if _local(comp.tag) == "Component":
            out += _component_bindings(
                comp, root_dir, f"{ssp}: component {comp.get('name')!r}", _is_archive(ssp)
            )
    return out


# --------------------------------------------------------------------------------------
# the system


def _fmus(root, root_dir: Path, source: str, contained: bool = False) -> dict:
    fmus: dict = {}
    for comp in _components(root, root_dir, source):
        kind = _local(comp.tag)
        name = comp.get("name")
        where = f"{source}: component {name!r}"
        if kind != "Component":
            raise ScenarioError(
                f"{where}: ssd:{kind} elements are not supported (only FMU "
                f"components, no nested systems)"
            )
        if comp.get("type") not in FMU_TYPES:
            raise ScenarioError(
                f"{where}: type {comp.get('type')!r} is not supported "
                f"(only application/x-fmu-sharedlibrary)"
            )
        if name in fmus:  # the first would be replaced without a word
            raise ScenarioError(
                f"{where}: a component of that name is declared already; allowed: each name once"
            )
        src = comp.get("source")
        if not src:
            raise ScenarioError(f"{where}: no source attribute")
        src = _reference(root_dir, src, where, contained)
        params = {b.name: b.value for b in _component_bindings(comp, root_dir, where, contained)}
        fmus[name] = {"path": src}
        if params:
            fmus[name]["parameters"] = params
        step = _component_step(comp, where)
        if step is not None:
            fmus[name]["step"] = step
    return fmus


def _connections(root, source: str) -> list[dict]:
    conns = []
    connections = _child(_child(root, "System"), "Connections")
    for c in [] if connections is None else _children(connections, "Connection"):
        for end in ("startConnector", "endConnector"):
            if not c.get(end):
                raise ScenarioError(
                    f"{source}: a connection {c.get('startElement')}."
                    f"{c.get('startConnector')} -> {c.get('endElement')}."
                    f"{c.get('endConnector')} has no {end}"
                )
        if not c.get("startElement") or not c.get("endElement"):
            raise ScenarioError(
                f"{source}: connections to the system's own connectors are "
                f"not supported ({c.get('startConnector')} -> "
                f"{c.get('endConnector')})"
            )
        conns.append(
            {
                "from": f"{c.get('startElement')}.{c.get('startConnector')}",
                "to": f"{c.get('endElement')}.{c.get('endConnector')}",
            }
        )
    return conns


def _ours(ann) -> Any:
    """The ``cosim:Experiment`` (or ``cosim:Master``) element of one of our annotations."""
    return next((m for m in ann.iter() if _local(m.tag) in ("Experiment", "Master")), None)


def _experiment(root, source: str) -> tuple[dict, Any, float | None]:
    """``({start_time, stop_time} as given, our experiment element or None, the OSP base
    step or None)`` from ``ssd:DefaultExperiment`` (our annotation is also accepted on the
    system or the root)."""
    times: dict = {}
    master = osp_base = None
    de = _child(root, "DefaultExperiment")
    if de is not None:
        for key, attr in (("start_time", "startTime"), ("stop_time", "stopTime")):
            value = _float(de.get(attr), f"{source}: DefaultExperiment {attr}")
            if value is not None:
                times[key] = value
        for ann in _annotations(de):
            if ann.get("type") in ANNOTATION_TYPES:
                found = _ours(ann)
                master = master if found is None else found
            elif ann.get("type") == OSP_ANNOTATION_TYPE:
                fixed = next((m for m in ann.iter() if _local(m.tag) == "FixedStepAlgorithm"), None)
                if fixed is not None and fixed.get("baseStepSize"):
                    osp_base = _float(
                        fixed.get("baseStepSize"), f"{source}: osp:FixedStepAlgorithm baseStepSize"
                    )
    if master is None:
        master = next(
            (
                _ours(e)
                for e in root.iter()
                if _local(e.tag) == "Annotation"
                and e.get("type") in ANNOTATION_TYPES
                and _ours(e) is not None
            ),
            None,
        )
    return times, master, osp_base


#: our annotation's attributes -> [simulation] keys, with how each is read
_MASTER_FIELDS = (
    ("algorithm", "algorithm", str),
    ("baseStep", "base_step", float),
    ("recordInterval", "record_interval", float),
    ("tolerance", "tolerance", float),
    ("stopCondition", "stop_condition", str),
    ("order", "order", str.split),
)


def _master_settings(master, fmus: dict, source: str) -> tuple[dict, list[str], dict]:
    """``([simulation] entries, record list, [postprocess])`` from our annotation; the
    per-component ``cosim:Step`` go into ``fmus``."""
    where = f"{source}: annotation {ANNOTATION_TYPE}"
    sim: dict = {}
    for attr, key, read in _MASTER_FIELDS:
        if master.get(attr):
            text = master.get(attr)
            sim[key] = _float(text, f"{where} {attr}") if read is float else read(text)
    for step in _children(master, "Step"):
        comp = step.get("component")
        if comp not in fmus:
            raise ScenarioError(f"{where}: Step for unknown component {comp!r}")
        fmus[comp]["step"] = _float(step.get("value"), f"{where} Step {comp}")
    record = [r.get("variable") for r in _children(master, "Record") if r.get("variable")]
    post = {}
    for key, tag in (("hooks", "Postprocess"), ("plots", "Plot")):
        hooks = [h.get("hook") for h in _children(master, tag) if h.get("hook")]
        if hooks:
            post[key] = hooks
    return sim, record, post


def to_dict(root, root_dir: Path, source: str, contained: bool = False) -> dict:
    """The scenario dictionary (shaped like a TOML scenario file) of an SSD root element."""
    if _local(root.tag) != "SystemStructureDescription":
        raise ScenarioError(
            f"{source}: the root element is {_local(root.tag)}, not SystemStructureDescription"
        )
    fmus = _fmus(root, root_dir, source, contained)
    conns = _connections(root, source)
    sim, master, osp_base = _experiment(root, source)
    record: list[str] = []
    post: dict = {}
    if master is not None:
        settings, record, post = _master_settings(master, fmus, source)
        sim.update(settings)
    if "base_step" not in sim and osp_base is not None:
        sim["base_step"] = osp_base
    if "base_step" not in sim:
        sim["base_step"] = _default_base_step(fmus, root_dir, source)
    if "stop_time" not in sim:
        raise ScenarioError(f"{source}: no stop time (ssd:DefaultExperiment stopTime)")
    out = {
        "simulation": sim,
        "fmus": fmus,
        "connections": conns,
        "record": {"variables": record or ALL_OUTPUTS},
    }
    if post:
        out["postprocess"] = post
    return out


def default_experiment(ssp: str | Path) -> dict:
    """``{"start_time", "stop_time", "base_step", "algorithm"}`` from the SSD (None where
    absent; the start time 0 by default). The base step is the OSP one (what libcosim
    reads), else ours."""
    root, _ = read_ssd(ssp)
    times, master, osp_base = _experiment(root, str(ssp))
    base = osp_base
    if base is None and master is not None and master.get("baseStep"):
        base = _float(master.get("baseStep"), f"{ssp}: baseStep")
    return {
        "start_time": times.get("start_time", 0.0),
        "stop_time": times.get("stop_time"),
        "base_step": base,
        "algorithm": None if master is None else master.get("algorithm"),
    }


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
    for spec in fmus.values():
        fmu = root_dir / spec["path"]
        if not fmu.is_file():  # refused by the validation (a FIFO would block the reader)
            continue
        try:
            md = read_model_description(str(fmu), validate=False)
        except Exception:  # noqa: BLE001 - reported later by validation
            continue
        if md.defaultExperiment is not None and md.defaultExperiment.stepSize:
            steps.append(float(md.defaultExperiment.stepSize))
    if not steps:
        raise ScenarioError(
            f"{source}: no base step: give an {ANNOTATION_TYPE} annotation "
            f"with baseStep, or FMUs with a default experiment stepSize"
        )
    return min(steps)
