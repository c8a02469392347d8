"""The process's temporary directory (cosim.fmi.files.process_tmp_dir): removed at a normal
exit, and, for a process killed by a signal, by the next process that makes one; never while
its process or a fork of it is alive."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: makes its directory in TMPDIR, forks a child that keeps running (FORK=1), prints the
#: directory and waits to be killed
HOLDER = """
import os, sys, time
sys.path.insert(0, {root!r})
from cosim.fmi.files import process_tmp_dir
d = process_tmp_dir()
(d / "payload").write_text("x")
if os.environ.get("FORK") == "1" and os.fork() == 0:
    time.sleep(60)
    os._exit(0)
print(d, flush=True)
time.sleep(60)
"""


def _holder(tmp: Path, fork: bool = False) -> tuple[subprocess.Popen, Path]:
    env = {**os.environ, "TMPDIR": str(tmp), "FORK": "1" if fork else "0"}
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLDER.format(root=str(ROOT))],
        env=env,
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    return proc, Path(proc.stdout.readline().strip())


def _kill(proc: subprocess.Popen, group: bool = False) -> None:
    if group:
        os.killpg(proc.pid, signal.SIGKILL)
    else:
        proc.kill()
    proc.wait()


@pytest.mark.rule("master-stale-tmp-removed")
def test_a_killed_process_directory_is_removed_by_the_next_one(tmp_path):
    from cosim.fmi.files import remove_stale

    proc, d = _holder(tmp_path)
    assert (d / "payload").is_file() and d.parent == tmp_path
    assert remove_stale(tmp_path) == []  # alive: kept
    _kill(proc)
    assert d.is_dir()  # SIGKILL: no clean-up of its own
    assert remove_stale(tmp_path) == [d]
    assert not d.exists()


def test_a_directory_is_kept_while_a_fork_of_its_process_lives(tmp_path):
    from cosim.fmi.files import remove_stale

    proc, d = _holder(tmp_path, fork=True)
    try:
        _kill(proc)  # the parent only: its fork still holds the lock
        time.sleep(0.1)
        assert remove_stale(tmp_path) == [] and (d / "payload").is_file()
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
    deadline = time.monotonic() + 10
    while remove_stale(tmp_path) != [d] and time.monotonic() < deadline:
        time.sleep(0.05)  # the fork is reaped by init, then its lock is free
    assert not d.exists()


@pytest.mark.rule("master-stale-tmp-removed")
def test_directories_of_others_and_without_a_lock_are_left_alone(tmp_path):
    from cosim.fmi.files import remove_stale

    (tmp_path / "cosim-fmus-nolock").mkdir()
    (tmp_path / "other-dir").mkdir()
    assert remove_stale(tmp_path) == []
    assert (tmp_path / "cosim-fmus-nolock").is_dir() and (tmp_path / "other-dir").is_dir()
    assert remove_stale(tmp_path / "missing") == []


def test_a_normal_exit_removes_the_directory_and_a_new_process_cleans_the_killed(tmp_path):
    proc, d = _holder(tmp_path)
    _kill(proc)
    code = (
        f"import sys; sys.path.insert(0, {str(ROOT)!r}); "
        "from cosim.fmi.files import process_tmp_dir; print(process_tmp_dir())"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={**os.environ, "TMPDIR": str(tmp_path)},
        timeout=60,
        check=True,
    )
    assert not d.exists()  # the stale one, removed by the new process
    assert not Path(out.stdout.strip()).exists()  # the new one, removed at its exit
    assert not list(tmp_path.iterdir())
