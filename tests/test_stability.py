"""Linearised closed-loop margin (biglide.stability) against the simulation code and analytic facts."""

import math

import numpy as np
import pytest

from biglide.control import CtcController, PdcController, ctc_gains
from biglide.dynamics import holding_forces, internal_forces, nominal_body
from biglide.kinematics import inverse_kinematics
from biglide.parameters import NOMINAL
from biglide.pdc_design import embedded_gains
from biglide.plant import AugmentedPlant
from biglide.stability import (
    RIGID_K_T,
    StabilityError,
    closed_loop_margin,
    operating_point,
    stiff_transmission,
)
from biglide.trajectory import DEFAULT_CENTRE
from biglide.ts_model import memberships

CASES = [("ctc", "min_gain"), ("pdc", "min_gain"), ("pdc", "feasibility"), ("pdc", "matched")]


@pytest.mark.parametrize("controller, design", CASES)
@pytest.mark.parametrize("rigid", [False, True])
@pytest.mark.parametrize("delta_m, aware", [(0.0, False), (0.816, False), (1.632, True)])
def test_analytic_linearisation_equals_finite_differences_of_the_code(
    controller, design, rigid, delta_m, aware
):
    """The assembled Jacobian equals central differences of the plant's own right-hand side
    (AugmentedPlant._rhs, friction off) and the controller's compute(), column by column."""
    p = NOMINAL.with_(delta_m=delta_m)
    model = p.nominal().with_(m=p.m + delta_m) if aware else None
    a = closed_loop_margin(controller, 50.0, design=design, params=p, model=model, rigid=rigid)
    n = closed_loop_margin(
        controller, 50.0, design=design, params=p, model=model, rigid=rigid, method="numeric"
    )
    scale = np.abs(a["A"]).max(axis=0)
    assert np.max(np.abs(a["A"] - n["A"]) / scale) < 1e-7
    # the equilibrium is one: the code's right-hand side vanishes there
    assert np.abs(n["residual"]).max() < 1e-9  # m/s, m/s^2, m
    assert a["alpha"] == pytest.approx(
        n["alpha"], rel=2e-3
    )  # eigenvalues: a triple root is ill-conditioned


@pytest.mark.parametrize("omega", [20.0, 50.0, 90.0])
def test_rigid_nominal_ctc_has_the_triple_pole(omega):
    """Rigid transmission, the plant = the controller's nominal model: the CTC cancels the dynamics,
    the closed loop is (s + omega)^3 per actuator (characteristic polynomial (s + omega)^6)."""
    r = closed_loop_margin("ctc", omega, rigid=True)
    assert np.real(np.poly(r["A"])) == pytest.approx(np.poly([-omega] * 6), rel=1e-10)
    assert r["alpha"] == pytest.approx(omega, rel=1e-4)
    # with a payload the cancellation is lost (the test can fail)
    r = closed_loop_margin("ctc", omega, rigid=True, params=NOMINAL.with_(delta_m=0.816))
    assert np.max(np.abs(np.real(np.poly(r["A"])) / np.poly([-omega] * 6) - 1)) > 1e-2


def test_operating_point_and_frozen_memberships():
    q, G = operating_point(NOMINAL)
    assert q == pytest.approx(inverse_kinematics(NOMINAL.a, *DEFAULT_CENTRE), abs=1e-15)
    assert G == pytest.approx(
        holding_forces(nominal_body(NOMINAL), *q), rel=1e-12
    )  # sliders horizontal
    r = closed_loop_margin("pdc", 50.0)
    g = embedded_gains(50.0)
    l1, l2 = internal_forces(nominal_body(NOMINAL), q[0], q[1], 0.0, 0.0, G[0], G[1])
    assert r["memberships"] == pytest.approx(memberships(l1, l2, g.lo1, g.hi1, g.lo2, g.hi2)[:4])
    assert not r["premise_violation"]
    # nominal model = plant model: the integral state of the equilibrium is zero (feed-forward exact)
    assert np.abs(r["integrator"]).max() < 1e-12
    # with an unknown payload it is not
    r = closed_loop_margin("ctc", 50.0, params=NOMINAL.with_(delta_m=0.816))
    z = np.array(r["integrator"])
    Kp, Kd, Ki = ctc_gains(50.0)
    ctrl = CtcController(50.0)
    ctrl.z1, ctrl.z2 = z
    out = ctrl.compute(*q, 0, 0, *q, 0, 0, 0, 0)
    assert (out.Gamma1, out.Gamma2) == pytest.approx(r["Gamma"], rel=1e-10)


def _growth_rate(controller, p, omega, design="min_gain", h=1e-4, T=1.0, kick=1e-8):
    """Simulated growth/decay rate [1/s] of a small perturbation of the equilibrium at the centre
    (plant + controller in-process, friction off): slope of log(envelope) over 50 ms windows."""
    r = closed_loop_margin(controller, omega, design=design, params=p)
    plant = AugmentedPlant(p, *DEFAULT_CENTRE)
    q = (plant.q1, plant.q2)
    s = list(plant.get_state())
    s[1] += kick
    plant.set_state(s)
    if controller == "pdc":
        ctrl = PdcController(embedded_gains(omega, objective=design))
        ctrl.xi1, ctrl.xi2 = r["integrator"]
    else:
        ctrl = CtcController(omega)
        ctrl.z1, ctrl.z2 = r["integrator"]
    errs = []
    for _ in range(int(round(T / h))):
        args = (plant.q1, plant.q2, plant.dq1, plant.dq2, q[0], q[1], 0, 0, 0, 0)
        out = (
            ctrl.compute(*args, plant.Gamma1_applied, plant.Gamma2_applied)
            if controller == "pdc"
            else ctrl.compute(*args)
        )
        plant.step(h, out.Gamma1, out.Gamma2)
        ctrl.commit(h, out)
        errs.append(math.hypot(plant.q1 - q[0], plant.q2 - q[1]))
    win = int(round(0.05 / h))
    env = np.array([max(errs[i : i + win]) for i in range(0, len(errs) - win + 1, win)])
    t = (np.arange(len(env)) + 0.5) * 0.05
    keep = slice(2, None)  # past the first transient
    return np.polyfit(t[keep], np.log(env[keep]), 1)[0], -r["alpha"]


@pytest.mark.parametrize("controller, delta_m", [("pdc", 0.816), ("ctc", 0.816)])
def test_linearised_margin_predicts_the_simulated_growth(controller, delta_m):
    """At a 0.1 ms step (close to continuous time) and friction off, a small perturbation of the
    equilibrium grows at the rate the linearisation predicts (-alpha): within 10 %."""
    p = NOMINAL.with_(delta_m=delta_m, Gamma_fs=0.0, Gamma_fc=0.0)
    measured, predicted = _growth_rate(controller, p, 50.0, T=0.6 if controller == "ctc" else 1.0)
    assert predicted > 0  # both unstable at 0.816 kg in the linearisation (docs/controllers.md)
    assert measured == pytest.approx(predicted, rel=0.1)


def test_stiff_transmission_converges_to_rigid_only_at_constant_damping_ratio():
    p = NOMINAL
    rigid = closed_loop_margin("ctc", 50.0, params=p, rigid=True)["alpha"]
    scaled = [
        closed_loop_margin("ctc", 50.0, params=stiff_transmission(p, k))["alpha"]
        for k in (1e5, 1e6, 1e7, 1e8)
    ]
    errs = [abs(a - rigid) for a in scaled]
    assert all(e2 < e1 for e1, e2 in zip(errs, errs[1:]))  # monotone convergence
    assert errs[2] < 0.04 * rigid and errs[3] < 0.02 * rigid
    assert all(e2 / e1 < 0.6 for e1, e2 in zip(errs, errs[1:]))  # about halved per decade of k_t
    # b_t fixed: the transmission mode stays at a fixed damping rate and limits the margin
    fixed = closed_loop_margin("ctc", 50.0, params=p.with_(k_t=1e8))["alpha"]
    assert fixed < 0.5 * rigid
    q = stiff_transmission(p, RIGID_K_T)
    assert q.k_t == RIGID_K_T and q.b_t == pytest.approx(p.b_t * math.sqrt(RIGID_K_T / p.k_t))
    assert q.b_t / math.sqrt(q.k_t) == pytest.approx(p.b_t / math.sqrt(p.k_t))


@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(controller="lqr", omega=50.0), ("controller='lqr'", "'pdc' or 'ctc'")),
        (dict(controller="ctc", omega=-5.0), ("omega=-5.0", "> 0")),
        (dict(controller="ctc", omega=True), ("omega=True",)),
        (dict(controller="pdc", omega=50.0, design="best"), ("design='best'", "'matched'")),
        (dict(controller="pdc", omega=55.0), ("omega=55.0", "20, 30, 40")),
        (dict(controller="pdc", omega=100.0, design="matched"), ("omega=100", "infeasible")),
        (
            dict(controller="ctc", omega=50.0, method="exact"),
            ("method='exact'", "'analytic' or 'numeric'"),
        ),
        (dict(controller="ctc", omega=50.0, params={"k_t": 1}), ("params=",)),
    ],
)
def test_bad_input_names_field_value_allowed(kwargs, words):
    with pytest.raises(StabilityError) as info:
        closed_loop_margin(**kwargs)
    assert all(w in str(info.value) for w in words), str(info.value)
    with pytest.raises(StabilityError, match=r"k_t=-1.*> 0"):
        stiff_transmission(NOMINAL, -1)
