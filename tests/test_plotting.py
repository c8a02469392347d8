"""The plot hooks in a forked plotting process (cosim/observer/plotting.py), through ``cosim run``:
the same answers as in the master's process, halves drawn side by side, a hook's exception
and a crash of the plotting process reported with the results kept, bad settings refused."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from functools import partial
from pathlib import Path

import pytest

from tests.hostile.corpus import cosim as run_cli
from tests.test_cli import SCENARIO
from tests.test_paper_scenario import scenario_dir  # noqa: F401 - fixture

HOOKS = """
import os, signal
from pathlib import Path

PRELOADED = []

def preload():
    PRELOADED.append(os.getpid())

def master_pid(result, output_dir):
    return {"master_pid": os.getpid()}

def halves(result, output_dir, part=None):
    k = -1 if part is None else part[0]
    name = f"part{k}.txt"
    Path(output_dir, name).write_text(str(len(result.time)))
    return {"figures": [name], f"pid{k}": os.getpid(), f"preloaded{k}": list(PRELOADED)}
halves.preload = preload

def whole(result, output_dir, scenario=None):
    return {"whole_pid": os.getpid(), "description": scenario.description}

def kwargs_only(result, output_dir, **options):
    Path(output_dir, "calls.txt").open("a").write(repr(sorted(options)) + "\\n")
    return {"kwargs_figures": ["k.png"]}

def broken(result, output_dir):
    raise RuntimeError("plot bug")

def crash(result, output_dir):
    os.kill(os.getpid(), signal.SIGSEGV)

def crash_second(result, output_dir, part=None):
    if part[0] == 1:
        os.kill(os.getpid(), signal.SIGSEGV)
    return {"figures": ["first"]}
"""


cosim = partial(run_cli, timeout=120)


@pytest.fixture
def scenario(write_scenario, tmp_path):
    (tmp_path / "post.py").write_text(HOOKS)

    def make(*plots: str) -> Path:
        text = 'description = "plots test"\n' + SCENARIO
        return write_scenario(
            text + '[postprocess]\nhooks = ["post.py:master_pid"]\n'
            f"plots = {json.dumps(list(plots))}\n"
        )

    return make


def _metrics(out: Path) -> dict:
    return json.loads((out / "metrics.json").read_text())


@pytest.mark.rule("master-plots-parts")
def test_halves_in_two_processes_beside_the_master(scenario, tmp_path):
    path = scenario("post.py:halves", "post.py:whole")
    out = tmp_path / "o"
    p = cosim("run", path, "--output-dir", out)
    assert p.returncode == 0, p.stderr
    m = _metrics(out)
    assert m["figures"] == ["part0.txt", "part1.txt"]  # joined in the order of the parts
    assert (out / "part0.txt").read_text() == (out / "part1.txt").read_text() == "11"
    pids = {m["master_pid"], m["pid0"], m["pid1"]}
    assert len(pids) == 3 and m["whole_pid"] == m["pid0"]
    # the preload ran once, in the first plotting process, before it forked the second
    assert m["preloaded0"] == m["preloaded1"] == [m["pid0"]]
    assert m["description"] == "plots test" and m["status"] == "ok"


@pytest.mark.rule("master-plots-parts")
def test_a_kwargs_hook_is_called_once_without_part(scenario, tmp_path):
    out = tmp_path / "o"
    p = cosim("run", scenario("post.py:kwargs_only"), "--output-dir", out)
    assert p.returncode == 0, p.stderr
    assert (out / "calls.txt").read_text() == "['plots', 'scenario']\n"
    assert _metrics(out)["kwargs_figures"] == ["k.png"]


@pytest.mark.rule("master-plots-identical")
def test_inline_gives_the_same_answers_in_the_master(scenario, tmp_path):
    path = scenario("post.py:halves", "post.py:whole")
    out = tmp_path / "o"
    p = cosim("run", path, "--output-dir", out, env={"COSIM_PLOTS": "inline"})
    assert p.returncode == 0, p.stderr
    m = _metrics(out)
    assert m["figures"] == ["part-1.txt"]  # called once, without part
    assert m["pid-1"] == m["whole_pid"] == m["master_pid"] and m["preloaded-1"] == []


def test_an_exception_in_a_plot_hook_is_reported(scenario, tmp_path):
    out = tmp_path / "o"
    p = cosim("run", scenario("post.py:broken", "post.py:whole"), "--output-dir", out)
    assert p.returncode == 1 and "post.py:broken: RuntimeError: plot bug" in p.stderr
    m = _metrics(out)
    assert m["postprocess_errors"] == ["post.py:broken: RuntimeError: plot bug"]
    assert m["description"] == "plots test" and (out / "results.csv").exists()


@pytest.mark.parametrize(
    "hook, said",
    [
        ("post.py:crash", "post.py:crash: the plotting process died of signal 11 (SIGSEGV)"),
        (
            "post.py:crash_second",
            "post.py:crash_second: the plotting process died of signal 11 "
            "(SIGSEGV) (second half of its figures)",
        ),
    ],
)
@pytest.mark.rule("master-plots-crash")
def test_a_crashed_plotting_process_is_reported(scenario, tmp_path, hook, said):
    out = tmp_path / "o"
    p = cosim("run", scenario(hook), "--output-dir", out)
    assert p.returncode == 1, p.stderr
    m = _metrics(out)
    assert m["postprocess_errors"] == [said] and said in p.stderr
    assert m["status"] == "ok" and m["steps"] == 10 and (out / "results.csv").exists()
    if hook.endswith("second"):
        assert m["figures"] == ["first"]  # the first half's answer is kept


@pytest.mark.rule("master-plots-knob")
def test_a_bad_plots_mode_is_refused(scenario, tmp_path):
    out = tmp_path / "o"
    p = cosim("run", scenario("post.py:whole"), "--output-dir", out, env={"COSIM_PLOTS": "threads"})
    assert p.returncode == 2
    assert "COSIM_PLOTS='threads': allowed are 'process' and 'inline'" in p.stderr
    assert not out.exists()


def test_no_plotting_process_is_left_after_a_refused_run(scenario, tmp_path):
    # refused after the fork: the FMU is looked for once the plotting process has started
    good = scenario("post.py:whole").read_text()
    path = tmp_path / "bad.toml"
    path.write_text(good.replace('[fmus.lag]\npath = "', '[fmus.lag]\npath = "missing/'))
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cosim",
            "run",
            str(path),
            "--output-dir",
            str(tmp_path / "o"),
            "--no-build",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    _, err = p.communicate(timeout=60)  # a plotting child left waiting would hold the pipes
    assert p.returncode == 2 and "FMU file not found" in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.rule("master-plots-identical")
def test_paper_figures_identical_in_both_modes(scenario_dir, tmp_path):  # noqa: F811
    outs = {}
    for mode in ("process", "inline"):
        outs[mode] = tmp_path / mode
        p = cosim(
            "run",
            scenario_dir / "paper.toml",
            "--eps",
            "1e-3",
            "-d",
            "0.05",
            "--output-dir",
            outs[mode],
            env={"COSIM_PLOTS": mode},
        )
        assert p.returncode == 0, p.stderr
    figures = _metrics(outs["process"])["figures"]
    assert (
        figures
        == _metrics(outs["inline"])["figures"]
        == [
            "trajectory.png",
            "radial_error.png",
            "velocities.png",
            "forces.png",
            "internal_forces.png",
        ]
    )
    for f in figures:
        assert (outs["process"] / f).read_bytes() == (outs["inline"] / f).read_bytes(), f


def test_the_pipe_carries_a_long_run_and_says_when_the_other_side_is_gone():
    import threading

    import numpy as np

    from cosim.observer import plotting

    rows = np.random.default_rng(1).random((300_000, 36))  # 86 MB: many pipe buffers
    r, w = os.pipe()
    got = []
    reader = threading.Thread(target=lambda: got.extend([plotting._recv(r), plotting._recv(r)]))
    reader.start()
    plotting._send(w, {"rows": rows})
    os.write(w, plotting._LEN.pack(100) + b"cut")  # a message cut short by a death
    os.close(w)
    reader.join(60)
    os.close(r)
    assert np.array_equal(got[0]["rows"], rows)
    assert got[1] is None


@pytest.mark.parametrize("sig, code", [("SIGTERM", 143), ("SIGINT", 130)])
@pytest.mark.rule("master-plots-interrupted")
def test_an_interrupt_of_the_whole_group_still_gets_the_figures(scenario, tmp_path, sig, code):
    """A terminal's Ctrl-C (or a SIGTERM to the process group) reaches the plotting process
    too: it ignores it, and draws the rows the interrupted run kept."""
    import signal
    import time

    path = scenario("post.py:halves")
    path.write_text(path.read_text().replace("stop_time = 0.01", "stop_time = 3000.0"))
    out = tmp_path / "o"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim", "run", str(path), "--output-dir", str(out), "-q"],
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while not (out / ".cosim.lock").exists():
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.05)
        time.sleep(2.0)  # stepping by now, even on a loaded machine (the FMUs load first)
        os.killpg(proc.pid, getattr(signal, sig))
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == code, err
    m = _metrics(out)
    assert m["status"] == "interrupted" and "postprocess_errors" not in m, m
    assert m["figures"] == ["part0.txt", "part1.txt"]
    rows = (out / "part0.txt").read_text()
    assert int(rows) > 1 and rows == (out / "part1.txt").read_text()


@pytest.mark.rule("master-plots-threads")
def test_no_fork_with_other_threads_running(monkeypatch, tmp_path):
    import threading

    from cosim.observer import plotting

    hooks = [("x", lambda result, output_dir: {})]
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        assert plotting.start(hooks, tmp_path) is None  # drawn in the caller after the run
    finally:
        stop.set()
        t.join()
    monkeypatch.setenv("COSIM_PLOTS", "inline")
    assert plotting.start(hooks, tmp_path) is None
    monkeypatch.setenv("COSIM_PLOTS", "bad")
    with pytest.raises(ValueError, match="COSIM_PLOTS='bad'"):
        plotting.start(hooks, tmp_path)
    monkeypatch.setenv("COSIM_PLOTS", "process")
    p = plotting.start(hooks, tmp_path)
    if threading.active_count() > 1:  # a thread an earlier test left (Dask's offload pool)
        assert p is None
    else:
        assert p is not None
        p.close()  # ends without drawing: nothing submitted
