"""Compile the model's modules with Cython for an FMU, from the same Python source.

The hot modules of ``biglide`` carry Cython's pure-Python-mode declarations
(``@cython.cclass``, ``@cython.cfunc``, ``@cython.locals``: :mod:`biglide.cython_shim`), which
plain Python ignores. At FMU build time each of them (its source as the FMU bundles it, imports
already renamed to the build-unique package) is translated by Cython and compiled by the
system's C compiler into an extension module for the building interpreter
(``<module>.cpython-3XY-<arch>.so`` beside ``<module>.py`` in the FMU's resources). Python's
import system prefers an extension module whose suffix matches the running interpreter over the
source, so:

* a host on the building CPython runs the compiled modules;
* any other interpreter (another minor version, a bare libpython with no extra packages) finds
  no matching suffix and runs the ``.py`` files, with :mod:`biglide.cython_shim` in place of
  Cython. The trajectories are the same bit for bit (tests/test_compiled_models.py): the
  compiler is told not to contract or reorder floating point (``-ffp-contract=off``, no
  ``-ffast-math``) and Cython keeps Python's semantics for division and powers.

Compiled modules are cached by a digest of their source, Cython's version, the compiler and the
flags (:data:`CACHE_ENV`, default ``~/.cache/biglide-cosim/compiled``), so that the four FMUs of
one build, and later builds of unchanged sources, compile each module once.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import sysconfig
import tempfile
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from .buildenv import c_compiler, user_cache_dir

__all__ = [
    "COMPILE_MODES",
    "COMPILE_ENV",
    "CACHE_ENV",
    "CFLAGS",
    "CompileError",
    "cython_version",
    "toolchain",
    "extension_suffix",
    "compile_sources",
    "cache_dir",
]

#: ``FmuSpec.compile``: compile when Cython and a C compiler are there (else ship the pure
#: modules, with a warning), always (else BuildError), or never.
COMPILE_MODES = ("auto", "on", "off")
#: Environment variable overriding the compile mode of ``cosim build`` / ``build_all``.
COMPILE_ENV = "BIGLIDE_FMU_COMPILE"
#: Environment variable naming the cache directory of compiled modules.
CACHE_ENV = "BIGLIDE_COMPILE_CACHE"
#: Flags of the C compiler: optimised, position independent, and no floating-point contraction
#: or reassociation, so that the compiled arithmetic is Python's operation for operation.
CFLAGS = (
    "-shared",
    "-fPIC",
    "-O2",
    "-fwrapv",
    "-fno-strict-aliasing",
    "-ffp-contract=off",
    "-DNDEBUG",
)
#: Cython directives (Cython 3's defaults, stated): Python semantics for division
#: (ZeroDivisionError) and for ``**``.
DIRECTIVES = ("language_level=3", "cdivision=False", "cpow=False")


class CompileError(RuntimeError):
    """A module could not be compiled (the message names the module and the tool's output)."""


def cython_version() -> str | None:
    """The installed Cython's version, or None."""
    try:
        import Cython
    except ImportError:
        return None
    return str(Cython.__version__)


def toolchain() -> tuple[str, str] | None:
    """(C compiler, Python include directory) for extension modules, or None if missing."""
    cc = c_compiler()
    include = sysconfig.get_paths().get("include")
    if cc is None or not include or not (Path(include) / "Python.h").is_file():
        return None
    return cc, include


def extension_suffix() -> str:
    """This interpreter's extension-module suffix (``.cpython-311-x86_64-linux-gnu.so``)."""
    return str(sysconfig.get_config_var("EXT_SUFFIX"))


def cache_dir() -> Path:
    """Where compiled modules are kept (``$BIGLIDE_COMPILE_CACHE`` or the user's cache)."""
    return user_cache_dir(CACHE_ENV, "compiled")


def _directives(source: bytes) -> tuple[str, ...]:
    if b"import cython" in source:
        return DIRECTIVES
    # a module without declarations is compiled as it is: its annotations are documentation,
    # not C types (Cython would refuse, e.g., a subclass of ``type`` for ``cls: type``)
    return DIRECTIVES + ("annotation_typing=False",)


def _digest(
    module: str, source: bytes, declarations: Mapping[str, bytes], cc: str, include: str
) -> str:
    h = hashlib.sha256()
    h.update(
        f"{module}\n{cython_version()}\n{cc}\n{include}\n{extension_suffix()}\n"
        f"{' '.join(CFLAGS)}\n{' '.join(_directives(source))}\n{sys.version}\n".encode()
    )
    h.update(source)
    # every declaration file: a module's C calls into another depend on that one's .pxd
    for name in sorted(declarations):
        h.update(f"\n{name}.pxd\n".encode())
        h.update(declarations[name])
    return h.hexdigest()


def _package_tree(
    root: Path, module: str, source: bytes, declarations: Mapping[str, bytes]
) -> Path:
    """Lay ``module`` and the ``.pxd`` files out as their package under ``root`` (Cython
    resolves a relative ``cimport`` through the package's directories); returns the .py."""
    files = {f"{m.replace('.', '/')}.pxd": data for m, data in declarations.items()}
    files[f"{module.replace('.', '/')}.py"] = source
    for rel, data in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
        for parent in path.relative_to(root).parents:
            if parent != Path("."):
                (root / parent / "__init__.py").touch()
    return root / f"{module.replace('.', '/')}.py"


def _compile_one(
    module: str, source: bytes, declarations: Mapping[str, bytes], cc: str, include: str, work: Path
) -> bytes:
    """Translate and compile one module; returns the extension module's bytes."""
    root = work / module  # one tree per module: the modules are compiled in parallel
    py = _package_tree(root, module, source, declarations)
    c = root / "module.c"
    so = root / "module.so"
    cmd = [
        sys.executable,
        "-m",
        "cython",
        "-3",
        "--module-name",
        module,
        "-I",
        str(root),
        "-o",
        str(c),
    ]
    for d in _directives(source):
        cmd += ["-X", d]
    _run(cmd + [str(py)], module, "Cython")
    _run([cc, *CFLAGS, f"-I{include}", "-o", str(so), str(c)], module, "the C compiler")
    return so.read_bytes()


def _run(cmd: list[str], module: str, tool: str) -> None:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise CompileError(
            f"compiling {module} with {tool} failed ({' '.join(cmd)}):\n{proc.stdout}{proc.stderr}"
        )


def compile_sources(
    sources: Mapping[str, bytes], declarations: Mapping[str, bytes] | None = None
) -> dict[str, bytes]:
    """``{dotted module name: source}`` -> ``{dotted module name: extension module bytes}``.

    The names are the ones the modules are imported under (the FMU's renamed package).
    ``declarations``: ``{dotted module name: .pxd source}`` of the package (Cython's
    declarations: a module's ``.pxd`` beside its source, and the ones it ``cimport`` s). A
    module that ``cimport`` s another calls it as C and needs it compiled too: compile the set
    together. Raises
    :class:`CompileError` without Cython or a C compiler, or when a module does not compile.
    """
    if cython_version() is None:
        raise CompileError("Cython is not installed (pip install cython)")
    tc = toolchain()
    if tc is None:
        raise CompileError(
            f"no C compiler (cc/gcc, or $CC) or no Python.h in "
            f"{sysconfig.get_paths().get('include')}"
        )
    cc, include = tc
    declarations = dict(declarations or {})
    cache = cache_dir()
    out: dict[str, bytes] = {}
    todo: dict[str, bytes] = {}
    for module, source in sources.items():
        hit = cache / f"{_digest(module, source, declarations, cc, include)}.so"
        if hit.is_file():
            out[module] = hit.read_bytes()
        else:
            todo[module] = source
    if todo:
        with tempfile.TemporaryDirectory(prefix="biglide_compile_") as tmp:
            # one module per core: Cython and the compiler are both single-threaded
            with ThreadPoolExecutor(max_workers=max(1, min(len(todo), os.cpu_count() or 1))) as ex:
                futures = {
                    m: ex.submit(_compile_one, m, src, declarations, cc, include, Path(tmp))
                    for m, src in todo.items()
                }
                built = {m: f.result() for m, f in futures.items()}
        for module, data in built.items():
            out[module] = data
            _store(cache, _digest(module, todo[module], declarations, cc, include), data)
    return {m: out[m] for m in sources}


def _store(cache: Path, digest: str, data: bytes) -> None:
    """Write a cache entry atomically; a cache that cannot be written is skipped."""
    try:
        cache.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=cache, prefix=".", suffix=".part")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, cache / f"{digest}.so")
    except OSError:
        pass
