"""Inputs from a CSV file for ``cosim run MODEL.fmu --input FILE.csv``: the file becomes a
small source FMU (pythonfmu) whose outputs are its columns, linearly interpolated in time and
held after the last row, connected to the model's inputs of the same names.

The CSV: a header ``time,NAME,...`` (NAME an input of the model, or ``INSTANCE.NAME``), then
rows of numbers with increasing times, as ``fmpy simulate --input-file`` reads them.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import tempfile
from pathlib import Path
from typing import cast

from ..scenario.datafiles import open_regular
from ..scenario.limits import csv_number
from ..scenario.schema import ScenarioError, repeated

__all__ = ["read_input_csv", "build_source_fmu", "SOURCE_INSTANCE"]

SOURCE_INSTANCE = "csv_input"

_TEMPLATE = """\
from pythonfmu import Fmi2Causality, Fmi2Slave, Real

TIME = {time!r}
COLUMNS = {columns!r}


def _at(t, values):
    if t <= TIME[0]:
        return values[0]
    if t >= TIME[-1]:
        return values[-1]
    lo, hi = 0, len(TIME) - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if TIME[mid] <= t:
            lo = mid
        else:
            hi = mid
    w = (t - TIME[lo]) / (TIME[hi] - TIME[lo])
    return values[lo] + w * (values[hi] - values[lo])


class {cls}(Fmi2Slave):
    description = "inputs read from a CSV file (cosim run MODEL.fmu --input FILE.csv)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._t = TIME[0]
        for k, (name, values) in enumerate(COLUMNS):
            setattr(self, "c%d" % k, values[0])
            self.register_variable(Real("c%d" % k, causality=Fmi2Causality.output,
                                        description=name))

    def _update(self, t):
        for k, (name, values) in enumerate(COLUMNS):
            setattr(self, "c%d" % k, _at(t, values))

    def exit_initialization_mode(self):
        self._update(TIME[0] if self._t is None else self._t)

    def setup_experiment(self, start_time, stop_time, tolerance):
        self._t = start_time
        self._update(start_time)  # the initial outputs, read in initialization mode

    def do_step(self, current_time, step_size):
        self._update(current_time + step_size)
        return True
"""


def _bounded_lines(f, path: Path):
    """The file's lines, each refused (ScenarioError naming the line and the limit) past
    :data:`~cosim.scenario.limits.MAX_CSV_LINE_CHARS`: never more than that read into one string."""
    from ..scenario.limits import MAX_CSV_LINE_CHARS

    n = 0
    while True:
        line = f.readline(MAX_CSV_LINE_CHARS + 1)
        if not line:
            return
        n += 1
        if len(line.rstrip("\r\n")) > MAX_CSV_LINE_CHARS:
            raise ScenarioError(
                f"--input {path}: line {n}: longer than {MAX_CSV_LINE_CHARS} "
                f"characters; allowed: at most {MAX_CSV_LINE_CHARS} per line"
            )
        yield line


def _read_rows(f, path: Path) -> list[tuple[int, list[str]]]:
    """The non-empty rows of the CSV file ``f``, each with its line number (blank lines
    skipped are counted); a field past
    :data:`~cosim.scenario.limits.MAX_CSV_FIELD_CHARS` is refused naming its line (Python's csv reader
    would stop at 131072 with a bare csv.Error)."""
    from ..scenario.limits import MAX_CSV_FIELD_CHARS, MAX_CSV_LINE_CHARS

    reader = csv.reader(_bounded_lines(f, path))
    rows = []
    # csv's own limit (a process-wide setting) raised to the line's for this read, so that a
    # long field gets the message below; put back after
    previous = csv.field_size_limit(MAX_CSV_LINE_CHARS + 2)
    try:
        for r in reader:
            long = next((x for x in r if len(x) > MAX_CSV_FIELD_CHARS), None)
            if long is not None:
                raise ScenarioError(
                    f"--input {path}: line {reader.line_num}: a field of "
                    f"{len(long)} characters; allowed: at most "
                    f"{MAX_CSV_FIELD_CHARS}"
                )
            if r:
                rows.append((reader.line_num, r))
    except csv.Error as e:  # a quoted field never closed, a field past csv's own limit
        raise ScenarioError(
            f"--input {path}: line {reader.line_num}: not CSV ({e}); allowed: "
            f"fields of at most {MAX_CSV_FIELD_CHARS} characters, quotes "
            f"closed"
        ) from None
    finally:
        csv.field_size_limit(previous)
    return rows


def read_input_csv(path: str | Path, inputs: list[str]) -> tuple[list[float], list[tuple]]:
    """(times, [(input name, values), ...]); refuses (ScenarioError) a bad file."""
    path = Path(path)
    raw = open_regular(path, "--input")  # a FIFO or a device: refused, never waited on
    try:
        with io.TextIOWrapper(raw, newline="", encoding="utf-8-sig") as f:  # (a spreadsheet's BOM)
            numbered = _read_rows(f, path)
    except UnicodeDecodeError:
        raise ScenarioError(f"--input {path}: not UTF-8 text") from None
    except OSError as e:
        raise ScenarioError(f"--input {path}: {e.strerror or e}") from None
    rows = [r for _, r in numbered]
    if len(rows) < 2 or rows[0][0].strip() != "time":
        raise ScenarioError(
            f"--input {path}: expected a header 'time,NAME,...' and at least one row"
        )
    names = [n.strip().rpartition(".")[2] for n in rows[0][1:]]
    unknown = [n for n in names if n not in inputs]
    if unknown:
        raise ScenarioError(
            f"--input {path}: column {unknown[0]!r} is not an input of the "
            f"model; allowed: {', '.join(inputs) or 'none'}"
        )
    twice = repeated(names)
    if twice:
        raise ScenarioError(
            f"--input {path}: column {twice[0]!r} given twice; allowed: each input once"
        )
    header = ["time", *names]
    data: list[list[float]] = []
    lines = []
    for i, r in numbered[1:]:
        # numbers as CSV readers elsewhere read them (cosim.scenario.limits.csv_number): float() would
        # take "1_000", " 1 ", "infinity"
        values = [csv_number(x) for x in r]
        if None in values:
            k = values.index(None)
            column = header[k] if k < len(header) else f"column {k + 1}"
            raise ScenarioError(
                f"--input {path}: line {i}, {column}: {r[k]!r} is not a number; "
                f"allowed: finite decimal numbers such as 1, -0.5, "
                f"2.5e-3"
            )
        if len(values) != len(names) + 1:
            raise ScenarioError(
                f"--input {path}: line {i}: expected {len(names) + 1} finite numbers"
            )
        data.append(cast("list[float]", values))  # (no None: refused above)
        lines.append(i)
    time = [r[0] for r in data]
    if any(b <= a for a, b in zip(time, time[1:])):
        raise ScenarioError(f"--input {path}: the times must increase")
    _check_interpolation(path, header, data, lines)
    return time, [(n, [r[k + 1] for r in data]) for k, n in enumerate(names)]


def _check_interpolation(
    path: Path, header: list[str], data: list[list[float]], lines: list[int]
) -> None:
    """Refuse rows whose differences overflow (1.5e308 then -1.5e308): the source FMU
    interpolates ``v0 + w * (v1 - v0)``, which would turn finite data into inf or NaN."""
    for j in range(1, len(data)):
        for k, (a, b) in enumerate(zip(data[j - 1], data[j])):
            if not math.isfinite(b - a):
                raise ScenarioError(
                    f"--input {path}: lines {lines[j - 1]}-{lines[j]}, {header[k]}: {a!r} to "
                    f"{b!r}: their difference is not finite (beyond about 1.8e308), so "
                    f"interpolating between them would be; allowed: rows whose differences "
                    f"are finite"
                )


def build_source_fmu(
    time: list[float], columns: list[tuple], dest: str | Path | None = None
) -> Path:
    """The source FMU of the columns (built with pythonfmu into ``dest``, or by default into
    this process's temporary directory, removed when the process ends:
    :func:`cosim.fmi.files.process_tmp_dir`); output ``c<k>`` is column k."""
    from pythonfmu import FmuBuilder

    text_key = repr((time, columns)).encode()
    cls = "CosimCsvInput_" + hashlib.sha256(text_key).hexdigest()[:12]
    if dest is None:
        from ..fmi.files import process_tmp_dir

        dest = tempfile.mkdtemp(prefix="csv-input-", dir=process_tmp_dir())
    dest = Path(dest)
    script = dest / f"{cls.lower()}.py"
    script.write_text(_TEMPLATE.format(time=time, columns=columns, cls=cls))
    return Path(FmuBuilder.build_FMU(script, dest=dest))
