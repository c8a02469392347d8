"""Build a pythonfmu script into an FMI 2.0 co-simulation FMU, and fix up its modelDescription.

Generic (knows nothing of the Biglide): :func:`build_fmu` runs pythonfmu's builder on a script,
then rewrites ``modelDescription.xml`` with what pythonfmu leaves out or gets wrong:

* ``<UnitDefinitions>`` for every ``unit`` used by a variable, with SI base-unit exponents
  parsed from the unit's symbol (``N.s/m``, ``kg.m2``, ``m/s2``, ``1``...);
* ``<ModelStructure>``: ``<Outputs>`` with explicit ``dependencies`` (value-list indices of the
  inputs each output depends on directly, ``""`` for none, ``dependenciesKind="dependent"``)
  and ``<InitialUnknowns>`` (the outputs with initial approx/calculated and the calculated
  parameters, in index order, depending on all knowns);
* the capability flags (``canGetAndSetFMUstate``, ``canSerializeFMUstate``,
  ``canHandleVariableCommunicationStepSize``, ``needsExecutionTool="false"``...);
* a check that every variable has a description.

The FMU's ``binaries/linux64/<modelIdentifier>.so`` is either pythonfmu's C++ export library or
(``FmuSpec(binary="native")``) our own FMI 2.0 shim ``fmus/native/biglide_fmi2.c``, compiled here
with the system C compiler against this interpreter's headers (not linked against libpython);
``binary="auto"`` takes the native shim when a compiler and the headers are available and falls
back to pythonfmu's binary with a warning otherwise. ``resources/build_info.json`` records which
(``"binary"``). pythonfmu's ``binaries/win64`` DLL is kept either way.

The build is cached: a digest of everything that goes into the FMU (script, bundled files, this
module, pythonfmu's version, the options) is stored in ``resources/build_info.json``; an existing
FMU with the same digest is not rebuilt (``force=True`` rebuilds). The FMU is written atomically.

pythonfmu imports the script (and with it the bundled packages) in the building process; the
builder removes the modules and ``sys.path`` entries it added, so that a later in-process load of
the FMU imports them from its own resources.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping, Sequence
from xml.dom.minidom import parseString
from xml.etree import ElementTree as ET

__all__ = ["BuildError", "FmuSpec", "build_fmu", "postprocess_model_description", "parse_unit",
           "read_build_info", "BUILDER_VERSION", "BINARIES", "NATIVE_SOURCE", "native_toolchain",
           "compile_native", "resolve_binary"]

#: Bumped when the post-processing changes (part of the cache digest, with this file's text).
BUILDER_VERSION = "1"

#: Capability flags written to <CoSimulation> unless a spec overrides them.
DEFAULT_CAPABILITIES = {
    "needsExecutionTool": False,
    "canHandleVariableCommunicationStepSize": True,
    "canInterpolateInputs": False,
    "canBeInstantiatedOnlyOncePerProcess": False,
    "canGetAndSetFMUstate": True,
    "canSerializeFMUstate": True,
}

_BUILD_INFO = "resources/build_info.json"

#: Values of ``FmuSpec.binary``: pythonfmu's export library, our C shim, or the shim if it can be
#: compiled here (else pythonfmu's, with a warning).
BINARIES = ("pythonfmu", "native", "auto")
#: The native shim's source (with its header next to it).
NATIVE_SOURCE = Path(__file__).resolve().parents[1] / "fmus" / "native" / "biglide_fmi2.c"
_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class BuildError(RuntimeError):
    """The FMU could not be built, or its modelDescription is inconsistent with the spec."""


@dataclass(frozen=True)
class FmuSpec:
    """Everything needed to build one FMU.

    ``script``: the pythonfmu script (one ``Fmi2Slave`` subclass, module name unique in the
    project). ``model_name``: the expected model name (= class name = file name). ``resources``:
    files or package directories bundled into ``resources/`` (importable from the script).
    ``output_dependencies``: for each output with direct feedthrough, the names of the inputs it
    depends on (outputs not listed depend on no input). ``capabilities``: overrides of
    :data:`DEFAULT_CAPABILITIES`.
    """

    model_name: str
    script: Path
    resources: tuple[Path, ...] = ()
    output_dependencies: Mapping[str, Sequence[str]] = field(default_factory=dict)
    capabilities: Mapping[str, bool] = field(default_factory=dict)
    description: str = ""
    binary: str = "pythonfmu"  # one of BINARIES: the linux64 binary of the FMU


# -- units -----------------------------------------------------------------------------------------
#: SI symbols -> (factor, exponents of kg, m, s, A, K, mol, cd, rad).
_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_SYMBOLS: dict[str, tuple[float, tuple[int, ...]]] = {
    "kg": (1.0, (1, 0, 0, 0, 0, 0, 0, 0)),
    "g": (1e-3, (1, 0, 0, 0, 0, 0, 0, 0)),
    "m": (1.0, (0, 1, 0, 0, 0, 0, 0, 0)),
    "mm": (1e-3, (0, 1, 0, 0, 0, 0, 0, 0)),
    "s": (1.0, (0, 0, 1, 0, 0, 0, 0, 0)),
    "A": (1.0, (0, 0, 0, 1, 0, 0, 0, 0)),
    "K": (1.0, (0, 0, 0, 0, 1, 0, 0, 0)),
    "mol": (1.0, (0, 0, 0, 0, 0, 1, 0, 0)),
    "cd": (1.0, (0, 0, 0, 0, 0, 0, 1, 0)),
    "rad": (1.0, (0, 0, 0, 0, 0, 0, 0, 1)),
    "N": (1.0, (1, 1, -2, 0, 0, 0, 0, 0)),
    "J": (1.0, (1, 2, -2, 0, 0, 0, 0, 0)),
    "W": (1.0, (1, 2, -3, 0, 0, 0, 0, 0)),
    "Hz": (1.0, (0, 0, -1, 0, 0, 0, 0, 0)),
}
_FACTOR = re.compile(r"^([A-Za-z]+)(-?\d+)?$")


def parse_unit(unit: str) -> tuple[float, dict[str, int]]:
    """``"N.s/m"`` -> (1.0, {"kg": 1, "s": -1}); ``"1"`` -> (1.0, {}). Raises BuildError."""
    text = unit.strip()
    if text in ("1", ""):
        return 1.0, {}
    parts = text.split("/")
    if len(parts) > 2:
        raise BuildError(f"unit {unit!r}: at most one '/'")
    factor, exps = 1.0, [0] * len(_BASE)
    for sign, part in zip((1, -1), parts):
        for token in part.split("."):
            if token == "1" and sign == 1:
                continue
            m = _FACTOR.match(token)
            if not m or m.group(1) not in _SYMBOLS:
                raise BuildError(f"unit {unit!r}: unknown factor {token!r} (known: {', '.join(_SYMBOLS)})")
            power = sign * int(m.group(2) or 1)
            f, e = _SYMBOLS[m.group(1)]
            factor *= f ** power
            exps = [a + power * b for a, b in zip(exps, e)]
    return factor, {b: e for b, e in zip(_BASE, exps) if e}


# -- modelDescription post-processing ------------------------------------------------------------
def _indent(elem: ET.Element) -> bytes:
    raw = ET.tostring(elem, encoding="utf-8")
    return parseString(raw).toprettyxml(indent="  ", encoding="UTF-8")


def postprocess_model_description(xml: bytes, spec: FmuSpec) -> bytes:
    """Return the fixed-up modelDescription (see the module docstring). Raises BuildError."""
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=False))
    root = ET.fromstring(xml, parser=parser)
    _strip_whitespace(root)
    if root.get("modelName") != spec.model_name:
        raise BuildError(f"{spec.script}: model name {root.get('modelName')!r}, expected {spec.model_name!r}")

    cosim = root.find("CoSimulation")
    if cosim is None:
        raise BuildError("no <CoSimulation> element")
    caps = {**DEFAULT_CAPABILITIES, **dict(spec.capabilities)}
    for name, value in caps.items():
        cosim.set(name, "true" if value else "false")

    variables = root.find("ModelVariables")
    svs = list(variables) if variables is not None else []
    index = {sv.get("name"): i + 1 for i, sv in enumerate(svs)}
    causality = {sv.get("name"): sv.get("causality", "local") for sv in svs}
    missing = [sv.get("name") for sv in svs if not (sv.get("description") or "").strip()]
    if missing:
        raise BuildError(f"{spec.model_name}: variables without a description: {', '.join(missing)}")

    # Units.
    units: dict[str, tuple[float, dict[str, int]]] = {}
    for sv in svs:
        real = sv.find("Real")
        if real is not None and real.get("unit"):
            u = real.get("unit")
            units.setdefault(u, parse_unit(u))
    old = root.find("UnitDefinitions")
    if old is not None:
        root.remove(old)
    if units:
        ud = ET.Element("UnitDefinitions")
        for name in sorted(units):
            factor, exps = units[name]
            unit_el = ET.SubElement(ud, "Unit", name=name)
            attrs = {k: str(v) for k, v in exps.items()}
            if factor != 1.0:
                attrs["factor"] = repr(factor)
            ET.SubElement(unit_el, "BaseUnit", attrs)
        root.insert(list(root).index(cosim) + 1, ud)

    # Model structure.
    inputs = {n for n, c in causality.items() if c == "input"}
    outputs = [sv.get("name") for sv in svs if sv.get("causality") == "output"]
    deps = dict(spec.output_dependencies)
    for out_name, in_names in deps.items():
        if causality.get(out_name) != "output":
            raise BuildError(f"{spec.model_name}: output_dependencies names {out_name!r}, not an output")
        bad = [n for n in in_names if n not in inputs]
        if bad:
            raise BuildError(f"{spec.model_name}: output {out_name!r} depends on {bad}, not inputs")
    structure = root.find("ModelStructure")
    if structure is not None:
        root.remove(structure)
    structure = ET.SubElement(root, "ModelStructure")
    if outputs:
        outs = ET.SubElement(structure, "Outputs")
        for name in outputs:
            d = sorted(index[n] for n in deps.get(name, ()))
            attrs = {"index": str(index[name]), "dependencies": " ".join(map(str, d))}
            if d:
                attrs["dependenciesKind"] = " ".join("dependent" for _ in d)
            ET.SubElement(outs, "Unknown", attrs)
    initial_unknowns = []
    for sv in svs:
        c, ini = sv.get("causality"), sv.get("initial")
        if (c == "output" and ini in (None, "approx", "calculated")) or c == "calculatedParameter":
            initial_unknowns.append(index[sv.get("name")])
    if initial_unknowns:
        iu = ET.SubElement(structure, "InitialUnknowns")
        for i in sorted(initial_unknowns):
            ET.SubElement(iu, "Unknown", index=str(i))
    return _indent(root)


def _strip_whitespace(elem: ET.Element) -> None:
    for e in elem.iter():
        if e.text is not None and not e.text.strip():
            e.text = None
        if e.tail is not None and not e.tail.strip():
            e.tail = None


# -- the native shim ------------------------------------------------------------------------------
def native_toolchain() -> tuple[str, str] | None:
    """(C compiler, Python include directory) to build the native shim, or None if missing."""
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    include = sysconfig.get_paths().get("include")
    if cc is None or not include or not (Path(include) / "Python.h").is_file() \
            or not NATIVE_SOURCE.is_file() or not sys.platform.startswith("linux"):
        return None
    return cc, include


def resolve_binary(binary: str) -> str:
    """``"native"`` or ``"pythonfmu"`` for a spec's ``binary`` (BuildError if unknown, or native
    without a toolchain; ``"auto"`` without one falls back to pythonfmu's with a warning)."""
    if binary not in BINARIES:
        raise BuildError(f"binary={binary!r}: expected one of {', '.join(BINARIES)}")
    if binary == "pythonfmu":
        return binary
    if native_toolchain() is None:
        why = (f"no C compiler (cc/gcc, or $CC), no Python.h in {sysconfig.get_paths().get('include')}, "
               f"or no {NATIVE_SOURCE}")
        if binary == "native":
            raise BuildError(f"binary='native' needs a C compiler and the Python headers: {why}")
        warnings.warn(f"cosim.fmubuild: cannot build the native FMI shim ({why}); the FMUs use "
                      f"pythonfmu's binary (fmi2Discard for every failed step, can crash at process "
                      f"exit: see docs/fmus.md)", RuntimeWarning, stacklevel=3)
        return "pythonfmu"
    return "native"


def compile_native(model_identifier: str, output: Path) -> dict:
    """Compile the native shim for ``model_identifier`` into ``output`` (a .so); return a record."""
    toolchain = native_toolchain()
    if toolchain is None:
        raise BuildError("no C compiler or Python headers for the native shim")
    if not _IDENTIFIER.match(model_identifier):
        raise BuildError(f"model identifier {model_identifier!r} is not a C identifier")
    cc, include = toolchain
    # -z nodelete: dlclose() leaves it loaded (like pythonfmu's C++ library): hosts such as
    # fmpy's FMU2Slave unload the library in freeInstance yet may call it again afterwards.
    cmd = [cc, "-shared", "-fPIC", "-O2", "-fvisibility=hidden", "-DNDEBUG", "-pthread",
           "-Wl,-z,nodelete",
           f"-I{include}", f"-I{NATIVE_SOURCE.parent}",
           f'-DBIGLIDE_MODEL_IDENTIFIER="{model_identifier}"', "-o", str(output), str(NATIVE_SOURCE)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"compiling the native shim failed ({' '.join(cmd)}):\n{proc.stderr}")
    return {"compiler": cc, "python": f"{sys.version_info[0]}.{sys.version_info[1]}",
            "include": include}


def _native_digest_part() -> bytes:
    h = hashlib.sha256()
    for f in sorted(NATIVE_SOURCE.parent.glob("*.[ch]")):
        h.update(f.name.encode() + b"\n" + f.read_bytes())
    h.update(f"{sysconfig.get_paths().get('include')} {sys.version_info[:2]}".encode())
    return h.hexdigest().encode()


# -- caching -------------------------------------------------------------------------------------
def _files_of(path: Path) -> Iterable[Path]:
    if path.is_dir():
        for f in sorted(path.rglob("*")):
            if f.is_file() and "__pycache__" not in f.parts and f.suffix not in (".pyc", ".pyo"):
                yield f
    else:
        yield path


def _digest(spec: FmuSpec, binary: str = "pythonfmu") -> str:
    import pythonfmu

    h = hashlib.sha256()
    h.update(f"builder {BUILDER_VERSION} pythonfmu {pythonfmu.__version__}\n".encode())
    h.update(f"binary {binary}\n".encode())
    if binary == "native":
        h.update(_native_digest_part())
    h.update(Path(__file__).read_bytes())
    h.update(json.dumps({"model": spec.model_name,
                         "deps": {k: list(v) for k, v in sorted(spec.output_dependencies.items())},
                         "caps": {**DEFAULT_CAPABILITIES, **dict(spec.capabilities)}},
                        sort_keys=True).encode())
    for root in (spec.script, *spec.resources):
        root = Path(root)
        for f in _files_of(root):
            rel = f.relative_to(root.parent).as_posix()
            h.update(f"\n{rel}\n".encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def tree_digest(path: Path) -> str:
    """sha256 of a file or package tree (names and contents, no caches)."""
    h = hashlib.sha256()
    path = Path(path)
    for f in _files_of(path):
        h.update(f"\n{f.relative_to(path.parent).as_posix()}\n".encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def read_build_info(fmu: Path) -> dict | None:
    """The build record stored in an FMU by :func:`build_fmu` (None if absent/unreadable)."""
    try:
        with zipfile.ZipFile(fmu) as zf:
            return json.loads(zf.read(_BUILD_INFO))
    except Exception:
        return None


# -- building ------------------------------------------------------------------------------------
def build_fmu(spec: FmuSpec, output_dir: str | os.PathLike = "build/fmus", force: bool = False) -> Path:
    """Build ``spec`` into ``output_dir/<model_name>.fmu`` (cached by content digest); return its path."""
    from pythonfmu import FmuBuilder

    script = Path(spec.script).resolve()
    resources = tuple(Path(r).resolve() for r in spec.resources)
    if not script.is_file():
        raise BuildError(f"{spec.model_name}: no script {script}")
    for r in resources:
        if not r.exists():
            raise BuildError(f"{spec.model_name}: no resource {r}")
    binary = resolve_binary(spec.binary)
    spec = FmuSpec(spec.model_name, script, resources, spec.output_dependencies, spec.capabilities,
                   spec.description, binary)
    out_dir = Path(output_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{spec.model_name}.fmu"
    digest = _digest(spec, binary)
    if not force and target.is_file():
        info = read_build_info(target)
        if info and info.get("digest") == digest:
            return target

    # pythonfmu imports the script in this process: make the bundled packages importable, and
    # undo that afterwards (the FMU, loaded later in this process, must import its own copies).
    added_paths = [str(r.parent) for r in resources if r.is_dir()] + [str(script.parent)]
    saved_path = list(sys.path)
    saved_modules = set(sys.modules)
    bundled = {script.stem} | {r.name if r.is_dir() else r.stem for r in resources}
    for p in reversed(added_paths):
        sys.path.insert(0, p)
    try:
        with tempfile.TemporaryDirectory(prefix=f"fmubuild_{spec.model_name}_") as tmp:
            raw = Path(FmuBuilder.build_FMU(
                script, dest=Path(tmp) / f"{spec.model_name}.fmu", project_files=list(resources),
                **{k: v for k, v in {**DEFAULT_CAPABILITIES, **dict(spec.capabilities)}.items()}))
            with zipfile.ZipFile(raw) as zf:
                md = postprocess_model_description(zf.read("modelDescription.xml"), spec)
                info = {"digest": digest, "model_name": spec.model_name, "builder": BUILDER_VERSION,
                        "script": script.name, "binary": binary,
                        "bundled": {r.name: tree_digest(r) for r in resources}}
                identifier = ET.fromstring(md).find("CoSimulation").get("modelIdentifier")
                linux_so = f"binaries/linux64/{identifier}.so"
                replacement = None
                if binary == "native":
                    so = Path(tmp) / f"{identifier}.so"
                    info["native"] = compile_native(identifier, so)
                    replacement = so.read_bytes()
                    if linux_so not in zf.namelist():
                        raise BuildError(f"{spec.model_name}: pythonfmu wrote no {linux_so}")
                fd, tmp_target = tempfile.mkstemp(prefix=f".{spec.model_name}.", suffix=".fmu.part",
                                                  dir=out_dir)
                os.close(fd)
                try:
                    with zipfile.ZipFile(tmp_target, "w", zipfile.ZIP_DEFLATED) as out:
                        for item in zf.infolist():
                            if item.filename in ("modelDescription.xml", _BUILD_INFO):
                                continue
                            if replacement is not None and item.filename == linux_so:
                                out.writestr(item, replacement)
                                continue
                            out.writestr(item, zf.read(item.filename))
                        out.writestr("modelDescription.xml", md)
                        out.writestr(_BUILD_INFO, json.dumps(info, indent=1, sort_keys=True))
                    umask = os.umask(0o022)
                    os.umask(umask)
                    os.chmod(tmp_target, 0o666 & ~umask)  # mkstemp creates 0600
                    os.replace(tmp_target, target)
                except BaseException:
                    Path(tmp_target).unlink(missing_ok=True)
                    raise
    except BuildError:
        raise
    except Exception as exc:
        raise BuildError(f"{spec.model_name}: pythonfmu build of {script} failed: {type(exc).__name__}: {exc}") from exc
    finally:
        sys.path[:] = saved_path
        for name in set(sys.modules) - saved_modules:
            if name.split(".")[0] in bundled:
                del sys.modules[name]
        sys.modules.pop(script.stem, None)
    return target
