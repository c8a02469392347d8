"""The stepping loop in C (cosim/algorithm/native.py) against the Python loop it replaces:
the same rows bit for bit, the same status, message, steps and stop time, for the algorithms,
multi-rate holds, truncated last steps, record intervals, streamed rows, failures, NaN/inf, a
stop condition's box, progress and interrupts; and when each loop runs."""

from __future__ import annotations

import signal
import threading

import numpy as np
import pytest

import cosim
from cosim import scenario
from cosim.algorithm import native
from tests.test_master import clock_probe, faulty, two_lags

pytestmark = pytest.mark.skipif(
    native.library() is None, reason="no C compiler: the Python loop only"
)


def _both(monkeypatch, s, **kwargs):
    """(Python loop's result, C loop's result) of scenario ``s``; checks which loop ran."""
    ran = []
    real_run = native.run

    def counting(*args, **kw):
        ran.append("c")
        return real_run(*args, **kw)

    monkeypatch.setattr(native, "run", counting)
    monkeypatch.setenv(native.LOOP_ENV, "python")
    py = cosim.run(s.copy(), **kwargs)
    assert ran == []
    monkeypatch.delenv(native.LOOP_ENV)
    c = cosim.run(s.copy(), **kwargs)
    assert ran == ["c"], "the C loop did not run"
    return py, c


def _same(py, c):
    assert (c.status, c.message, c.failed_instance, c.steps, c.stop_time) == (
        py.status,
        py.message,
        py.failed_instance,
        py.steps,
        py.stop_time,
    )
    assert c.time.tobytes() == py.time.tobytes()
    assert c.values.tobytes() == py.values.tobytes()


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("step_b", [1, 3])
@pytest.mark.rule("master-c-loop-identical")
def test_algorithms_and_multirate_holds(write_scenario, monkeypatch, algorithm, step_b):
    s = scenario.load(two_lags(write_scenario, algorithm, step_b=step_b * 1e-3, n=10))
    py, c = _both(monkeypatch, s)
    assert py.status == "ok" and len(py.time) == 11
    _same(py, c)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_truncated_last_step_and_record_interval(write_scenario, monkeypatch, algorithm):
    s = clock_probe(write_scenario, algorithm, 3, 1, True, n=10)
    py, c = _both(monkeypatch, s)
    _same(py, c)
    s = scenario.load(two_lags(write_scenario, algorithm, step_b=2e-3, n=13))
    s.record_interval = 4e-3
    py, c = _both(monkeypatch, s)
    assert len(py.time) == 5  # 0, 4, 8, 12 ms and the stop time
    _same(py, c)


@pytest.mark.parametrize(
    "mode, fail_at, extra",
    [
        (0, 0.005, ""),  # fmi2Discard inside a step
        (1, 0.003, ""),  # NaN at a connection (Gauss-Seidel)
        (1, 0.003, 'algorithm = "jacobi"'),  # NaN first seen in a recorded row
    ],
    ids=["discard", "nan-input", "nan-row"],
)
@pytest.mark.rule("master-c-loop-identical")
def test_failures_stop_at_the_same_point_with_the_same_message(
    write_scenario, monkeypatch, mode, fail_at, extra
):
    py, c = _both(monkeypatch, faulty(write_scenario, mode=mode, fail_at=fail_at, extra=extra))
    assert py.status == "diverged" and py.failed_instance == "f"
    _same(py, c)


@pytest.mark.rule("master-stop-box")
def test_a_box_stop_condition_stops_at_the_same_row(write_scenario, monkeypatch):
    calls = []

    def stop(t, values):
        calls.append(t)
        return "clock ran too far" if values["clock.t"] > 0.0025 else None

    stop.box = {"clock.t": (0.0, 0.0025)}
    s = faulty(write_scenario, mode=0, fail_at=1.0)
    py, c = _both(monkeypatch, s, stop_condition=stop)
    assert py.status == "diverged" and "clock ran too far" in py.message
    _same(py, c)
    assert calls == [py.time[-1], c.time[-1]]  # once per run: the row outside the box


@pytest.mark.rule("master-stop-box")
def test_a_box_row_the_condition_lets_pass_is_kept(write_scenario, monkeypatch):
    """Outside the box but the condition answers no: the row counts and the run goes on."""
    calls = []

    def stop(t, values):
        calls.append(t)
        return None

    stop.box = {"clock.t": (0.0, 0.0065)}
    py, c = _both(monkeypatch, faulty(write_scenario, mode=0, fail_at=1.0), stop_condition=stop)
    assert py.status == "ok" and len(py.time) == 11
    _same(py, c)
    assert len(calls) == 2 * 4  # 7, 8, 9 and 10 ms, in each run


def test_progress_is_called_at_the_same_points(write_scenario, monkeypatch):
    seen = {"python": [], "c": []}
    which = ["python"]

    def progress(t, t0, t1):
        seen[which[0]].append((t, t0, t1))

    s = faulty(write_scenario, mode=0, fail_at=1.0)
    monkeypatch.setenv(native.LOOP_ENV, "python")
    cosim.run(s.copy(), progress=progress, progress_every=3)
    monkeypatch.delenv(native.LOOP_ENV)
    which[0] = "c"
    cosim.run(s.copy(), progress=progress, progress_every=3)
    assert seen["c"] == seen["python"] and len(seen["c"]) == 5  # 0, 3, 6, 9 ms and the end


class _Rows:
    """A sink that keeps what it is given, in chunks of 3 rows."""

    chunk_rows = 3

    def __init__(self):
        self.times, self.values = [], []

    def write(self, times, values):
        self.times.append(np.array(times))
        self.values.append(np.array(values))

    def close(self):
        pass


def test_streamed_rows_flush_at_the_same_rows(write_scenario, monkeypatch):
    s = scenario.load(two_lags(write_scenario, "gauss-seidel", step_b=2e-3, n=10))
    sinks = {"python": _Rows(), "c": _Rows()}
    monkeypatch.setenv(native.LOOP_ENV, "python")
    cosim.run(s.copy(), sinks=[sinks["python"]])
    monkeypatch.delenv(native.LOOP_ENV)
    cosim.run(s.copy(), sinks=[sinks["c"]])
    a, b = sinks["python"], sinks["c"]
    assert [len(t) for t in b.times] == [len(t) for t in a.times] == [3, 3, 3, 2]
    assert np.concatenate(b.times).tobytes() == np.concatenate(a.times).tobytes()
    assert np.concatenate(b.values).tobytes() == np.concatenate(a.values).tobytes()


@pytest.mark.rule("master-c-loop-identical")
def test_the_paper_scenario_is_bit_identical(monkeypatch, project_fmus):
    """The three project FMUs at 1 ms with the scenario's stop condition (its box)."""
    from tests.test_paper_scenario import SCENARIOS

    s = scenario.load(SCENARIOS / "paper.toml")
    s = scenario.apply_option(s, "eps", 1e-3)
    for f in s.fmus.values():
        f.path = project_fmus[f.path.stem]
    scenario.set_times(s, None, 0.2)
    scenario.validate(s)
    py, c = _both(monkeypatch, s)
    assert py.status == "ok"
    _same(py, c)


@pytest.mark.rule("master-signals")
def test_an_interrupt_stops_the_c_loop_with_its_rows(write_scenario, monkeypatch):
    """SIGINT while the C loop runs: interrupted, the rows done kept (a long run: 200000
    steps of two lags: seconds, stopped after 0.3 s)."""
    s = scenario.load(two_lags(write_scenario, "gauss-seidel", n=200000))
    timer = threading.Timer(0.3, signal.raise_signal, (signal.SIGINT,))
    from cosim.algorithm import signals

    try:
        with signals.deferred():
            timer.start()
            r = cosim.run(s)
        timer.join()
    finally:  # deferred() keeps the signal seen for its caller: clear it for the next runs
        signals.STATE.signum = signals.STATE.count = 0
    assert r.status == "interrupted", r.message
    # the rows end at the point reached (its row recorded before the loop stopped)
    assert 0 < r.steps < 200000 and len(r.time) == r.steps + 1 and r.time[-1] == r.stop_time
    assert np.all(np.isfinite(r.values))


@pytest.mark.rule("master-c-loop-fallback")
def test_which_loop_runs(write_scenario, monkeypatch):
    """The C loop needs a plain fixed-step run: not with iterated loops, nor a stop condition
    without a box (the Python loop calls it anyway), nor with COSIM_LOOP=python."""
    ran = []
    real_run = native.run
    monkeypatch.setattr(native, "run", lambda *a, **k: (ran.append(1), real_run(*a, **k))[1])
    s = faulty(write_scenario, mode=0, fail_at=1.0)
    cosim.run(s.copy())
    assert ran == [1]
    cosim.run(s.copy(), stop_condition=lambda t, v: None)
    assert ran == [1]
    monkeypatch.setenv(native.LOOP_ENV, "python")
    cosim.run(s.copy())
    assert ran == [1]
    monkeypatch.delenv(native.LOOP_ENV)
    it = scenario.load(two_lags(write_scenario, "gauss-seidel"))
    it.coupling.algebraic_loops = "iterate"
    r = cosim.run(it)
    assert r.status == "ok" and ran == [1]


@pytest.mark.rule("master-c-loop-fallback")
def test_an_unwritable_cache_compiles_the_loop_elsewhere(tmp_path):
    """The loop's cache directory cannot be made (here: under a regular file, which fails even
    for root): it is compiled into the temporary directory instead; no run fails for it."""
    import os
    import subprocess
    import sys

    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    code = (
        "import tempfile; from cosim.algorithm import native; lib = native.library(); "
        "import os; print(lib is not None and os.path.dirname(lib._name) == "
        "os.path.join(tempfile.gettempdir(), 'biglide-cosim-loop'))"
    )
    env = dict(os.environ, COSIM_LOOP_CACHE=str(blocker / "cache"))
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "True"


def test_a_call_that_runs_out_of_time_resumes_where_it_stopped(write_scenario, monkeypatch):
    """BUDGET = 0: every call of the C loop returns after one base step (as with FMUs slower
    than the time budget); the run is still the Python loop's, bit for bit."""
    monkeypatch.setattr(native, "BUDGET", 0.0)
    s = scenario.load(two_lags(write_scenario, "jacobi", step_b=3e-3, n=10))
    py, c = _both(monkeypatch, s)
    _same(py, c)
    py, c = _both(monkeypatch, faulty(write_scenario, mode=1, fail_at=0.003))
    _same(py, c)


def test_progress_at_a_row_the_box_condition_lets_pass(write_scenario, monkeypatch):
    """A record point outside the box, the condition answering no, and a progress point at the
    same base step: both happen, as in the Python loop."""
    seen = {"python": [], "c": []}
    which = ["python"]

    def stop(t, values):
        seen[which[0]].append(("stop", t))
        return None

    stop.box = {"clock.t": (0.0, 0.0055)}

    def progress(t, t0, t1):
        seen[which[0]].append(("progress", t))

    s = faulty(write_scenario, mode=0, fail_at=1.0)
    monkeypatch.setenv(native.LOOP_ENV, "python")
    cosim.run(s.copy(), progress=progress, progress_every=3, stop_condition=stop)
    monkeypatch.delenv(native.LOOP_ENV)
    which[0] = "c"
    cosim.run(s.copy(), progress=progress, progress_every=3, stop_condition=stop)
    assert seen["c"] == seen["python"]
    assert ("progress", 0.006) in seen["c"] and ("stop", 0.006) in seen["c"]


def test_the_c_loops_clean_time_is_pythons():
    """The record rows' times: the C loop's shortcut (an integer and one exact power of ten)
    gives the double that float(f"{t:.15g}") gives, on grids of every kind of step, random
    times over 40 decades and the edges (powers of ten, ...5 at the 16th digit, negatives)."""
    import ctypes

    from cosim.algorithm.timegrid import clean_time

    lib = native.library()
    if lib is None:
        pytest.skip("no C compiler: the Python loop runs")
    f = lib.cosim_clean_time
    f.argtypes, f.restype = [ctypes.c_double], ctypes.c_double
    rng = np.random.default_rng(7)
    times = []
    for h in (1e-4, 1e-3, 3e-4, 2.5e-5, 1 / 3, 0.1, 7e-6, 1e-7, 0.02, 1.1e-3):
        for t0 in (0.0, 0.1, -1.0, 12.5):
            times += [t0 + n * h for n in range(0, 20000, 7)]
    times += list(10.0 ** rng.uniform(-20, 20, 300_000) * rng.choice([-1, 1], 300_000))
    times += list(rng.uniform(0, 100, 300_000))
    for e in range(-25, 25):
        p = 10.0**e
        times += [
            p,
            np.nextafter(p, 0),
            np.nextafter(p, 2 * p),
            0.5 * p,
            9.999999999999995 * p,
            1.000000000000005 * p,
            1.2345678901234550 * p,
            1.23456789012345e0 * p,
        ]
    times += [0.0, -0.0, 5e-324, 1.7976931348623157e308, float("inf"), float("-inf")]
    bad = [
        (t, f(t), clean_time(t))
        for t in times
        if f(t) != clean_time(t) or np.signbit(f(t)) != np.signbit(clean_time(t))
    ]
    assert len(times) > 700_000 and not bad[:5], bad[:5]
    assert np.isnan(f(float("nan")))
