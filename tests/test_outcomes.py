"""One event, one status (cosim/algorithm/outcomes.py) and ``cosim run MODEL.fmu`` (cosim/scenario/single.py)."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import pytest

import cosim
from biglide.metrics import left_workspace
from cosim import scenario
from cosim.algorithm.outcomes import failure_status
from cosim.observer.results import read_csv

FAULTY = """
[simulation]
stop_time = 0.01
base_step = 0.001
[fmus.clock]
path = "{CosimTestClock}"
[fmus.f]
path = "{CosimTestFaulty}"
parameters = { fail_at = 0.005, mode = 2 }
[record]
variables = ["clock.t", "f.y"]
"""


@pytest.mark.rule("master-fault-classified")
def test_workspace_error_is_divergence():
    msg = (
        "fmi2DoStep(t=0.0325, h=0.001) returned Error; FMU said: step failed at t=0.0325 s: "
        "cause: WorkspaceError: left the rails' stroke"
    )
    assert failure_status(left_workspace, "error", msg) == "diverged"
    assert failure_status(left_workspace, "error", "cause: InputError: NaN") == "error"
    assert failure_status(left_workspace, "diverged", msg) == "diverged"
    assert failure_status(None, "error", msg) == "error"


@pytest.mark.rule("master-fault-classified")
def test_stop_condition_classifies_an_fmu_error(write_scenario):
    s = scenario.load(write_scenario(FAULTY))

    def stop(t, values):
        return None

    assert cosim.run(s, stop_condition=stop).status == "error"
    stop.failure_status = lambda message: "diverged"
    r = cosim.run(s, stop_condition=stop)
    assert r.status == "diverged" and r.failed_instance == "f"

    def broken(message):
        raise RuntimeError("classifier bug")

    stop.failure_status = broken
    assert cosim.run(s, stop_condition=stop).status == "error"


@pytest.mark.rule("master-single-fmu")
def test_run_one_fmu_on_its_own(test_fmus, tmp_path):
    out = tmp_path / "out"
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "cosim",
            "run",
            str(test_fmus["CosimTestLag"]),
            "--set",
            "CosimTestLag.u=1",
            "--set",
            "CosimTestLag.a=2",
            "-q",
            "--output-dir",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    data = read_csv(out / "results.csv")
    assert list(data) == ["time", "CosimTestLag.x"]  # every output
    assert data["time"][0] == 0.0 and data["time"][-1] == 1.0 and len(data["time"]) == 501
    assert math.isclose(data["CosimTestLag.x"][-1], (1 - math.exp(-2)) * 0.5, rel_tol=1e-12)
    # the input at its start value (0): x stays 0
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "cosim",
            "run",
            str(test_fmus["CosimTestLag"]),
            "-q",
            "-d",
            "0.5",
            "--output-dir",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    data = read_csv(out / "results.csv")
    assert data["time"][-1] == 0.5 and not data["CosimTestLag.x"].any()


@pytest.mark.rule("master-plain-numbers")
def test_stop_messages_print_numbers_plainly(write_scenario):
    s = scenario.load(write_scenario(FAULTY.replace("mode = 2", "mode = 1")))
    r = cosim.run(s)  # f.y becomes NaN at t = 0.005
    assert r.status == "diverged" and "np." not in r.message, r.message
    assert "f.y = nan at t = 0.00" in r.message, r.message
    r = cosim.run(s, stop_condition=lambda t, v: "stop" if t >= 0.003 else None)
    assert r.message.startswith("stop at t = 0.003") and "np." not in r.message, r.message


@pytest.mark.rule("master-csv-input")
def test_run_one_fmu_with_inputs_from_a_csv(test_fmus, tmp_path):
    fmu = str(test_fmus["CosimTestLag"])
    csv_in = tmp_path / "in.csv"
    csv_in.write_text("time,u\n0,1\n1,1\n")  # u = 1: x(t) = 1 - exp(-t), exact for a held input
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "cosim", "run", fmu, "-q", "--output-dir", str(out)]
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    p = subprocess.run(
        cmd + ["--input", str(csv_in)],
        capture_output=True,
        text=True,
        timeout=180,
        env={**os.environ, "TMPDIR": str(tmp)},
    )
    assert p.returncode == 0, p.stderr
    assert not list(tmp.iterdir())  # the source FMU built from the CSV is removed at exit
    data = read_csv(out / "results.csv")
    assert list(data) == ["time", "CosimTestLag.x"]
    assert math.isclose(data["CosimTestLag.x"][-1], 1 - math.exp(-1), rel_tol=1e-12)
    csv_in.write_text("time,v\n0,1\n")
    p = subprocess.run(cmd + ["--input", str(csv_in)], capture_output=True, text=True, timeout=180)
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [
        f"cosim: error: --input {csv_in}: column 'v' is not an input of the model; allowed: u"
    ]
