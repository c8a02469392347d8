"""The controller and trajectory FMUs through fmpy: variables, dependencies, faults, closed loop.

The FMUs are the session's catalogue build (``tests.conftest_fmus.project_fmus``); the expected
output dependencies below are written out independently of ``fmus.CATALOGUE`` and checked
against the built modelDescriptions.
"""

import math
import xml.etree.ElementTree as ET
import zipfile

import pytest

from biglide.control import CtcController, PdcController
from biglide.pdc_design import embedded_gains
from biglide.trajectory import CircleTrajectory
from tests.conftest_fmus import FmuRun

CTC_IN = (
    "q1",
    "q2",
    "dq1",
    "dq2",
    "q1_ref",
    "q2_ref",
    "dq1_ref",
    "dq2_ref",
    "ddq1_ref",
    "ddq2_ref",
)
PDC_IN = CTC_IN + ("Gamma1_prev", "Gamma2_prev")
# eq. 17 reads the state and Gamma_prev; q_ref off the rails gives the safe output (the start
# point's lambda_hat and memberships)
LAMBDA_IN = ("q1", "q2", "dq1", "dq2", "q1_ref", "q2_ref", "Gamma1_prev", "Gamma2_prev")
PDC_DEPS = {
    **{k: PDC_IN for k in ("Gamma1", "Gamma2", "saturated")},
    **{
        k: LAMBDA_IN
        for k in ("lambda1_hat", "lambda2_hat", "h1", "h2", "h3", "h4", "premise_violation")
    },
}
CTC_DEPS = {k: CTC_IN for k in ("Gamma1", "Gamma2", "saturated")}


@pytest.fixture(scope="module")
def fmus_built(project_fmus):
    return project_fmus


def model_description(path):
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


@pytest.mark.parametrize(
    "name, inputs, outputs, params",
    [
        (
            "BiglidePdcController",
            PDC_IN,
            (
                "Gamma1",
                "Gamma2",
                "lambda1_hat",
                "lambda2_hat",
                "h1",
                "h2",
                "h3",
                "h4",
                "premise_violation",
                "premise_violations",
            ),
            ("omega", "mode", "design", "Gamma_max"),
        ),
        ("BiglideCtcController", CTC_IN, ("Gamma1", "Gamma2"), ("omega", "Gamma_max")),
        (
            "BiglideTrajectory",
            (),
            (
                "x_ref",
                "y_ref",
                "dx_ref",
                "dy_ref",
                "ddx_ref",
                "ddy_ref",
                "q1_ref",
                "q2_ref",
                "dq1_ref",
                "dq2_ref",
                "ddq1_ref",
                "ddq2_ref",
            ),
            ("xc", "yc", "radius", "period"),
        ),
    ],
)
def test_interface_variables(fmus_built, name, inputs, outputs, params):
    md = model_description(fmus_built[name])
    assert md.get("modelName") == name
    svs = {v.get("name"): v for v in md.iter("ScalarVariable")}
    units = {
        "q1": "m",
        "dq1": "m/s",
        "ddq1_ref": "m/s2",
        "Gamma1": "N",
        "lambda1_hat": "N",
        "x_ref": "m",
        "ddx_ref": "m/s2",
        "Gamma1_prev": "N",
        "omega": "rad/s",
        "radius": "m",
        "period": "s",
    }
    for n, causality in (
        [(n, "input") for n in inputs]
        + [(n, "output") for n in outputs]
        + [(n, "parameter") for n in params]
    ):
        assert n in svs, n
        assert svs[n].get("causality") == causality, n
        real = svs[n].find("Real")
        if n in units and real is not None:
            assert real.get("unit") == units[n], n
    if name == "BiglideTrajectory":
        assert not [v for v in svs.values() if v.get("causality") == "input"]


def test_output_dependencies(fmus_built):
    for name, deps in (
        ("BiglidePdcController", PDC_DEPS),
        ("BiglideCtcController", CTC_DEPS),
        ("BiglideTrajectory", {}),
    ):
        md = model_description(fmus_built[name])
        svs = list(md.iter("ScalarVariable"))
        index = {v.get("name"): i + 1 for i, v in enumerate(svs)}
        names = {i + 1: v.get("name") for i, v in enumerate(svs)}
        for o in md.find("ModelStructure").find("Outputs"):
            n = names[int(o.get("index"))]
            got = {names[int(i)] for i in (o.get("dependencies") or "").split()}
            assert got == set(deps.get(n, ())), (name, n)
        assert index


def test_trajectory_fmu_matches_library(fmus_built):
    tr = CircleTrajectory()
    with FmuRun(fmus_built["BiglideTrajectory"], "trajectory") as f:
        assert f.initialize() == 0
        fields = tr.evaluate(0.0)._fields
        for k in range(0, 520, 7):
            got = f.get(*fields)
            # the FMU time is the sum of the steps (fmpy adds h): equal to k*h to round-off
            assert got == pytest.approx(list(tr.evaluate(k * 1e-3)), rel=1e-10, abs=1e-12)
            for _ in range(7):
                assert f.step(1e-3) == 0


@pytest.mark.rule("fmus-fault-init")
def test_trajectory_fmu_invalid_parameters(fmus_built):
    with FmuRun(fmus_built["BiglideTrajectory"], "trajectory") as f:
        f.initialize(radius=0.05)
        assert f.get("fault_code") == [3]
        assert f.step(1e-3) != 0
        assert any("radius=0.05" in m and "allowed" in m for m in f.messages())


def test_pdc_fmu_refuses_omega_not_designed(fmus_built):
    with FmuRun(fmus_built["BiglidePdcController"], "controller") as f:
        f.initialize(omega=55.0)
        assert f.get("fault_code") == [3]
        assert any("omega=55" in m and "20, 30, 40, 50, 60, 70, 80, 90" in m for m in f.messages())


def test_pdc_fmu_design_parameter(fmus_built):
    md = model_description(fmus_built["BiglidePdcController"])
    sv = next(v for v in md.iter("ScalarVariable") if v.get("name") == "design")
    assert sv.find("Integer") is not None and sv.find("Integer").get("start") == "0"
    assert "0 min_gain" in sv.get("description") and "2 matched" in sv.get("description")
    omega = next(v for v in md.iter("ScalarVariable") if v.get("name") == "omega")
    assert "20, 30, 40, 50, 60, 70, 80, 90, 100 rad/s" in omega.get("description")


@pytest.mark.parametrize("design, objective", [(0, "min_gain"), (1, "feasibility"), (2, "matched")])
def test_pdc_fmu_design_selects_embedded_objective(fmus_built, design, objective):
    args = dict(
        zip(PDC_IN, (0.071, 0.148, 0.05, -0.02, 0.072, 0.147, 0.01, 0.0, 0.3, -0.2, 1.0, -2.0))
    )
    ctrl = PdcController(embedded_gains(60.0, objective=objective))
    with FmuRun(fmus_built["BiglidePdcController"], "controller") as f:
        assert f.initialize(omega=60.0, design=design) == 0
        f.set(**args)
        out = ctrl.compute(*args.values())
        assert f.get("Gamma1", "Gamma2") == pytest.approx(
            [out.Gamma1, out.Gamma2], rel=1e-12, abs=1e-12
        )
    if design:  # the objectives give different commands (else the parameter would do nothing)
        other = PdcController(embedded_gains(60.0)).compute(*args.values())
        assert abs(other.Gamma1 - out.Gamma1) > 1e-3


@pytest.mark.parametrize(
    "params, words",
    [
        (dict(omega=100.0, design=2), ("omega=100", "'matched'", "infeasible", "sat")),
        (dict(omega=100.0), ("omega=100", "'min_gain'", "infeasible", "u_max")),
        (dict(design=3), ("design=3", "allowed: 0 (min_gain), 1 (feasibility), 2 (matched)")),
    ],
)
def test_pdc_fmu_refuses_infeasible_or_unknown_design(fmus_built, params, words):
    with FmuRun(fmus_built["BiglidePdcController"], "controller") as f:
        f.initialize(**params)
        assert f.get("fault_code") == [3]
        assert f.step(1e-3) != 0
        assert any(all(w in m for w in words) for m in f.messages()), f.messages()


def test_pdc_fmu_outputs_match_library(fmus_built):
    args = dict(
        zip(PDC_IN, (0.071, 0.148, 0.05, -0.02, 0.072, 0.147, 0.01, 0.0, 0.3, -0.2, 1.0, -2.0))
    )
    for mode, name in ((0, "tracking"), (1, "paper")):
        ctrl = PdcController(embedded_gains(30.0), mode=name)
        with FmuRun(fmus_built["BiglidePdcController"], "controller") as f:
            assert f.initialize(omega=30.0, mode=mode) == 0
            for _ in range(3):
                f.set(**args)
                out = ctrl.compute(*args.values())
                got = f.get_dict(
                    "Gamma1", "Gamma2", "lambda1_hat", "lambda2_hat", "h1", "h2", "h3", "h4"
                )
                assert [got[n] for n in got] == pytest.approx(
                    [getattr(out, n) for n in got], rel=1e-12, abs=1e-12
                )
                assert f.step(1e-3) == 0
                ctrl.commit(1e-3, out)


@pytest.mark.rule("fmus-state-replay")
def test_controller_fmu_state_save_restore(fmus_built):
    args = dict(
        zip(PDC_IN, (0.071, 0.148, 0.05, -0.02, 0.072, 0.147, 0.01, 0.0, 0.3, -0.2, 1.0, -2.0))
    )
    with FmuRun(fmus_built["BiglidePdcController"], "controller") as f:
        assert f.initialize(mode=1) == 0
        f.set(**args)
        f.step(1e-3)
        state = f.fmu.getFMUState()
        before = f.get("Gamma1", "Gamma2", "xi1", "xi2")
        for _ in range(5):
            f.step(1e-3)
        assert f.get("xi1") != [before[2]]
        f.fmu.setFMUState(state)
        assert f.get("Gamma1", "Gamma2", "xi1", "xi2") == before
        f.fmu.freeFMUState(state)


def run_fmu_loop(fmus_built, controller, delta_m=0.0, h=1e-3, t_end=0.5, **ctrl_params):
    """plant, controller, trajectory FMUs; Gauss-Seidel (trajectory -> controller -> plant);
    Gamma_prev = plant.Gamma*_applied of the previous step."""
    tr = CircleTrajectory()
    refs = ("q1_ref", "q2_ref", "dq1_ref", "dq2_ref", "ddq1_ref", "ddq2_ref")
    worst = 0.0
    hmax = 0.0
    pdc = controller == "BiglidePdcController"
    with (
        FmuRun(fmus_built["BiglidePlant"], "plant") as plant,
        FmuRun(fmus_built[controller], "controller") as ctrl,
        FmuRun(fmus_built["BiglideTrajectory"], "trajectory") as traj,
    ):
        assert traj.initialize() == 0
        x0, y0 = traj.get("x_ref", "y_ref")
        assert plant.initialize(x0=x0, y0=y0, delta_m=delta_m) == 0
        assert ctrl.initialize(**ctrl_params) == 0
        n = int(round(t_end / h))
        for k in range(n + 1):
            r = traj.get_dict(*refs)
            s = plant.get_dict(
                "q1", "q2", "dq1", "dq2", "x", "y", "Gamma1_applied", "Gamma2_applied"
            )
            worst = max(worst, abs(math.hypot(s["x"] - tr.xc, s["y"] - tr.yc) - tr.radius))
            if k == n:
                break
            vals = {**{v: s[v] for v in ("q1", "q2", "dq1", "dq2")}, **r}
            if pdc:
                vals["Gamma1_prev"], vals["Gamma2_prev"] = s["Gamma1_applied"], s["Gamma2_applied"]
            ctrl.set(**vals)
            G1, G2 = ctrl.get("Gamma1", "Gamma2")
            if pdc:
                hs = ctrl.get("h1", "h2", "h3", "h4")
                assert all(0.0 <= v <= 1.0 for v in hs) and sum(hs) == pytest.approx(1.0, abs=1e-12)
                hmax = max(hmax, max(hs))
            plant.set(Gamma1=G1, Gamma2=G2)
            for f in (traj, plant, ctrl):
                assert f.step(h) == 0, f.messages()
        viol = ctrl.get("premise_violations")[0] if pdc else 0
    return worst, viol


@pytest.mark.parametrize("controller", ["BiglidePdcController", "BiglideCtcController"])
def test_closed_loop_through_fmus_nominal(fmus_built, controller):
    worst, viol = run_fmu_loop(fmus_built, controller)
    assert worst < 1e-3
    assert viol == 0


def test_fmu_loop_equals_in_process(fmus_built):
    """The FMU loop reproduces the in-process closed loop (same order, same delays)."""
    from biglide.control import closed_loop
    from biglide.parameters import NOMINAL

    worst, _ = run_fmu_loop(fmus_built, "BiglideCtcController", t_end=0.2)
    r = closed_loop(CtcController(50.0), NOMINAL, t_end=0.2)
    assert worst == pytest.approx(r.max_radial_error, rel=1e-9, abs=1e-12)
