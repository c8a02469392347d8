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
(``FmuSpec(binary="native")``) our own native binary (its FMI 2.0 front ``fmus/native/biglide_fmi2.c``), compiled here
with the system C compiler against this interpreter's headers (not linked against libpython);
``binary="auto"`` takes the native binary when a compiler and the headers are available and falls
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

import dataclasses
import hashlib
import json
import os
import re
import subprocess
import sys
import sysconfig
import tempfile
import warnings
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from xml.dom.minidom import parseString
from xml.etree import ElementTree as ET

from .. import config
from .buildenv import c_compiler

__all__ = [
    "BuildError",
    "FmuSpec",
    "build_fmu",
    "postprocess_model_description",
    "parse_unit",
    "read_build_info",
    "BUILDER_VERSION",
    "BINARIES",
    "NATIVE_SOURCE",
    "native_toolchain",
    "compile_native",
    "resolve_binary",
]

#: Bumped when the post-processing changes (part of the cache digest, with this file's text).
BUILDER_VERSION = "2"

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

#: Values of ``FmuSpec.binary``: pythonfmu's export library, our native binary, or the native one if it can be
#: compiled here (else pythonfmu's, with a warning).
BINARIES = ("pythonfmu", "native", "auto")
#: The native binary's FMI 2.0 front (with its header next to it).
NATIVE_SOURCE = Path(__file__).resolve().parents[2] / "fmus" / "native" / "biglide_fmi2.c"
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
    fmi_version: int = 2  # 2, or 3: an FMI 3.0 FMU of the same adapter (native binary only)
    #: Integer variables declared UInt32 in an FMI 3.0 FMU (codes, counters, modes >= 0);
    #: the other Integers are Int32
    unsigned_integers: tuple[str, ...] = ()
    #: Modules of the bundled packages (dotted, as in the sources: ``"biglide.plant"``) shipped
    #: compiled as well (:mod:`cosim.build.fmucompile`); ``compile``: one of ``COMPILE_MODES``
    compiled_modules: tuple[str, ...] = ()
    compile: str = "auto"
    #: the modelDescription's ``version`` (the project's version: :data:`cosim.config.__version__`);
    #: empty: the script's own, if any
    version: str = ""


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
                raise BuildError(
                    f"unit {unit!r}: unknown factor {token!r} (known: {', '.join(_SYMBOLS)})"
                )
            power = sign * int(m.group(2) or 1)
            f, e = _SYMBOLS[m.group(1)]
            factor *= f**power
            exps = [a + power * b for a, b in zip(exps, e)]
    return factor, {b: e for b, e in zip(_BASE, exps) if e}


# -- modelDescription post-processing ------------------------------------------------------------
def _attr(el: ET.Element, name: str) -> str:
    """Attribute ``name`` of a modelDescription element; BuildError if it is missing (the
    description is not one this builder knows how to rewrite)."""
    value = el.get(name)
    if value is None:
        raise BuildError(f"modelDescription: <{el.tag}> without the attribute {name!r}")
    return value


def _child(el: ET.Element, tag: str) -> ET.Element:
    """The first ``tag`` element under ``el``; BuildError if there is none."""
    found = el.find(tag)
    if found is None:
        raise BuildError(f"modelDescription: <{el.tag}> without a <{tag}> element")
    return found


def _indent(elem: ET.Element) -> bytes:
    raw = ET.tostring(elem, encoding="utf-8")
    return parseString(raw).toprettyxml(indent="  ", encoding="UTF-8")


def postprocess_model_description(xml: bytes, spec: FmuSpec) -> bytes:
    """Return the fixed-up modelDescription (see the module docstring). Raises BuildError."""
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=False))
    root = ET.fromstring(xml, parser=parser)
    _strip_whitespace(root)
    if root.get("modelName") != spec.model_name:
        raise BuildError(
            f"{spec.script}: model name {root.get('modelName')!r}, expected {spec.model_name!r}"
        )

    if spec.version:  # one version source: the builder writes it, the scripts do not repeat it
        root.set("version", spec.version)
    cosim = root.find("CoSimulation")
    if cosim is None:
        raise BuildError("no <CoSimulation> element")
    caps = {**DEFAULT_CAPABILITIES, **dict(spec.capabilities)}
    for name, value in caps.items():
        cosim.set(name, "true" if value else "false")

    variables = root.find("ModelVariables")
    svs = list(variables) if variables is not None else []
    index = {_attr(sv, "name"): i + 1 for i, sv in enumerate(svs)}
    causality = {_attr(sv, "name"): sv.get("causality", "local") for sv in svs}
    missing = [_attr(sv, "name") for sv in svs if not (sv.get("description") or "").strip()]
    if missing:
        raise BuildError(
            f"{spec.model_name}: variables without a description: {', '.join(missing)}"
        )

    # Units.
    units: dict[str, tuple[float, dict[str, int]]] = {}
    for sv in svs:
        real = sv.find("Real")
        if real is not None and real.get("unit"):
            u = _attr(real, "unit")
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
    outputs = [_attr(sv, "name") for sv in svs if sv.get("causality") == "output"]
    deps = dict(spec.output_dependencies)
    for out_name, in_names in deps.items():
        if causality.get(out_name) != "output":
            raise BuildError(
                f"{spec.model_name}: output_dependencies names {out_name!r}, not an output"
            )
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
            initial_unknowns.append(index[_attr(sv, "name")])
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


# -- the native binary ----------------------------------------------------------------------------
#: The runtimes' source (the Python half of the native binary, one build per CPython minor).
RUNTIME_SOURCE = NATIVE_SOURCE.parent / "biglide_pyrt.c"
#: What the FMI 2.0 and FMI 3.0 binaries share: finding Python, the table of variables...
LOADER_SOURCE = NATIVE_SOURCE.parent / "biglide_loader.c"
#: ... and, per instance, the state machine's refusals, the value-reference checks, FMU states.
FRONT_SOURCE = NATIVE_SOURCE.parent / "biglide_front.c"
#: Environment variable: the other interpreters (executables, ``:``-separated) to compile a
#: runtime for, besides the building one (each needs its headers; docs/using-the-fmus.md);
#: unset: every CPython >= 3.10 found (:func:`discovered_pythons`), empty: none.
EXTRA_PYTHONS_ENV = "BIGLIDE_FMU_PYTHONS"
#: The oldest CPython the runtime builds for (it uses Py_NewRef, PyConfig as in 3.10).
MIN_RUNTIME_PYTHON = (3, 10)
#: The record of the building interpreter, in resources/ (read by the binary, key=value lines).
PYTHON_RECORD = "resources/biglide_python.txt"


@dataclass(frozen=True)
class PythonTarget:
    """A CPython installation the native binary gets a runtime for."""

    version: str  # "3.11.7"
    executable: str  # the installation's own interpreter (not a venv's)
    prefix: str  # sys.base_prefix: PyConfig.home of the embedded interpreter
    libpython: str  # its shared library ("" if it has none)
    include: str  # its Python.h directory
    gil_disabled: bool

    @property
    def tag(self) -> str:
        major, minor = self.version.split(".")[:2]
        return f"cp{major}{minor}"

    def record(self) -> str:
        return "".join(
            f"{k}={v}\n"
            for k, v in (
                ("version", self.version),
                ("executable", self.executable),
                ("prefix", self.prefix),
                ("libpython", self.libpython),
                ("shared", int(bool(self.libpython))),
                ("gil_disabled", int(self.gil_disabled)),
            )
        )


_TARGET_QUERY = r"""
import json, os, sys, sysconfig
v = sysconfig.get_config_var
d = [v('LIBDIR') or '', os.path.join(v('LIBDIR') or '', v('MULTIARCH') or ''), v('LIBPL') or '']
lib = ''
for n in (v('INSTSONAME'), v('LDLIBRARY')):
    if n and '.so' in n and not lib:
        lib = next((os.path.join(x, n) for x in d if x and os.path.isfile(os.path.join(x, n))), '')
print(json.dumps({'version': '%d.%d.%d' % sys.version_info[:3],
                  'executable': getattr(sys, '_base_executable', '') or sys.executable,
                  'prefix': sys.base_prefix, 'libpython': lib,
                  'include': sysconfig.get_paths().get('include') or '',
                  'gil_disabled': bool(v('Py_GIL_DISABLED'))}))
"""


def python_target(executable: str | None = None) -> PythonTarget:
    """The installation of ``executable`` (default: this interpreter). Raises BuildError."""
    cmd = [executable or sys.executable, "-S", "-c", _TARGET_QUERY]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
        data = json.loads(proc.stdout)
    except (OSError, ValueError, subprocess.SubprocessError) as exc:
        raise BuildError(f"cannot query the Python interpreter {cmd[0]!r}: {exc}") from exc
    return PythonTarget(**data)


def _unusable(t: PythonTarget) -> str | None:
    """Why the native binary cannot carry a runtime for ``t`` (None: it can)."""
    if tuple(map(int, t.version.split(".")[:2])) < MIN_RUNTIME_PYTHON:
        return (
            f"CPython {t.version}; the native binary's runtime needs CPython >= "
            f"{'.'.join(map(str, MIN_RUNTIME_PYTHON))}"
        )
    if not (Path(t.include) / "Python.h").is_file():
        return f"CPython {t.version} has no Python.h in {t.include!r}: install its headers"
    if t.gil_disabled:
        return f"CPython {t.version} is a free-threaded build, which the native binary does not support"
    return None


#: Where :func:`discovered_pythons` looks besides the PATH: pyenv's installations.
PYENV_ENV = "PYENV_ROOT"


def discovered_pythons() -> list[str]:
    """The CPython executables of this machine that may get a runtime: ``python3.N`` (N >= 10)
    on the ``PATH``, and each installation in pyenv's ``$PYENV_ROOT/versions`` (default
    ``~/.pyenv``); in that order, without duplicates (pyenv's shims, which run another
    version than their name only when pyenv selects it, are left to the installations)."""
    found: list[str] = []
    names = [f"python3.{minor}" for minor in range(MIN_RUNTIME_PYTHON[1], 40)]
    for directory in (config.value("PATH") or "").split(os.pathsep):
        if not directory or "shims" in Path(directory).parts:
            continue
        for name in names:
            exe = Path(directory) / name
            if exe.is_file() and os.access(exe, os.X_OK):
                found.append(str(exe))
    root = Path(config.value(PYENV_ENV) or Path("~/.pyenv").expanduser())
    for version in sorted((root / "versions").glob("3.*")) if (root / "versions").is_dir() else ():
        for name in names:
            exe = version / "bin" / name
            if exe.is_file() and os.access(exe, os.X_OK):
                found.append(str(exe))
    return list(dict.fromkeys(found))


_TARGETS: dict[tuple, tuple[list[PythonTarget], dict[str, str]]] = {}  # once a process


def python_targets(skipped: dict[str, str] | None = None) -> list[PythonTarget]:
    """This interpreter, then one per other CPython minor version: those named in
    ``$BIGLIDE_FMU_PYTHONS`` (``:``-separated; empty: none; BuildError for one that cannot
    carry a runtime), or, when it is unset, every one :func:`discovered_pythons` finds that
    can (``skipped`` gets the others, with the reason: an FMU build records them)."""
    raw = config.value(EXTRA_PYTHONS_ENV)
    key = (raw, config.value("PATH"), config.value(PYENV_ENV), sys.executable)
    if key not in _TARGETS:
        targets, left_out = [python_target()], {}
        named = raw is not None
        candidates = [e for e in raw.split(":") if e] if raw is not None else discovered_pythons()
        for exe in candidates:
            try:
                t = python_target(exe)
                why = _unusable(t)
            except BuildError as e:
                if named:
                    raise
                left_out[exe] = str(e)
                continue
            if why and named:
                raise BuildError(f"${EXTRA_PYTHONS_ENV}: {exe}: {why}; drop it")
            if why:
                left_out[exe] = why
            elif all(t.tag != u.tag for u in targets):
                targets.append(t)
        _TARGETS[key] = (targets, left_out)
    targets, left_out = _TARGETS[key]
    if skipped is not None:
        skipped.update(left_out)
    return list(targets)


def native_toolchain() -> tuple[str, str] | None:
    """(C compiler, Python include directory) to build the native binary, or None if missing."""
    cc = c_compiler()
    include = sysconfig.get_paths().get("include")
    if (
        cc is None
        or not include
        or not (Path(include) / "Python.h").is_file()
        or not NATIVE_SOURCE.is_file()
        or not sys.platform.startswith("linux")
        or sysconfig.get_config_var("Py_GIL_DISABLED")
    ):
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
        why = (
            f"no C compiler (cc/gcc, or $CC), no Python.h in {sysconfig.get_paths().get('include')}, "
            f"or no {NATIVE_SOURCE}"
        )
        if binary == "native":
            raise BuildError(f"binary='native' needs a C compiler and the Python headers: {why}")
        warnings.warn(
            f"cosim.build.fmubuild: cannot build the native FMI binary ({why}); the FMUs use "
            f"pythonfmu's binary (fmi2Discard for every failed step, can crash at process "
            f"exit: see docs/fmus.md)",
            RuntimeWarning,
            stacklevel=3,
        )
        return "pythonfmu"
    return "native"


def _compile(cmd: list[str], what: str) -> None:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"compiling {what} failed ({' '.join(cmd)}):\n{proc.stderr}")


def compile_native(model_identifier: str, output_dir: Path) -> tuple[dict, dict[str, bytes]]:
    """Compile the native binary of ``model_identifier`` into ``output_dir``.

    Returns (a record for build_info.json, ``{path in the FMU: bytes}``): the loader
    ``binaries/linux64/<model_identifier>.so`` (no Python symbols), one runtime
    ``binaries/linux64/biglide_pyrt_cp3XY.so`` per :func:`python_targets` entry, and the
    record of the building interpreter :data:`PYTHON_RECORD`.
    """
    toolchain = native_toolchain()
    if toolchain is None:
        raise BuildError("no C compiler or Python headers for the native binary")
    if not _IDENTIFIER.match(model_identifier):
        raise BuildError(f"model identifier {model_identifier!r} is not a C identifier")
    cc, _ = toolchain
    skipped: dict[str, str] = {}
    targets = python_targets(skipped)
    common = _native_flags(cc)
    files: dict[str, bytes] = {}
    loader = output_dir / f"{model_identifier}.so"
    _compile(
        common
        + [
            f'-DBIGLIDE_MODEL_IDENTIFIER="{model_identifier}"',
            "-o",
            str(loader),
            str(NATIVE_SOURCE),
            str(LOADER_SOURCE),
            str(FRONT_SOURCE),
            "-ldl",
        ],
        "the FMU's binary",
    )
    files[f"binaries/linux64/{model_identifier}.so"] = loader.read_bytes()
    for t in targets:
        rt = _runtime(common + [f"-I{t.include}"], t)
        files[f"binaries/linux64/biglide_pyrt_{t.tag}.so"] = rt.read_bytes()
    files[PYTHON_RECORD] = targets[0].record().encode()
    record = {
        "compiler": cc,
        "python": ".".join(targets[0].version.split(".")[:2]),
        "include": targets[0].include,
        "runtimes": {t.tag: t.version for t in targets},
        "interpreter": targets[0].executable,
    }
    if skipped:
        record["runtimes_skipped"] = skipped
    return record, files


def _runtime(cmd: list[str], t: PythonTarget) -> Path:
    """The runtime for ``t`` (the compiler command ``cmd`` without output and source),
    compiled once per sources, command and headers into the compiled-module cache: the four
    FMUs of a build, one runtime per CPython each, share the compilations."""
    from .fmucompile import cache_dir

    h = hashlib.sha256(" ".join(cmd).encode())
    for f in sorted(NATIVE_SOURCE.parent.glob("*.[ch]")):
        h.update(f.name.encode() + b"\n" + f.read_bytes())
    h.update(f"{t.version} {t.prefix} {t.include}".encode())
    rt = cache_dir() / f"biglide_pyrt_{t.tag}_{h.hexdigest()[:16]}.so"
    if rt.is_file():
        return rt
    rt.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=rt.parent, prefix=".biglide_pyrt.", suffix=".so")
    os.close(fd)
    try:
        _compile(
            cmd + ["-o", tmp, str(RUNTIME_SOURCE)], f"the Python runtime for CPython {t.version}"
        )
        os.replace(tmp, rt)  # atomically: builds may run at once
    finally:
        Path(tmp).unlink(missing_ok=True)
    return rt


def _native_digest_part() -> bytes:
    h = hashlib.sha256()
    for f in sorted(NATIVE_SOURCE.parent.glob("*.[ch]")):
        h.update(f.name.encode() + b"\n" + f.read_bytes())
    h.update(
        f"{sysconfig.get_paths().get('include')} {sys.version_info[:2]} "
        f"{sys._base_executable if hasattr(sys, '_base_executable') else sys.executable} "
        f"{config.value(EXTRA_PYTHONS_ENV)}".encode()
    )
    # the runtimes it carries (with $BIGLIDE_FMU_PYTHONS unset: those found on this machine)
    h.update(json.dumps([t.record() for t in python_targets()]).encode())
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
    if spec.compiled_modules and spec.compile != "off":
        from . import fmucompile

        h.update(
            f"compile {spec.compile} {list(spec.compiled_modules)} cython "
            f"{fmucompile.cython_version()} {fmucompile.extension_suffix()} "
            f"{fmucompile.toolchain()}\n".encode()
        )
        h.update(Path(fmucompile.__file__).read_bytes())
    h.update(Path(__file__).read_bytes())
    h.update(
        json.dumps(
            {
                "model": spec.model_name,
                "fmi": spec.fmi_version,
                "version": spec.version,
                "unsigned": list(spec.unsigned_integers),
                "deps": {k: list(v) for k, v in sorted(spec.output_dependencies.items())},
                "caps": {**DEFAULT_CAPABILITIES, **dict(spec.capabilities)},
            },
            sort_keys=True,
        ).encode()
    )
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


#: The variables as the native binary reads them (resources/: an importer need not unzip
#: modelDescription.xml, fmpy's simulate_fmu does not).
VARIABLES_TABLE = "resources/biglide_variables.txt"


def variables_table(model_description: bytes) -> bytes:
    """``guid GUID`` then ``VR TYPE CAUSALITY VARIABILITY INITIAL NAME`` per ScalarVariable."""
    root = ET.fromstring(model_description)
    lines = [
        f"guid {root.get('guid')}",
        "# value reference, type, causality, variability, initial, name (from modelDescription.xml)",
    ]
    for sv in root.iter("ScalarVariable"):
        kind = next(
            (c.tag for c in sv if c.tag in ("Real", "Integer", "Boolean", "String", "Enumeration")),
            None,
        )
        if kind is None or " " in sv.get("name", " "):
            raise BuildError(
                f"variable {sv.get('name')!r}: no type element, or a space in its name"
            )
        lines.append(
            " ".join(
                (
                    _attr(sv, "valueReference"),
                    kind,
                    sv.get("causality", "local"),
                    sv.get("variability", "continuous"),
                    sv.get("initial", "-"),
                    _attr(sv, "name"),
                )
            )
        )
    return ("\n".join(lines) + "\n").encode()


# -- FMI 3.0 ----------------------------------------------------------------------------------
#: The FMI 3.0 binary's front (the loader and the runtime are the FMI 2.0 ones).
FMI3_SOURCE = NATIVE_SOURCE.parent / "biglide_fmi3.c"
#: FMI 3.0's name of the platform directory of binaries/.
FMI3_PLATFORM = "x86_64-linux"
#: Name of the independent variable FMI 3.0 requires (its value reference: the largest + 1).
TIME_VARIABLE = "time"


def fmi3_model_description(model_description: bytes, spec: FmuSpec) -> bytes:
    """The FMI 3.0 modelDescription of the FMU whose (post-processed) FMI 2.0 one is given: the
    same names, value references, units, causalities, variabilities, start values, bounds,
    dependencies and default experiment; Real -> Float64, Integer -> Int32 (UInt32 for
    ``spec.unsigned_integers``), plus the independent variable ``time``."""
    src = ET.fromstring(model_description)
    cs2 = _child(src, "CoSimulation")
    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": "3.0",
            "modelName": _attr(src, "modelName"),
            "instantiationToken": "{" + _attr(src, "guid").strip("{}") + "}",
            **{
                k: _attr(src, k)
                for k in (
                    "description",
                    "author",
                    "version",
                    "generationDateAndTime",
                    "variableNamingConvention",
                )
                if src.get(k)
            },
            "generationTool": "biglide-cosim fmubuild (FMI 3.0 from the FMI 2.0 adapter)",
        },
    )
    caps = {**DEFAULT_CAPABILITIES, **dict(spec.capabilities)}
    ET.SubElement(
        root,
        "CoSimulation",
        {
            "modelIdentifier": _attr(cs2, "modelIdentifier"),
            "needsExecutionTool": "true" if caps["needsExecutionTool"] else "false",
            "canBeInstantiatedOnlyOncePerProcess": "true"
            if caps["canBeInstantiatedOnlyOncePerProcess"]
            else "false",
            "canGetAndSetFMUState": "true" if caps["canGetAndSetFMUstate"] else "false",
            "canSerializeFMUState": "true" if caps["canSerializeFMUstate"] else "false",
            "canHandleVariableCommunicationStepSize": "true"
            if caps["canHandleVariableCommunicationStepSize"]
            else "false",
            "hasEventMode": "false",
            "providesIntermediateUpdate": "false",
            "canReturnEarlyAfterIntermediateUpdate": "false",
            "maxOutputDerivativeOrder": "0",
        },
    )
    for tag in ("UnitDefinitions", "LogCategories", "DefaultExperiment"):
        el = src.find(tag)
        if el is not None:
            root.append(el)
    for category in root.findall("LogCategories/Category"):  # pythonfmu's texts name fmi2 statuses
        status = category.get("name", "").removeprefix("logStatus")
        if status and status != category.get("name"):
            category.set("description", f"Log messages with fmi3{status} status.")
    svs = list(_child(src, "ModelVariables"))
    vr_of_index = {i + 1: _attr(sv, "valueReference") for i, sv in enumerate(svs)}
    variables = ET.SubElement(root, "ModelVariables")
    time_vr = str(1 + max(int(_attr(sv, "valueReference")) for sv in svs))
    ET.SubElement(
        variables,
        "Float64",
        {
            "name": TIME_VARIABLE,
            "valueReference": time_vr,
            "causality": "independent",
            "variability": "continuous",
            "description": "simulation time",
            "unit": "s",
        },
    )
    if "s" not in {u.get("name") for u in root.iter("Unit")}:
        units = root.find("UnitDefinitions")
        if units is None:
            units = ET.Element("UnitDefinitions")
            root.insert(list(root).index(_child(root, "CoSimulation")) + 1, units)
        ET.SubElement(ET.SubElement(units, "Unit", name="s"), "BaseUnit", s="1")
    for sv in svs:
        kind = next(c for c in sv if c.tag in ("Real", "Integer", "Boolean", "String"))
        tag = {
            "Real": "Float64",
            "Boolean": "Boolean",
            "String": "String",
            "Integer": "UInt32" if sv.get("name") in spec.unsigned_integers else "Int32",
        }[kind.tag]
        attrs = {
            k: _attr(sv, k)
            for k in (
                "name",
                "valueReference",
                "description",
                "causality",
                "variability",
                "initial",
            )
            if sv.get(k) is not None
        }
        attrs.update({k: v for k, v in kind.attrib.items() if k in ("start", "unit", "min", "max")})
        if tag == "Boolean" and "start" in attrs:
            attrs["start"] = "true" if attrs["start"] in ("true", "1") else "false"
        ET.SubElement(variables, tag, attrs)
    structure = ET.SubElement(root, "ModelStructure")
    s2 = _child(src, "ModelStructure")
    outputs2, initial2 = s2.find("Outputs"), s2.find("InitialUnknowns")
    for unknown in outputs2 if outputs2 is not None else ():
        deps = unknown.get("dependencies", "")
        attrs = {
            "valueReference": vr_of_index[int(_attr(unknown, "index"))],
            "dependencies": " ".join(vr_of_index[int(i)] for i in deps.split()),
        }
        if unknown.get("dependenciesKind"):
            attrs["dependenciesKind"] = _attr(unknown, "dependenciesKind")
        ET.SubElement(structure, "Output", attrs)
    for unknown in initial2 if initial2 is not None else ():
        ET.SubElement(
            structure,
            "InitialUnknown",
            {"valueReference": vr_of_index[int(_attr(unknown, "index"))]},
        )
    return _indent(root)


def variables_table3(model_description: bytes) -> bytes:
    """The table of :func:`variables_table` for an FMI 3.0 modelDescription."""
    root = ET.fromstring(model_description)
    lines = [
        f"guid {root.get('instantiationToken')}",
        "# value reference, type, causality, variability, initial, name (from modelDescription.xml)",
    ]
    for v in _child(root, "ModelVariables"):
        lines.append(
            " ".join(
                (
                    _attr(v, "valueReference"),
                    v.tag,
                    v.get("causality", "local"),
                    v.get("variability", "continuous"),
                    v.get("initial", "-"),
                    _attr(v, "name"),
                )
            )
        )
    return ("\n".join(lines) + "\n").encode()


def _native_flags(cc: str) -> list[str]:
    """The compiler and the flags every part of the native binary is built with.

    -z nodelete: dlclose() leaves the libraries loaded (like pythonfmu's C++ library): hosts
    such as fmpy's FMU2Slave unload the library in freeInstance yet may call it again
    afterwards. -Werror=implicit-function-declaration: a C API function missing from a CPython
    version's headers must fail the build, not become an undefined symbol at run time.
    """
    return [
        cc,
        "-shared",
        "-fPIC",
        "-O2",
        "-fvisibility=hidden",
        "-DNDEBUG",
        "-pthread",
        "-Wl,-z,nodelete",
        "-Werror=implicit-function-declaration",
        f"-I{NATIVE_SOURCE.parent}",
    ]


def compile_fmi3_binary(model_identifier: str, output_dir: Path) -> bytes:
    """The FMI 3.0 front + the shared loader for ``model_identifier``, compiled."""
    toolchain = native_toolchain()
    if toolchain is None:
        raise BuildError("no C compiler or Python headers for the native binary")
    out = output_dir / f"{model_identifier}.fmi3.so"
    _compile(
        [
            *_native_flags(toolchain[0]),
            f'-DBIGLIDE_MODEL_IDENTIFIER="{model_identifier}"',
            "-o",
            str(out),
            str(FMI3_SOURCE),
            str(LOADER_SOURCE),
            str(FRONT_SOURCE),
            "-ldl",
        ],
        "the FMU's FMI 3.0 binary",
    )
    return out.read_bytes()


# -- names unique to a build ------------------------------------------------------------------
#: Binaries not shipped: pythonfmu's win64 DLL was never run (docs/using-the-fmus.md: ship
#: nothing that claims more than was tested).
_DROPPED = ("binaries/win64/", "binaries/win32/", "binaries/darwin64/", "binaries/linux32/")


def _unique_names(
    script: Path, resources: Sequence[Path], bundled: Mapping[str, str]
) -> dict[str, str]:
    """``{name in the sources: name in the FMU}`` for the bundled packages and the script.

    Every Python module is imported once per process under its name, so FMUs of two builds in
    one process would share the first one's code: the FMU carries its packages and its script
    under names suffixed with a digest of their contents (same contents, same names, so the
    FMUs of one build share one copy).
    """
    packages = sorted(r.name for r in resources if r.is_dir() and (r / "__init__.py").is_file())
    pkg_id = hashlib.sha256(
        json.dumps({n: bundled[n] for n in packages}, sort_keys=True).encode()
    ).hexdigest()[:12]
    names = {n: f"{n}_{pkg_id}" for n in packages}
    script_id = hashlib.sha256(script.read_bytes() + pkg_id.encode()).hexdigest()[:12]
    names[script.stem] = f"{script.stem}_{script_id}"
    return names


def _rewrite_imports(source: str, names: Mapping[str, str], where: str) -> str:
    """``from biglide.x import y`` -> ``from biglide_<id>.x import y``; ``import biglide`` ->
    ``import biglide_<id> as biglide`` (BuildError for ``import biglide.x`` without ``as``)."""
    alternatives = "|".join(re.escape(n) for n in sorted(names, key=len, reverse=True))
    head = re.compile(
        rf"^(?P<indent>[ \t]*)(?P<kw>from|import)[ \t]+(?P<name>{alternatives})"
        rf"(?P<rest>(\.[\w.]+)?)(?P<tail>[ \t]+as[ \t]+\w+)?(?=[ \t,;]|$)",
        re.M,
    )

    def sub(m: re.Match) -> str:
        new = names[m["name"]]
        if m["kw"] == "from":
            return f"{m['indent']}from {new}{m['rest']}{m['tail'] or ''}"
        if m["tail"]:
            return f"{m['indent']}import {new}{m['rest']}{m['tail']}"
        if m["rest"]:
            raise BuildError(
                f"{where}: 'import {m['name']}{m['rest']}' binds {m['name']!r}; write "
                f"'from {m['name']} import ...' (the FMU renames the package)"
            )
        return f"{m['indent']}import {new} as {m['name']}"

    return head.sub(sub, source)


def _renamed(arcname: str, data: bytes, names: Mapping[str, str]) -> tuple[str, bytes]:
    """The FMU's file ``arcname`` under the build-unique names (imports rewritten in .py files)."""
    parts = arcname.split("/")
    if len(parts) >= 2 and parts[0] == "resources":
        if parts[1] == "slavemodule.txt":
            module = data.decode().strip()
            return arcname, names.get(module, module).encode()
        if len(parts) > 2 and parts[1] in names:
            parts[1] = names[parts[1]]
        elif len(parts) == 2 and parts[1].endswith(".py") and parts[1][:-3] in names:
            parts[1] = names[parts[1][:-3]] + ".py"
        if arcname.endswith(".py"):
            data = _rewrite_imports(data.decode("utf-8"), names, arcname).encode("utf-8")
    return "/".join(parts), data


# -- compiled modules ----------------------------------------------------------------------------
#: Extension-module file endings (any interpreter's): not bundled from a source tree.
_EXTENSION_SUFFIXES = (".so", ".pyd")


def _in_bundled_package(arcname: str) -> bool:
    """A file of a bundled package (``resources/<package>/...``)."""
    parts = arcname.split("/")
    return len(parts) >= 3 and parts[0] == "resources"


def _module_of(arcname: str) -> str | None:
    """``resources/biglide/plant.py`` -> ``biglide.plant`` (None for anything else)."""
    if not (_in_bundled_package(arcname) and arcname.endswith(".py")):
        return None
    return ".".join(arcname[:-3].split("/")[1:])


def _compile_into(
    out: zipfile.ZipFile,
    spec: FmuSpec,
    sources: Mapping[str, tuple[str, bytes]],
    declarations: Mapping[str, bytes],
) -> dict:
    """Add the compiled modules of ``sources`` (``{module: (renamed arcname, source)}``) next
    to their sources in ``out``; ``declarations``: the bundled packages' Cython ``.pxd``
    files (``{renamed module: source}``); returns the build record's ``"compiled"`` entry."""
    from . import fmucompile

    if not spec.compiled_modules or spec.compile == "off":
        return {"status": "off"}
    missing = sorted(set(spec.compiled_modules) - set(sources))
    if missing:
        raise BuildError(
            f"{spec.model_name}: compiled_modules {missing} are not among the bundled sources"
        )
    suffix = fmucompile.extension_suffix()
    renamed = {
        arc[len("resources/") : -3].replace("/", "."): (arc, src) for arc, src in sources.values()
    }
    try:
        built = fmucompile.compile_sources(
            {m: src for m, (_, src) in renamed.items()}, declarations
        )
    except fmucompile.CompileError as exc:
        if spec.compile == "on":
            raise BuildError(f"{spec.model_name}: compile='on': {exc}") from exc
        warnings.warn(
            f"cosim.build.fmubuild: {spec.model_name} ships its model as pure Python "
            f"(slower, same results): {exc}",
            RuntimeWarning,
            stacklevel=4,
        )
        return {"status": f"not compiled: {str(exc).splitlines()[0]}"}
    for module, data in built.items():
        arc = renamed[module][0][:-3] + suffix
        out.writestr(zipfile.ZipInfo(arc, date_time=(2000, 1, 1, 0, 0, 0)), data)
    return {
        "status": "compiled",
        "modules": sorted(spec.compiled_modules),
        "suffix": suffix,
        "cython": fmucompile.cython_version(),
    }


# -- building ------------------------------------------------------------------------------------
def build_fmu(
    spec: FmuSpec, output_dir: str | os.PathLike = "build/fmus", force: bool = False
) -> Path:
    """Build ``spec`` into ``output_dir/<model_name>.fmu`` (cached by content digest); return its path."""
    from pythonfmu import FmuBuilder

    script = Path(spec.script).resolve()
    resources = tuple(Path(r).resolve() for r in spec.resources)
    if not script.is_file():
        raise BuildError(f"{spec.model_name}: no script {script}")
    for r in resources:
        if not r.exists():
            raise BuildError(f"{spec.model_name}: no resource {r}")
    if spec.fmi_version not in (2, 3):
        raise BuildError(f"{spec.model_name}: fmi_version={spec.fmi_version!r}: expected 2 or 3")
    from .fmucompile import COMPILE_MODES

    if spec.compile not in COMPILE_MODES:
        raise BuildError(
            f"{spec.model_name}: compile={spec.compile!r}: expected one of "
            f"{', '.join(COMPILE_MODES)}"
        )
    binary = resolve_binary(spec.binary)
    if binary != "native" and any(r.name == "biglide_fmu_support" for r in resources):
        # its do_step returns FMI statuses (ints), which pythonfmu's glue would read as booleans
        raise BuildError(
            f"{spec.model_name}: the project's adapter (biglide_fmu_support) runs under "
            f'the native binary only (binary={binary!r}); docs/fmus.md, "The FMUs\' binary"'
        )
    if spec.fmi_version == 3 and binary != "native":
        raise BuildError(
            f"{spec.model_name}: an FMI 3.0 FMU needs the native binary (a C compiler "
            f"and the Python headers); pythonfmu 0.7's binary is FMI 2.0 only"
        )
    spec = dataclasses.replace(spec, script=script, resources=resources, binary=binary)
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
            raw = Path(
                FmuBuilder.build_FMU(
                    script,
                    dest=Path(tmp) / f"{spec.model_name}.fmu",
                    project_files=list(resources),
                    **{
                        k: v for k, v in {**DEFAULT_CAPABILITIES, **dict(spec.capabilities)}.items()
                    },
                )
            )
            with zipfile.ZipFile(raw) as zf:
                md = postprocess_model_description(zf.read("modelDescription.xml"), spec)
                info = {
                    "digest": digest,
                    "model_name": spec.model_name,
                    "builder": BUILDER_VERSION,
                    "script": script.name,
                    "binary": binary,
                    "bundled": {r.name: tree_digest(r) for r in resources},
                }
                identifier = _attr(_child(ET.fromstring(md), "CoSimulation"), "modelIdentifier")
                linux_so = f"binaries/linux64/{identifier}.so"
                if linux_so not in zf.namelist():
                    raise BuildError(f"{spec.model_name}: pythonfmu wrote no {linux_so}")
                native_files: dict[str, bytes] = {}
                if binary == "native":
                    info["native"], native_files = compile_native(identifier, Path(tmp))
                names = _unique_names(script, resources, info["bundled"])
                info["module_names"] = names
                table = variables_table(md)
                if spec.fmi_version == 3:
                    md = fmi3_model_description(md, spec)
                    table = variables_table3(md)
                    native_files = {
                        (
                            f"binaries/{FMI3_PLATFORM}/" + n.split("/", 2)[2]
                            if n.startswith("binaries/linux64/")
                            else n
                        ): data
                        for n, data in native_files.items()
                    }
                    native_files[f"binaries/{FMI3_PLATFORM}/{identifier}.so"] = compile_fmi3_binary(
                        identifier, Path(tmp)
                    )
                    info["fmi_version"] = 3
                fd, tmp_target = tempfile.mkstemp(
                    prefix=f".{spec.model_name}.", suffix=".fmu.part", dir=out_dir
                )
                os.close(fd)
                to_compile: dict[str, tuple[str, bytes]] = {}
                declarations: dict[str, bytes] = {}
                try:
                    with zipfile.ZipFile(tmp_target, "w", zipfile.ZIP_DEFLATED) as out:
                        for item in zf.infolist():
                            if (
                                item.filename in ("modelDescription.xml", _BUILD_INFO)
                                or item.filename in native_files
                                or item.filename.startswith(_DROPPED)
                                or (spec.fmi_version == 3 and item.filename.startswith("binaries/"))
                            ):
                                continue
                            if (
                                spec.compiled_modules
                                and spec.compile != "off"
                                and _in_bundled_package(item.filename)
                                and item.filename.endswith(_EXTENSION_SUFFIXES)
                            ):
                                raise BuildError(
                                    f"{spec.model_name}: {item.filename} is an extension module "
                                    f"in a bundled package: beside its source it would shadow "
                                    f"it (the build compiles its own); remove it"
                                )
                            data = zf.read(item.filename)
                            original = item.filename
                            item.filename, data = _renamed(item.filename, data, names)
                            out.writestr(item, data)
                            module = _module_of(original)
                            if module in spec.compiled_modules:
                                to_compile[module] = (item.filename, data)
                            elif _in_bundled_package(item.filename) and item.filename.endswith(
                                ".pxd"
                            ):
                                declarations[
                                    item.filename[len("resources/") : -4].replace("/", ".")
                                ] = data
                        info["compiled"] = _compile_into(out, spec, to_compile, declarations)
                        for name, data in native_files.items():
                            out.writestr(
                                zipfile.ZipInfo(name, date_time=(2000, 1, 1, 0, 0, 0)), data
                            )
                        out.writestr("modelDescription.xml", md)
                        out.writestr(VARIABLES_TABLE, table)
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
        raise BuildError(
            f"{spec.model_name}: pythonfmu build of {script} failed: {type(exc).__name__}: {exc}"
        ) from exc
    finally:
        sys.path[:] = saved_path
        for name in set(sys.modules) - saved_modules:
            if name.split(".")[0] in bundled:
                del sys.modules[name]
        sys.modules.pop(script.stem, None)
    return target
