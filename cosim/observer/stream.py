"""Results written as the run goes: the recorder keeps one chunk of rows in memory and hands
each full chunk to its sinks, so memory stays bounded whatever the duration.

Sinks (any object with ``write(times, values)`` and ``close()``):

* :class:`CsvSink` -- ``results.csv``, the same bytes as :func:`cosim.observer.results.write_csv`;
* :class:`InstanceCsvSink` -- one CSV per instance, ``<instance>.csv``, ``Time`` first, then
  the instance's variables by their own names (as OSP's cosim-cli writes them);
* :class:`ParquetSink` -- ``results.parquet`` (pyarrow), one row group per chunk, the same
  columns as the CSV.

The CSV and Parquet sinks hand the rows as raw float64 to a child process that writes the
file on another core (:class:`_ChildSink`, :mod:`cosim.observer.writer_io`).

:func:`write_units` writes the sidecar ``units.json`` (column -> unit, from the
modelDescriptions). ``cosim.algorithm.execution.run(..., sinks=[...])`` streams; without sinks, the run
keeps every row (the :class:`RunResult` arrays).
"""

from __future__ import annotations

import atexit
import glob
import json
import os
import time as _time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .recorder import Recorder

if TYPE_CHECKING:
    import subprocess

    from .results import WriteError

__all__ = [
    "StreamingRecorder",
    "CsvSink",
    "InstanceCsvSink",
    "ParquetSink",
    "make_sinks",
    "write_units",
    "load_rows",
    "units_of",
    "CHUNK_ROWS",
    "FORMATS",
    "partial_path",
    "keep_partials",
    "trim_last_line",
    "take_reserve",
    "release_reserve",
    "salvage",
    "PARTIAL_NAMES",
    "RESERVE_BYTES",
    "RESERVE_FILE",
    "StreamedRows",
    "READ_ROWS",
    "RESULT_FILES",
    "FLUSH_SECONDS",
]

CHUNK_ROWS = 1024
"""rows kept in memory between two writes, unless the sinks ask for fewer (``chunk_rows``)"""
FLUSH_SECONDS = 1.0
"""wall time [s] after which the rows recorded are handed to the sinks even if the chunk is
not full (a slow or paced run): what a killed run can lose is at most this, or one chunk"""
FORMATS = ("csv", "parquet")


class StreamingRecorder(Recorder):
    """A :class:`Recorder` whose rows go to ``sinks`` every ``chunk`` rows. ``rows`` counts
    the rows of the current chunk (what a :class:`~cosim.fmi.status.Stop` keeps), ``written``
    those handed to the sinks; :meth:`result` flushes, closes the sinks and returns no rows.

    A sink that cannot write (its writer died, a full disk) stops the run at the record point
    where it is found (a :class:`~cosim.fmi.status.Stop`, status ``"error"``: the FMUs are
    then terminated and freed as after any failure); the error is kept in ``write_error``
    (a :class:`~cosim.observer.results.WriteError`) and no further row is written."""

    def __init__(self, names, stop_condition=None, sinks=(), chunk: int | None = None):
        super().__init__(names, stop_condition)
        self.sinks = list(sinks)
        if chunk is None:  # the smallest chunk a sink asks for (the CSV writer: short tail)
            chunk = min([getattr(k, "chunk_rows", CHUNK_ROWS) for k in self.sinks] or [CHUNK_ROWS])
        self.chunk = max(1, int(chunk))
        self.written = 0
        self.write_error: WriteError | None = None
        self._closed = False
        self._flushed_at = _time.monotonic()

    def allocate(self, n_rows: int) -> None:
        super().allocate(min(n_rows, self.chunk))
        base_record = self.record
        cap = len(self.times)
        self._flushed_at = _time.monotonic()

        def record(t: float) -> None:
            rows = self.rows
            # the clock read every 16 rows only: a full chunk, or FLUSH_SECONDS gone by
            if rows == cap or (rows & 15 == 0 and rows and self.flush_due()):
                self.flush()
            base_record(t)

        # the closure replaces the method (not a method that calls it): the loop calls it at
        # every base step
        self.record = record  # type: ignore[method-assign]

    def flush_due(self) -> bool:
        """:data:`FLUSH_SECONDS` have gone by since the last write (the C loop asks between
        its calls, the Python loops every 16 rows)."""
        return _time.monotonic() - self._flushed_at >= FLUSH_SECONDS

    def flush(self) -> None:
        from ..fmi.status import ERROR, Stop
        from .results import WriteError

        n = self.rows
        if n and self.write_error is None:
            t, v = self.times[:n], self.values[:n]
            try:
                for sink in self.sinks:
                    sink.write(t, v)
            except WriteError as e:
                self.write_error = e
                raise Stop(ERROR, None, f"stopped: {e}") from None
            self.written += n
            self.rows = 0
        self._flushed_at = _time.monotonic()

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        from ..fmi.status import Stop
        from .results import WriteError

        if not self._closed:
            self._closed = True
            try:
                self.flush()
            except Stop:
                pass  # the error is in write_error
            finally:
                for sink in self.sinks:
                    try:
                        if self.write_error is not None:  # no file is complete: none renamed
                            getattr(sink, "abandon", sink.close)()
                        else:
                            sink.close()
                    except WriteError as e:  # found at the end (the last chunk, the close)
                        if self.write_error is None:
                            self.write_error = e
        return np.zeros(0), np.zeros((0, len(self.names)))


def _widen_pipe(fd: int) -> None:
    """Let the pipe to a writer hold up to 1 MiB (Linux; the default 64 kB is less than one
    chunk): the first chunks then wait in the pipe while the writer starts and imports what it
    needs, instead of blocking the run."""
    try:
        import fcntl

        limit = int(Path("/proc/sys/fs/pipe-max-size").read_text())
        fcntl.fcntl(fd, fcntl.F_SETPIPE_SZ, min(limit, 1 << 20))
    except (ImportError, AttributeError, OSError, ValueError):
        pass  # another system: the default pipe


#: writer processes that reported ``ok`` and are still exiting (an exit takes about a ms,
#: which a run's close need not wait for): reaped when the next writer starts, and at exit
_EXITING: list = []


def _reap(wait: bool = False) -> None:
    for proc in list(_EXITING):
        if (proc.wait() if wait else proc.poll()) is not None:
            _EXITING.remove(proc)
            proc.stdout.close()


atexit.register(_reap, True)


def partial_path(path: str | Path) -> Path:
    """Where a streamed file is written until it is complete: ``results.partial.csv`` for
    ``results.csv`` (renamed at the end). A run killed, or whose writer failed, leaves its
    rows there, under a name that says they are not the whole run."""
    path = Path(path)
    return path.with_name(f"{path.stem}.partial{path.suffix}")


class _ChildSink:
    """Rows handed as raw float64 to a writer child process (:mod:`cosim.observer.writer_io`)
    that turns them into the file on another core while the run goes on; the file is written
    to :func:`partial_path` and renamed by the child at the end. An error of the child
    (reported when the sink is closed, or when the pipe breaks) is raised as a
    :class:`~cosim.observer.results.WriteError` naming the partial file, which keeps the rows written
    before the error."""

    #: the child: a script of this directory, and whether it starts without site (-S)
    script = ""
    bare = True
    what = ""
    proc: subprocess.Popen[bytes] | None
    """the writer process (None once closed)"""

    def _args(self) -> list[str]:
        """The writer's arguments after TMP, FINAL and NCOLS."""
        return []

    def _start(self, path: str | Path, ncols: int) -> None:
        import subprocess
        import sys

        self.path = Path(path)
        self.tmp = partial_path(self.path)
        self.ncols = ncols
        writer = Path(__file__).with_name(self.script)
        _reap()
        proc = subprocess.Popen(
            [
                sys.executable,
                *(["-S"] if self.bare else []),
                str(writer),
                str(self.tmp),
                str(self.path),
                str(self.ncols),
                *self._args(),
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
        )
        # both pipes asked for (PIPE), so neither is None
        assert proc.stdin is not None and proc.stdout is not None
        self.proc, self._stdin, self._stdout = proc, proc.stdin, proc.stdout
        _widen_pipe(proc.stdin.fileno())

    def _send(self, data: bytes | memoryview) -> None:
        try:
            self._stdin.write(data)
        except BrokenPipeError:
            self.close()  # raises the writer's error

    def write(self, times, values) -> None:
        import struct

        from .results import rows_with_time

        block = rows_with_time(times, values)
        self._send(struct.pack("<I", len(times)))
        self._send(block.data)  # no copy: the pipe reads the array's memory

    def abandon(self) -> None:
        """End the file under its partial name (another sink could not write: the rows are
        not the whole run): the writer sees its pipe close without the end mark, ends the
        file as after a killed run, and is waited for."""
        if self.proc is None:
            return
        proc, self.proc = self.proc, None
        try:
            self._stdin.close()
        except OSError:
            pass
        self._stdout.read()
        proc.wait()
        self._stdout.close()

    def close(self) -> None:
        import struct

        from .results import WriteError

        if self.proc is None:
            return
        proc, self.proc = self.proc, None
        try:
            self._stdin.write(struct.pack("<I", 0))
            self._stdin.close()
        except (BrokenPipeError, OSError):
            pass
        line = self._stdout.readline()
        if line == b"ok\n":  # the file is complete and renamed: the writer's exit is not waited for
            _EXITING.append(proc)
            return
        out = (line + self._stdout.read()).decode("utf-8", "replace").strip()
        proc.wait()
        if proc.returncode != 0 or out != "ok":
            # the partial file stays: the rows written before the error are the run's
            raise WriteError(
                self.tmp,
                OSError(
                    out.removeprefix("error ")
                    or f"the {self.what} writer exited with {proc.returncode}"
                ),
            )


class CsvSink(_ChildSink):
    """``results.csv`` written chunk by chunk (the bytes of :func:`cosim.observer.results.write_csv`);
    written to ``results.partial.csv`` and renamed on close. The header is written here; the
    rows are formatted by a child process (:mod:`cosim.observer.csv_writer`) that gets them as raw
    float64 and turns them into text on another core while the run goes on."""

    #: rows per chunk: the writer formats the last chunk after the run, so a short one
    chunk_rows = 256
    script, bare, what = "csv_writer.py", True, "CSV"

    def __init__(self, path: str | Path, names: list[str]):
        with open(partial_path(path), "w", newline="\n", encoding="utf-8") as f:
            f.write(",".join(["time", *names]) + "\n")
        self._start(path, len(names) + 1)

    def _args(self) -> list[str]:
        from .float_text import library_path

        lib = library_path()
        return [] if lib is None else [lib]


class InstanceCsvSink:
    """One CSV per instance in ``directory``: ``<instance>.csv``, columns ``Time`` and the
    instance's recorded variables (their names without the instance); written to
    ``<instance>.partial.csv`` (each chunk handed to the system at once) and renamed on
    close, as the results file is. A failed write is a :class:`~cosim.observer.results.WriteError`
    naming the file."""

    def __init__(self, directory: str | Path, names: list[str]):
        from .float_text import row_formatter

        self.directory = Path(directory)
        groups: dict[str, list[int]] = {}
        for k, n in enumerate(names):
            groups.setdefault(n.partition(".")[0], []).append(k)
        self.files, self.paths = [], []
        for inst, cols in groups.items():
            path = self.directory / f"{inst}.csv"
            f = open(partial_path(path), "wb")
            f.write(
                (",".join(["Time", *[names[k].partition(".")[2] for k in cols]]) + "\n").encode()
            )
            self.files.append((f, np.array(cols, dtype=np.intp), row_formatter(len(cols) + 1)))
            self.paths.append(path)

    def write(self, times, values) -> None:
        from .results import WriteError, rows_with_time

        for f, cols, rows in self.files:
            try:
                for a in range(0, len(times), 256):
                    tl = times[a : a + 256]
                    f.write(rows.rows(rows_with_time(tl, values[a : a + 256, cols]), len(tl)))
                f.flush()  # the lines stay if the run is killed
            except OSError as e:
                raise WriteError(f.name, e) from None

    def close(self) -> None:
        """Close the files and give them their names: the run's rows are complete."""
        from .results import WriteError

        self.abandon()
        for path in self.paths:
            try:
                os.replace(partial_path(path), path)
            except OSError as e:
                raise WriteError(path, e) from None

    def abandon(self) -> None:
        """Close the files under their partial names (the run could not write all its rows)."""
        for f, _, _ in self.files:
            if not f.closed:
                try:
                    f.close()
                except OSError:
                    pass


class ParquetSink(_ChildSink):
    """``results.parquet``: columns ``time`` and ``instance.variable`` (float64), one row
    group per chunk; encoded by a child process (:mod:`cosim.observer.parquet_writer`, which
    imports pyarrow: the run does not) from the raw float64 rows, as the CSV writer gets them;
    written to ``results.partial.parquet`` and renamed on close."""

    script, bare, what = "parquet_writer.py", False, "Parquet"

    def __init__(self, path: str | Path, names: list[str]):
        import json
        import struct

        self._start(path, len(names) + 1)
        header = json.dumps(["time", *names]).encode("utf-8")
        self._send(struct.pack("<I", len(header)) + header)


def make_sinks(
    output_dir: str | Path, names: list[str], fmt: str = "csv", per_instance: bool = False
) -> list:
    """The sinks of ``cosim run``: ``results.csv`` or ``results.parquet``, plus one CSV per
    instance with ``per_instance``."""
    out = Path(output_dir)
    if fmt not in FORMATS:
        raise ValueError(f"format {fmt!r}: expected one of {', '.join(FORMATS)}")
    sinks: list[_ChildSink | InstanceCsvSink] = [
        CsvSink(out / "results.csv", names)
        if fmt == "csv"
        else ParquetSink(out / "results.parquet", names)
    ]
    if per_instance:
        sinks.append(InstanceCsvSink(out, names))
    return sinks


#: the streamed files' partial names (:func:`partial_path`) a killed run may leave
PARTIAL_NAMES = ("results.partial.csv", "results.partial.parquet")
#: space kept back in the output directory while the rows stream [bytes]: freed when a write
#: fails, so that a full disk still takes metrics.json, units.json and fmu_messages.log
RESERVE_BYTES = 1 << 20
RESERVE_FILE = ".cosim.reserve"


def keep_partials(output_dir: str | Path) -> list[tuple[Path, Path, int]]:
    """Move the partial files an earlier run left in ``output_dir`` (it was killed, or a
    writer failed: ``results.partial.csv``, ``results.partial.parquet``,
    ``<instance>.partial.csv``) out of this run's way: ``X.partial.csv`` becomes ``X.partial-N.csv``, N one more than any
    ``X.partial-K.*``'s already there (so the numbers follow the runs), never replacing a
    file; a CSV loses an incomplete last line (:func:`trim_last_line`). Returns
    ``[(old, new, bytes trimmed), ...]``."""
    out = Path(output_dir)
    moved = []
    for old in sorted([*out.glob("*.partial.csv"), *out.glob("*.partial.parquet")]):
        if not old.is_file() or old.is_symlink():
            continue
        stem = old.name[: -len(".partial" + old.suffix)]
        taken = 0
        for p in out.glob(f"{glob.escape(stem)}.partial-*.*"):
            number = p.name[len(stem + ".partial-") :].partition(".")[0]
            if number.isdigit():
                taken = max(taken, int(number))
        new = out / f"{stem}.partial-{taken + 1}{old.suffix}"
        try:
            os.link(old, new)  # fails if `new` exists: nothing is replaced
            os.unlink(old)
        except OSError:  # taken meanwhile, or a directory this run cannot write (refused)
            continue
        moved.append((old, new, trim_last_line(new) if new.suffix == ".csv" else 0))
    return moved


def trim_last_line(path: str | Path) -> int:
    """Remove a CSV's incomplete last line (its writer killed while writing it: a number cut
    short reads as another number), reading only the file's tail. Returns the bytes
    removed (0: the file ends with a complete line, or cannot be changed)."""
    try:
        with open(path, "r+b") as f:
            size = f.seek(0, os.SEEK_END)
            pos = size
            while pos > 0:
                start = max(0, pos - (1 << 16))
                f.seek(start)
                k = f.read(pos - start).rfind(b"\n")
                if k >= 0:
                    end = start + k + 1
                    break
                pos = start
            else:
                end = 0
            if end < size:
                f.truncate(end)
            return size - end
    except OSError:
        return 0


def take_reserve(output_dir: str | Path) -> None:
    """Write :data:`RESERVE_BYTES` to ``output_dir/.cosim.reserve`` (a stale one replaced)."""
    with open(Path(output_dir) / RESERVE_FILE, "wb") as f:
        f.write(bytes(RESERVE_BYTES))


def release_reserve(output_dir: str | Path) -> None:
    """Remove the reserve (its space free again); nothing if there is none."""
    try:
        os.unlink(Path(output_dir) / RESERVE_FILE)
    except FileNotFoundError:
        pass


def salvage(path: str | Path) -> int | None:
    """The rows a partial file holds after its writer stopped, made readable: a CSV loses an
    incomplete last line (a number cut short would read as another number), in one pass of
    1 MiB blocks; a Parquet file is read for its footer. Returns the data rows, or None when
    the file is gone or cannot be read (a Parquet file without its footer: the writer was
    killed before it could write it)."""
    path = Path(path)
    if path.suffix == ".parquet":
        try:
            import pyarrow.parquet as pq

            return int(pq.ParquetFile(path).metadata.num_rows)
        except Exception:  # noqa: BLE001 - no footer, no pyarrow: not readable
            return None
    try:
        with open(path, "r+b") as f:
            lines, last, block = 0, -1, 1 << 20
            pos = 0
            while True:
                data = f.read(block)
                if not data:
                    break
                k = data.rfind(b"\n")
                if k >= 0:
                    lines += data.count(b"\n")
                    last = pos + k
                pos += len(data)
            if last + 1 < pos:
                f.truncate(last + 1)
    except OSError:
        return None
    return max(lines - 1, 0)  # the header


#: rows per chunk when a streamed file is read back (about 1.2 MB for the paper's 36 columns)
READ_ROWS = 4096


class StreamedRows:
    """The rows of a streamed run's file (``results.csv`` or ``results.parquet``), read back
    a chunk at a time: what the post-processing reads instead of holding the run in memory.

    Parameters
    ----------
    path : str or Path
        The file.
    names : list of str
        The recorded columns (without ``time``), in the run's order.
    """

    def __init__(self, path: str | Path, names: list[str]):
        self.path, self.names = Path(path), list(names)

    def chunks(self, columns=None, rows: int = READ_ROWS):
        """``(time, {column: values})`` per chunk of at most ``rows`` rows (float64 arrays),
        in file order; ``columns``: the columns wanted (default: all recorded)."""
        columns = list(self.names if columns is None else columns)
        if self.path.suffix == ".parquet":
            import pyarrow.parquet as pq

            f = pq.ParquetFile(self.path)
            for batch in f.iter_batches(batch_size=rows, columns=["time", *columns]):
                data = {n: batch.column(n).to_numpy() for n in batch.schema.names}
                yield data["time"], {c: data[c] for c in columns}
            return
        import itertools

        with open(self.path, newline="", encoding="utf-8") as f:
            header = f.readline().rstrip("\r\n").split(",")
            index = [header.index(c) for c in ["time", *columns]]
            while True:
                lines = list(itertools.islice(f, rows))
                if not lines:
                    return
                # float() of the wanted fields only, as cosim.observer.results.read_csv reads them (the
                # exact value of each repr)
                split = [ln.split(",") for ln in lines if ln.strip()]
                block = np.array(
                    [[float(p[k]) for k in index] for p in split], dtype=float
                ).reshape(-1, len(index))
                yield block[:, 0], {c: block[:, j + 1] for j, c in enumerate(columns)}

    def load(self) -> tuple[np.ndarray, np.ndarray]:
        """Every row: ``(time, values)`` (for a hook that takes the whole run)."""
        ts, vs = [], []
        for t, cols in self.chunks():
            ts.append(t)
            vs.append(
                np.column_stack([cols[n] for n in self.names])
                if self.names
                else np.zeros((len(t), 0))
            )
        if not ts:
            return np.zeros(0), np.zeros((0, len(self.names)))
        return np.concatenate(ts), np.concatenate(vs)

    def decimated(self, max_rows: int) -> tuple[np.ndarray, np.ndarray]:
        """At most about ``max_rows`` rows, evenly strided (the first and the last row kept),
        in one pass: what a figure needs of a long run. The stride is found from the file's
        size (CSV) or its footer (Parquet) without reading the rows twice."""
        n = self._count()
        step = max(1, -(-n // max(1, max_rows)))
        ts, vs, seen = [], [], 0
        last = None
        for t, cols in self.chunks():
            v = (
                np.column_stack([cols[c] for c in self.names])
                if self.names
                else np.zeros((len(t), 0))
            )
            first = (-seen) % step  # the rows of this chunk on the stride
            # copies: a strided view would keep the whole chunk it is cut from alive
            ts.append(t[first::step].copy())
            vs.append(v[first::step].copy())
            seen += len(t)
            last = (t[-1:].copy(), v[-1:].copy(), (seen - 1) % step == 0)
        if last is not None and not last[2]:
            ts.append(last[0])
            vs.append(last[1])
        if not ts:
            return np.zeros(0), np.zeros((0, len(self.names)))
        return np.concatenate(ts), np.concatenate(vs)

    def _count(self) -> int:
        """The rows of the file (Parquet: its footer; CSV: its lines, counted in 1 MiB
        blocks)."""
        if self.path.suffix == ".parquet":
            import pyarrow.parquet as pq

            return int(pq.ParquetFile(self.path).metadata.num_rows)
        lines = 0
        with open(self.path, "rb") as f:
            while block := f.read(1 << 20):
                lines += block.count(b"\n")
        return max(lines - 1, 0)


def load_rows(result, output_dir: str | Path, fmt: str = "csv") -> None:
    """Read a streamed run's rows back into ``result.time``/``result.values`` (for the
    post-processing hooks that take the whole run in memory)."""
    rows = StreamedRows(Path(output_dir) / RESULT_FILES[fmt], result.names)
    result.time, result.values = rows.load()


#: the streamed results file of each format
RESULT_FILES = {"csv": "results.csv", "parquet": "results.parquet"}


def units_of(s, names: list[str]) -> dict[str, str]:
    """column -> unit (``""`` when the FMU gives none), from the modelDescriptions."""
    out = {"time": "s"}
    for n in names:
        inst, _, var = n.partition(".")
        md = s._models.get(inst)
        unit = ""
        if md is not None:
            v = next((x for x in md.modelVariables if x.name == var), None)
            if v is not None:
                unit = getattr(v, "unit", None) or ""
                if not unit and getattr(v, "declaredType", None) is not None:
                    unit = getattr(v.declaredType, "unit", None) or ""
        out[n] = unit
    return out


def write_units(path: str | Path, s, names: list[str]) -> Path:
    """The sidecar ``units.json``: ``{"time": "s", "plant.x": "m", ...}``."""
    path = Path(path)
    path.write_text(json.dumps(units_of(s, names), indent=2) + "\n", encoding="utf-8")
    return path
