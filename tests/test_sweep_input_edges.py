"""`cosim sweep` at the edges of its input: refused before any work (exit 2, nothing written,
no traceback), resumed without losing a row, nothing adjusted silently (docs/sweep.md)."""

from __future__ import annotations

import json
import math
import resource
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from cosim.app import sweep as cli
from cosim.sweep import execution as ex, journal as jn, study as st

REPO = Path(__file__).resolve().parents[1]
COSIM = str(REPO / ".venv" / "bin" / "cosim")
HEAD = f"""[study]
scenario = "{REPO / "scenarios" / "paper.toml"}"
[base]
"simulation.duration" = 0.02
"""


@pytest.fixture(scope="module", autouse=True)
def paper_fmus_built():
    """The paper's FMUs in build/fmus (the studies' scenario names them there); built if
    missing or stale, as `cosim run` would (a clean checkout has none)."""
    import subprocess

    p = subprocess.run([COSIM, "build"], capture_output=True, text=True, timeout=900, cwd=REPO)
    assert p.returncode == 0, p.stderr[-2000:]


def write(tmp_path: Path, body: str, name: str = "study.toml", base: str = "") -> Path:
    p = tmp_path / name
    p.write_text(HEAD + base + body)
    return p


def refused(capsys, path: Path, *args: str) -> str:
    """``cosim sweep PATH ARGS`` in this process: exit 2, one error, no traceback."""
    code = cli.main([str(path), *args])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err and "error:" in err
    return err


def _limit_memory():
    resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))


# --- 1. run count ------------------------------------------------------------------------


def test_a_ten_million_run_grid_is_refused_before_expanding(tmp_path):
    keys = [
        "plant.b1",
        "plant.b2",
        "plant.k_t",
        "plant.b_t",
        "plant.Gamma_max",
        "options.payload",
        "plant.delta_m",
    ]
    body = "[grid]\n" + "".join(f'"{k}" = {[1.0 + i for i in range(10)]}\n' for k in keys)
    path = write(tmp_path, body)
    t0 = time.monotonic()
    r = subprocess.run(
        [COSIM, "sweep", str(path), "--dry-run"],
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=_limit_memory,
        cwd=tmp_path,
    )
    assert r.returncode == 2, r.stderr[-2000:]
    assert time.monotonic() - t0 < 30
    assert "Traceback" not in r.stderr
    assert "10000000 runs" in r.stderr and str(st.MAX_RUNS) in r.stderr
    assert "'plant.delta_m': 10" in r.stderr


def test_the_limit_is_on_the_product_of_grid_cases_and_samples():
    def problems(grid_sizes, cases, samples):
        c = st._Checker("x")
        grid = {f"plant.p{i}": list(range(n)) for i, n in enumerate(grid_sizes)}
        st._check_run_count(c, grid, [{}] * cases, {"samples": samples} if samples else {})
        return c.problems

    assert st.MAX_RUNS >= 10**6
    assert problems([100, 100], 1, 100) == []  # 10^6 runs: loads
    bad = problems([11], 1, 100_000)  # each size allowed, the product not
    assert bad and "random samples: 100000" in bad[0] and "1100000 runs" in bad[0]
    assert problems([1000], 2, 1000) and problems([1000, 1001], 1, 0)


# --- 2. workers ----------------------------------------------------------------------------


class _FakeCluster:
    sizes: list = []

    def __init__(self, scheduler, workers, quiet, **_):
        _FakeCluster.sizes.append(workers)

    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


def test_workers_are_bounded(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(ex, "_Cluster", _FakeCluster)
    monkeypatch.setattr(ex, "run_dask", lambda tasks, sink, client: ex.run_serial(tasks, sink))
    monkeypatch.setattr(ex, "start_forkserver", lambda: "spawn")
    _FakeCluster.sizes = []
    study = st.load_study(write(tmp_path, '[grid]\n"plant.b1" = [0.0, 1.0]\n'))
    with pytest.raises(st.StudyError, match="--workers 1000: at most"):
        ex.sweep(study, tmp_path / "o1", workers=1000, plots=False, quiet=True)
    assert not (tmp_path / "o1").exists() and _FakeCluster.sizes == []
    ex.sweep(study, tmp_path / "o2", workers=3, plots=False, quiet=True)
    assert _FakeCluster.sizes == [2]
    assert "--workers 3 reduced to 2" in capsys.readouterr().err


# --- 3. a half-written journal line ---------------------------------------------------------


def test_resume_after_a_half_written_last_line(tmp_path):
    path = write(tmp_path, '[grid]\n"plant.b1" = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]\n')
    out = tmp_path / "out"
    cmd = [COSIM, "sweep", str(path), "--output-dir", str(out), "--serial", "--no-plots"]
    r = subprocess.run(cmd + ["-q"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    lines = (out / jn.JOURNAL).read_bytes().splitlines(keepends=True)
    n = len(lines)
    assert n == 6
    (out / jn.JOURNAL).write_bytes(
        b"".join(lines[: n - 3]) + lines[n - 3][: len(lines[n - 3]) // 2]
    )
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "half-written" in r.stderr and f"{n} runs: {n} ok" in r.stderr
    rows = jn.finished_rows(jn.read_journal(out / jn.JOURNAL))
    assert len(rows) == n and all(v["status"] == "ok" for v in rows.values())


# --- 4. --scheduler -------------------------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _http400_server():
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(16)

    def serve():
        while True:
            try:
                c, _ = srv.accept()
            except OSError:
                return
            try:
                c.settimeout(2)
                c.recv(100)
                c.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")
            except OSError:
                pass
            c.close()

    threading.Thread(target=serve, daemon=True).start()
    return srv


@pytest.fixture
def not_dask():
    """Two TCP services that are not Dask: one answering HTTP 400, python -m http.server."""
    srv = _http400_server()
    port = _free_port()
    http = subprocess.Popen(
        [sys.executable, "-m", "http.server", str(port), "--bind", "127.0.0.1"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            break
        except OSError:
            time.sleep(0.1)
    yield [f"tcp://127.0.0.1:{srv.getsockname()[1]}", f"tcp://127.0.0.1:{port}"]
    srv.close()
    http.terminate()
    http.wait(10)


BAD_ADDRESSES = ["inproc://x", "tcp://127.0.0.1:1", "tcp://localhost:99999", "tcp://256.1.1.1:8786"]


def test_bad_schedulers_are_refused_before_anything_is_written(tmp_path, not_dask):
    path = write(tmp_path, '[grid]\n"plant.b1" = [0.0, 1.0]\n')
    for i, address in enumerate(BAD_ADDRESSES + not_dask):
        out = tmp_path / f"out{i}"
        t0 = time.monotonic()
        r = subprocess.run(
            [COSIM, "sweep", str(path), "--output-dir", str(out), "--scheduler", address],
            capture_output=True,
            text=True,
            timeout=60,
            preexec_fn=_limit_memory,
        )
        took = time.monotonic() - t0
        assert r.returncode == 2, (address, r.stderr[-2000:])
        assert "Traceback" not in r.stderr and "--scheduler" in r.stderr, r.stderr
        assert address in r.stderr
        assert not out.exists() or not any(out.iterdir()), (address, list(out.iterdir()))
        limit = ex.SCHEDULER_TIMEOUT + 10 if address in not_dask else 8
        assert took < limit, (address, took)


# --- 5-9. the study file --------------------------------------------------------------------


@pytest.mark.parametrize(
    "body,words",
    [
        (
            '"plant.b1" = { expr = "(-2) ** 0.5" }\n[grid]\n"plant.b2" = [0.0, 1.0]\n',
            ["plant.b1", "not a real number"],
        ),
        (
            '"plant.b1" = { expr = "10.0 ** 400" }\n[grid]\n"plant.b2" = [0.0, 1.0]\n',
            ["plant.b1", "overflow"],
        ),
        (
            '[grid]\n"plant.b1" = [0.0, 1.0]\n[random]\nsamples = 2\nseed = -1\n'
            'parameters = { "plant.b2" = { uniform = [0.0, 1.0] } }\n',
            ["random.seed", ">= 0"],
        ),
        (
            '[grid]\n"options.payload" = [0.0, 0.5]\n"simulation.macro_step" = [1e-4, 2e-4]\n'
            '[convergence]\nparameter = "simulation.macro_step"\nsignals = ["plant.x"]\n'
            "reference = 5e-5\n",
            ["convergence.reference", "5e-05", "0.0001"],
        ),
        (
            '[grid]\n"options.payload" = [0.0, 0.5]\n"simulation.macro_step" = [1e-4, 2e-4]\n'
            '[convergence]\nparameter = "simulation.macro_step"\nsignals = ["plant.x"]\n'
            'group = ["options.nosuch"]\n',
            ["convergence.group", "options.nosuch"],
        ),
        (
            '[grid]\n"plant.b1" = [0.0, 1.0]\n[plots]\nx = ["options.nothing"]\n',
            ["plots.x", "options.nothing", "plant.b1"],
        ),
        (
            '[grid]\n"plant.b1" = [0.0, 1.0]\n[plots]\nlines = ["plant.b2"]\n',
            ["plots.lines", "plant.b2"],
        ),
        (
            '[grid]\n"plant.b1" = [0.0, 1.0]\n[metrics]\nIAE = { rms = "plant.x" }\n',
            ["metrics.IAE", "column every run already has"],
        ),
        (
            '[grid]\n"plant.b1" = [0.0, 1.0]\n[metrics]\nstatus = { rms = "plant.x" }\n',
            ["metrics.status"],
        ),
    ],
)
def test_bad_study_is_refused_at_load(tmp_path, capsys, body, words):
    err = refused(capsys, write(tmp_path, body), "--dry-run")
    for w in words:
        assert w in err, err


def test_unknown_plot_metrics_are_named_at_plot_time(tmp_path, capsys):
    import pandas as pd

    from cosim.sweep import analysis

    study = st.load_study(
        write(tmp_path, '[grid]\n"plant.b1" = [0.0, 1.0]\n[plots]\nmetrics = ["NOPE", "IAE"]\n'),
        validate=False,
    )
    df = pd.DataFrame(
        {
            "run_id": ["a", "b"],
            "index": [0, 1],
            "plant.b1": [0.0, 1.0],
            "simulation.duration": [0.02, 0.02],
            "status": ["ok", "ok"],
            "IAE": [1.0, 2.0],
        }
    )
    paths = analysis.make_plots(df, study, tmp_path / "plots")
    assert paths
    err = capsys.readouterr().err
    assert "'NOPE'" in err and "not plotted" in err


# --- 10. --force twice in a second ----------------------------------------------------------


def test_force_twice_in_the_same_second(tmp_path, monkeypatch, capsys):
    a = st.load_study(
        write(tmp_path, '[grid]\n"plant.b1" = [0.0, 1.0]\n', "a.toml"), validate=False
    )
    b = st.load_study(
        write(tmp_path, '[grid]\n"plant.b1" = [0.0, 2.0]\n', "b.toml"), validate=False
    )
    out = tmp_path / "out"
    monkeypatch.setattr(jn.time, "strftime", lambda fmt, *a: "20260101-000000")
    jn.prepare_output(a, out, force=False)
    jn.prepare_output(b, out, force=True)
    jn.prepare_output(a, out, force=True)
    prev = sorted(p.name for p in out.glob("previous-*"))
    assert prev == ["previous-20260101-000000", "previous-20260101-000000-2"]
    assert json.loads((out / jn.MANIFEST).read_text())["hash"] == a.hash()


# --- minor: duplicates said in the summary, rows of runs that failed at initialisation -----


def test_duplicates_in_the_summary_and_no_metrics_for_failed_initialisation(tmp_path):
    import pandas as pd

    body = (
        '[grid]\n"controller.omega" = [50.0, 1e200]\n[[cases]]\n"plant.b1" = 1.0\n'
        '[[cases]]\n"plant.b1" = 1.0\n'
    )
    path = write(tmp_path, body)
    out = tmp_path / "out"
    r = subprocess.run(
        [COSIM, "sweep", str(path), "--output-dir", str(out), "--serial", "--no-plots"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert "2 duplicates dropped" in r.stderr, r.stderr
    df = pd.read_csv(out / jn.SWEEP_CSV)
    bad = df[df["controller.omega"] > 1e100].iloc[0]
    assert bad["status"] == "error"
    for m in ("IAE", "ISV", "max_radial_error"):
        assert math.isnan(bad[m]), (m, bad[m])
    good = df[df["controller.omega"] == 50.0].iloc[0]
    assert good["status"] == "ok" and good["IAE"] > 0
