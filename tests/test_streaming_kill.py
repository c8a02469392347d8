"""A streamed ``cosim run`` killed with SIGKILL keeps its rows, and the whole streamed command
runs in bounded memory (docs/master.md "Streaming results").

* ``kill -9`` of the run after 4 s: the writer process sees its pipe close, ends the file
  (CSV: complete lines; Parquet: the footer) and leaves it as ``results.partial.csv`` /
  ``results.partial.parquet``: at least 1000 readable rows.
* peak resident memory of the whole command (the run, its writer, the metrics hook) for
  ``-d 20`` within 20 MB of ``-d 2``.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.hostile.corpus import ensure_paper_fmus

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "scenarios" / "paper.toml"


@pytest.fixture(autouse=True, scope="module")
def _paper_fmus():
    """The paper's FMUs, built if missing (a clean checkout): these tests never skip for it."""
    ensure_paper_fmus()


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rpartition(")")[2].split()[1]) == pid:
                out.append(int(d.name))
    return out


def _gone(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except OSError:
        return True
    return state == "Z"


def _kill_after(fmt: str, tmp: Path, seconds: float = 4.0) -> Path:
    """Start ``cosim run --stream -d 300 --record-interval 1e-3``, SIGKILL it after
    ``seconds`` and wait for its writer to end; returns the output directory."""
    out = tmp / "out"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cosim",
            "run",
            str(PAPER),
            "--stream",
            "-d",
            "300",
            "--record-interval",
            "1e-3",
            "--no-plots",
            "-q",
            "--format",
            fmt,
            "--output-dir",
            str(out),
        ],
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    time.sleep(seconds)
    writers = _children(proc.pid)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGKILL)
    proc.communicate()
    deadline = time.monotonic() + 30
    while not all(_gone(p) for p in writers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert all(_gone(p) for p in writers), "the writer did not end after the run was killed"
    return out


@pytest.mark.rule("master-stream-killed")
def test_kill_9_keeps_the_streamed_csv_rows(tmp_path):
    out = _kill_after("csv", tmp_path)
    assert not (out / "results.csv").exists()
    with open(out / "results.partial.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    assert rows[0][0] == "time"
    data = rows[1:]
    assert len(data) >= 1000, len(data)
    assert all(len(r) == len(rows[0]) for r in data)
    times = [float(r[0]) for r in data]
    assert times == sorted(times) and times[0] == 0.0
    [float(x) for r in data for x in r]


@pytest.mark.rule("master-stream-killed")
def test_kill_9_keeps_the_streamed_parquet_row_groups(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    out = _kill_after("parquet", tmp_path)
    assert not (out / "results.parquet").exists()
    table = pq.read_table(out / "results.partial.parquet")
    assert table.num_rows >= 1000, table.num_rows
    assert table.column_names[0] == "time"


MEASURE = r"""
import resource, subprocess, sys
p = subprocess.run(sys.argv[1:], stdin=subprocess.DEVNULL, capture_output=True, text=True)
if p.returncode != 0:
    sys.stderr.write(p.stderr)
    sys.exit(p.returncode)
# the largest resident set of the command and of every process it waited for (writer)
print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
"""


def peak_rss_mb(duration: float, out: Path, plots: bool = False) -> float:
    """Peak resident memory [MB] of ``cosim run scenarios/paper.toml --stream -d DURATION
    [--no-plots]`` (the largest of the command's processes: ru_maxrss of the children of a
    fresh interpreter that only waits for it)."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    p = subprocess.run(
        [
            sys.executable,
            "-c",
            MEASURE,
            sys.executable,
            "-m",
            "cosim",
            "run",
            str(PAPER),
            "--stream",
            "-d",
            str(duration),
            *([] if plots else ["--no-plots"]),
            "-q",
            "--output-dir",
            str(out),
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert p.returncode == 0, p.stderr[-3000:]
    return int(p.stdout.split()[-1]) / 1024.0


@pytest.mark.rule("master-stream-memory")
def test_the_whole_streamed_command_runs_in_bounded_memory(tmp_path):
    short = peak_rss_mb(2, tmp_path / "d2")
    long = peak_rss_mb(20, tmp_path / "d20")
    print(f"peak RSS of cosim run --stream --no-plots: -d 2 {short:.1f} MB, -d 20 {long:.1f} MB")
    m = json.loads((tmp_path / "d20" / "metrics.json").read_text())
    assert m["status"] == "ok" and m["IAE"] > 0  # the metrics hook ran on the 20 s rows
    assert long - short <= 20.0, (short, long)


def test_the_whole_streamed_command_with_its_figures_runs_in_bounded_memory(tmp_path):
    """The figures of a streamed run are drawn from a decimated read of its file."""
    short = peak_rss_mb(2, tmp_path / "d2", plots=True)
    long = peak_rss_mb(20, tmp_path / "d20", plots=True)
    print(f"peak RSS of cosim run --stream with figures: -d 2 {short:.1f} MB, -d 20 {long:.1f} MB")
    m = json.loads((tmp_path / "d20" / "metrics.json").read_text())
    assert "radial_error.png" in m["figures"] and not m.get("postprocess_errors"), m
    assert long - short <= 20.0, (short, long)


@pytest.mark.rule("master-stream-chunked-hooks")
def test_streamed_metrics_are_those_of_the_rows_in_memory(tmp_path):
    """The metrics hook reads a streamed file a chunk at a time: the same metrics, to the
    bit, as from the rows kept in memory (CSV and Parquet)."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    got = {}
    for name, extra in (("kept", []), ("csv", ["--stream"]), ("parquet", ["--format", "parquet"])):
        subprocess.run(
            [
                sys.executable,
                "-m",
                "cosim",
                "run",
                str(PAPER),
                "-q",
                "--no-plots",
                "--output-dir",
                str(tmp_path / name),
                *extra,
            ],
            env=env,
            check=True,
            timeout=300,
        )
        m = json.loads((tmp_path / name / "metrics.json").read_text())
        got[name] = {k: v for k, v in m.items() if k not in ("wall_time_s", "files")}
    assert got["csv"] == got["kept"] and got["parquet"] == got["kept"]
    assert got["kept"]["IAE"] == 3.726467072055705e-05  # the paper's 37.26 um s


@pytest.mark.rule("master-stream-decimated")
def test_a_decimated_read_strides_and_keeps_both_ends(tmp_path):
    import numpy as np

    from cosim.observer import stream

    times = np.arange(10_001) * 1e-3
    values = np.column_stack([np.sin(times), np.cos(times)])
    for fmt in ("csv", "parquet"):
        (tmp_path / fmt).mkdir()
        sink = stream.make_sinks(tmp_path / fmt, ["a.s", "a.c"], fmt)[0]
        for a in range(0, len(times), 700):
            sink.write(times[a : a + 700], values[a : a + 700])
        sink.close()
        rows = stream.StreamedRows(tmp_path / fmt / stream.RESULT_FILES[fmt], ["a.s", "a.c"])
        t, v = rows.decimated(1000)
        step = 11  # ceil(10001 / 1000)
        expect = np.r_[times[::step], times[-1]]
        assert np.array_equal(t, expect), fmt
        assert np.array_equal(v, np.column_stack([np.sin(expect), np.cos(expect)])), fmt
        t_all, v_all = rows.load()
        assert np.array_equal(t_all, times) and np.array_equal(v_all, values), fmt
        sizes = [len(c[0]) for c in rows.chunks(["a.c"], rows=4096)]
        assert sizes == [4096, 4096, 1809], (fmt, sizes)


@pytest.mark.rule("master-stream-flush")
def test_a_slow_run_hands_its_rows_to_the_writer_every_second(tmp_path):
    """A paced run records 50 rows a second: its first chunk (256 rows) would wait 5 s for
    the writer; after FLUSH_SECONDS (1 s) the rows go anyway, so the file holds rows well
    before a chunk is full, and ``kill -9`` keeps them. Timed by what the file holds, not by
    the wall clock alone: on a loaded machine the FMUs take longer to load and a paced run
    may fall behind real time (both only make the first hand-over smaller)."""
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cosim",
            "run",
            str(PAPER),
            "--stream",
            "-d",
            "8",
            "--record-interval",
            "0.02",
            "--real-time",
            "1",
            "--no-plots",
            "-q",
            "--output-dir",
            str(out),
        ],
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    partial = out / "results.partial.csv"

    def rows() -> int:
        try:
            with open(partial, newline="", encoding="utf-8") as f:
                lines = f.read().split("\n")
        except FileNotFoundError:
            return 0
        return max(0, len(lines) - 2)  # less the header and the (possibly partial) last line

    deadline = time.monotonic() + 60
    while not _children(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    writers = _children(proc.pid)
    while rows() == 0 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.02)
    first = rows()
    assert proc.poll() is None, proc.communicate()
    # handed over by the time rule: a full chunk would be 256 rows (5 s of the run)
    assert 0 < first < 256, first
    time.sleep(1.5)  # one more hand-over
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGKILL)
    proc.communicate()
    while not all(_gone(p) for p in writers) and time.monotonic() < deadline:
        time.sleep(0.05)
    with open(partial, newline="", encoding="utf-8") as f:
        kept = list(csv.reader(f))[1:]
    assert len(kept) >= first, (len(kept), first)  # what was handed over stays on disk


@pytest.mark.rule("master-stream-flush")
def test_the_flush_interval_splits_chunks_without_changing_a_row(tmp_path, monkeypatch):
    """With FLUSH_SECONDS = 0 the rows go to the sinks at every chance (the C loop between
    its calls, the Python loop every 16 rows): smaller chunks, the same rows."""
    import numpy as np

    import cosim
    from cosim import scenario as sc
    from cosim.observer import stream

    class Chunks:
        def __init__(self):
            self.sizes, self.t = [], []

        def write(self, times, values):
            self.sizes.append(len(times))
            self.t.append(np.array(times))

        def close(self):
            pass

    s = sc.load(PAPER)
    s.stop_time = 0.2
    sc.validate(s)
    kept = cosim.run(s)
    monkeypatch.setattr(stream, "FLUSH_SECONDS", 0.0)
    for loop in ("c", "python"):
        monkeypatch.setenv("COSIM_LOOP", loop)
        sink = Chunks()
        r = cosim.run(s, sinks=[sink])
        assert r.ok and sum(sink.sizes) == len(kept.time), loop
        assert max(sink.sizes) < stream.CHUNK_ROWS and len(sink.sizes) > 8, (loop, sink.sizes)
        assert np.array_equal(np.concatenate(sink.t), kept.time), loop
