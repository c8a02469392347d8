"""Writing and reading what a run produces: ``results.csv`` and ``metrics.json``.

The CSV has the column ``time`` first, then one column per recorded ``instance.variable``.
Numbers are written with ``repr`` (the shortest text that reads back as the same float), so
two identical runs give identical bytes.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

RESULTS_CSV = "results.csv"
METRICS_JSON = "metrics.json"
LOG_TXT = "fmu_messages.log"


def format_number(x: float) -> str:
    """Shortest round-trip text; integral values of integer columns stay integral."""
    return repr(float(x))


#: rows formatted at once by :func:`write_csv`
CSV_CHUNK_ROWS = 4096


def rows_with_time(time, values) -> np.ndarray:
    """CSV rows as one C-contiguous float64 array: ``time`` (n) first, then ``values``
    (n x m): what :class:`cosim.observer.float_text.RowFormatter` formats."""
    block = np.empty((len(time), values.shape[1] + 1))
    block[:, 0] = time
    block[:, 1:] = values
    return block


def write_csv(path: str | Path, names: list[str], time: np.ndarray, values: np.ndarray) -> Path:
    """``time`` (n) and ``values`` (n x len(names)) as a CSV, through ``<path>.tmp`` renamed at
    the end; each number's text is its ``repr`` (made in C where a compiler built
    :mod:`cosim.observer.float_text`: the same bytes)."""
    from .float_text import row_formatter

    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    time = np.asarray(time, dtype=float)
    values = np.asarray(values, dtype=float).reshape(len(time), len(names))
    rows = row_formatter(len(names) + 1)
    try:
        with open(tmp, "wb") as f:
            f.write((",".join(["time", *names]) + "\n").encode())
            for a in range(0, len(time), CSV_CHUNK_ROWS):
                b = min(len(time), a + CSV_CHUNK_ROWS)
                f.write(rows.rows(rows_with_time(time[a:b], values[a:b]), b - a))
        os.replace(tmp, path)
    except BaseException:  # a full disk, an I/O error, a signal: no temporary file left
        _remove(tmp)
        raise
    return path


def _remove(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass


class WriteError(OSError):
    """Writing an output failed: ``path`` and ``cause`` (the OSError's text)."""

    def __init__(self, path: str | Path, error: OSError):
        self.path, self.cause = Path(path), error.strerror or str(error)
        super().__init__(error.errno, f"cannot write {path}: {self.cause}")

    def __str__(self) -> str:
        return f"cannot write {self.path}: {self.cause}"


def write_result_csv(result, path: str | Path) -> Path:
    """Write a :class:`cosim.RunResult`'s records."""
    return write_csv(path, result.names, result.time, result.values)


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """``{column name: values}`` of a results.csv (``time`` included)."""
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        header = next(reader)
        rows = [[float(x) for x in row] for row in reader if row]
    data = np.array(rows, dtype=float).reshape(len(rows), len(header))
    return {name: data[:, k] for k, name in enumerate(header)}


def _clean(value: Any) -> Any:
    """JSON-safe: NaN/inf become null, numpy scalars and arrays become Python values."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: str | Path, data: dict) -> Path:
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(json.dumps(_clean(data), indent=2, allow_nan=False) + "\n")
        os.replace(tmp, path)
    except BaseException:
        _remove(tmp)
        raise
    return path


def write_log(path: str | Path, result) -> Path:
    path = Path(path)
    with open(path, "w", encoding="utf-8") as f:
        f.write("".join(line + "\n" for line in result.log_lines()))
    return path


def check_writable(directory: str | Path) -> Path:
    """Create ``directory`` if needed and check that files can be written in it.

    Raises ``OSError`` with a readable message otherwise."""
    directory = Path(directory)
    try:
        directory.mkdir(parents=True, exist_ok=True)
        probe = directory / ".cosim-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise OSError(f"output directory {directory} is not writable: {e.strerror or e}") from None
    return directory
