"""Tests of ``cosim sweep`` (cosim/sweep/) on the master's tiny test FMUs.

The system: two first-order lags in a feedback loop (``a`` and ``b``, CosimTestLag), a
post-processing hook computing two metrics, which also crashes the run's process
(SIGSEGV) or hangs when the parameter ``a.a`` has the value 13 or 14 -- a stand-in for a
crashing or hanging FMU.

A real Dask cluster is started by a module fixture on 127.0.0.1: ``dask scheduler`` and two
``dask worker`` processes (subprocesses, stopped at the end).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cosim import sweep as sw
from cosim.app import sweep as sweep_cli
from cosim.sweep import study as st

REPO = Path(__file__).resolve().parents[1]
VENV_BIN = Path(sys.executable).parent

HOOK = """
import os, signal, time

def metrics(result, output_dir=None, scenario=None, **_):
    a = scenario.fmus["a"].parameters.get("a")
    if a == 13.0:
        os.kill(os.getpid(), signal.SIGSEGV)   # a crashing FMU, for the sweep
    if a == 14.0:
        time.sleep(60)                          # a hanging one
    x = result["a.x"]
    return {"x_end": float(x[-1]), "x_abs_max": float(abs(x).max()),
            "units": {"x_end": "1"}}
"""

SCENARIO = """
[simulation]
stop_time = 0.2
base_step = 1e-3
algorithm = "gauss-seidel"
[fmus.a]
path = "{CosimTestLag}"
parameters = {{ a = 2.0, b = 1.0, x0 = 1.0 }}
[fmus.b]
path = "{CosimTestLag}"
parameters = {{ a = 1.0, b = -1.0 }}
[[connections]]
from = "a.x"
to = "b.u"
[[connections]]
from = "b.x"
to = "a.u"
[record]
variables = ["a.x", "b.x"]
[postprocess]
hooks = ["hook.py:metrics"]
[options.gain]
set = ["b.b"]
help = "feedback gain"
[options.eps]
step = ["b"]
help = "communication step of b"
"""


@pytest.fixture(scope="module")
def system(tmp_path_factory, test_fmus) -> Path:
    """The directory holding lag.toml and hook.py."""
    d = tmp_path_factory.mktemp("sweep_system")
    (d / "hook.py").write_text(HOOK)
    (d / "lag.toml").write_text(SCENARIO.format(CosimTestLag=test_fmus["CosimTestLag"]))
    return d


def write_study(directory: Path, text: str, name: str = "study.toml") -> Path:
    p = directory / name
    p.write_text(f'[study]\nscenario = "lag.toml"\n{text}')
    return p


def journal(out: Path) -> list[dict]:
    return sw.read_journal(out / sw.JOURNAL)


# --------------------------------------------------------------------------------------
# the study file


def test_expansion_grid_cases_random(system):
    p = write_study(
        system,
        """
[base]
"simulation.duration" = 0.05
[grid]
"options.gain" = [-1, -2]
"simulation.algorithm" = ["jacobi", "gauss-seidel"]
[[cases]]
"a.a" = 1.0
[[cases]]
"a.a" = 3.0
[random]
samples = 3
seed = 7
parameters = { "fmus.a.parameters.x0" = { uniform = [0.5, 1.5] } }
""",
        "expand.toml",
    )
    s = st.load_study(p)
    assert len(s.runs) == 2 * 2 * 2 * 3
    assert len({r.id for r in s.runs}) == len(s.runs)
    assert s.swept == ["a.a", "options.gain", "simulation.algorithm", "fmus.a.parameters.x0"]
    again = st.load_study(p)
    assert [r.id for r in again.runs] == [r.id for r in s.runs]  # stable ids, same samples
    assert all(0.5 <= r.overrides["fmus.a.parameters.x0"] <= 1.5 for r in s.runs)
    # ids: the key order and 1 vs 1.0 do not matter
    assert st.run_id({"x.y": 1, "a.b": "s"}) == st.run_id({"a.b": "s", "x.y": 1.0})


def test_overrides_use_the_scenario_mechanisms(system):
    from cosim import scenario as sc

    base = sc.load(system / "lag.toml")
    s = st.apply_overrides(
        base,
        {
            "options.eps": 4e-3,
            "options.gain": -3.0,
            "simulation.macro_step": 2e-3,
            "a.a": 5.0,
            "simulation.duration": 0.1,
            "fmus.a.step": 4e-3,
        },
    )
    assert s.base_step == 2e-3 and s.fmus["b"].step == 4e-3 and s.fmus["a"].step == 4e-3
    assert s.fmus["b"].parameters["b"] == -3.0 and s.fmus["a"].parameters["a"] == 5.0
    assert s.stop_time == pytest.approx(0.1)
    assert base.base_step == 1e-3 and base.fmus["a"].parameters["a"] == 2.0  # untouched


BAD_STUDIES = {
    "unknown parameter": (
        '[grid]\n"a.aa" = [1.0, 2.0]\n',
        ["a.aa = 1.0", "has no variable 'aa'", "did you mean 'a'"],
    ),
    "unknown instance": ('[grid]\n"plant.a" = [1.0, 2.0]\n', ["unknown instance 'plant'"]),
    "unknown option": ('[grid]\n"options.gian" = [1.0]\n', ["options.gian", "did you mean 'gain'"]),
    "unknown simulation field": (
        '[grid]\n"simulation.base_stpe" = [1e-3]\n',
        ["did you mean 'base_step'"],
    ),
    "unknown table": ('[gird]\n"a.a" = [1.0]\n', ["unknown key 'gird'", "did you mean 'grid'"]),
    "unknown study key": (
        'isolaton = "worker"\n[grid]\n"a.a" = [1.0]\n',
        ["did you mean 'isolation'"],
    ),
    "empty grid list": ('[grid]\n"a.a" = []\n', ["grid.'a.a'", "empty list"]),
    "empty grid": ("[grid]\n", ["empty grid"]),
    "scalar grid value": ('[grid]\n"a.a" = 1.0\n', ["expected a non-empty array"]),
    "bad algorithm": (
        '[grid]\n"simulation.algorithm" = ["jacobi", "jacoby"]\n',
        ["'jacoby' is not allowed", "did you mean 'jacobi'"],
    ),
    "negative step": ('[grid]\n"options.eps" = [1e-3, -1e-3]\n', ["-0.001", "positive number"]),
    "step not a multiple": (
        '[grid]\n"fmus.b.step" = [1e-3, 1.5e-3]\n',
        ["not an integer multiple of base_step"],
    ),
    "wrong type": ('[grid]\n"a.a" = [1.0, "fast"]\n', ["'fast'", "type Real"]),
    "bad distribution": (
        '[random]\nsamples = 2\nparameters = { "a.a" = { unifrom = [1, 2] } }\n',
        ["did you mean 'uniform'"],
    ),
    "missing scenario": ('[grid]\n"a.a" = [1.0]\n', ["scenario file not found"]),
    "bad metric op": (
        '[grid]\n"a.a" = [1.0]\n[metrics]\ne = { rms_dif = ["a.x", "b.x"] }\n',
        ["metrics.e", "did you mean 'rms_diff'"],
    ),
    "metric signal not recorded": (
        '[grid]\n"a.a" = [1.0]\n[metrics]\ne = { rms = "a.u" }\n',
        ["metrics.e", "'a.u' is recorded by no run"],
    ),
}


@pytest.mark.parametrize("case", list(BAD_STUDIES))
def test_bad_study_exits_2_before_any_run(system, tmp_path, capsys, case):
    text, expected = BAD_STUDIES[case]
    p = write_study(system, text, f"bad_{case.replace(' ', '_')}.toml")
    if case == "missing scenario":
        p.write_text(p.read_text().replace('"lag.toml"', '"nowhere.toml"'))
    out = tmp_path / "out"
    assert sweep_cli.main([str(p), "--output-dir", str(out), "-q"]) == 2
    err = capsys.readouterr().err
    for e in expected:
        assert e in err, err
    assert not out.exists()  # nothing ran, nothing written


def test_signal_metrics(system, tmp_path):
    import numpy as np

    import cosim
    from cosim import scenario as sc

    p = write_study(
        system,
        """
[grid]
"a.a" = [1.0]
[metrics]
d_rms = { rms_diff = ["a.x", "b.x"] }
d_max = { max_abs_diff = ["a.x", "b.x"], after = 0.1 }
x_final = { final = "a.x" }
x_mean = { mean = "a.x" }
x_iae = { integral_abs = "a.x" }
x_inc = { max_abs_increment = "a.x" }
""",
        "metrics.toml",
    )
    study = st.load_study(p)
    row = sw.run_in_process(sw.make_task(study, study.runs[0]))["row"]
    r = cosim.run(st.apply_overrides(sc.load(system / "lag.toml"), study.runs[0].overrides))
    t, a, b = r.time, r["a.x"], r["b.x"]
    d = a - b
    assert row["d_rms"] == pytest.approx(np.sqrt(np.trapezoid(d * d, t) / (t[-1] - t[0])))
    assert row["d_max"] == pytest.approx(np.abs(d[t >= 0.1 - 1e-12]).max())
    assert row["x_final"] == a[-1] == row["x_end"]
    assert row["x_mean"] == pytest.approx(np.trapezoid(a, t) / (t[-1] - t[0]))
    assert row["x_iae"] == pytest.approx(np.trapezoid(np.abs(a), t))
    assert row["x_inc"] == pytest.approx(np.abs(np.diff(a)).max())


def test_dry_run_lists_runs(system, capsys):
    p = write_study(system, '[grid]\n"a.a" = [1.0, 2.0]\n', "dry.toml")
    assert sweep_cli.main([str(p), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "2 runs" in out and "a.a=1.0" in out


# --------------------------------------------------------------------------------------
# a real Dask cluster: dask scheduler + 2 dask worker subprocesses on 127.0.0.1


def _stop(procs):
    for p in procs:
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
    for p in procs:
        try:
            p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """``(address, [worker processes])``; everything is stopped at the end of the module."""
    d = tmp_path_factory.mktemp("dask")
    sched_file = d / "scheduler.json"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    procs = []
    logs = []
    try:
        log = open(d / "scheduler.log", "wb")
        logs.append(log)
        procs.append(
            subprocess.Popen(
                [
                    str(VENV_BIN / "dask"),
                    "scheduler",
                    "--host",
                    "127.0.0.1",
                    "--port",
                    "0",
                    "--no-dashboard",
                    "--dashboard-address",
                    "127.0.0.1:0",  # its HTTP server too
                    "--scheduler-file",
                    str(sched_file),
                ],
                stdout=log,
                stderr=log,
                env=env,
                start_new_session=True,
                cwd=d,
            )
        )
        deadline = time.monotonic() + 60
        while not sched_file.exists():
            assert time.monotonic() < deadline, (d / "scheduler.log").read_text()
            time.sleep(0.1)
        time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        for i in range(2):
            log = open(d / f"worker{i}.log", "wb")
            logs.append(log)
            procs.append(
                subprocess.Popen(
                    [
                        str(VENV_BIN / "dask"),
                        "worker",
                        address,
                        "--nthreads",
                        "1",
                        "--host",
                        "127.0.0.1",
                        "--no-dashboard",
                        "--dashboard-address",
                        "127.0.0.1:0",
                        "--name",
                        f"w{i}",
                    ],
                    stdout=log,
                    stderr=log,
                    env=env,
                    start_new_session=True,
                    cwd=d,
                )
            )
        from distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
        yield address, procs
    finally:
        _stop(procs)
        for log in logs:
            log.close()


def worker_pids(address: str) -> dict[str, int]:
    from distributed import Client

    with Client(address, timeout="30s") as c:
        c.wait_for_workers(2, timeout=60)
        return c.run(os.getpid)


METRICS = ["x_end", "x_abs_max", "stop_time", "steps"]


def test_sweep_on_dask_cluster_equals_local_runs(system, tmp_path, dask_cluster):
    address, _ = dask_cluster
    p = write_study(
        system,
        """
[grid]
"options.gain" = [-1.0, -2.0, -4.0]
"simulation.algorithm" = ["jacobi", "gauss-seidel"]
""",
        "cluster.toml",
    )
    out = tmp_path / "out"
    assert sweep_cli.main([str(p), "--scheduler", address, "--output-dir", str(out), "-q"]) == 0
    import pandas as pd

    df = pd.read_parquet(out / sw.SWEEP_PARQUET)
    csv = pd.read_csv(out / sw.SWEEP_CSV)
    study = st.load_study(p)
    assert len(df) == len(csv) == len(study.runs) == 6
    assert list(df["run_id"]) == [r.id for r in study.runs]
    assert set(df["status"]) == {"ok"}
    assert df["worker"].str.startswith("tcp://127.0.0.1:").all()
    for c in ["options.gain", "simulation.algorithm", "wall_time_s", "pid", *METRICS]:
        assert c in df.columns
    # the same runs made locally, one by one, in this process
    for r in study.runs:
        local = sw.run_in_process(sw.make_task(study, r))["row"]
        row = df[df["run_id"] == r.id].iloc[0]
        assert local["status"] == "ok"
        for m in METRICS:
            assert row[m] == local[m], (r.varied, m)
    assert (out / sw.PLOTS_DIR / "metrics_vs_options_gain.png").exists()


CRASH_STUDY = """
timeout = 3
retries = 0
[grid]
"a.a" = [1.0, 13.0, 14.0, 2.0, 3.0, 4.0]
"""


def _check_crash_rows(out: Path, isolation: str) -> dict:
    rows = sw.finished_rows(journal(out))
    by_a = {r["a.a"]: r for r in rows.values()}
    assert len(journal(out)) == 6  # every run, exactly once
    for a in (1.0, 2.0, 3.0, 4.0):
        r = by_a[a]
        assert r["status"] == "ok", (a, r["status"], r.get("isolation"), r.get("message"))
        assert by_a[a]["x_end"] == pytest.approx(by_a[a]["x_end"])  # a finite metric
    assert by_a[13.0]["status"] == "crashed" and "SIGSEGV" in by_a[13.0]["message"]
    assert by_a[14.0]["status"] == "timeout"
    if isolation == "auto":
        # the crashing and the hanging run ended in a child process, after their worker died
        assert by_a[13.0]["isolation"] == by_a[14.0]["isolation"] == "subprocess (fallback)"
        assert {by_a[a]["isolation"] for a in (1.0, 2.0, 3.0, 4.0)} <= {
            "worker",
            "subprocess (fallback)",
        }
        assert any(by_a[a]["isolation"] == "worker" for a in (1.0, 2.0, 3.0, 4.0))
    else:
        assert {r["isolation"] for r in rows.values()} == {"subprocess"}
    return by_a


@pytest.mark.parametrize("isolation", ["auto", "subprocess"])
def test_crashing_and_hanging_runs_fail_alone(system, tmp_path, dask_cluster, isolation):
    """On a cluster with Dask's default allowed-failures (3): in-worker runs (auto) that crash
    or hang their worker end up in a child process; no finished run is lost."""
    address, _ = dask_cluster
    p = write_study(system, CRASH_STUDY, "crash.toml")
    out = tmp_path / "out"
    assert (
        sweep_cli.main(
            [
                str(p),
                "--scheduler",
                address,
                "--output-dir",
                str(out),
                "-q",
                "--no-plots",
                "--isolation",
                isolation,
            ]
        )
        == 1
    )
    _check_crash_rows(out, isolation)
    # both workers are (again) alive and serve further sweeps
    from distributed import Client

    with Client(address, timeout="30s") as c:
        c.wait_for_workers(2, timeout=60)
    assert len(worker_pids(address)) == 2


def test_short_runs_travel_in_batches(system, tmp_path, dask_cluster, monkeypatch):
    """60 one-step runs: once runs are timed, one task carries several (batches of about
    BATCH_SECONDS, raised here: the test FMU's instantiation alone takes tens of ms on a
    loaded machine); every run is in the journal exactly once, with the metrics of the
    same run made alone."""
    from cosim.sweep import execution

    monkeypatch.setattr(execution, "BATCH_SECONDS", 5.0)
    address, _ = dask_cluster
    gains = ", ".join(f"{-1.0 - 0.01 * k:.2f}" for k in range(60))
    p = write_study(
        system,
        f"""
[base]
"simulation.duration" = 1e-3
[grid]
"options.gain" = [{gains}]
""",
        "short.toml",
    )
    out = tmp_path / "out"
    assert (
        sweep_cli.main(
            [str(p), "--scheduler", address, "--output-dir", str(out), "-q", "--no-plots"]
        )
        == 0
    )
    rows = journal(out)
    study = st.load_study(p)
    assert sorted(r["run_id"] for r in rows) == sorted(r.id for r in study.runs)
    assert max(r["batch"] for r in rows) > 1 and min(r["batch"] for r in rows) == 1
    by_id = {r["run_id"]: r for r in rows}
    for r in study.runs[::7]:
        alone = sw.run_in_process(sw.make_task(study, r))["row"]
        for m in METRICS:
            assert by_id[r.id][m] == alone[m], (r.varied, m)


def test_auto_isolation_on_a_local_cluster(system, tmp_path):
    """The default on the sweep's own LocalCluster: the first death of a worker sends its runs
    to a child process (allowed-failures 0); the ok runs' results equal subprocess runs'."""
    p = write_study(system, CRASH_STUDY, "crash_local.toml")
    out = tmp_path / "out"
    assert (
        sweep_cli.main([str(p), "--workers", "2", "--output-dir", str(out), "-q", "--no-plots"])
        == 1
    )
    by_a = _check_crash_rows(out, "auto")
    study = st.load_study(p)
    for r in study.runs:
        a = r.overrides["a.a"]
        if a in (1.0, 2.0):
            ref = sw.execute_run(sw.make_task(study, r, "subprocess"))["row"]
            assert ref["isolation"] == "subprocess"
            for m in METRICS:
                assert by_a[a][m] == ref[m], (a, m)


def test_worker_isolation_gives_the_same_results(system, tmp_path, dask_cluster):
    address, _ = dask_cluster
    p = write_study(system, '[grid]\n"options.gain" = [-1.0, -3.0]\n', "iso.toml")
    results = {}
    for iso in ("worker", "subprocess"):
        out = tmp_path / iso
        assert (
            sweep_cli.main(
                [
                    str(p),
                    "--scheduler",
                    address,
                    "--output-dir",
                    str(out),
                    "-q",
                    "--no-plots",
                    "--isolation",
                    iso,
                ]
            )
            == 0
        )
        results[iso] = {
            i: {m: r[m] for m in METRICS} for i, r in sw.finished_rows(journal(out)).items()
        }
    assert results["worker"] == results["subprocess"]


def test_killed_worker_every_run_exactly_once(system, tmp_path, dask_cluster):
    address, _ = dask_cluster
    p = write_study(
        system,
        """
[base]
"simulation.duration" = 6.0
[grid]
"options.gain" = [-1.0, -1.5, -2.0, -2.5, -3.0, -3.5]
""",
        "kill.toml",
    )
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            str(VENV_BIN / "cosim"),
            "sweep",
            str(p),
            "--scheduler",
            address,
            "--output-dir",
            str(out),
            "-q",
            "--no-plots",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env=dict(os.environ, PYTHONPATH=str(REPO)),
    )
    try:
        deadline = time.monotonic() + 120
        while not journal(out):
            assert proc.poll() is None, proc.stdout.read().decode()
            assert time.monotonic() < deadline
            time.sleep(0.05)
        pids = worker_pids(address)
        victim = sorted(pids.values())[0]
        os.kill(victim, signal.SIGKILL)  # mid-sweep: it holds a run
        n_at_kill = len(journal(out))
        code = proc.wait(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    output = proc.stdout.read().decode()
    rows = journal(out)
    assert code == 0, (output, [(r["run_id"], r["status"], r.get("message")) for r in rows])
    ids = [r["run_id"] for r in rows]
    study = st.load_study(p)
    assert sorted(ids) == sorted(r.id for r in study.runs)  # every run, exactly once
    assert all(r["status"] == "ok" for r in rows)
    assert n_at_kill < len(study.runs)
    # the nanny restarted the killed worker
    assert victim not in worker_pids(address).values()


# --------------------------------------------------------------------------------------
# interrupt, resume, refuse a changed study


@pytest.mark.rule("sweep-grows")
def test_interrupt_resume_and_changed_study(system, tmp_path):
    body = """
[base]
"simulation.duration" = 3.0
[grid]
"options.gain" = [-1.0, -1.5, -2.0, -2.5, -3.0, -3.5, -4.0, -4.5]
"""
    p = write_study(system, body, "resume.toml")
    out = tmp_path / "out"
    cmd = [str(VENV_BIN / "cosim"), "sweep", str(p), "--output-dir", str(out), "-q", "--no-plots"]
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(
        cmd + ["--workers", "1"], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT
    )
    try:
        deadline = time.monotonic() + 120
        while len(journal(out)) < 2:
            assert proc.poll() is None, proc.stdout.read().decode()
            assert time.monotonic() < deadline
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = proc.stdout.read().decode()
    assert code == 130, text  # 128 + SIGINT
    assert "interrupted" in text and "resume" in text
    first = journal(out)
    assert 2 <= len(first) < 8
    import pandas as pd

    assert len(pd.read_csv(out / sw.SWEEP_CSV)) == len(first)  # the tables have them too
    assert len(pd.read_parquet(out / sw.SWEEP_PARQUET)) == len(first)

    # resume: only the remaining runs are made
    r = subprocess.run(
        cmd + ["--workers", "1"], env=env, capture_output=True, text=True, timeout=180
    )
    assert r.returncode == 0, r.stderr
    rows = journal(out)
    assert rows[: len(first)] == first  # finished runs kept as they were
    ids = [x["run_id"] for x in rows]
    assert len(ids) == len(set(ids)) == 8  # nothing recomputed
    assert len(pd.read_parquet(out / sw.SWEEP_PARQUET)) == 8
    # and once more: nothing to do
    r = subprocess.run(cmd + ["--serial"], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and len(journal(out)) == 8

    # a grid value added: the study grew, only the new run runs, the finished ones are kept
    p.write_text(p.read_text().replace("-4.5]", "-4.5, -5.0]"))
    r = subprocess.run(cmd + ["--serial"], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "the study grew by 1 run(s)" in r.stderr
    grown = journal(out)
    assert grown[:8] == rows and len(grown) == 9
    assert len(pd.read_csv(out / sw.SWEEP_CSV)) == 9
    assert json.loads((out / "study.json").read_text())["n_runs"] == 9
    # a changed base changes every run: refused, saying what changed...
    p.write_text(
        p.read_text().replace('"simulation.duration" = 3.0', '"simulation.duration" = 2.0')
    )
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "different study" in r.stderr and "--force" in r.stderr
    assert "9 run(s) added, 9 removed" in r.stderr
    assert len(journal(out)) == 9
    # ... unless --force: the old results are moved aside, nothing is lost
    r = subprocess.run(
        cmd + ["--force", "--serial"], env=env, capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0, r.stderr
    prev = list(out.glob("previous-*"))
    assert len(prev) == 1 and len(sw.read_journal(prev[0] / sw.JOURNAL)) == 9
    assert len(journal(out)) == 9


# --------------------------------------------------------------------------------------
# convergence analysis and plots


def test_convergence_order_of_coupled_lags(system, tmp_path):
    p = write_study(
        system,
        """
[base]
"simulation.duration" = 0.4
"simulation.record_interval" = 0.04
[grid]
"simulation.macro_step" = [6.25e-5, 0.0005, 0.001, 0.002, 0.004, 0.008]
"simulation.algorithm" = ["jacobi", "gauss-seidel"]
[convergence]
parameter = "simulation.macro_step"
signals = ["a.x", "b.x"]
""",
        "conv.toml",
    )
    out = tmp_path / "out"
    assert sweep_cli.main([str(p), "--output-dir", str(out), "--serial", "-q"]) == 0
    info = json.loads((out / "convergence.json").read_text())
    orders = {g: f["order"] for g, f in info["groups"].items()}
    assert set(orders) == {"algorithm=jacobi", "algorithm=gauss-seidel"}
    for g, order in orders.items():
        assert 0.85 < order < 1.15, (g, order)  # zero-order hold: first order
    assert (out / sw.PLOTS_DIR / "convergence.png").exists()
    assert len(list((out / sw.SIGNALS_DIR).glob("*.npz"))) == 12
    assert all(f["reference_ratio"] == 8 for f in info["groups"].values())


# --------------------------------------------------------------------------------------
# the shipped studies


STUDIES = sorted((REPO / "studies").glob("*.toml"))


@pytest.mark.parametrize("path", STUDIES, ids=[p.stem for p in STUDIES])
def test_shipped_studies_are_valid(path):
    import tomllib

    scen = (path.parent / tomllib.loads(path.read_text())["study"]["scenario"]).resolve()
    if not scen.exists():
        pytest.skip(f"{scen} does not exist yet")
    s = st.load_study(path)  # validates every run against the FMUs (builds them if missing)
    assert s.runs
    if path.stem == "smoke":
        assert 2 <= len(s.runs) <= 4


def test_smoke_study_runs(tmp_path):
    path = REPO / "studies" / "smoke.toml"
    if not (REPO / "scenarios" / "paper.toml").exists():
        pytest.skip("scenarios/paper.toml does not exist yet")
    t0 = time.monotonic()
    out = tmp_path / "smoke"
    assert sweep_cli.main([str(path), "--output-dir", str(out), "-q"]) == 0
    assert time.monotonic() - t0 < 60
    import pandas as pd

    df = pd.read_parquet(out / sw.SWEEP_PARQUET)
    assert set(df["status"]) == {"ok"} and 2 <= len(df) <= 4
    assert df["IAE"].notna().all() and df["ISV"].notna().all()


def test_the_coupling_study_validates_and_sets_the_coupling():
    """studies/coupling.toml: the delay (coupling.algebraic_loops) is an axis beside the step."""
    from cosim import scenario as sc
    from cosim.sweep.study import apply_overrides, load_study

    study = load_study(Path(__file__).resolve().parents[1] / "studies" / "coupling.toml")
    assert len(study.runs) == 30
    modes = {r.overrides["coupling.algebraic_loops"] for r in study.runs}
    assert modes == {"delay", "iterate"}
    base = sc.load(Path(__file__).resolve().parents[1] / "scenarios" / "paper.toml")
    s = apply_overrides(base, {"coupling.algebraic_loops": "iterate", "coupling.tolerance": 1e-10})
    assert s.coupling.iterate and s.coupling.tolerance == 1e-10
    assert base.coupling.algebraic_loops == "delay"
    with pytest.raises(sc.ScenarioError, match="allowed: delay, iterate"):
        apply_overrides(base, {"coupling.algebraic_loops": "solve"})
    with pytest.raises(sc.ScenarioError, match="unknown coupling field"):
        apply_overrides(base, {"coupling.method2": 1})


def test_adaptive_step_fields_are_override_keys():
    """coupling.step_control / rtol / atol / max_step as study keys, checked by the scenario's
    own [coupling] reader (the same messages as in a scenario file)."""
    from cosim import scenario as sc
    from cosim.sweep.study import apply_overrides

    base = sc.load(Path(__file__).resolve().parents[1] / "scenarios" / "paper.toml")
    s = apply_overrides(
        base,
        {
            "coupling.step_control": "adaptive",
            "coupling.rtol": 1e-3,
            "coupling.atol": 1e-5,
            "coupling.max_step": 1e-3,
        },
    )
    assert s.coupling.adaptive and (s.coupling.rtol, s.coupling.atol) == (1e-3, 1e-5)
    assert s.coupling.max_step == 1e-3 and not base.coupling.adaptive
    with pytest.raises(sc.ScenarioError, match="adaptive"):
        apply_overrides(base, {"coupling.step_control": "variable"})
    with pytest.raises(sc.ScenarioError, match="rtol"):
        apply_overrides(base, {"coupling.rtol": 2.0})
    with pytest.raises(sc.ScenarioError, match="unknown coupling field"):
        apply_overrides(base, {"coupling.error_outputs": ["plant.q1"]})


def test_local_workers_fork_from_a_preloaded_server():
    """The local cluster's worker processes are forks of a server that imported Dask and the
    task's modules once (``start_forkserver``): a process started from it has them loaded
    before it runs anything."""
    import multiprocessing

    from cosim.sweep import execution as ex

    method = ex.start_forkserver()
    if method != "forkserver":
        pytest.skip("no forkserver start method on this platform")
    with multiprocessing.get_context("forkserver").Pool(1) as pool:
        loaded = pool.apply(eval, ("[m for m in __import__('sys').modules]",))
    assert set(ex.FORKSERVER_PRELOAD) <= set(loaded)
    assert "distributed.nanny" in loaded and "cosim.algorithm.execution" in loaded


def test_a_bad_worker_start_method_is_refused(system, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("COSIM_WORKER_START", "fork")
    out = tmp_path / "out"
    assert (
        sweep_cli.main([str(REPO / "studies" / "smoke.toml"), "--output-dir", str(out), "-q"]) == 2
    )
    assert "COSIM_WORKER_START='fork': allowed are 'forkserver', 'spawn'" in capsys.readouterr().err
    assert not out.exists()


def test_a_forkserver_that_cannot_start_falls_back_to_spawn(monkeypatch):
    import multiprocessing.forkserver

    from cosim.sweep import execution as ex

    def refuse():
        raise OSError(24, "Too many open files")

    monkeypatch.setattr(multiprocessing.forkserver, "ensure_running", refuse)
    with pytest.warns(RuntimeWarning, match="forkserver did not start.*Too many open files"):
        assert ex.start_forkserver() == "spawn"
