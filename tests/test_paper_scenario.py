"""The paper's scenario (scenarios/paper.toml, paper_ctc.toml) through the ``cosim`` CLI.

Each run is a subprocess (the real console behaviour: exit status, files), on copies of the
scenario files whose FMU paths point at the session's freshly built FMUs (so the tests do not
depend on, nor write to, the repository's build/fmus), with short durations. One test runs
``cosim run`` with no SYSTEM, the repository's own default.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from functools import partial
from pathlib import Path

import numpy as np
import pytest

from tests.hostile.corpus import cosim as run_cli

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "scenarios"
CONTRACT_KEYS = ("status", "IAE", "ISV", "max_radial_error", "stop_time", "wall_time_s", "steps")


cosim = partial(run_cli, cwd=REPO, timeout=300)


@pytest.fixture(scope="module")
def scenario_dir(tmp_path_factory, project_fmus):  # noqa: F811
    """paper.toml and paper_ctc.toml copied, their FMU paths at the session-built FMUs."""
    d = tmp_path_factory.mktemp("paper_scenarios")
    fmu_dir = Path(next(iter(project_fmus.values()))).parent.as_posix()
    for name in ("paper.toml", "paper_ctc.toml"):
        text = (SCENARIOS / name).read_text().replace("../build/fmus", fmu_dir)
        (d / name).write_text(text)
    return d


def _metrics(out: Path) -> dict:
    return json.loads((out / "metrics.json").read_text())


def _csv(out: Path):
    from cosim.observer.results import read_csv

    return read_csv(out / "results.csv")


def _header(out: Path) -> list[str]:
    with open(out / "results.csv") as f:
        return f.readline().strip().split(",")


def test_scenario_files_are_valid_and_feedback_delay_is_eps(scenario_dir):
    for name in ("paper.toml", "paper_ctc.toml"):
        p = cosim("check", scenario_dir / name, "--json")
        assert p.returncode == 0, p.stderr
        info = json.loads(p.stdout)
        assert info["stop_time"] == 0.5 and info["base_step"] == 1e-4
        assert [e["instance"] for e in info["instances"]] == ["trajectory", "controller", "plant"]
    p = cosim("check", scenario_dir / "paper.toml", "--eps", "2e-3", "--json")
    assert p.returncode == 0, p.stderr
    info = json.loads(p.stdout)
    assert info["base_step"] == 2e-3
    assert all(e["step"] == 2e-3 for e in info["instances"])
    fb = [d for d in info["delays"] if d["to"].startswith("controller.Gamma")]
    assert len(fb) == 2
    for d in fb:  # epsilon_t: the applied force is exactly one communication step old
        assert d["min_s"] == pytest.approx(2e-3) and d["max_s"] == pytest.approx(2e-3)
    for d in info["delays"]:
        if d["from"].startswith("controller.Gamma") or d["from"].startswith("trajectory."):
            assert d["max_s"] == 0.0, d


def test_plant_starts_at_the_circle_start(scenario_dir):
    import tomllib

    from biglide.trajectory import CircleTrajectory

    for name in ("paper.toml", "paper_ctc.toml"):
        data = tomllib.loads((scenario_dir / name).read_text())
        tp = data["fmus"]["trajectory"]["parameters"]
        pp = data["fmus"]["plant"]["parameters"]
        tr = CircleTrajectory(
            tp["xc"],
            tp["yc"],
            tp["radius"],
            tp["period"],
            phase0=tp["phase0"],
            direction=tp["direction"],
            profile=tp["profile"],
        )
        p0 = tr.evaluate(0.0)
        assert pp["x0"] == pytest.approx(p0.x_ref, abs=1e-15)
        assert pp["y0"] == pytest.approx(p0.y_ref, abs=1e-15)
        assert p0.dx_ref == 0.0 and p0.dy_ref == 0.0
        assert data["simulation"]["stop_time"] == 0.5


@pytest.mark.parametrize("controller", ["pdc", "ctc"])
def test_run_metrics_and_columns(scenario_dir, tmp_path, controller):
    out = tmp_path / controller
    p = cosim(
        "run",
        scenario_dir / "paper.toml",
        "--controller",
        controller,
        "-d",
        "0.05",
        "--output-dir",
        out,
    )
    assert p.returncode == 0, p.stderr
    m = _metrics(out)
    for k in CONTRACT_KEYS + ("IAE_tracking", "max_tracking_error"):
        assert k in m, k
    assert m["status"] == "ok"
    assert m["stop_time"] == pytest.approx(0.05)
    assert m["steps"] == 500
    # in range: the circle starts at rest on the reference; 50 ms of tracking
    assert 0.0 <= m["IAE"] < 0.05 * 1e-3  # mean radial error below 1 mm
    assert 0.0 <= m["max_radial_error"] < 1e-3
    assert 0.0 < m["ISV"] < 0.05 * 2 * 50.0**2  # below full saturation on both axes
    assert m["IAE_tracking"] >= 0.0
    header = _header(out)
    assert header[0] == "time"
    inst = {h.split(".", 1)[0] for h in header[1:]}
    assert inst == {"plant", "controller", "trajectory"}
    needed = [
        "plant.x",
        "plant.y",
        "plant.dx",
        "plant.dy",
        "plant.q1",
        "plant.q2",
        "plant.Gamma1_applied",
        "plant.Gamma2_applied",
        "plant.lambda1",
        "plant.lambda2",
        "controller.Gamma1",
        "controller.Gamma2",
        "trajectory.x_ref",
        "trajectory.y_ref",
        "trajectory.dx_ref",
        "trajectory.dy_ref",
    ]
    if controller == "pdc":
        needed += [
            "controller.lambda1_hat",
            "controller.lambda2_hat",
            "controller.h1",
            "controller.h2",
            "controller.h3",
            "controller.h4",
            "controller.premise_violation",
        ]
    for name in needed:
        assert name in header, name
    d = _csv(out)
    assert len(d["time"]) == 501 and d["time"][-1] == pytest.approx(0.05)
    assert d["plant.x"][0] == pytest.approx(d["trajectory.x_ref"][0], abs=1e-15)
    assert d["plant.y"][0] == pytest.approx(d["trajectory.y_ref"][0], abs=1e-15)
    if controller == "pdc":
        s = d["controller.h1"] + d["controller.h2"] + d["controller.h3"] + d["controller.h4"]
        assert max(abs(v - 1.0) for v in s) < 1e-12
    for f in (
        "trajectory.png",
        "radial_error.png",
        "velocities.png",
        "forces.png",
        "internal_forces.png",
    ):
        assert (out / f).stat().st_size > 1000, f


def test_payload_and_eps_options(scenario_dir, tmp_path):
    out = tmp_path / "o"
    p = cosim(
        "run",
        scenario_dir / "paper.toml",
        "--payload",
        "0.816",
        "--eps",
        "1e-3",
        "-d",
        "0.02",
        "--output-dir",
        out,
        "--no-plots",
    )
    assert p.returncode == 0, p.stderr
    m = _metrics(out)
    assert m["steps"] == 20
    d = _csv(out)
    assert list(d["time"]) == pytest.approx([k * 1e-3 for k in range(21)])
    assert not list(out.glob("*.png"))
    p = cosim(
        "run", scenario_dir / "paper.toml", "--eps", "3e-4", "-d", "0.01", "--output-dir", out
    )
    assert p.returncode == 2 and "not an integer multiple" in p.stderr


def test_default_scenario_no_argument(tmp_path):
    """`cosim run` with no SYSTEM runs scenarios/paper.toml (building the FMUs if missing)."""
    out = tmp_path / "default"
    p = cosim("run", "-d", "0.01", "--no-plots", "--output-dir", out)
    assert p.returncode == 0, p.stderr
    m = _metrics(out)
    assert m["status"] == "ok" and m["steps"] == 100
    assert "controller.lambda1_hat" in _header(out)  # the PDC is the default


def test_lost_robot_diverges_with_partial_results(scenario_dir, tmp_path):
    """20 kg of payload weigh 196 N, more than the two saturated actuators (50 N each) can
    hold: the robot sinks; the scenario's stop condition (biglide.metrics:left_workspace)
    stops the run as "diverged" 1 mm before the plant's rails end."""
    out = tmp_path / "lost"
    p = cosim(
        "run",
        scenario_dir / "paper.toml",
        "--payload",
        "20",
        "-d",
        "0.15",
        "--output-dir",
        out,
        "--no-plots",
    )
    assert p.returncode == 1, p.stderr
    assert "diverged" in p.stderr and "the robot is lost" in p.stderr
    m = _metrics(out)
    assert m["status"] == "diverged"
    assert 0.05 < m["stop_time"] < 0.15
    d = _csv(out)
    assert d["time"][-1] == pytest.approx(m["stop_time"])
    assert len(d["time"]) == m["steps"] + 1
    assert all(math.isfinite(v) for v in d["plant.x"])
    assert m["IAE"] is not None and m["IAE"] > 0  # the metrics cover the time reached


def test_plant_fault_gives_exit_1_and_partial_results(scenario_dir, tmp_path):
    """Without the stop condition the plant itself fails when it leaves its rails (fmi2Error):
    exit 1, status recorded, a readable partial results.csv that ends at the fault time."""
    text = (scenario_dir / "paper.toml").read_text()
    assert "stop_condition" in text
    bare = tmp_path / "paper_no_stop.toml"
    bare.write_text(
        "\n".join(line for line in text.splitlines() if not line.startswith("stop_condition"))
    )
    out = tmp_path / "fault"
    p = cosim("run", bare, "--payload", "20", "-d", "0.15", "--output-dir", out, "--no-plots")
    assert p.returncode == 1, p.stderr
    assert "plant" in p.stderr and "WorkspaceError" in p.stderr
    m = _metrics(out)
    assert m["status"] == "error"
    assert m["failed_instance"] == "plant"
    assert 0.05 < m["stop_time"] < 0.15
    assert "WorkspaceError" in m["message"]
    d = _csv(out)
    assert d["time"][-1] == pytest.approx(m["stop_time"])
    assert len(d["time"]) == m["steps"] + 1
    assert all(math.isfinite(v) for v in d["plant.x"])
    assert "WorkspaceError" in (out / "fmu_messages.log").read_text()


@pytest.mark.parametrize("controller", ["pdc", "ctc"])
def test_deterministic(scenario_dir, tmp_path, controller):
    outs = [tmp_path / f"{controller}{k}" for k in range(2)]
    for out in outs:
        p = cosim(
            "run",
            scenario_dir / "paper.toml",
            "--controller",
            controller,
            "-d",
            "0.03",
            "--payload",
            "0.816",
            "--output-dir",
            out,
            "--no-plots",
        )
        assert p.returncode == 0, p.stderr
    a, b = ((o / "results.csv").read_bytes() for o in outs)
    assert a == b


def test_two_runs_in_one_process(scenario_dir):
    """A second run in the same process gives the same result (the FMUs' unzipped files stay
    for the process: the PDC's modules keep reading the directory they were imported from)."""
    code = f"""
import sys, numpy as np
from cosim import scenario as sc
import cosim
def run():
    s = sc.load({str(scenario_dir / "paper.toml")!r})
    sc.set_times(s, None, 0.01)
    r = cosim.run(s)
    assert r.ok, r.message
    return r.values
a = run(); b = run()
assert np.array_equal(a, b)
print("same")
cosim.exit_process(0)
"""
    p = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120
    )
    assert p.returncode == 0, p.stderr
    assert "same" in p.stdout


def test_parameter_out_of_declared_range_is_refused_before_the_run(scenario_dir, tmp_path):
    """The FMUs declare each parameter's lower bound (modelDescription min); the scenario
    validation refuses a value below it with exit 2, naming field, value and range, and no
    result file is written."""
    out = tmp_path / "bad"
    p = cosim("run", scenario_dir / "paper.toml", "--set", "plant.k_t=-5", "--output-dir", out)
    assert p.returncode == 2
    assert "fmus.plant.parameters.k_t = -5.0 N/m" in p.stderr and "allowed >= 0" in p.stderr
    assert not (out / "results.csv").exists()
    p = cosim("run", scenario_dir / "paper.toml", "--set", "controller.m=-0.1", "--output-dir", out)
    assert p.returncode == 2 and "controller.parameters.m = -0.1 kg" in p.stderr


def test_a_stop_conditions_box_skips_its_calls_and_changes_nothing(scenario_dir):
    """``left_workspace.box``: the recorder tests the box and calls the stop condition only for
    a row outside it. The lost robot (20 kg) stops at the same row with the same message and the
    same rows as with the condition called at every record point; it is called once."""
    import cosim
    from biglide.metrics import left_workspace
    from cosim import scenario as sc

    calls = {"boxed": 0, "plain": 0}

    def boxed(t, values):
        calls["boxed"] += 1
        return left_workspace(t, values)

    def plain(t, values):
        calls["plain"] += 1
        return left_workspace(t, values)

    boxed.box = left_workspace.box
    results = {}
    for name, hook in (("boxed", boxed), ("plain", plain)):
        s = sc.load(scenario_dir / "paper.toml")
        s = sc.apply_option(s, "payload", 20.0)
        sc.set_times(s, None, 0.15)
        sc.validate(s)
        results[name] = cosim.run(s, stop_condition=hook)
    b, p = results["boxed"], results["plain"]
    assert b.status == p.status == "diverged"
    assert b.message == p.message and "the robot is lost" in b.message
    assert np.array_equal(b.time, p.time) and np.array_equal(b.values, p.values, equal_nan=True)
    assert calls["boxed"] == 1
    assert calls["plain"] == len(p.time)
    lo, hi = left_workspace.box()["plant.q2"]
    assert lo < 0.147 < hi  # the box is the workspace's, widened (q2's centre 147 mm)
