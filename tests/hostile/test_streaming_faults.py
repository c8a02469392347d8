"""Hostile cases of streamed runs (docs/master.md "Streaming results", "Write errors", "One
writer per output directory"): the writer process killed mid-run, the disk filling up while
the rows stream, and a directory left behind by a run that was killed.

What every case promises: exit 1 (or 0 for a clean rerun), one line on stderr and no
traceback, the rows written so far kept under a name that says they are partial, and
``metrics.json``, ``units.json`` and ``fmu_messages.log`` beside them.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

from .corpus import PAPER, REPO, Case, check, ensure_paper_fmus

BUILT = REPO / "build" / "fmus"


@pytest.fixture(autouse=True, scope="module")
def _paper_fmus():
    """The paper's FMUs, built if missing (a clean checkout): these tests never skip for it."""
    ensure_paper_fmus()


#: a streamed paper run long enough to be hit while it runs (it never reaches its end)
LONG = [
    "run",
    str(PAPER),
    "--stream",
    "-d",
    "60",
    "--record-interval",
    "1e-3",
    "--no-plots",
    "-q",
    "--output-dir",
    "{tmp}/out",
]


def _csv_rows(path: Path) -> list[list[str]]:
    """The data rows of a CSV file (the header checked and left out)."""
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    assert rows and rows[0][0] == "time", rows[:1]
    return rows[1:]


def _writers(marker: str) -> list[int]:
    """PIDs of the writer processes whose command line names ``marker`` (a path of the case's
    own directory: other tests' writers are left alone)."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if any(b"_writer.py" in c for c in cmd) and any(marker.encode() in c for c in cmd):
            pids.append(int(d.name))
    return pids


def _rows_on_disk(tmp: Path) -> bool:
    """Whether a partial results file of this case holds bytes (its writer has written rows)."""
    return any(p.stat().st_size > 0 for p in (tmp / "out").glob("*.partial.*") if p.is_file())


def _when_streaming(tmp: Path, action, after_s: float = 1.5, ready=None) -> None:
    """Call ``action()`` once a writer process of this case has run ``after_s`` seconds (and
    ``ready()`` is true, when given) (in a thread: the case's command runs meanwhile)."""

    def watch() -> None:
        deadline = time.monotonic() + 120
        seen = None
        while time.monotonic() < deadline:
            if _writers(str(tmp)) and (ready is None or ready()):
                seen = seen or time.monotonic()
                if time.monotonic() - seen >= after_s:
                    action()
                    return
            time.sleep(0.05)

    threading.Thread(target=watch, daemon=True).start()


def _kill_writer(tmp: Path) -> None:
    # killed once it has written rows: on a loaded machine a writer may take longer than the
    # 1.5 s to write its first ones (the case is about the rows it leaves)
    _when_streaming(
        tmp,
        lambda: [os.kill(pid, signal.SIGKILL) for pid in _writers(str(tmp))],
        ready=lambda: _rows_on_disk(tmp),
    )


def _incomplete(name: str, readable: bool = True):
    """After the case: metrics.json says the results are incomplete, where the run stopped
    and how many rows the kept file holds; the file holds them (CSV: complete lines)."""

    def after(tmp: Path, proc) -> None:
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1, proc.stderr
        m = json.loads((tmp / "out" / "metrics.json").read_text())
        assert m["results_incomplete"] is True and m["status"] == "error", m
        assert m["results_file"] == name, m
        assert 0 < m["stop_time"] < 60, m
        assert str(m["stop_time"]) in lines[0] or f"{m['stop_time']:g}" in lines[0], lines
        if name.endswith(".csv"):
            rows = _csv_rows(tmp / "out" / name)
            assert len(rows) == m["rows_written"] >= 100, (len(rows), m)
            assert all(len(r) == len(rows[0]) for r in rows)
            [float(x) for r in rows for x in r]  # every value complete
        elif readable:
            import pyarrow.parquet as pq

            assert pq.read_table(tmp / "out" / name).num_rows == m["rows_written"] > 0
        assert "fmu_messages.log" in m["files"] and "units.json" in m["files"], m

    return after


def _stale(fmt: str):
    """An earlier streamed run's leftovers: its stale lock and its partial rows."""

    def prepare(tmp: Path) -> None:
        out = tmp / "out"
        out.mkdir()
        # a PID that cannot be alive (above the kernel's pid_max)
        (out / ".cosim.lock").write_text("4194305 cosim run\n")
        # a CSV cut short in its last line (the writer killed with the run): "2." is not the
        # value that was being written
        (out / f"results.partial.{fmt}").write_bytes(
            b"time,x\n0.0,1.0\n" + (b"0.1,2." if fmt == "csv" else b"")
        )
        (out / "results.partial-1.csv").write_bytes(b"older\n")
        (out / ".cosim.reserve").write_bytes(bytes(1 << 20))  # the space it kept back

    return prepare


def _stale_kept(fmt: str):
    def after(tmp: Path, proc) -> None:
        out = tmp / "out"
        assert (out / f"results.partial-2.{fmt}").read_bytes() == b"time,x\n0.0,1.0\n"
        assert (out / "results.partial-1.csv").read_bytes() == b"older\n"
        assert not (out / f"results.partial.{fmt}").exists()
        said = [x for x in proc.stderr.splitlines() if "partial" in x]
        assert len(said) == 1, proc.stderr
        assert ("incomplete last line of 6 bytes removed" in said[0]) == (fmt == "csv"), said

    return after


def _mount_full_disk(tmp: Path) -> dict:
    """A tmpfs of 64 MB as the output directory's file system (room for the rows the run
    could write: it is not refused before it starts), filled up by another writer once the
    run's rows are streaming."""
    if os.getuid() != 0:
        pytest.skip("the ENOSPC case mounts a tmpfs: it needs root (id -u is not 0)")
    disk = tmp / "disk"
    disk.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=64m", "tmpfs", str(disk)],
        capture_output=True,
        text=True,
    )
    if done.returncode != 0:
        pytest.skip(f"the ENOSPC case mounts a tmpfs, which failed here: {done.stderr.strip()}")
    _MOUNTED.append(disk)

    def fill() -> None:
        try:
            with open(disk / "filler", "wb") as f:
                while True:
                    f.write(b"\0" * (1 << 20))
        except OSError:
            pass

    _when_streaming(tmp, fill)
    return {"disk": disk}


def _full_disk_after(tmp: Path, proc) -> None:
    assert "No space left on device" in proc.stderr, proc.stderr
    disk = tmp / "disk"
    os.unlink(disk / "filler")
    (tmp / "out").symlink_to(disk / "out")
    _incomplete("results.partial.csv")(tmp, proc)


_MOUNTED: list[Path] = []


@pytest.fixture(autouse=True)
def _unmount():
    yield
    while _MOUNTED:
        subprocess.run(["umount", "-l", str(_MOUNTED.pop())], check=False)


def _whole_hook(tmp: Path) -> None:
    """The paper's scenario with one more post-processing hook, one that takes the whole run
    in memory (no ``reads_chunks``)."""
    text = PAPER.read_text(encoding="utf-8").replace('"../build/fmus/', f'"{BUILT}/')
    text = text.replace(
        'hooks = ["biglide.metrics:hook"]', 'hooks = ["biglide.metrics:hook", "whole.py:hook"]'
    )
    assert "whole.py:hook" in text
    (tmp / "paper.toml").write_text(text, encoding="utf-8")
    (tmp / "whole.py").write_text(
        "def hook(result, output_dir):\n    return {'rows_seen': len(result.time)}\n"
    )


def _whole_hook_metrics(rows_seen, errors: bool):
    def after(tmp: Path, proc) -> None:
        m = json.loads((tmp / "out" / "metrics.json").read_text())
        assert m.get("rows_seen") == rows_seen and m["IAE"] > 0, m
        assert bool(m.get("postprocess_errors")) == errors, m

    return after


CASES = [
    Case(
        "writer-killed-csv",
        LONG,
        1,
        r"cannot write .*results\.partial\.csv: the CSV writer exited with -9",
        prepare=_kill_writer,
        exists=[
            "{tmp}/out/results.partial.csv",
            "{tmp}/out/units.json",
            "{tmp}/out/fmu_messages.log",
            "{tmp}/out/metrics.json",
        ],
        absent=["{tmp}/out/results.csv", "{tmp}/out/.cosim.lock", "{tmp}/out/.cosim.reserve"],
        after=_incomplete("results.partial.csv"),
    ),
    # the per-instance files are not complete either: they keep their partial names
    Case(
        "writer-killed-csv-per-instance",
        [*LONG, "--csv-per-instance"],
        1,
        r"cannot write .*results\.partial\.csv: the CSV writer exited with -9",
        prepare=_kill_writer,
        exists=[
            "{tmp}/out/results.partial.csv",
            "{tmp}/out/plant.partial.csv",
            "{tmp}/out/controller.partial.csv",
            "{tmp}/out/metrics.json",
        ],
        absent=["{tmp}/out/results.csv", "{tmp}/out/plant.csv", "{tmp}/out/controller.csv"],
        after=_incomplete("results.partial.csv"),
    ),
    # a killed Parquet writer cannot write its footer: the row groups stay on disk, the file
    # is kept (not readable as Parquet) and metrics.json says so
    Case(
        "writer-killed-parquet",
        [*LONG, "--format", "parquet"],
        1,
        r"cannot write .*results\.partial\.parquet: the Parquet writer exited with -9",
        prepare=_kill_writer,
        exists=[
            "{tmp}/out/results.partial.parquet",
            "{tmp}/out/units.json",
            "{tmp}/out/fmu_messages.log",
            "{tmp}/out/metrics.json",
        ],
        absent=["{tmp}/out/results.parquet", "{tmp}/out/.cosim.lock"],
        after=_incomplete("results.partial.parquet", readable=False),
    ),
    Case(
        "disk-full-while-streaming",
        [
            "run",
            str(PAPER),
            "--stream",
            "-d",
            "60",
            "--record-interval",
            "1e-3",
            "--no-plots",
            "-q",
            "--output-dir",
            "{disk}/out",
        ],
        1,
        r"cannot write .*results\.partial\.csv: .*No space left on device",
        prepare=_mount_full_disk,
        after=_full_disk_after,
    ),
    # a streamed run holds one chunk in memory: rows that would not fit in memory are no
    # reason to refuse it (their disk space still is); kept in memory, they are refused
    Case(
        "streamed-run-larger-than-memory-runs",
        ["run", str(PAPER), "--stream", "-d", "5", "--no-plots", "-q", "--output-dir", "{tmp}/out"],
        0,
        env={"COSIM_MAX_RESULT_BYTES": "1e6"},
        exists=["{tmp}/out/results.csv", "{tmp}/out/metrics.json"],
    ),
    Case(
        "kept-run-larger-than-memory-refused",
        ["run", str(PAPER), "-d", "5", "--no-plots", "-q", "--output-dir", "{tmp}/out"],
        2,
        r"need 14\.4 MB of memory; allowed 1 MB",
        env={"COSIM_MAX_RESULT_BYTES": "1e6"},
        absent=["{tmp}/out"],
    ),
    # a hook that takes the whole run gets it read whole, when it fits in memory; when it
    # does not, that hook fails (the run, its file and the other hooks' metrics are kept)
    Case(
        "streamed-rows-read-whole-for-a-hook",
        [
            "run",
            "{tmp}/paper.toml",
            "--stream",
            "-d",
            "5",
            "--no-plots",
            "-q",
            "--output-dir",
            "{tmp}/out",
        ],
        0,
        prepare=_whole_hook,
        after=_whole_hook_metrics(50001, False),
    ),
    Case(
        "streamed-rows-too-large-for-a-hook",
        [
            "run",
            "{tmp}/paper.toml",
            "--stream",
            "-d",
            "5",
            "--no-plots",
            "-q",
            "--output-dir",
            "{tmp}/out",
        ],
        1,
        r"whole\.py:hook.*takes the whole run in memory \(14\.4 MB; allowed 1 MB\)",
        prepare=_whole_hook,
        env={"COSIM_MAX_RESULT_BYTES": "1e6"},
        exists=["{tmp}/out/results.csv"],
        after=_whole_hook_metrics(None, True),
    ),
    # a run that does not stream keeps them too (and removes the space reserve)
    Case(
        "stale-lock-and-partial-csv-kept",
        ["run", str(PAPER), "-d", "0.02", "--no-plots", "-q", "--output-dir", "{tmp}/out"],
        0,
        r"results\.partial\.csv .*kept as .*results\.partial-2\.csv",
        prepare=_stale("csv"),
        exists=["{tmp}/out/results.csv"],
        absent=["{tmp}/out/.cosim.lock", "{tmp}/out/.cosim.reserve"],
        after=_stale_kept("csv"),
    ),
    Case(
        "stale-partial-parquet-kept",
        [
            "run",
            str(PAPER),
            "--format",
            "parquet",
            "-d",
            "0.02",
            "--no-plots",
            "-q",
            "--output-dir",
            "{tmp}/out",
        ],
        0,
        r"results\.partial\.parquet .*kept as .*results\.partial-2\.parquet",
        prepare=_stale("parquet"),
        exists=["{tmp}/out/results.parquet"],
        absent=["{tmp}/out/.cosim.lock", "{tmp}/out/.cosim.reserve"],
        after=_stale_kept("parquet"),
    ),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
@pytest.mark.rule("master-stream-write-error", "master-partial-kept")
def test_streaming_fault(case, tmp_path):
    check(case, tmp_path)
