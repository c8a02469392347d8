"""The stability analysis's edges that mutation testing found unstated (docs/mutation.md): every
refusal of closed_loop_margin and stiff_transmission with its exact message, the bounds they
state (omega > 0, k_t > 0, |Gamma*| < Gamma_max), the design read only for the PDC's embedded
gains, the controller's model, the returned record's fields, the PDC's frozen premise variables,
and the numeric method's unsaturated loop."""

import math

import numpy as np
import pytest

from biglide.dynamics import internal_forces, nominal_body
from biglide.parameters import NOMINAL
from biglide.pdc_design import embedded_gains
from biglide.stability import (
    ELASTIC_STATES,
    RIGID_STATES,
    StabilityError,
    closed_loop_margin,
    operating_point,
    stiff_transmission,
)

PARAMS_ALLOWED = "a biglide.parameters.Parameters"
MODEL_ALLOWED = "a biglide.parameters.Parameters or None (the nominal model)"
OMEGA_ALLOWED = "a finite number > 0 [rad/s]"

# (keyword arguments, the exact message): every refusal made before any work starts
REFUSALS = [
    (dict(controller="lqr", omega=50.0), "controller='lqr': allowed: 'pdc' or 'ctc'"),
    (dict(controller="ctc", omega=0.0), f"omega=0.0: allowed: {OMEGA_ALLOWED}"),
    (dict(controller="ctc", omega=-5.0), f"omega=-5.0: allowed: {OMEGA_ALLOWED}"),
    (dict(controller="ctc", omega=math.inf), f"omega=inf: allowed: {OMEGA_ALLOWED}"),
    (dict(controller="ctc", omega="50"), f"omega='50': allowed: {OMEGA_ALLOWED}"),
    (
        dict(controller="pdc", omega=50.0, design="best"),
        "design='best': allowed: 'min_gain', 'feasibility', 'matched'",
    ),
    (
        dict(controller="ctc", omega=50.0, params={"k_t": 1}),
        f"params={{'k_t': 1}}: allowed: {PARAMS_ALLOWED}",
    ),
    (
        dict(controller="ctc", omega=50.0, model="nominal"),
        f"model='nominal': allowed: {MODEL_ALLOWED}",
    ),
    (
        dict(controller="pdc", omega=50.0, model={"m": 1.0}),
        f"model={{'m': 1.0}}: allowed: {MODEL_ALLOWED}",
    ),
    (
        dict(controller="ctc", omega=50.0, method="exact"),
        "method='exact': allowed: 'analytic' or 'numeric'",
    ),
]


@pytest.mark.parametrize("kwargs, message", REFUSALS)
def test_refusal_messages(kwargs, message):
    """'closed_loop_margin: FIELD=VALUE: allowed: WHAT', word for word."""
    with pytest.raises(StabilityError) as info:
        closed_loop_margin(**kwargs)
    assert str(info.value) == f"closed_loop_margin: {message}"


def test_omega_bound_is_zero_exclusive():
    """Any omega > 0 is accepted, below 1 rad/s too: the rigid nominal CTC's poles sit at -omega."""
    r = closed_loop_margin("ctc", 0.5, rigid=True)
    assert r["alpha"] == pytest.approx(0.5, rel=1e-3)


def test_design_is_read_only_for_the_pdc_without_gains():
    """The CTC ignores design (and reports none); PDC gains given replace the embedded design, so
    the design is not checked then; a PDC design picks the embedded gains of that objective."""
    r = closed_loop_margin("ctc", 50.0, design="best")
    assert r["design"] is None
    g = embedded_gains(50.0, objective="feasibility")
    given = closed_loop_margin("pdc", 50.0, design="best", gains=g)
    assert given["design"] == "best"
    by_name = closed_loop_margin("pdc", 50.0, design="feasibility")
    assert by_name["design"] == "feasibility"
    # the given gains are the ones used, not the embedded design of the (default) objective
    given = closed_loop_margin("pdc", 50.0, gains=g)
    assert np.array_equal(given["A"], by_name["A"])
    default = closed_loop_margin("pdc", 50.0)
    assert default["design"] == "min_gain"
    assert not np.allclose(default["A"], by_name["A"])
    assert default["alpha"] != by_name["alpha"]


def test_holding_force_must_lie_inside_the_saturation():
    """|Gamma*| < Gamma_max, strictly: refused at equality and above, with the holding force and
    the bound in the message; accepted just below."""
    G = operating_point(NOMINAL)[1]
    top = max(abs(G[0]), abs(G[1]))
    for gmax in (top, 0.5 * top):
        p = NOMINAL.with_(Gamma_max=gmax)
        with pytest.raises(StabilityError) as info:
            closed_loop_margin("ctc", 50.0, params=p)
        assert str(info.value) == (
            f"closed_loop_margin: params='holding force {G} N': allowed: "
            f"|Gamma| < Gamma_max = {p.Gamma_max} N at the operating point"
        )
    p = NOMINAL.with_(Gamma_max=top * (1 + 1e-9))
    assert closed_loop_margin("ctc", 50.0, params=p)["Gamma"] == tuple(G)


def test_the_controllers_model_is_the_one_given():
    """Rigid plant with a payload, CTC on a model that knows it: the cancellation is exact again,
    (s + omega)^6; on the default nominal model it is not."""
    omega = 50.0
    p = NOMINAL.with_(delta_m=0.816)
    aware = p.nominal().with_(m=p.m + p.delta_m)
    assert nominal_body(aware) == pytest.approx(nominal_body(p), rel=1e-15)
    r = closed_loop_margin("ctc", omega, params=p, model=aware, rigid=True)
    assert np.real(np.poly(r["A"])) == pytest.approx(np.poly([-omega] * 6), rel=1e-9)
    assert np.abs(r["integrator"]).max() < 1e-12  # the model's feed-forward holds the payload
    r = closed_loop_margin("ctc", omega, params=p, rigid=True)
    assert np.abs(r["integrator"]).max() > 1e-6


@pytest.mark.parametrize("controller", ["ctc", "pdc"])
def test_returned_record(controller):
    """The record's fields and their values, the input's types normalised (omega a float,
    rigid a bool)."""
    r = closed_loop_margin(controller, 50, rigid=1)
    keys = {
        "controller",
        "omega",
        "design",
        "rigid",
        "method",
        "states",
        "q",
        "Gamma",
        "integrator",
        "A",
        "eigenvalues",
        "alpha",
    }
    if controller == "pdc":
        keys |= {"memberships", "lambda_hat", "premise_violation", "F_mixed"}
    assert set(r) == keys
    assert r["controller"] == controller
    assert r["omega"] == 50.0 and type(r["omega"]) is float
    assert r["rigid"] is True
    assert r["method"] == "analytic"
    assert r["states"] == RIGID_STATES
    q, G = operating_point(NOMINAL)
    assert r["q"] == tuple(q) and r["Gamma"] == tuple(G)
    assert np.array_equal(
        np.sort_complex(np.linalg.eigvals(r["A"])), np.sort_complex(r["eigenvalues"])
    )
    assert r["alpha"] == -max(e.real for e in r["eigenvalues"])
    e = closed_loop_margin(controller, 50.0)
    assert e["rigid"] is False and e["states"] == ELASTIC_STATES and e["A"].shape == (10, 10)


def test_pdc_frozen_premise_variables():
    """lambda_hat = a * (the internal forces at (q*, 0, Gamma*)) [N], the mixed gain F(h*) =
    sum h*_i Fbar_i, and a premise outside the design's bounds reported as violated."""
    q, G = operating_point(NOMINAL)
    g = embedded_gains(50.0)
    l1, l2 = internal_forces(nominal_body(NOMINAL), q[0], q[1], 0.0, 0.0, G[0], G[1])
    r = closed_loop_margin("pdc", 50.0, gains=g)
    assert r["lambda_hat"] == pytest.approx((NOMINAL.a * l1, NOMINAL.a * l2), rel=1e-12)
    assert abs(l1) > 0 and abs(l2) > 0
    h = r["memberships"]
    F = sum(h[i] * np.array(g.F[i]) for i in range(4))
    assert np.array(r["F_mixed"]) == pytest.approx(F, rel=1e-12)
    assert r["premise_violation"] is False
    narrow = g._replace(lo1=l1 + 1.0, hi1=l1 + 2.0)
    r = closed_loop_margin("pdc", 50.0, gains=narrow)
    assert r["premise_violation"] is True


@pytest.mark.parametrize("controller", ["ctc", "pdc"])
def test_numeric_method_differentiates_the_unsaturated_loop(controller):
    """The controller's model may saturate below the holding force: the linearisation is the
    unsaturated loop in both methods (the numeric one's controller has no effective bound)."""
    q, G = operating_point(NOMINAL)
    model = NOMINAL.with_(Gamma_max=0.5 * min(abs(G[0]), abs(G[1])))
    a = closed_loop_margin(controller, 50.0, model=model)
    n = closed_loop_margin(controller, 50.0, model=model, method="numeric")
    assert np.abs(n["residual"]).max() < 1e-9
    scale = np.abs(a["A"]).max(axis=0)
    assert np.max(np.abs(a["A"] - n["A"]) / scale) < 1e-7


STIFF = "a finite number > 0 [N/m]"


@pytest.mark.parametrize("k_t", [True, "1e7", 0, 0.0, -1.0, math.nan, math.inf])
def test_stiff_transmission_refusals(k_t):
    with pytest.raises(StabilityError) as info:
        stiff_transmission(NOMINAL, k_t)
    assert str(info.value) == f"stiff_transmission: k_t={k_t!r}: allowed: {STIFF}"


def test_stiff_transmission_accepts_any_stiffness_above_zero():
    """Below 1 N/m too (a softening), with b_t scaled by sqrt(k_t / k_t0)."""
    p = stiff_transmission(NOMINAL, 0.5)
    assert p.k_t == 0.5
    assert p.b_t == pytest.approx(NOMINAL.b_t * math.sqrt(0.5 / NOMINAL.k_t), rel=1e-15)


ACCURACY_CASES = [
    (controller, design, rigid, delta_m, aware)
    for controller, design in [("ctc", "min_gain"), ("pdc", "min_gain"), ("pdc", "matched")]
    for rigid in (False, True)
    for delta_m, aware in [(0.0, False), (0.816, False), (1.632, True)]
]


def test_numeric_steps_balance_truncation_and_rounding():
    """The numeric method's steps (1e-7 m for positions, 1e-6 m/s for velocities, 1e-7/omega for
    the integrators) give each column of the closed-loop matrix to 1e-10 of its largest entry
    (3.5e-11 measured): the positions' step 10 times larger leaves a truncation error of about
    4e-10, the velocities' 10 times smaller a rounding error of 2e-10, and 1e-7/omega for the
    velocities 1e-8."""
    worst = 0.0
    for controller, design, rigid, delta_m, aware in ACCURACY_CASES:
        p = NOMINAL.with_(delta_m=delta_m)
        model = p.nominal().with_(m=p.m + delta_m) if aware else None
        kw = dict(design=design, params=p, model=model, rigid=rigid)
        a = closed_loop_margin(controller, 50.0, **kw)["A"]
        n = closed_loop_margin(controller, 50.0, method="numeric", **kw)["A"]
        worst = max(worst, np.max(np.abs(a - n) / np.abs(a).max(axis=0)))
    assert worst < 1e-10
