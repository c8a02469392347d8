"""Before the loop is closed: start values, the safe command, and defaults (docs/fmus.md).

* The controllers' input start values are the plant's default state at t = 0 (at rest at the
  trajectory's default start point) and the trajectory's default outputs at t = 0; the PDC's
  Gamma*_prev start at the plant's default applied force.
* Finite position inputs outside the plant's rails (an importer that starts its connections
  at 0) give the safe command: the controller's output at its start values (the nominal holding
  force at the start point); a step taken there freezes the integral states, logs one warning
  per set of input values and returns fmi2Warning; the getters return fmi2OK (fmucontainer treats anything else from
  fmi2GetReal as an error). Non-finite inputs stay fmi2Error.
* Every FMU's defaults are the paper scenario's: the scenario without any parameter table gives
  the same results.csv, byte for byte.
"""

from __future__ import annotations

import json
import re
import tomllib
from functools import partial
from pathlib import Path

import pytest

from biglide.dynamics import holding_forces, nominal_body
from biglide.parameters import NOMINAL
from biglide.trajectory import CircleTrajectory
from tests.conftest_fmus import FmuRun
from tests.hostile.corpus import cosim as run_cli

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "scenarios"
CONTROLLERS = ("BiglidePdcController", "BiglideCtcController")
MEASURED = ("q1", "q2", "dq1", "dq2")
REFERENCE = ("q1_ref", "q2_ref", "dq1_ref", "dq2_ref", "ddq1_ref", "ddq2_ref")
WARNING, ERROR = 1, 3
ZEROS = dict.fromkeys(MEASURED + REFERENCE, 0.0)  # what fmpy's simulate_ssp feeds first


def _md(fmu):
    from fmpy import read_model_description

    return read_model_description(str(fmu))


def _starts(fmu) -> dict:
    return {
        v.name: float(v.start)
        for v in _md(fmu).modelVariables
        if v.start is not None and v.type == "Real"
    }


def _status(f, function: str, *args) -> int:
    """The FMI status of a raw call (fmpy's wrappers drop fmi2Warning, raise above it)."""
    from fmpy.fmi1 import FMICallException

    try:
        return int(getattr(f.fmu, function)(f.fmu.component, *args))
    except FMICallException as exc:
        return int(exc.status)


def _step(f, h: float) -> int:
    st = _status(f, "fmi2DoStep", f.t, h, 1)
    if st <= WARNING:
        f.t += h
    return st


def _get_status(f, *names) -> int:
    from ctypes import c_double, c_uint

    vr = (c_uint * len(names))(*(f.vr[n] for n in names))
    return _status(f, "fmi2GetReal", vr, len(names), (c_double * len(names))())


def _pdc_extra(name):
    return ("Gamma1_prev", "Gamma2_prev") if name == "BiglidePdcController" else ()


# -- start values ---------------------------------------------------------------------------------
@pytest.mark.rule("fmus-start-command")
def test_controller_start_values_are_the_default_plant_and_trajectory_at_t0(project_fmus):
    with FmuRun(project_fmus["BiglidePlant"], "plant") as p:
        assert p.initialize() == 0
        plant = p.get_dict(
            "q1", "q2", "dq1", "dq2", "Gamma1_applied", "Gamma2_applied", "x", "y", "dx", "dy"
        )
    with FmuRun(project_fmus["BiglideTrajectory"], "trajectory") as tr:
        assert tr.initialize() == 0
        traj = tr.get_dict(*REFERENCE, "x_ref", "y_ref", "dx_ref", "dy_ref")
    # the plant at rest at the trajectory's start point (bit for bit)
    assert (plant["x"], plant["y"]) == (traj["x_ref"], traj["y_ref"])
    assert plant["dx"] == plant["dy"] == 0.0 and traj["dx_ref"] == traj["dy_ref"] == 0.0
    for name in CONTROLLERS:
        s = _starts(project_fmus[name])
        for n in MEASURED:
            assert s[n] == plant[n], (name, n)
        for n in REFERENCE:
            assert s[n] == traj[n], (name, n)
        for n in _pdc_extra(name):
            assert s[n] == plant[n.replace("_prev", "_applied")], (name, n)


@pytest.mark.rule("fmus-defaults-paper")
def test_default_experiment_and_parameters_are_the_paper_scenarios(project_fmus):
    paper = tomllib.loads((SCENARIOS / "paper.toml").read_text())
    ctc = tomllib.loads((SCENARIOS / "paper_ctc.toml").read_text())
    sim = paper["simulation"]
    for name, fmu in project_fmus.items():
        de = _md(fmu).defaultExperiment
        assert (float(de.startTime), float(de.stopTime), float(de.stepSize)) == (
            sim["start_time"],
            sim["stop_time"],
            sim["base_step"],
        ), name
    instances = {
        ("trajectory", "BiglideTrajectory"): paper,
        ("plant", "BiglidePlant"): paper,
        ("controller", "BiglidePdcController"): paper,
        ("controller", "BiglideCtcController"): ctc,
    }
    for (inst, name), data in instances.items():
        md = {v.name: v for v in _md(project_fmus[name]).modelVariables}
        for k, value in data["fmus"][inst]["parameters"].items():
            assert float(md[k].start) == value, (name, k, md[k].start, value)  # exact


# -- the safe command -----------------------------------------------------------------------------
def _holding_force():
    tr = CircleTrajectory().evaluate(0.0)
    return holding_forces(nominal_body(NOMINAL.nominal()), tr.q1_ref, tr.q2_ref)


def _warnings(run):
    return [m for m in run.messages("warning") if "rails" in m]


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.rule("fmus-safe-command")
def test_inputs_outside_the_rails_give_the_safe_command(project_fmus, name):  # noqa: F811
    fmu = project_fmus[name]
    integral = ("xi1", "xi2") if name == "BiglidePdcController" else ("z1", "z2")
    off = dict(
        q1=0.0787, q2=0.1543, dq1=0.001, dq2=-0.002
    )  # inside the rails, an error to integrate
    with FmuRun(fmu, "controller") as f:
        assert f.initialize() == 0
        before_any_step = f.get("Gamma1", "Gamma2")
        assert before_any_step == pytest.approx(list(_holding_force()), rel=1e-9, abs=1e-12)
        f.set(**off)
        for _ in range(3):
            assert f.step(1e-4) == 0
        xi = f.get(*integral)
        assert xi != [0.0, 0.0]
        # fmpy's simulate_ssp: every connection at 0 in the first step
        f.set(**ZEROS, **{n: 0.0 for n in _pdc_extra(name)})
        assert _get_status(f, "Gamma1", "Gamma2") == 0  # fmi2OK (fmucontainer needs it)
        assert f.get("Gamma1", "Gamma2") == before_any_step  # the safe command
        assert f.get("saturated") == [0] and f.get("fault_code") == [0]
        assert _warnings(f) == []  # the getters do not log
        for _ in range(3):  # the same values three steps in a row: one message
            assert _step(f, 1e-4) == WARNING
            assert f.get(*integral) == xi  # frozen
            assert f.get("fault_code") == [0]
        (msg,) = _warnings(f)
        for text in (
            "q1=0.0 m",
            "q2=0.0 m",
            "q1_ref=0.0 m",
            "q2_ref=0.0 m",
            "[0.0445, 0.0995] m",
            "[0.1195, 0.1745] m",
            "safe command",
            f"Gamma1={before_any_step[0]!r} N",
            "integral states frozen",
            "fmi2Warning",
        ):
            assert text in msg, (text, msg)
        f.set(q1=0.001)  # other values: a second message
        assert _step(f, 1e-4) == WARNING
        assert len(_warnings(f)) == 2 and "q1=0.001 m" in _warnings(f)[-1]
        # the loop closes: the law goes on from the frozen state, as if the held steps had not been
        starts = _starts(fmu)
        f.set(**{n: starts[n] for n in REFERENCE + _pdc_extra(name)}, **off)
        after = f.get("Gamma1", "Gamma2")
        assert _step(f, 1e-4) == 0
        assert f.get(*integral) != xi
    with FmuRun(fmu, "controller") as g:  # the same history without the held steps
        assert g.initialize() == 0
        g.set(**off)
        for _ in range(3):
            assert g.step(1e-4) == 0
        assert g.get("Gamma1", "Gamma2") == after


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.rule("fmus-non-finite-inputs")
def test_non_finite_inputs_stay_errors(project_fmus, name):  # noqa: F811
    """fmi2Error from the getter (the binary returns the worst status logged during a call) and
    from the step, fault_code 2."""
    fmu = project_fmus[name]
    for bad in (float("nan"), float("inf"), float("-inf")):
        with FmuRun(fmu, "controller") as f:
            assert f.initialize() == 0
            f.set(q1=bad, q2=0.0)  # q2 outside the rails too: non-finite wins
            assert _get_status(f, "Gamma1") == ERROR
            assert any("must be a finite real number" in m for m in f.messages("error"))
            # the instance is in the error state: calls are refused
            assert _status(f, "fmi2DoStep", 0.0, 1e-4, 1) == ERROR
        with FmuRun(fmu, "controller") as f:
            assert f.initialize() == 0
            f.set(q1=bad)
            assert _step(f, 1e-4) == ERROR
            assert f.get("fault_code") == [2]


# -- the scenario without parameters is the paper's run ----------------------------------------------
_cosim = partial(run_cli, cwd=REPO, timeout=600)


def _without_parameter_tables(text: str) -> str:
    out, skip = [], False
    for line in text.splitlines(keepends=True):
        if line.startswith("["):
            skip = re.match(r"\[fmus\.\w+\.parameters\]", line) is not None
        if not skip:
            out.append(line)
    return "".join(out)


@pytest.mark.parametrize("scenario", ["paper.toml", "paper_ctc.toml"])
@pytest.mark.rule("fmus-defaults-paper")
def test_scenario_without_parameters_reproduces_the_paper_run(tmp_path, project_fmus, scenario):  # noqa: F811
    fmu_dir = Path(next(iter(project_fmus.values()))).parent.as_posix()
    text = (SCENARIOS / scenario).read_text().replace("../build/fmus", fmu_dir)
    bare = _without_parameter_tables(text)
    assert "parameters]" not in bare and bare.count("[fmus.") == 3
    (tmp_path / "full.toml").write_text(text)
    (tmp_path / "bare.toml").write_text(bare)
    for which in ("full", "bare"):
        p = _cosim(
            "run",
            tmp_path / f"{which}.toml",
            "--no-plots",
            "-q",
            "--no-build",
            "--output-dir",
            tmp_path / which,
        )
        assert p.returncode == 0, p.stderr
    full, bare_ = ((tmp_path / w / "results.csv").read_bytes() for w in ("full", "bare"))
    assert len(full) > 100_000 and full == bare_
    m = [json.loads((tmp_path / w / "metrics.json").read_text()) for w in ("full", "bare")]
    for d in m:
        d.pop("wall_time_s")
    assert m[0] == m[1] and m[0]["status"] == "ok" and m[0]["steps"] == 5000
