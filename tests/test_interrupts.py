"""SIGINT and SIGTERM to real ``cosim run``/``cosim sweep`` processes, one writer per output
directory, and a write error mid-run (docs/master.md, "Signals", "One writer per output
directory", "Write errors")."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cosim.app import cli
from cosim.observer import locks, results
from cosim.observer.results import read_csv

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "scenarios" / "paper.toml"
ENV = dict(os.environ, PYTHONPATH=str(REPO))


def _popen(*args) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "cosim", *map(str, args)],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for(predicate, proc, timeout=120.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def _finish(proc, timeout=120):
    try:
        out, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, out, err


# --------------------------------------------------------------------------------------
# cosim run


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
@pytest.mark.rule("master-signals")
def test_run_interrupted_keeps_rows(tmp_path, sig, code):
    out = tmp_path / "out"
    proc = _popen("run", "-d", "60", "--no-plots", "-q", "--output-dir", out)
    # the lock is taken before the FMUs are loaded; most of the time is then spent inside
    # the FMUs' doStep, so the signal lands in an FMU callback
    _wait_for(lambda: (out / locks.LOCK_FILE).exists(), proc)
    time.sleep(3.0)
    proc.send_signal(sig)
    rc, _, err = _finish(proc)
    assert rc == code, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert f"interrupted by {signal.Signals(sig).name}" in err
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "interrupted"
    assert m["failed_instance"] is None  # not blamed on an FMU
    assert 0 < m["stop_time"] < 60
    data = read_csv(out / "results.csv")
    # every row up to the time reached, that one included (its outputs were computed)
    assert len(data["time"]) == m["steps"] + 1
    assert data["time"][-1] == m["stop_time"]  # (it was one base step short)
    assert not list(out.glob("*.tmp")) and not (out / locks.LOCK_FILE).exists()


# --------------------------------------------------------------------------------------
# cosim sweep


def _study(tmp: Path, duration: float, n: int = 4) -> Path:
    p = tmp / "long.toml"
    payloads = ", ".join(repr(0.2 * k) for k in range(n))
    p.write_text(
        f'[study]\nscenario = "{PAPER}"\nname = "long"\n[base]\n'
        f'"simulation.duration" = {duration}\n[grid]\n"options.payload" = '
        f"[{payloads}]\n"
    )
    return p


def _journal(out: Path) -> list[dict]:
    path = out / "runs.jsonl"
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def test_sweep_sigterm_then_resume(tmp_path):
    study = _study(tmp_path, 2.0)
    out = tmp_path / "sweep"
    args = ["sweep", study, "--output-dir", out, "--workers", "1", "-q", "--no-plots"]
    proc = _popen(*args)
    _wait_for(lambda: len(_journal(out)) >= 1, proc, timeout=240)
    proc.send_signal(signal.SIGTERM)
    rc, _, err = _finish(proc)
    assert rc == 143, err
    assert "Traceback" not in err and "resume" in err
    first = _journal(out)
    assert 1 <= len(first) < 4
    assert not (out / locks.LOCK_FILE).exists()
    rc, _, err = _finish(_popen(*args), timeout=400)
    assert rc == 0, err
    rows = _journal(out)
    assert rows[: len(first)] == first
    assert len({r["run_id"] for r in rows}) == len(rows) == 4


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_serial_in_process_sweep_interrupted_blames_no_fmu_then_resumes(tmp_path, sig, code):
    """``--serial --isolation worker``: the runs execute inside the sweep's own process, so the
    signal arrives while an FMU computes. The run in progress stops at its next communication
    point and is not journaled (no FMU is blamed); the finished ones are kept; a resume runs
    the rest."""
    study = _study(tmp_path, 2.0)
    out = tmp_path / "sweep"
    args = [
        "sweep",
        study,
        "--output-dir",
        out,
        "--serial",
        "--isolation",
        "worker",
        "-q",
        "--no-plots",
    ]
    proc = _popen(*args)
    _wait_for(lambda: len(_journal(out)) >= 1, proc, timeout=240)
    time.sleep(0.3)  # inside the next run
    proc.send_signal(sig)
    rc, _, err = _finish(proc)
    assert rc == code, err
    assert "Traceback" not in err and "resume" in err
    first = _journal(out)
    assert 1 <= len(first) < 4
    assert all(r["status"] == "ok" for r in first), first  # nothing blamed on an FMU
    rc, _, err = _finish(_popen(*args), timeout=400)
    assert rc == 0, err
    rows = _journal(out)
    assert rows[: len(first)] == first
    assert len({r["run_id"] for r in rows}) == len(rows) == 4
    assert all(r["status"] == "ok" for r in rows)


@pytest.mark.rule("master-one-writer")
def test_second_writer_refused_and_stale_lock_taken_over(tmp_path):
    study = _study(tmp_path, 30.0, n=2)
    out = tmp_path / "sweep"
    first = _popen("sweep", study, "--output-dir", out, "--workers", "1", "-q", "--no-plots")
    try:
        _wait_for(lambda: (out / locks.LOCK_FILE).exists(), first)
        for argv in (
            ["sweep", study, "--output-dir", out, "-q"],
            ["run", "-d", "0.01", "--output-dir", out, "-q"],
        ):
            p = subprocess.run(
                [sys.executable, "-m", "cosim", *map(str, argv)],
                env=ENV,
                capture_output=True,
                text=True,
                timeout=120,
            )
            assert p.returncode == 2, p.stderr
            assert f"in use by process {first.pid}" in p.stderr, p.stderr
            assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
        assert len(_journal(out)) == 0 or len({r["run_id"] for r in _journal(out)}) == len(
            _journal(out)
        )
    finally:
        first.send_signal(signal.SIGTERM)
        _finish(first)
    assert not (out / locks.LOCK_FILE).exists()

    # a stale lock (its process is gone) is taken over, with a message
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / locks.LOCK_FILE).write_text(f"{dead.pid} cosim run\n")
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "cosim",
            "run",
            "-d",
            "0.01",
            "-q",
            "--no-plots",
            "--output-dir",
            str(run_dir),
        ],
        env=ENV,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    assert "taking over the stale lock" in p.stderr and str(dead.pid) in p.stderr
    assert not (run_dir / locks.LOCK_FILE).exists()
    assert json.loads((run_dir / "metrics.json").read_text())["status"] == "ok"


# --------------------------------------------------------------------------------------
# a write error mid-run


class _FullDisk:
    """A file that takes ``room`` bytes, then raises ENOSPC."""

    def __init__(self, f, room: int):
        self.f, self.room = f, room

    def write(self, text: str) -> int:
        self.room -= len(text)
        if self.room < 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return self.f.write(text)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.f.close()
        return False

    def flush(self):
        self.f.flush()

    def fileno(self):
        return self.f.fileno()


class _FullAfterWrites(_FullDisk):
    """A file whose first ``n`` writes succeed; the next ones raise ENOSPC."""

    def __init__(self, f, n: int):
        super().__init__(f, 0)
        self.n = n

    def write(self, text: str) -> int:
        self.n -= 1
        if self.n < 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return self.f.write(text)

    def close(self):
        self.f.close()


@pytest.mark.rule("master-write-error")
def test_disk_full_while_writing_results(tmp_path, monkeypatch, capsys):
    real_open = open

    def full_disk_open(path, *args, **kwargs):
        f = real_open(path, *args, **kwargs)
        return _FullDisk(f, 20_000) if str(path).endswith("results.csv.tmp") else f

    monkeypatch.setattr(results, "open", full_disk_open, raising=False)
    out = tmp_path / "out"
    code = cli._main(["run", "-d", "0.05", "--no-plots", "-q", "--output-dir", str(out)])
    err = capsys.readouterr().err
    assert code == 1
    errors = [line for line in err.splitlines() if line.startswith("cosim: error:")]
    assert errors == [
        f"cosim: error: cannot write {out / 'results.csv'}: {os.strerror(errno.ENOSPC)}"
    ], err
    assert "Traceback" not in err
    assert not list(out.glob("*.tmp")) and not (out / "results.csv").exists()
    m = json.loads((out / "metrics.json").read_text())
    assert m["results_incomplete"] is True and m["status"] == "error"
    assert m["run_status"] == "ok" and "No space left" in m["write_error"]
    assert not (out / locks.LOCK_FILE).exists()


def test_disk_full_while_writing_the_journal(tmp_path, monkeypatch, capsys):
    from cosim.app import sweep as sweep_cli
    from cosim.sweep import journal

    real_open = open

    def full_disk_open(path, mode="r", *args, **kwargs):
        f = real_open(path, mode, *args, **kwargs)
        if mode == "a":  # the journal: its first row is written, then the disk is full
            return _FullAfterWrites(f, 1)
        return f

    monkeypatch.setattr(journal, "open", full_disk_open, raising=False)
    study = _study(tmp_path, 0.01, n=3)
    out = tmp_path / "sweep"
    code = sweep_cli.main([str(study), "--output-dir", str(out), "--serial", "-q", "--no-plots"])
    err = capsys.readouterr().err
    assert code == 1
    errors = [line for line in err.splitlines() if line.startswith("cosim sweep: error:")]
    assert errors == [
        f"cosim sweep: error: cannot write {out / 'runs.jsonl'}: {os.strerror(errno.ENOSPC)}"
    ], err
    assert "Traceback" not in err and "resume" in err
    assert not list(out.rglob("*.tmp")) and not (out / locks.LOCK_FILE).exists()
    assert len(_journal(out)) == 1  # the run recorded before the error is kept
    monkeypatch.setattr(journal, "open", real_open, raising=False)
    assert (
        sweep_cli.main([str(study), "--output-dir", str(out), "--serial", "-q", "--no-plots"]) == 0
    )
    assert len({r["run_id"] for r in _journal(out)}) == 3
