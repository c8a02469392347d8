"""``cosim table1`` (cosim.app.table1): the six runs, table1.json / table1.md, figures, diverged rows.

Short runs (``-d``) on a copy of the paper's scenarios pointing at the session-built FMUs.
"""

from __future__ import annotations

import json
import subprocess
import sys
from functools import partial
from pathlib import Path

import pytest

from tests.hostile.corpus import cosim as run_cli

REPO = Path(__file__).resolve().parents[1]


cosim = partial(run_cli, cwd=REPO, timeout=600)


@pytest.fixture(scope="module")
def scenario(tmp_path_factory, project_fmus):  # noqa: F811
    d = tmp_path_factory.mktemp("table1_scenarios")
    fmu_dir = Path(next(iter(project_fmus.values()))).parent.as_posix()
    for name in ("paper.toml", "paper_ctc.toml"):
        text = (REPO / "scenarios" / name).read_text().replace("../build/fmus", fmu_dir)
        (d / name).write_text(text)
    return d / "paper.toml"


def test_six_rows_json_md_and_figures(scenario, tmp_path):
    from cosim.app.table1 import PAPER

    out = tmp_path / "t1"
    p = cosim("table1", "--scenario", scenario, "--output-dir", out, "-d", "0.02", "--eps", "1e-3")
    assert p.returncode == 0, p.stderr
    data = json.loads((out / "table1.json").read_text())
    rows = data["rows"]
    assert [(r["controller"], r["delta_m"]) for r in rows] == [
        (c, m) for c in ("pdc", "ctc") for m in (0.0, 0.816, 1.632)
    ]
    for r in rows:
        for k in (
            "controller",
            "delta_m",
            "IAE",
            "ISV",
            "status",
            "IAE_tracking",
            "max_radial_error",
            "max_tracking_error",
            "wall_time_s",
            "verdict",
        ):
            assert k in r, k
        assert r["status"] == "ok"
        assert r["IAE"] >= 0 and r["ISV"] > 0
        assert r["stop_time"] == pytest.approx(0.02)
        run = Path(r["output_dir"])
        assert (run / "results.csv").exists() and (run / "metrics.json").exists()
        assert (run / "trajectory.png").exists() and (run / "radial_error.png").exists()
    assert data["paper"]["IAE"] == PAPER["IAE"] and data["paper"]["ISV"] == PAPER["ISV"]
    assert data["paper"]["IAE"]["pdc"][0] == 0.4287 and data["paper"]["IAE"]["ctc"][0] == 28.06
    assert data["units"]["IAE"] == "m*s" and data["units"]["ISV"] == "N^2*s"
    assert data["eps"] == 1e-3
    md = (out / "table1.md").read_text()
    assert "0.4287" in md and "28.06" in md and "446.6" in md  # the paper's numbers beside ours
    assert "um*s" in md and "N^2 s" in md  # our units stated
    assert md.count("| TS-PDC |") == 3 and md.count("| CTC |") == 3
    assert (out / "table1_comparison.png").stat().st_size > 10_000


def test_diverged_run_is_a_row(scenario, tmp_path):
    """20 kg (196 N of weight against 2 x 50 N): the robot is lost (the scenario's stop
    condition fires before the plant leaves its rails): the row says so, the command still
    writes the table and exits 0."""
    out = tmp_path / "t1"
    p = cosim(
        "table1",
        "--scenario",
        scenario,
        "--output-dir",
        out,
        "-d",
        "0.12",
        "--payloads",
        "0,20",
        "--controllers",
        "pdc",
        "--no-plots",
    )
    assert p.returncode == 0, p.stderr
    rows = json.loads((out / "table1.json").read_text())["rows"]
    assert [r["delta_m"] for r in rows] == [0.0, 20.0]
    ok, bad = rows
    assert ok["status"] == "ok" and ok["verdict"] == "tracks"
    assert bad["status"] == "diverged" and bad["verdict"] == "diverged"
    assert 0.05 < bad["stop_time"] < 0.12
    assert "the robot is lost" in bad["message"]
    assert bad["exit_status"] == 1
    md = (out / "table1.md").read_text()
    assert "diverged at t = " in md
    assert not (out / "table1_comparison.png").exists()


def test_bad_options(scenario, tmp_path):
    assert cosim("table1", "--controllers", "pid", "--output-dir", tmp_path).returncode == 2
    assert cosim("table1", "--eps", "-1", "--output-dir", tmp_path).returncode == 2
    p = cosim("table1", "--scenario", tmp_path / "nope.toml", "--output-dir", tmp_path)
    assert p.returncode == 2 and "not found" in p.stderr
    p = cosim("table1", "--help")
    assert p.returncode == 0 and "--output-dir" in p.stdout and "--eps" in p.stdout


def test_verdict_thresholds():
    from cosim.app.table1 import verdict

    R = 0.007
    assert verdict({"status": "ok", "max_radial_error": 0.0005}, R) == "tracks"
    assert verdict({"status": "ok", "max_radial_error": 0.002}, R) == "degraded"
    assert verdict({"status": "ok", "max_radial_error": 0.005}, R) == "loses the path"
    assert verdict({"status": "diverged", "max_radial_error": 0.001}, R) == "diverged"
    assert verdict({"status": "error"}, R) == "error"


def test_sigterm_stops_table1_with_the_rows_so_far(scenario, tmp_path):
    """SIGTERM while the six runs go: exit 143, table1.json holds the rows so far and says it
    was interrupted, no traceback."""
    import json
    import signal
    import time

    out = tmp_path / "t1"
    # 50000 steps per run (about a second each): the signal lands while the runs go, after the
    # first one has written its results (a fixed sleep raced the runs once they got faster)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cosim",
            "table1",
            "--scenario",
            str(scenario),
            "--output-dir",
            str(out),
            "-d",
            "0.5",
            "--eps",
            "1e-5",
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 240
    while (
        not (out / "pdc_0kg" / "metrics.json").exists()
        and proc.poll() is None
        and time.monotonic() < deadline
    ):
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 143, err
    assert "Traceback" not in err and "interrupted by SIGTERM" in err
    data = json.loads((out / "table1.json").read_text())
    assert (
        data.get("interrupted") == "SIGTERM" or data.get("meta", {}).get("interrupted") == "SIGTERM"
    ), data.keys()
    assert 1 <= len(data["rows"]) <= 6
