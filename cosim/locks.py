"""One writer per output directory: ``DIR/.cosim.lock`` holds the PID of the ``cosim run`` or
``cosim sweep`` writing there (docs/master.md, "One writer per output directory").

A second command on the same directory is refused (exit 2) with the holder's PID. A lock
whose process is gone (killed, machine restarted) is stale: it is taken over, with a message.
"""

from __future__ import annotations

import os
import sys
from contextlib import contextmanager
from pathlib import Path

from .scenario import ScenarioError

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


def holder(directory: str | Path) -> int | None:
    """The PID written in the directory's lock file (None: no lock, or unreadable)."""
    try:
        text = (Path(directory) / LOCK_FILE).read_text(encoding="utf-8").split()
        return int(text[0]) if text else None
    except (OSError, ValueError):
        return None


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
            pid = holder(directory)
            if pid is not None and pid != os.getpid() and _alive(pid):
                raise LockedError(f"output directory {directory} is in use by process {pid} "
                                  f"(lock {path}); wait for it to finish or choose another "
                                  f"--output-dir") from None
            print(f"cosim: taking over the stale lock {path} (process "
                  f"{pid if pid is not None else '?'} is gone)", file=sys.stderr)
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
