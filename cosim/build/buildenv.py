"""This machine's build environment, for what the project compiles here: the C compiler, and
the user cache that keeps the results (``$<ENV>`` if set, else
``$XDG_CACHE_HOME/biglide-cosim/<leaf>``, default ``~/.cache/biglide-cosim/<leaf>``)."""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import struct
import subprocess
import tempfile
import warnings
from pathlib import Path

from .. import config

__all__ = ["c_compiler", "user_cache_dir", "compiled_library", "SHARED_CFLAGS"]

#: how the project's C helpers are compiled: no contraction of a*b+c into an FMA, so that the
#: C arithmetic rounds as Python's does
SHARED_CFLAGS = ("-shared", "-fPIC", "-O2", "-fno-strict-aliasing", "-ffp-contract=off")


def c_compiler() -> str | None:
    """The C compiler: ``$CC`` (default ``cc``) or ``gcc`` on the PATH, or None."""
    cc = config.value("CC")
    return (shutil.which(cc) if cc else None) or shutil.which("gcc")


def user_cache_dir(env: str, leaf: str) -> Path:
    """The cache directory named by the environment variable ``env``, else the user's one."""
    value = config.value(env)
    if value:
        return Path(value)
    base = config.value("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "biglide-cosim" / leaf


def compiled_library(
    source: str | Path, leaf: str, env: str, cflags: tuple[str, ...] = SHARED_CFLAGS
) -> Path | None:
    """The shared library compiled from the C file ``source``: once per source, compiler,
    flags and kind of machine (a home directory's cache may be shared by the nodes of a
    cluster), into the user cache (:func:`user_cache_dir` of ``env``, ``leaf``), else (not
    writable) the temporary directory. It is loaded once here to check it.

    None without a C compiler or a writable directory, or with a warning when the library
    does not load (a damaged file): the callers then do without it. A compile error raises
    RuntimeError (not hidden)."""
    cc = c_compiler()
    if cc is None:
        return None
    source = Path(source)
    machine = f"{platform.system()}-{platform.machine()}-{struct.calcsize('P') * 8}bit"
    key = source.read_bytes() + f"\n{cc}\n{' '.join(cflags)}\n{machine}".encode()
    name = f"{source.stem}_{hashlib.sha256(key).hexdigest()[:16]}.so"
    for cache in (user_cache_dir(env, leaf), Path(tempfile.gettempdir()) / f"biglide-cosim-{leaf}"):
        try:
            so = _compiled(cc, source, cflags, cache / name)
        except OSError:
            continue
        try:
            ctypes.CDLL(str(so))
        except OSError as e:
            warnings.warn(
                f"cosim: {so} does not load ({e}); going on without it (remove the "
                f"file to have it compiled again)",
                RuntimeWarning,
                stacklevel=2,
            )
            return None
        return so
    return None


def _compiled(cc: str, source: Path, cflags: tuple[str, ...], so: Path) -> Path:
    """``so`` compiled unless there already (atomically: concurrent processes may compile it
    at once). OSError if the directory cannot be written."""
    if so.is_file():
        return so
    so.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=so.parent, prefix=f".{source.stem}.", suffix=".so")
    os.close(fd)
    try:
        proc = subprocess.run(
            [cc, *cflags, "-o", tmp, str(source), "-lm"], capture_output=True, text=True
        )
        if proc.returncode != 0:
            raise RuntimeError(f"cosim: compiling {source} failed:\n{proc.stderr}")
        os.replace(tmp, so)
    finally:
        Path(tmp).unlink(missing_ok=True)
    return so
