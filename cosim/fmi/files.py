"""FMU files in this process: where each FMU is unzipped (once per process), and how the
process must end once FMU libraries are loaded."""

from __future__ import annotations

import atexit
import fcntl
import os
import shutil
import sys
import tempfile
from pathlib import Path

from .instance import log_router

__all__ = [
    "unzip_fmu",
    "process_tmp_dir",
    "remove_stale",
    "remove_unzipped",
    "unzipped_dirs",
    "unzip_roots",
    "fmu_libraries_loaded",
    "exit_process",
]


_UNZIPPED: dict[tuple, str] = {}
"""(path, size, mtime) -> the directory it is unzipped into"""
_UNZIP_ROOTS: list[Path] = []
"""the process's temporary directory of unzipped FMUs (one, created on first use)"""
_OWNER_FDS: list[int] = []
"""the open ``.owner.lock`` of that directory (inherited by forks, closed on exec)"""
_ROOT_PREFIX = "cosim-fmus-"
_OWNER_LOCK = ".owner.lock"


def unzip_fmu(path: Path, workdir: str | Path | None = None) -> str:
    """The directory an FMU is unzipped into, shared by every run of this process.

    An FMU is extracted once per process (keyed by its path, size and modification time) and
    the directory lives until the process ends (:func:`remove_unzipped`, called by
    :func:`exit_process` and at normal interpreter exit). It must not be removed after a run:
    a pythonfmu FMU's Python modules stay imported in the process-wide interpreter after
    ``fmi2FreeInstance`` and keep reading files (data, lazy imports) from the directory they
    were first imported from; a second run that unzipped to a new directory and deleted the
    old one would see those files vanish (the PDC controller's embedded gains did).

    Parameters
    ----------
    path : path
        The FMU file.
    workdir : path, optional
        Where this process's directory is made (:func:`process_tmp_dir`).

    Returns
    -------
    str
        The directory the FMU is unzipped in.
    """
    from fmpy import extract

    path = Path(path).resolve()
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    d = _UNZIPPED.get(key)
    if d is not None and Path(d).is_dir():
        return d
    target = process_tmp_dir(workdir) / f"{len(_UNZIPPED)}_{path.stem}"
    import zipfile

    from ..scenario.datafiles import check_zip, open_regular

    # the bounds a scenario's validation checks already (cosim.scenario.read_model), for the
    # callers that unzip without it: nothing is written for an archive that is not one FMU
    with open_regular(path, "FMU") as f, zipfile.ZipFile(f) as z:
        check_zip(path, z, "FMU", "modelDescription.xml", target.parent, size=st.st_size)
    d = extract(str(path), unzipdir=str(target))
    _UNZIPPED[key] = d
    return d


def process_tmp_dir(workdir: str | Path | None = None) -> Path:
    """This process's temporary directory (``cosim-fmus-*``, created on first use in
    ``workdir`` or the system's temporary directory): the unzipped FMUs, and files made for
    this process's runs only (the source FMU of ``cosim run FMU --input CSV``). Removed with
    them (:func:`remove_unzipped`).

    A process killed by a signal cannot remove its directory: each one holds a shared
    ``flock`` on its ``.owner.lock`` for as long as it (or a fork of it) lives, and the
    directories whose lock nobody holds are removed when the next one is created
    (:func:`remove_stale`).

    Parameters
    ----------
    workdir : path, optional
        Where the directory is made on first use; default the system's temporary directory
        (later calls return the first one).

    Returns
    -------
    pathlib.Path
    """
    if not _UNZIP_ROOTS:
        base = Path(workdir) if workdir is not None else Path(tempfile.gettempdir())
        remove_stale(base)
        root = Path(tempfile.mkdtemp(prefix=_ROOT_PREFIX, dir=base))
        fd = os.open(root / _OWNER_LOCK, os.O_CREAT | os.O_RDWR, 0o600)
        fcntl.flock(fd, fcntl.LOCK_SH)  # released when the last process holding fd ends
        _UNZIP_ROOTS.append(root)
        _OWNER_FDS.append(fd)
        atexit.register(remove_unzipped)
    return _UNZIP_ROOTS[0]


def remove_stale(base: str | Path) -> list[Path]:
    """Remove the process directories in ``base`` whose owners have ended without removing
    them (their ``.owner.lock`` is not held); returns those removed. A directory without the
    lock file (being created, or made by another program) is left alone.

    Parameters
    ----------
    base : path
        The directory that holds process directories.

    Returns
    -------
    list of pathlib.Path
    """
    removed: list[Path] = []
    try:
        names = [n for n in os.listdir(base) if n.startswith(_ROOT_PREFIX)]
    except OSError:
        return removed
    for name in names:
        root = Path(base) / name
        try:
            fd = os.open(root / _OWNER_LOCK, os.O_RDWR)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:  # held: its process, or a fork of it, is alive
            os.close(fd)
            continue
        shutil.rmtree(root, ignore_errors=True)
        os.close(fd)
        removed.append(root)
    return removed


def remove_unzipped() -> None:
    """Remove the process's unzipped FMUs (at exit: the FMU libraries must not be used after)."""
    for root in _UNZIP_ROOTS:
        shutil.rmtree(root, ignore_errors=True)
    for fd in _OWNER_FDS:
        try:
            os.close(fd)
        except OSError:
            pass
    _UNZIP_ROOTS.clear()
    _OWNER_FDS.clear()
    _UNZIPPED.clear()


def unzipped_dirs() -> set[str]:
    """The directories this process has unzipped FMUs into (for a forked run: also those
    inherited from its parent).

    Returns
    -------
    set of str
    """
    return set(_UNZIPPED.values())


def unzip_roots() -> list[Path]:
    """The directories this process has unzipped FMUs into (a copy of the list).

    Returns
    -------
    list of pathlib.Path
    """
    return list(_UNZIP_ROOTS)


def fmu_libraries_loaded() -> bool:
    """Whether an FMU's shared library (``.../binaries/<platform>/*.so``) is mapped in this
    process (by this master or by anything else).

    Returns
    -------
    bool
    """
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as f:
            return any("/binaries/linux" in line for line in f)
    except OSError:
        return log_router.next_env > 1


def exit_process(code: int) -> None:
    """Exit at once, without running shared-library destructors, if FMU libraries are loaded.

    pythonfmu 0.7.0's library destructor (``finalizePythonInterpreter``) releases a
    ``shared_ptr`` that the library's static destructors have already freed: at process exit
    this is a use-after-free (seen with valgrind) that, depending on the heap layout, aborts
    the process ("corrupted double-linked list") after all the work is done. Call this last,
    once every file is written; it flushes stdout and stderr first.

    Parameters
    ----------
    code : int
        The exit status.
    """
    import os

    if not fmu_libraries_loaded():
        raise SystemExit(code)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # noqa: BLE001
            pass
    remove_unzipped()
    os._exit(code)
