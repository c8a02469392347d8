"""What a data file may do (``docs/master.md``, "What a data file may do"), in one place.

An SSP archive, an SSD, an SSV parameter file, a CSV input and an FMU archive are *data*: they
may come from someone else, and reading them must neither run code nor write anywhere but
where the user asked. The rules, each a function here that raises
:class:`~cosim.scenario.schema.ScenarioError` (exit status 2) before any work:

* a file is read only if it is a regular file, opened so that a FIFO or a device can never
  block the reader (:func:`require_regular_file`, :func:`open_regular`);
* a zip archive (SSP or FMU) is unpacked only if its directory is sound: each entry once, no two
  entries that are the same file once case and ``.``/``..``/``\\`` are normalised, no entry
  outside the archive, and at most :data:`MAX_EXPANSION` times the archive's size (at least
  :data:`MAX_EXPANSION` MiB) and within the free disk space (:func:`check_zip`);
* a name that becomes part of a path (a study's name, an instance, a case label, a system
  name) holds no path separator, no ``..`` and is not absolute (:func:`check_path_name`);
* an output that exists and is not a regular file (a FIFO, a device, a socket, a symbolic
  link) is never written over (:func:`check_output_file`);
* a hook (``module:function``) named by a data file runs only if an installed package
  registers it in the entry-point group :data:`HOOK_GROUP`, or if the user allows it on the
  command line (``--allow-hooks``): :func:`registered_hooks`. The check itself is in
  :func:`cosim.scenario.load`, where an SSP becomes a scenario.

This module imports only :mod:`cosim.scenario.schema`, so that every reader can use it.
"""

from __future__ import annotations

import os
import posixpath
import shutil
import stat
import unicodedata
import zipfile
from pathlib import Path
from typing import BinaryIO

from .schema import ScenarioError, repeated

__all__ = [
    "MAX_EXPANSION",
    "HOOK_GROUP",
    "ALLOW_HOOKS_OPTION",
    "file_kind",
    "require_regular_file",
    "open_regular",
    "check_zip",
    "check_path_name",
    "check_output_file",
    "registered_hooks",
]

MAX_EXPANSION = 100
"""An archive unpacks to at most this many times its own size, counted from at least 1 MiB
(an SSP stores its FMUs, which are zip files already: about 1x; an FMU's binaries and sources
deflate 3-5x; a zip bomb: 1000x and more)."""

HOOK_GROUP = "cosim.hooks"
"""The entry-point group in which an installed package registers the hooks a data file may
name without ``--allow-hooks`` (``pyproject.toml``: ``[project.entry-points."cosim.hooks"]``)."""

ALLOW_HOOKS_OPTION = "--allow-hooks"
"""The command-line option that lets a data file's hooks run."""


def file_kind(mode: int) -> str:
    """What a file of mode ``mode`` (``os.stat``/``os.lstat(path).st_mode``) is, for a
    message: "a directory", "a FIFO", "a symbolic link", ...

    Parameters
    ----------
    mode : int
        The file's mode bits.
    """
    for test, name in (
        (stat.S_ISREG, "a regular file"),
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISLNK, "a symbolic link"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def require_regular_file(path: str | Path, what: str) -> Path:
    """Refuse ``path`` unless it is a regular file (a symbolic link to one is followed).

    Parameters
    ----------
    path
        The file to be read.
    what
        How the message names it (``"--input"``, ``"SSP file"``...).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ScenarioError
        The file does not exist, or is a directory, a FIFO, a device or a socket (reading a
        FIFO or a terminal would block; a device may never end).
    """
    path = Path(path)
    try:
        st = os.stat(path)
    except OSError as e:
        raise ScenarioError(f"{what} {path}: {e.strerror or e}") from None
    if not stat.S_ISREG(st.st_mode):
        raise ScenarioError(f"{what} {path}: is {file_kind(st.st_mode)}; allowed: a regular file")
    return path


def open_regular(path: str | Path, what: str) -> BinaryIO:
    """Open a regular file for reading (binary) without ever blocking.

    The file is checked with :func:`require_regular_file`, then opened with ``O_NONBLOCK`` (a
    FIFO put in its place in between opens at once instead of waiting for a writer) and
    checked again on the open descriptor, which is what is read.

    Raises
    ------
    ScenarioError
        As :func:`require_regular_file`, or the file cannot be opened.
    """
    require_regular_file(path, what)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as e:
        raise ScenarioError(f"{what} {path}: {e.strerror or e}") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise ScenarioError(f"{what} {path}: is {file_kind(st.st_mode)}; allowed: a regular file")
    os.set_blocking(fd, True)  # a regular file: reads never block anyway; clear the flag
    return os.fdopen(fd, "rb")


def _normalised(name: str) -> str:
    """The file an entry name would be on a case-insensitive file system, or after a tool
    that treats ``\\`` as a separator and resolves ``.`` and ``..``."""
    text = unicodedata.normalize("NFC", name.replace("\\", "/"))
    return posixpath.normpath(text).casefold()


def check_zip(
    path: str | Path,
    z: zipfile.ZipFile,
    kind: str,
    required: str | None = None,
    where: str | Path | None = None,
    size: int | None = None,
) -> int:
    """Refuse an archive that extraction would get wrong without a word, from its directory
    alone (nothing is unpacked).

    Parameters
    ----------
    path
        The archive (for messages and its size).
    z
        The archive, open.
    kind
        ``"SSP"`` or ``"FMU"`` (for messages).
    required
        The entry the archive must hold once (``SystemStructure.ssd``,
        ``modelDescription.xml``), or None.
    where
        The directory it would be unpacked into (its free space is compared); None: not
        compared.
    size
        The archive's size in bytes; None: ``path``'s.

    Returns
    -------
    int
        The total uncompressed size in bytes.

    Raises
    ------
    ScenarioError
        Without the required entry; an entry name given twice, or two names that are the same
        file once normalised (``a.xml`` and ``A.xml``, ``x/../a.xml``: one would replace the
        other); an absolute name or one leading out with ``..``; more than
        :data:`MAX_EXPANSION` x max(size, 1 MiB) bytes unpacked, or more than the free space.
    """
    infos = z.infolist()
    names = [i.filename for i in infos]
    if required is not None and required not in names:
        raise ScenarioError(f"{path}: not an {kind} archive (no {required} inside)")
    twice = repeated(names)
    if twice:
        raise ScenarioError(
            f"{path}: the archive holds {', '.join(twice)} more than once; "
            f"allowed: each entry once (one {kind})"
        )
    seen: dict[str, str] = {}
    for name in names:
        norm = _normalised(name)
        parts = name.replace("\\", "/").split("/")
        if name.startswith(("/", "\\")) or ".." in parts or (len(name) > 1 and name[1] == ":"):
            raise ScenarioError(
                f"{path}: entry {name!r} points outside the archive; allowed: "
                f"relative names inside it"
            )
        if norm in seen and not name.endswith("/"):
            raise ScenarioError(
                f"{path}: entries {seen[norm]!r} and {name!r} are the same file "
                f"once case and separators are normalised (one would replace "
                f"the other); allowed: distinct names (one {kind})"
            )
        seen.setdefault(norm, name)
    total = sum(i.file_size for i in infos)
    if size is None:
        size = os.stat(path).st_size
    limit = MAX_EXPANSION * max(size, 1 << 20)
    free = None
    if where is not None:
        try:
            free = shutil.disk_usage(where).free
        except OSError:
            free = None
    if total > limit or (free is not None and total > free):
        room = f"; free in {where}: {free}" if free is not None else ""
        raise ScenarioError(
            f"{path}: the {kind} unpacks to {total} bytes from {size}{room}; "
            f"allowed: at most {MAX_EXPANSION}x the archive's size (at least "
            f"{MAX_EXPANSION} MiB), within the free space"
        )
    return total


def check_path_name(value: str, what: str) -> str:
    """Refuse a name that becomes part of a path unless it is one plain path component.

    Parameters
    ----------
    value
        The name (a study's name, an instance, a case label, a system name).
    what
        How the message names the field (``"study.name"``).

    Raises
    ------
    ScenarioError
        Empty, absolute, holding ``/`` or ``\\``, ``.`` or ``..``, or a NUL character: it would
        write outside the directory it is meant for (or fail there).
    """
    text = str(value)
    bad = None
    if not text.strip():
        bad = "empty"
    elif text.startswith(("/", "\\")) or Path(text).is_absolute():
        bad = "an absolute path"
    elif "/" in text or "\\" in text:
        bad = "holds a path separator"
    elif text in (".", ".."):
        bad = "a directory reference"
    elif "\0" in text:
        bad = "holds a NUL character"
    if bad is not None:
        raise ScenarioError(
            f"{what} = {text!r}: {bad}; allowed: a plain name without '/', "
            f"'\\' or '..' (it becomes a file or directory name)"
        )
    return text


def check_output_file(path: str | Path, what: str) -> Path:
    """Refuse to write over ``path`` if it exists and is not a regular file.

    Parameters
    ----------
    path
        The file about to be written or replaced.
    what
        How the message names it (``"--output"``).

    Raises
    ------
    ScenarioError
        ``path`` is a FIFO, a device, a socket, a directory or a symbolic link (writing would
        block, write into a device, or replace what the link points to or the link itself);
        the path is left as it was.
    """
    path = Path(path)
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return path
    except OSError as e:
        raise ScenarioError(f"{what} {path}: {e.strerror or e}") from None
    if not stat.S_ISREG(st.st_mode):
        hint = (
            " (give the path it points to, if that is what you mean)"
            if stat.S_ISLNK(st.st_mode)
            else ""
        )
        raise ScenarioError(
            f"{what} {path}: exists and is {file_kind(st.st_mode)}; allowed: "
            f"a regular file (replaced) or a new path{hint}; left as it is"
        )
    return path


def registered_hooks() -> dict[str, str]:
    """The hooks installed packages register (entry-point group :data:`HOOK_GROUP`).

    Returns
    -------
    dict
        ``{"module:function": entry-point name}``.
    """
    from importlib.metadata import entry_points

    try:
        eps = entry_points(group=HOOK_GROUP)
    except Exception:  # noqa: BLE001 - a broken installed distribution: nothing registered
        return {}
    return {ep.value.replace(" ", ""): ep.name for ep in eps}
