"""One writer per output directory: ``DIR/.cosim.lock`` holds the PID of the ``cosim run`` or
``cosim sweep`` writing there (docs/master.md, "One writer per output directory").

A second command on the same directory is refused (exit 2) with the holder's PID. A lock
whose process is gone (killed, machine restarted) is stale: it is taken over, with a message.
"""

from __future__ import annotations

import os
import re
import stat
import sys
from contextlib import contextmanager
from pathlib import Path

from ..scenario import ScenarioError
from ..scenario.datafiles import file_kind

__all__ = ["LOCK_FILE", "LockedError", "acquire", "release", "locked", "holder"]

LOCK_FILE = ".cosim.lock"


class LockedError(ScenarioError):
    """The output directory is held by another running command (bad input: exit 2)."""


def _alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


#: what a lock file holds: "PID COMMAND" and a newline (PIDs are below 2**22 on Linux)
_LOCK_TEXT = re.compile(r"([0-9]{1,10}) [^\n]{0,200}\n?")
_LOCK_MAX_BYTES = 256


def holder(directory: str | Path) -> int | None:
    """The PID written in the directory's lock file (None: no lock, or unreadable)."""
    try:
        return _read_lock(Path(directory) / LOCK_FILE)
    except ScenarioError:
        return None


def _read_lock(path: Path) -> int | None:
    """The PID in the lock file ``path``: None when it is absent or empty (a process killed
    between creating and writing it). Refused (:class:`LockedError`) when it is not a regular
    file (a directory, a FIFO: reading one would block), cannot be read, or does not hold what
    :func:`acquire` writes: such a file is not a lock this program took, and is left as it
    is."""
    hint = f"remove it if no cosim command is writing to {path.parent}"
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    except OSError as e:
        raise LockedError(f"{path}: cannot read the lock file: {e.strerror or e}; {hint}") from None
    if not stat.S_ISREG(st.st_mode):
        raise LockedError(
            f"{path}: the lock file is {file_kind(st.st_mode)}, not a regular file; {hint}"
        )
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW)
        try:
            data = os.read(fd, _LOCK_MAX_BYTES + 1)
        finally:
            os.close(fd)
    except FileNotFoundError:  # removed meanwhile: released
        return None
    except OSError as e:
        raise LockedError(f"{path}: cannot read the lock file: {e.strerror or e}; {hint}") from None
    if not data:
        return None
    try:
        m = _LOCK_TEXT.fullmatch(data.decode("utf-8")) if len(data) <= _LOCK_MAX_BYTES else None
    except UnicodeDecodeError:
        m = None
    if m is None or int(m.group(1)) >= 2**31:
        raise LockedError(
            f"{path}: not a lock written by cosim (expected 'PID COMMAND', "
            f"found {data[:40]!r}); {hint}"
        )
    return int(m.group(1))


def acquire(directory: str | Path, command: str = "cosim") -> Path:
    """Create the directory if needed and take its lock; raises :class:`LockedError` if a
    live process holds it. Returns the lock file."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / LOCK_FILE
    me = f"{os.getpid()} {command}\n"
    for _ in range(3):
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            pid = _read_lock(path)
            if pid is not None and pid != os.getpid() and _alive(pid):
                raise LockedError(
                    f"output directory {directory} is in use by process {pid} "
                    f"(lock {path}); wait for it to finish or choose another "
                    f"--output-dir"
                ) from None
            print(
                f"cosim: taking over the stale lock {path} (process "
                f"{pid if pid is not None else '?'} is gone)",
                file=sys.stderr,
            )
            try:
                path.unlink()
            except FileNotFoundError:
                pass
            continue
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(me)
        return path
    raise LockedError(f"output directory {directory}: could not take the lock {path}")


def release(directory: str | Path) -> None:
    """Remove the lock if this process holds it."""
    path = Path(directory) / LOCK_FILE
    if holder(directory) == os.getpid():
        try:
            path.unlink()
        except OSError:
            pass


@contextmanager
def locked(directory: str | Path, command: str = "cosim"):
    acquire(directory, command)
    try:
        yield
    finally:
        release(directory)
