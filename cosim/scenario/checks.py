"""Checks made before any FMU is loaded and before anything is written (docs/master.md,
"Refused before any work"): the time grid's resolution, the size of the results, the output
directory. Each raises :class:`~cosim.scenario.ScenarioError` with a one-line message naming
the field, the value and what is allowed.
"""

from __future__ import annotations

import math
import os
import shutil
import stat
from pathlib import Path

from .. import config
from . import Scenario, ScenarioError

__all__ = [
    "MIN_STEP_ULPS",
    "MAX_RESULT_BYTES",
    "CSV_BYTES_PER_VALUE",
    "check_time_resolution",
    "output_dir_argument",
    "check_result_size",
    "check_output_dir",
    "RUN_OUTPUT_FILES",
    "check_output_files",
    "preflight",
]

MIN_STEP_ULPS = 1000
"""the base step must be at least this many floating-point spacings (ulp) of the largest of
|start_time| and |stop_time|: below it, t0 + n * h no longer advances in distinct steps"""

MAX_RESULT_BYTES = None
"""the bound on the recorded rows in memory (8 bytes per value); None: half the machine's
physical memory (or ``$COSIM_MAX_RESULT_BYTES``)"""

CSV_BYTES_PER_VALUE = 24
"""an upper estimate of one number in results.csv (repr of a float and a comma)"""


def check_time_resolution(s: Scenario) -> None:
    t = max(abs(s.start_time), abs(s.stop_time))
    ulp = math.ulp(t) if t else 0.0
    if s.base_step < MIN_STEP_ULPS * ulp:
        raise ScenarioError(
            f"simulation.base_step = {s.base_step!r} s: below the resolution of the time "
            f"{t!r} s (floating-point spacing {ulp!r} s); allowed >= "
            f"{MIN_STEP_ULPS * ulp!r} s, or start nearer 0"
        )


def _memory_bound() -> float:
    env = config.value("COSIM_MAX_RESULT_BYTES")
    if env:
        try:
            value = float(env)
        except ValueError:
            value = math.nan
        if not value > 0:
            raise ScenarioError(
                f"COSIM_MAX_RESULT_BYTES={env!r}: allowed: a positive number of bytes"
            )
        return value
    if MAX_RESULT_BYTES is not None:
        return MAX_RESULT_BYTES
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") / 2
    except (ValueError, OSError, AttributeError):
        return 8 * 2**30


def _size(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if n < 1000 or unit == "PB":
            return f"{n:.3g} {unit}"
        n /= 1000
    return f"{n:.3g} PB"  # pragma: no cover


def check_result_size(
    s: Scenario, out: Path | None = None, streamed: bool = False
) -> tuple[int, int]:
    """Rows x columns of the results: refused if they cannot fit in memory (not with
    ``streamed``: a streamed run holds one chunk) or, with ``out``, on the disk of the
    output directory. Returns (rows, columns)."""
    rows = s.n_steps // s.record_multiple + 1
    cols = len(s.record) + 1
    in_memory = 8.0 * rows * cols
    hint = (
        "record less often (simulation.record_interval), record fewer variables, or shorten the run"
    )
    bound = _memory_bound()
    if in_memory > bound and not streamed:
        raise ScenarioError(
            f"results of {rows} rows x {cols} columns need {_size(in_memory)} of memory; "
            f"allowed {_size(bound)}: {hint}"
        )
    if out is not None:
        on_disk = CSV_BYTES_PER_VALUE * rows * cols
        probe = Path(out)
        while not probe.exists() and probe != probe.parent:
            probe = probe.parent
        try:
            free = shutil.disk_usage(probe).free
        except OSError:
            free = None
        if free is not None and on_disk > free:
            raise ScenarioError(
                f"results of {rows} rows x {cols} columns need about {_size(on_disk)} in "
                f"results.csv; {probe} has {_size(free)} free: {hint}"
            )
    return rows, cols


def output_dir_argument(value: str, option: str = "--output-dir") -> Path:
    """The directory an option names; ScenarioError for an empty one (``Path("")`` would be
    the current directory without a word)."""
    if not str(value).strip():
        raise ScenarioError(
            f'{option} {value!r}: empty; allowed: a directory path ("." for the current directory)'
        )
    return Path(value)


def check_output_dir(out: Path, option: str = "--output-dir") -> None:
    """Refuse an output path that is a file, or whose nearest existing ancestor is not a
    writable directory. Writes nothing."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        from .datafiles import file_kind

        mode = os.stat(out).st_mode
        kind = "a file" if stat.S_ISREG(mode) else file_kind(mode)  # a FIFO, a device
        raise ScenarioError(
            f"{option}: output directory {out} is not writable: it is {kind}; "
            f"allowed: a directory or a path that does not exist yet"
        )
    probe = out
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise ScenarioError(
            f"{option}: output directory {out} is not writable: {probe} is a file, not a directory"
        )
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ScenarioError(
            f"{option}: output directory {out} is not writable: {probe}: permission denied"
        )


#: the files a run writes in its output directory, besides its figures (``<instance>.csv``
#: with ``--csv-per-instance``)
RUN_OUTPUT_FILES = (
    "results.csv",
    "results.parquet",
    "units.json",
    "fmu_messages.log",
    "metrics.json",
    "results.partial.csv",
    "results.partial.parquet",
)


def check_output_files(out: Path, names, option: str = "--output-dir") -> None:
    """Refuse an output directory in which one of the files ``names`` exists and is not a
    regular file (a FIFO would block the writer, a device would be written into, a symbolic
    link followed or replaced): :func:`cosim.scenario.datafiles.check_output_file`. Writes nothing.

    Parameters
    ----------
    out
        The output directory (need not exist).
    names
        The file names about to be written there.
    option
        How the message names the directory."""
    from .datafiles import check_output_file

    out = Path(out)
    if not out.is_dir():
        return
    for name in names:
        check_output_file(out / name, f"{option} {out}: output file")


def preflight(s: Scenario, out: Path | None = None, streamed: bool = False) -> None:
    """Every check above, in order (``streamed``: see :func:`check_result_size`)."""
    check_time_resolution(s)
    if out is not None:
        check_output_dir(out)
        check_output_files(
            out,
            RUN_OUTPUT_FILES
            + tuple(f"{name}{part}.csv" for name in s.fmus for part in ("", ".partial")),
        )
    check_result_size(s, out, streamed)
