"""BiglidePlant.fmu through FMI only: runs in fmpy and libcosim, physics checks, FMU state.

The FMU is built once per session (tests/conftest_fmus.py). Every physical check drives the FMU
through its FMI interface; the model package is used only to compute expected values.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from biglide.kinematics import forward_kinematics, workspace_centre
from biglide.parameters import NOMINAL, PARAMETER_SPECS
from biglide.trajectory import CircleTrajectory
from tests.conftest_fmus import FmuRun

OUTPUTS = (
    "Gamma1_applied",
    "Gamma2_applied",
    "q1",
    "q2",
    "dq1",
    "dq2",
    "qa1",
    "qa2",
    "dqa1",
    "dqa2",
    "x",
    "y",
    "dx",
    "dy",
    "lambda1",
    "lambda2",
)
NO_FRICTION = {"Gamma_fs": 0.0, "Gamma_fc": 0.0}
#: The workspace centre, where the profile runs start (the plant's default start is the circle's).
CENTRE = dict(zip(("x0", "y0"), workspace_centre(NOMINAL.a)))


def profile(t: float) -> tuple[float, float]:
    """A fixed smooth input profile [N] that moves the robot well inside the workspace."""
    return (
        0.497 + 5.0 * math.cos(2 * math.pi * 5.0 * t),
        -0.497 + 4.0 * math.cos(2 * math.pi * 4.0 * t),
    )


def run_profile(fmu, h: float, t_end: float, params=None, outputs=OUTPUTS, record=False):
    with FmuRun(fmu) as r:
        assert r.initialize(**{**CENTRE, **(params or {})}) == 0
        n = round(t_end / h)
        rows = []
        for k in range(n):
            G1, G2 = profile(k * h)
            r.set(Gamma1=G1, Gamma2=G2)
            assert r.step(h) == 0, r.messages()
            if record:
                rows.append(r.get(*outputs))
        final = r.get(*outputs)
    return (np.array(rows) if record else None), np.array(final)


# -- interface ------------------------------------------------------------------------------------
def test_interface_variables(plant_fmu):
    from fmpy import read_model_description

    md = read_model_description(str(plant_fmu))
    v = {x.name: x for x in md.modelVariables}
    for n in ("Gamma1", "Gamma2"):
        assert (v[n].causality, v[n].unit, v[n].start) == ("input", "N", "0.0")
    units = {
        "Gamma1_applied": "N",
        "Gamma2_applied": "N",
        "q1": "m",
        "q2": "m",
        "dq1": "m/s",
        "dq2": "m/s",
        "qa1": "m",
        "qa2": "m",
        "dqa1": "m/s",
        "dqa2": "m/s",
        "x": "m",
        "y": "m",
        "dx": "m/s",
        "dy": "m/s",
        "lambda1": "N",
        "lambda2": "N",
    }
    for n, u in units.items():
        assert (v[n].causality, v[n].unit) == ("output", u), n
    for s in PARAMETER_SPECS:
        assert v[s.name].causality == "parameter" and v[s.name].variability == "fixed"
        assert v[s.name].unit == s.unit and float(v[s.name].start) == getattr(NOMINAL, s.name)
        assert s.description in v[s.name].description
    x0, y0 = CircleTrajectory().evaluate(0.0)[:2]  # the default trajectory's start point
    assert float(v["x0"].start) == x0 and float(v["y0"].start) == y0  # exact (repr) start values
    assert float(v["delta_m"].start) == 0.0 and float(v["Gamma_max"].start) == 50.0
    assert all(x.description for x in md.modelVariables)
    cs = md.coSimulation
    assert (
        cs.canGetAndSetFMUstate
        and cs.canSerializeFMUstate
        and cs.canHandleVariableCommunicationStepSize
    )
    assert not cs.needsExecutionTool


@pytest.mark.rule("fmus-valid")
def test_fmpy_validation_zero_problems(plant_fmu):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(plant_fmu)) == []


@pytest.mark.rule("fmus-plant-feedthrough")
def test_output_dependencies(plant_fmu):
    from fmpy import read_model_description

    md = read_model_description(str(plant_fmu))
    deps = {u.variable.name: [d.name for d in u.dependencies] for u in md.outputs}
    assert deps.pop("Gamma1_applied") == ["Gamma1"]
    assert deps.pop("Gamma2_applied") == ["Gamma2"]
    assert all(d == [] for d in deps.values())
    outputs = {x.name for x in md.modelVariables if x.causality == "output"}
    assert {u.variable.name for u in md.initialUnknowns} == outputs


# -- runs in the importers -------------------------------------------------------------------------
def test_simulate_fmu_with_output_interval(plant_fmu):
    from fmpy import simulate_fmu

    signals = np.array(
        [(0.0, 2.0, -1.0), (0.05, 2.0, -1.0), (0.05, 0.5, 0.5), (0.1, 0.5, 0.5)],
        dtype=[("time", float), ("Gamma1", float), ("Gamma2", float)],
    )
    res = simulate_fmu(
        str(plant_fmu),
        stop_time=0.1,
        step_size=1e-3,
        output_interval=5e-3,
        input=signals,
        output=list(OUTPUTS),
    )
    assert len(res) == 21 and res["time"][-1] == pytest.approx(0.1)
    x0, y0 = CircleTrajectory().evaluate(0.0)[:2]
    assert res["x"][0] == pytest.approx(x0, abs=1e-12) and res["y"][0] == pytest.approx(
        y0, abs=1e-12
    )
    assert np.all(np.isfinite(res["q1"])) and res["Gamma1_applied"][0] == 2.0


@pytest.mark.rule("fmus-plant-variable-step")
def test_low_level_api_variable_steps(plant_fmu):
    """Any communication step 1e-5 .. 1e-2 s, changing from step to step."""
    rng = np.random.default_rng(1)
    with FmuRun(plant_fmu) as r:
        assert r.initialize(delta_m=0.816) == 0
        for _ in range(60):
            h = float(10 ** rng.uniform(-5, -2))
            r.set(Gamma1=3.0, Gamma2=-3.0)
            assert r.step(h) == 0, r.messages()
        assert r.t > 0
        q1, q2 = r.get("q1", "q2")
        assert math.isfinite(q1) and math.isfinite(q2)
        assert r.get("fault_code") == [0]
        assert not r.messages("error")


def test_libcosim_runs_the_plant(plant_fmu):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_step_size(step_size=int(1e6))  # 1 ms in ns
    index = execution.add_local_slave(
        CosimLocalSlave(fmu_path=str(plant_fmu), instance_name="plant")
    )
    vr = {
        v.name.decode() if isinstance(v.name, bytes) else v.name: v.reference
        for v in execution.slave_variables(index)
    }
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    manipulator = CosimManipulator.create_override()
    execution.add_manipulator(manipulator)
    execution.real_initial_value(index, vr["delta_m"], 0.2)
    assert execution.simulate_until(target_time=int(1e7))  # 10 ms
    manipulator.slave_real_values(index, [vr["Gamma1"], vr["Gamma2"]], [3.0, -3.0])
    assert execution.simulate_until(target_time=int(5e7))  # 50 ms
    q1, q2, x, y, G1 = observer.last_real_values(
        index, [vr[n] for n in ("q1", "q2", "x", "y", "Gamma1_applied")]
    )
    assert G1 == 3.0
    xf, yf = forward_kinematics(NOMINAL.a, q1, q2)
    assert (x, y) == pytest.approx((xf, yf), abs=1e-12)
    assert q1 != pytest.approx(0.072, abs=1e-6)  # it moved
    del execution


# -- physics through the FMU --------------------------------------------------------------------
def test_outputs_kinematically_consistent(plant_fmu):
    rows, _ = run_profile(plant_fmu, 1e-3, 0.2, record=True)
    q1, q2, x, y = rows[:, 2], rows[:, 3], rows[:, 10], rows[:, 11]
    for a, b, c, d in zip(q1, q2, x, y):
        assert (c, d) == pytest.approx(forward_kinematics(NOMINAL.a, a, b), abs=1e-12)
    dq1, dq2, dx, dy = rows[:, 4], rows[:, 5], rows[:, 12], rows[:, 13]
    assert np.allclose(dx, 0.5 * (dq1 + dq2), atol=1e-12)
    c = 0.5 * (q2 - q1)
    assert np.allclose(dy, c * (dq1 - dq2) / (2 * y), atol=1e-12)
    assert np.ptp(q1) > 1e-3  # the profile really moves the robot


@pytest.mark.rule("fmus-plant-feedthrough")
def test_saturation_is_direct_feedthrough(plant_fmu):
    with FmuRun(plant_fmu) as r:
        assert r.initialize(Gamma_max=20.0) == 0
        r.set(Gamma1=35.0, Gamma2=-7.0)
        assert r.get("Gamma1_applied", "Gamma2_applied") == [20.0, -7.0]  # without a step
        r.set(Gamma1=-100.0)
        assert r.get("Gamma1_applied") == [-20.0]


def test_stick_at_rest(plant_fmu):
    """Friction on, small commands (the static load is carried by the pre-loaded springs): the
    actuators stay stuck, exactly, and the robot does not move."""
    with FmuRun(plant_fmu) as r:
        assert r.initialize() == 0
        start = r.get("q1", "q2", "qa1", "qa2")
        # the springs carry the static load Gt = +-0.497 N; |Gamma - Gt| < Gamma_fs = 1.5 N
        r.set(Gamma1=1.4, Gamma2=-1.2)
        for _ in range(200):
            assert r.step(1e-3) == 0
        assert r.get("mode1", "mode2") == [0, 0]
        assert r.get("dqa1", "dqa2") == [0.0, 0.0]
        qa = r.get("qa1", "qa2")
        assert qa == start[2:]
        q = r.get("q1", "q2")
        assert q == pytest.approx(start[:2], abs=1e-6)


def test_static_holding_force_keeps_the_robot_still(plant_fmu):
    """Friction off: commanding the static holding forces keeps the robot at rest."""
    from biglide.dynamics import holding_forces, linkage_body

    q1, q2 = 0.065, 0.155  # off-centre, low: a large static load
    x0, y0 = forward_kinematics(NOMINAL.a, q1, q2)
    p = NOMINAL.with_(**NO_FRICTION, delta_m=0.5)
    G1, G2 = holding_forces(linkage_body(p), q1, q2)
    with FmuRun(plant_fmu) as r:
        assert r.initialize(**NO_FRICTION, delta_m=0.5, x0=x0, y0=y0) == 0
        r.set(Gamma1=G1, Gamma2=G2)
        for _ in range(300):
            assert r.step(1e-3) == 0
        got = r.get_dict("q1", "q2", "dq1", "dq2", "x", "y")
    assert (got["q1"], got["q2"]) == pytest.approx((q1, q2), abs=1e-9)
    assert (got["x"], got["y"]) == pytest.approx((x0, y0), abs=1e-9)
    assert abs(got["dq1"]) < 1e-8 and abs(got["dq2"]) < 1e-8
    # ... and without the holding force it falls.
    with FmuRun(plant_fmu) as r:
        assert r.initialize(**NO_FRICTION, delta_m=0.5, x0=x0, y0=y0) == 0
        for _ in range(50):
            assert r.step(1e-3) == 0
        assert r.get("y")[0] < y0 - 1e-4


def test_energy_balance_without_friction(plant_fmu):
    """Friction off: stored(t) - stored(0) = work of the applied forces - dissipated."""
    with FmuRun(plant_fmu) as r:
        assert r.initialize(**NO_FRICTION) == 0
        E0 = r.get("E_stored")[0]
        assert r.get("W_in", "E_diss") == [0.0, 0.0]
        h = 1e-3
        for k in range(300):
            G1, G2 = profile(k * h)
            r.set(Gamma1=G1, Gamma2=G2)
            assert r.step(h) == 0
        E, W, D = r.get("E_stored", "W_in", "E_diss")
    assert W != 0.0 and D > 0.0
    assert E - E0 == pytest.approx(W - D, abs=1e-6 * max(1.0, abs(W)))


def test_matches_rigid_model_with_stiff_transmission(plant_fmu):
    """No friction, no damping, very stiff transmission: the plant is the rigid robot with
    m_i = m_a + m_Li (joint-space dynamics of biglide.dynamics, integrated here with scipy)."""
    from scipy.integrate import solve_ivp

    from biglide.dynamics import joint_accelerations, nominal_body

    params = dict(NO_FRICTION, b_t=0.0, b1=0.0, b2=0.0, k_t=1e7, delta_m=0.3)
    body = nominal_body(NOMINAL.with_(**params))
    h, T = 1e-3, 0.15
    ts = np.arange(0, round(T / h) + 1) * h

    def rhs(t, s, G1, G2):
        ddq1, ddq2, _, _ = joint_accelerations(body, s[0], s[1], s[2], s[3], G1, G2)
        return [s[2], s[3], ddq1, ddq2]

    # Both start at rest at the workspace centre (the plant with its springs pre-loaded).
    ref = np.empty((len(ts), 4))
    ref[0] = s = (0.072, 0.147, 0.0, 0.0)
    for k in range(len(ts) - 1):  # piecewise: the input is held over each communication step
        sol = solve_ivp(
            rhs, (ts[k], ts[k + 1]), s, args=profile(ts[k]), rtol=1e-11, atol=1e-13, method="DOP853"
        )
        ref[k + 1] = s = sol.y[:, -1]
    rows, _ = run_profile(
        plant_fmu, h, T, params=params, outputs=("q1", "q2", "dq1", "dq2"), record=True
    )
    err_q = np.max(np.abs(rows[:, :2] - ref[1:, :2]))
    err_v = np.max(np.abs(rows[:, 2:] - ref[1:, 2:]))
    span = np.max(np.abs(ref[:, :2] - ref[0, :2]))
    assert span > 1e-3
    assert err_q < 2e-3 * span, (err_q, span)
    assert err_v < 2e-2 * np.max(np.abs(ref[:, 2:])), err_v


def test_convergence_with_the_communication_step(plant_fmu, record_property):
    """Fixed input profile, sampled and held at the communication points: the final state
    converges as h shrinks (zero-order hold of the input: first order expected)."""
    T = 0.1
    hs = [1e-2, 5e-3, 2.5e-3, 1.25e-3]
    finals = {
        h: run_profile(plant_fmu, h, T, params=NO_FRICTION, outputs=("q1", "q2", "dq1", "dq2"))[1]
        for h in hs + [1.25e-4]
    }
    ref = finals[1.25e-4]
    scale = np.array([1.0, 1.0, 0.0, 0.0])
    errs = [float(np.max(np.abs(finals[h] - ref) * scale)) for h in hs]
    orders = [math.log(errs[i] / errs[i + 1], 2) for i in range(len(errs) - 1)]
    record_property("convergence_errors_m", errs)
    record_property("convergence_orders", orders)
    print(f"\nconvergence: h={hs} final position error {errs} m, observed orders {orders}")
    assert all(e1 > e2 for e1, e2 in zip(errs, errs[1:]))
    assert min(orders) > 0.7


# -- FMU state --------------------------------------------------------------------------------------
def _drive(r, k0, n, h=1e-3):
    rows = []
    for k in range(k0, k0 + n):
        G1, G2 = profile(k * h)
        r.set(Gamma1=G1, Gamma2=G2)
        assert r.step(h) == 0
        rows.append(r.get(*OUTPUTS, "E_stored", "W_in", "E_diss") + r.get("mode1", "mode2"))
    return rows


@pytest.mark.rule("fmus-state-replay")
def test_state_restore_replays_bit_identically(plant_fmu):
    with FmuRun(plant_fmu) as r:
        assert r.initialize(delta_m=0.816) == 0
        _drive(r, 0, 40)
        t1 = r.t
        state = r.fmu.getFMUstate()
        first = _drive(r, 40, 60)
        r.fmu.setFMUstate(state)
        r.t = t1
        second = _drive(r, 40, 60)
        assert first == second  # exact equality, friction events included
        blob = r.fmu.serializeFMUstate(state)
        r.fmu.freeFMUstate(state)
        assert isinstance(blob, bytes) and len(blob) > 100
        restored = r.fmu.deSerializeFMUstate(blob)
        r.fmu.setFMUstate(restored)
        r.t = t1
        third = _drive(r, 40, 60)
        r.fmu.freeFMUstate(restored)
        assert third == first
        assert not r.messages("error")
    # a serialized state restores into another instance too (parameters included)
    with FmuRun(plant_fmu, instance_name="other") as o:
        assert o.initialize() == 0  # default parameters: the state brings delta_m = 0.816
        st = o.fmu.deSerializeFMUstate(blob)
        o.fmu.setFMUstate(st)
        o.fmu.freeFMUstate(st)
        o.t = t1
        assert _drive(o, 40, 60) == first
        assert o.get("delta_m") == [0.816]


def test_state_saved_before_initialisation(plant_fmu):
    with FmuRun(plant_fmu) as r:
        r.fmu.setupExperiment(startTime=0.0)
        r.fmu.enterInitializationMode()
        r.set(x0=0.11, y0=0.05)
        state = r.fmu.getFMUstate()
        r.set(x0=0.112)
        r.fmu.setFMUstate(state)
        r.fmu.freeFMUstate(state)
        assert r.call("exitInitializationMode") == 0
        assert r.get("x", "y") == pytest.approx([0.11, 0.05], abs=1e-12)
        assert r.step(1e-3) == 0
