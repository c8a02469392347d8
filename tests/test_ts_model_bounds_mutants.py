"""Edges of the TS model's checks that mutation testing found unstated (docs/mutation.md): the
constant-legs check reads each slider's own friction and keeps the worst deviation over the whole
grid (not the last point's), the leg forces scale every bound, and the bounds' refinement
converges on a premise that is flat in absolute terms (its tolerances are tight enough)."""

import warnings

import pytest

import biglide.ts_model as ts
from biglide.dynamics import legs_model
from biglide.kinematics import WORKSPACE_Q1, WORKSPACE_Q2
from biglide.parameters import NOMINAL
from biglide.ts_model import LambdaBounds, compute_lambda_bounds

P = NOMINAL


def test_constant_legs_check_reads_each_sliders_friction():
    """With b1 != b2 the constant N_q is diag(b1, b2): no deviation over the grid."""
    p = P.with_(b1=1.3, b2=2.1)
    assert ts.check_constant_legs_matrices(p, n=2) < 1e-12


@pytest.mark.parametrize(
    "point",
    [
        (WORKSPACE_Q1[0], WORKSPACE_Q2[0], 0.0, 0.0, 0.0),  # the first point visited
        (WORKSPACE_Q1[1], WORKSPACE_Q2[0], 0.3, -0.3, 0.0),
        (WORKSPACE_Q1[0], WORKSPACE_Q2[1], 0.3, 0.3, "total"),
    ],
)
def test_constant_legs_check_keeps_the_worst_deviation_of_the_grid(monkeypatch, point):
    """A deviation of 0.25 at one early or middle grid point is what the check returns: the
    points visited after it (all exact) do not replace it."""
    q1, q2, dq1, dq2, dm = point
    dm = P.total_mass if dm == "total" else dm

    def bumped(body, a, b, c, d):
        lm = legs_model(body, a, b, c, d)
        at = (round(a, 12), round(b, 12), c, d, round(body.mX - P.m, 12))
        if at == (round(q1, 12), round(q2, 12), dq1, dq2, round(dm, 12)):
            lm = lm._replace(M_q=(lm.M_q[0] + 0.25, *lm.M_q[1:]))
        return lm

    monkeypatch.setattr(ts, "legs_model", bumped)
    assert ts.check_constant_legs_matrices(P, n=2, qdot_max=0.3) == pytest.approx(0.25, abs=1e-12)


def test_leg_forces_scale_every_bound():
    """a * lambda for each of the four bounds [N]."""
    lb = LambdaBounds(-3.0, 5.0, -7.0, 11.0)
    assert lb.leg_forces(0.07) == pytest.approx((-0.21, 0.35, -0.49, 0.77), rel=1e-12)


def test_refinement_converges_on_a_flat_premise(monkeypatch):
    """A premise whose peak off the grid is only 3e-8 above the grid's best (gradients of about
    1e-6 per unit of q and payload): the refinement still reaches the peak, to 1e-11, and the
    optimiser is given only options it knows (no warning)."""
    peak, scale = (0.071, 0.137, 0.5), 1e-7

    def flat(body, q1, q2, qdot_max, Gamma_max):
        dm = body.mX - P.m
        bump = -scale * (
            ((q1 - peak[0]) ** 2) * 1e4 + ((q2 - peak[1]) ** 2) * 1e4 + (dm - peak[2]) ** 2
        )
        l1 = 100.0 * q1 - 50.0 * q2 + 3.0 * dm
        return (l1 - 1.0, l1 + 1.0, bump - 2.0, bump + 2.0)

    monkeypatch.setattr(ts, "lambda_extremes_at", flat)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lb = compute_lambda_bounds(
            P,
            q1_range=(0.055, 0.085),
            q2_range=(0.125, 0.15),
            delta_m_max=1.0,
            grid=3,
            n_payload=2,
            refine=1,
        )
    assert lb.raw[3] == pytest.approx(2.0, abs=1e-11)
    assert lb.where["hi2"][:2] == pytest.approx(peak[:2], abs=1e-4)
    assert lb.where["hi2"][2] == pytest.approx(peak[2], abs=1e-2)


@pytest.mark.parametrize("kwargs", [{"Gamma_max": 0.5}, {"qdot_max": 0.01}])
def test_bounds_search_accepts_small_positive_bounds(kwargs):
    """Any positive velocity and force bound is accepted (the refusal is at 0 and below), and
    the box's bounds are the ones recorded."""
    lb = compute_lambda_bounds(P, grid=2, n_payload=2, refine=1, **kwargs)
    assert lb.lo1 < lb.hi1 and lb.lo2 < lb.hi2
    for k, v in kwargs.items():
        assert getattr(lb, k) == v


@pytest.mark.parametrize("k", range(4))
def test_the_recorded_refinement_gain_is_the_largest_of_the_four(monkeypatch, k):
    """Only extreme k (lo1, hi1, lo2, hi2) lies off the grid: the gain the method records is its
    refinement over the grid's best, relative to its premise's range."""
    import numpy as np

    peak = (0.071, 0.137, 0.5)
    sign = (-1.0, 1.0, -1.0, 1.0)

    def premise(q1, q2, dm):
        lin = 100.0 * q1 - 50.0 * q2 + 3.0 * dm
        out = [lin - 1.0, lin + 1.0, lin - 2.0, lin + 2.0]
        bump = -(((q1 - peak[0]) ** 2) * 1e4 + ((q2 - peak[1]) ** 2) * 1e4 + (dm - peak[2]) ** 2)
        out[k] = sign[k] * 5.0 * (bump + 1.0)  # extreme at the peak, off the grid
        return tuple(out)

    monkeypatch.setattr(
        ts, "lambda_extremes_at", lambda body, q1, q2, qd, G: premise(q1, q2, body.mX - P.m)
    )
    q1r, q2r = (0.055, 0.085), (0.125, 0.15)
    lb = compute_lambda_bounds(
        P, q1_range=q1r, q2_range=q2r, delta_m_max=1.0, grid=3, n_payload=2, refine=1
    )
    grid = [
        premise(a, b, c)
        for c in (0.0, 1.0)
        for a in np.linspace(*q1r, 3)
        for b in np.linspace(*q2r, 3)
    ]
    best = min(g[k] for g in grid) if sign[k] < 0 else max(g[k] for g in grid)
    width = lb.raw[1] - lb.raw[0] if k < 2 else lb.raw[3] - lb.raw[2]
    assert abs(lb.raw[k] - best) > 0.1
    txt = lb.method.split("largest refinement gain ")[1].split(" ")[0]
    assert float(txt) == pytest.approx(abs(lb.raw[k] - best) / width, rel=1e-2)


def test_memberships_clamp_a_premise_just_past_its_upper_bound():
    """lambda2 a quarter of its range above hi2 (w = 1.25): clamped to hi2 all the same."""
    *h, violated = ts.memberships(5.0, 20.0, -10.0, 10.0, -5.0, 15.0)
    assert h == pytest.approx((0.0, 0.25, 0.0, 0.75), abs=1e-12) and violated
    *h, violated = ts.memberships(15.0, 0.0, -10.0, 10.0, -5.0, 15.0)
    assert h == pytest.approx((0.0, 0.0, 0.75, 0.25), abs=1e-12) and violated
