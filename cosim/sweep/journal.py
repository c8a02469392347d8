"""A study's results on disk, and how a sweep resumes.

``runs.jsonl`` (the journal) gets one JSON row per finished run, appended and fsync'ed;
``sweep.csv`` and ``sweep.parquet`` are rewritten from it; ``study.json`` (the manifest)
holds the study's hash, so that a changed study is refused unless ``--force`` (which moves
the old results aside to ``previous-<time>/``). Re-running a study skips the run ids in the
journal.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import shutil
import sys
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from ..scenario.datafiles import open_regular
from ..scenario.schema import ScenarioError
from .study import FIRST_COLUMNS, LAST_COLUMNS, Study, StudyError

__all__ = [
    "JOURNAL",
    "MANIFEST",
    "SWEEP_CSV",
    "SWEEP_PARQUET",
    "SIGNALS_DIR",
    "PLOTS_DIR",
    "OUTPUT_FILES",
    "RUN_STATUSES",
    "FAILED",
    "Journal",
    "read_journal",
    "finished_rows",
    "write_tables",
    "prepare_output",
    "end_fragment",
    "json_safe",
    "clean_number",
    "atomic_write",
]

JOURNAL = "runs.jsonl"
MANIFEST = "study.json"
SWEEP_CSV = "sweep.csv"
SWEEP_PARQUET = "sweep.parquet"
SIGNALS_DIR = "runs"
PLOTS_DIR = "plots"
OUTPUT_FILES = (
    JOURNAL,
    MANIFEST,
    SWEEP_CSV,
    SWEEP_PARQUET,
    "study.toml",
    SIGNALS_DIR,
    PLOTS_DIR,
    "convergence.csv",
    "convergence.json",
    "summary.md",
    "summary.html",
)

RUN_STATUSES = ("ok", "diverged", "error", "crashed", "timeout")
FAILED = ("error", "crashed", "timeout")
"""statuses that count as failures (and are re-run by --retry-failed)"""


def clean_number(value: Any) -> Any:
    """A numpy scalar as a Python one; NaN and inf as None (JSON has neither)."""
    try:
        import numpy as np

        if isinstance(value, np.generic):
            value = value.item()
    except ImportError:  # pragma: no cover
        pass
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    value = clean_number(value)
    if isinstance(value, Path):
        return str(value)
    return value


class Journal:
    """``runs.jsonl``: one JSON row per finished run, appended.

    Each row is written and flushed to the operating system at once: a crash of the driver,
    of a worker or of an FMU loses no finished run. ``fsync`` (the disk itself) is grouped:
    at most once per ``fsync_interval`` seconds and at :meth:`close`, because one fsync per
    row bounds a sweep of short runs to the disk's sync rate (about 10 ms each on the
    machines measured, docs/sweep.md "Scale"); a power loss or a kernel crash can lose the
    rows of the last interval, which a resume runs again."""

    def __init__(self, path: Path, fsync_interval: float = 0.5):
        self.path = Path(path)
        self.fsync_interval = fsync_interval
        self._f: io.TextIOWrapper | None = None
        self._synced = time.monotonic()

    def append(self, row: dict) -> None:
        line = json.dumps(json_safe(row), allow_nan=False)
        with self._errors():
            if self._f is None:
                end_fragment(self.path)  # never append onto a half-written line
                self._f = open(self.path, "a", encoding="utf-8")
            self._f.write(line + "\n")
            self._f.flush()
            if time.monotonic() - self._synced >= self.fsync_interval:
                self._sync()

    def close(self) -> None:
        """fsync and close (idempotent)."""
        if self._f is None:
            return
        f, self._f = self._f, None
        with self._errors():
            try:
                f.flush()
                os.fsync(f.fileno())
            finally:
                f.close()

    def _sync(self) -> None:
        assert self._f is not None  # called by append, after it opened the file
        os.fsync(self._f.fileno())
        self._synced = time.monotonic()

    @contextlib.contextmanager
    def _errors(self):
        from ..observer.results import WriteError

        try:
            yield
        except WriteError:
            raise
        except OSError as e:  # a full disk, an I/O error: named, one line (docs/master.md)
            f, self._f = self._f, None
            if f is not None:
                with contextlib.suppress(OSError):
                    f.close()
            raise WriteError(self.path, e) from None


def end_fragment(path: Path) -> int:
    """End the journal's half-written last line (a write cut short by a full disk, a power
    loss, a killed client) with a newline, so that the next row starts a line of its own; the
    fragment stays in the file and is ignored by :func:`read_journal` (its run runs again).
    Returns the fragment's length in bytes (0: the file ends in a newline or is absent)."""
    path = Path(path)
    try:
        with open(path, "rb+") as f:
            size = f.seek(0, os.SEEK_END)
            if size == 0:
                return 0
            f.seek(size - 1)
            if f.read(1) == b"\n":
                return 0
            block = min(size, 1 << 20)
            f.seek(size - block)
            tail = f.read(block)
            f.write(b"\n")
            f.flush()
            os.fsync(f.fileno())
    except FileNotFoundError:
        return 0
    return len(tail) - (tail.rfind(b"\n") + 1)


def _say_ignored(path: Path, line: int, why: str) -> None:
    print(
        f"cosim sweep: {path}: line {line}: {why}; ignored (not counted: its run, if any, "
        f"runs again)",
        file=sys.stderr,
    )


def read_journal(path: Path, ids: Iterable[str] | None = None, report=_say_ignored) -> list[dict]:
    """Every row of a journal that can be read: a JSON object with a ``run_id`` string and a
    ``status`` of :data:`RUN_STATUSES` (and, given the study's run ``ids``, a run of the
    study). Every other line (a truncated last line from an interrupted write, text that is
    not JSON, a row of another study) is passed to ``report(path, line number, why)`` (by
    default one line on stderr) and never counted."""
    path = Path(path)
    if not path.exists():
        return []
    known = None if ids is None else set(ids)
    rows = []
    try:
        raw = open_regular(path, "journal")  # a FIFO in its place: refused, never waited on
    except ScenarioError as e:
        raise StudyError(str(e)) from None
    with io.TextIOWrapper(raw, encoding="utf-8", errors="replace") as f:  # a bad byte: one line
        for n, line in enumerate(f, start=1):
            line = line.strip()
            if not line:
                continue
            try:
                row = json.loads(line)
            except (json.JSONDecodeError, RecursionError):
                report(
                    path, n, "not a JSON row (an interrupted write, or not written by cosim sweep)"
                )
                continue
            if (
                not isinstance(row, dict)
                or not isinstance(row.get("run_id"), str)
                or not row["run_id"]
            ):
                report(path, n, "not a run's row (no run_id)")
                continue
            if row.get("status") not in RUN_STATUSES:
                report(
                    path,
                    n,
                    f"run {row['run_id']}: status {row.get('status')!r} is not "
                    f"one of {', '.join(RUN_STATUSES)}",
                )
                continue
            if known is not None and row["run_id"] not in known:
                report(path, n, f"run id {row['run_id']!r} is not a run of this study")
                continue
            rows.append(row)
    return rows


def finished_rows(rows: Iterable[dict]) -> dict[str, dict]:
    """run id -> its latest row."""
    out: dict[str, dict] = {}
    for r in rows:
        if r.get("run_id"):
            out[r["run_id"]] = r
    return out


def _table(study: Study, rows: dict[str, dict]):
    import pandas as pd

    ids = {r.id: r for r in study.runs}
    records = [rows[i] for i in ids if i in rows]
    records += [r for i, r in rows.items() if i not in ids]  # (cannot happen: hash checked)
    df = pd.DataFrame.from_records(records)
    if df.empty:
        df = pd.DataFrame(columns=list(FIRST_COLUMNS) + study.parameters + ["status"])
    params = [p for p in study.parameters if p in df.columns]
    last = [c for c in LAST_COLUMNS if c in df.columns]
    first = [c for c in FIRST_COLUMNS if c in df.columns]
    metrics = [c for c in df.columns if c not in set(first) | set(params) | set(last)]
    last_meta = [c for c in last if c not in ("status", "message")]
    cols = (
        first
        + params
        + (["status"] if "status" in df else [])
        + metrics
        + (["message"] if "message" in df else [])
        + last_meta
    )
    df = df[cols]
    if "index" in df and len(df):
        df = df.sort_values("index", kind="stable").reset_index(drop=True)
    return df


def atomic_write(path: Path, write) -> None:
    from ..observer.results import WriteError

    tmp = path.with_name(path.name + ".tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException as e:  # no temporary file left behind
        try:
            tmp.unlink()
        except OSError:
            pass
        if isinstance(e, OSError) and not isinstance(e, WriteError):
            raise WriteError(path, e) from None
        raise


def write_tables(study: Study, out: Path, rows: dict[str, dict] | None = None):
    """Rewrite ``sweep.csv`` and ``sweep.parquet`` from the journal; returns the DataFrame."""
    import pandas as pd

    out = Path(out)
    if rows is None:  # (its odd lines were reported when the sweep read it first)
        rows = finished_rows(
            read_journal(out / JOURNAL, [r.id for r in study.runs], report=lambda *_: None)
        )
    df = _table(study, rows)
    atomic_write(out / SWEEP_CSV, lambda p: df.to_csv(p, index=False))
    pq = df.copy()
    for c in pq.columns:
        if pq[c].dtype == object:
            kinds = {
                type(v)
                for v in pq[c]
                if v is not None and not (isinstance(v, float) and math.isnan(v))
            }
            if len(kinds) > 1 or (kinds and not kinds <= {str, bool}):
                if kinds <= {int, float}:
                    pq[c] = pd.to_numeric(pq[c])
                else:
                    pq[c] = pq[c].map(lambda v: None if v is None else str(v))
    atomic_write(out / SWEEP_PARQUET, lambda p: pq.to_parquet(p, index=False))
    return df


# --------------------------------------------------------------------------------------
# the output directory


def _value_changes(old_runs: list, new_runs: list, limit: int = 4) -> list[str]:
    """What changed in the runs' values, key by key: ``KEY: 0.1 -> 0.2`` for a key whose set
    of values differs (a changed ``[base]`` value, a grid axis edited), ``KEY added`` /
    ``KEY removed``. ``old_runs``: the manifest's runs (``overrides`` each)."""

    def values(runs) -> dict[str, list[str]]:
        out: dict[str, list[str]] = {}
        for r in runs:
            if not isinstance(r, dict) or not isinstance(r.get("overrides"), dict):
                continue
            for k, v in r["overrides"].items():
                text = repr(v)
                if text not in out.setdefault(k, []):
                    out[k].append(text)
        return out

    def shown(vals: list[str]) -> str:
        return (
            vals[0]
            if len(vals) == 1
            else "[" + ", ".join(vals[:6]) + (", ...]" if len(vals) > 6 else "]")
        )

    o, n = values(old_runs), values(new_runs)
    parts = []
    for k in [*o, *(k for k in n if k not in o)]:
        if k not in n:
            parts.append(f"{k} removed")
        elif k not in o:
            parts.append(f"{k} added ({shown(n[k])})")
        elif sorted(o[k]) != sorted(n[k]):
            parts.append(f"{k}: {shown(o[k])} -> {shown(n[k])}")
    if len(parts) > limit:
        parts = [*parts[:limit], f"{len(parts) - limit} more key(s)"]
    return parts


def _describe_change(
    old: dict, new: dict, old_runs: list | None = None, new_runs: list | None = None
) -> str:
    parts = []
    if old.get("scenario") != new.get("scenario"):
        parts.append(f"base scenario {old.get('scenario')} -> {new.get('scenario')}")
    elif old.get("scenario_sha256") != new.get("scenario_sha256"):
        parts.append(f"the base scenario file {new.get('scenario')} has changed")
    o, n = set(old.get("runs", [])), set(new.get("runs", []))
    if o != n:
        parts.append(f"{len(n - o)} run(s) added, {len(o - n)} removed")
        if old_runs is not None and new_runs is not None:
            parts += _value_changes(old_runs, new_runs)
    if old.get("save") != new.get("save"):
        parts.append(f"saved signals {old.get('save')} -> {new.get('save')}")
    return "; ".join(parts) or "the study definition differs"


def _new_previous(out: Path) -> Path:
    """A new directory ``out/previous-<time>`` (``-2``, ``-3``, ... when one of that second
    exists already)."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for n in range(1, 10_000):
        dest = out / (f"previous-{stamp}" if n == 1 else f"previous-{stamp}-{n}")
        try:
            dest.mkdir()
            return dest
        except FileExistsError:
            continue
    raise StudyError(f"{out}: too many previous-{stamp}* directories")


def _grows(old: dict | None, new: dict) -> bool:
    """Whether the study ``new`` only adds runs to ``old`` (fingerprints): the same scenario
    file and content, saved signals and metrics, and every run of ``old`` still in it (a run
    id is the hash of its overrides, so a run whose values are unchanged keeps its id). Adding
    grid values, cases or samples grows a study; changing ``[base]`` or a value changes ids."""
    if not isinstance(old, dict) or not isinstance(old.get("runs"), list):
        return False
    same = all(old.get(k) == new.get(k) for k in ("scenario", "scenario_sha256", "save", "metrics"))
    return same and set(old["runs"]) < set(new["runs"])


def _write_manifest(
    study: Study, manifest: Path, fingerprint: dict, h: str, created: str | None = None
) -> None:
    """Write ``study.json`` for ``study`` (``created`` kept from an earlier manifest of a study
    that grew, with ``grown`` the time of this write)."""
    info = {
        "hash": h,
        "name": study.name,
        "study_file": str(study.path.resolve()),
        "created": created or time.strftime("%Y-%m-%dT%H:%M:%S"),
        **({"grown": time.strftime("%Y-%m-%dT%H:%M:%S")} if created else {}),
        "n_runs": len(study.runs),
        "parameters": study.parameters,
        "swept": study.swept,
        "fingerprint": fingerprint,
        "runs": [{"run_id": r.id, "index": r.index, "overrides": r.overrides} for r in study.runs],
    }
    atomic_write(manifest, lambda p: p.write_text(json.dumps(json_safe(info), indent=1) + "\n"))


def prepare_output(study: Study, out: Path, force: bool) -> None:
    """Create the output directory and its manifest; refuse a different study (StudyError)
    unless ``force``, which moves the old results to ``previous-<time>/``. A study that only
    adds runs to the one in ``out`` (:func:`_grows`) is the same study grown: its manifest is
    rewritten and the finished runs are kept (the sweep runs the new ones only)."""
    from ..observer.results import check_writable

    out = Path(out)
    try:
        check_writable(out)
    except OSError as e:
        raise StudyError(str(e)) from None
    manifest = out / MANIFEST
    fingerprint = study.fingerprint()
    h = study.hash()
    old = None
    if manifest.exists():
        try:
            old = json.loads(manifest.read_text())
        except (OSError, ValueError, RecursionError):  # (nested past the reader's depth)
            old = {"hash": "unreadable"}
        if not isinstance(old, dict):  # JSON, but not a manifest
            old = {"hash": "unreadable"}
    elif (out / JOURNAL).exists():
        old = {"hash": "unknown (no study.json)"}
    if old is not None and old.get("hash") != h and _grows(old.get("fingerprint"), fingerprint):
        added = len(set(fingerprint["runs"]) - set(old["fingerprint"]["runs"]))
        print(
            f"cosim sweep: the study grew by {added} run(s) (the scenario, the saved signals, "
            f"the metrics and every run already in {out} unchanged): only the new runs run, "
            f"the results of the others are kept",
            file=sys.stderr,
        )
        _write_manifest(study, manifest, fingerprint, h, created=old.get("created"))
        with contextlib.suppress(OSError):
            shutil.copyfile(study.path, out / "study.toml")
        old = {"hash": h}
    if old is not None and old.get("hash") != h:
        change = (
            _describe_change(
                old.get("fingerprint", {}),
                fingerprint,
                old.get("runs") if isinstance(old.get("runs"), list) else None,
                [{"overrides": r.overrides} for r in study.runs],
            )
            if "fingerprint" in old
            else "the directory's study is unknown"
        )
        if not force:
            raise StudyError(
                f"{out} holds the results of a different study (hash {old.get('hash')}, this "
                f"study {h}: {change}). Refusing to mix them: choose another --output-dir, or "
                f"pass --force to move the old results to {out}/previous-<time>/ and start "
                f"afresh."
            )
        dest = _new_previous(out)
        for name in OUTPUT_FILES:
            if (out / name).exists():
                shutil.move(str(out / name), str(dest / name))
        print(f"cosim sweep: --force: the previous results moved to {dest}", file=sys.stderr)
        old = None
    if old is None:
        _write_manifest(study, manifest, fingerprint, h)
        try:
            shutil.copyfile(study.path, out / "study.toml")
        except OSError:
            pass
