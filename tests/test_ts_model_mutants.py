"""The TS model's pieces stated in the fast tier (docs/mutation.md): the constant legs matrices
(closed form of the module docstring), the exact polynomial of lambda in (qdot, Gamma), the
exact extremes of a quadratic over a square (against a dense search), the bounds' search over
the workspace (against a cheap premise whose extremes are known), its refusals, the vertex
models of eq. 24 and the memberships of eq. 25."""

import json
import math
import random

import numpy as np
import pytest

import biglide.ts_model as ts
from biglide.dynamics import internal_forces, legs_model, nominal_body
from biglide.kinematics import WORKSPACE_Q1, WORKSPACE_Q2
from biglide.parameters import NOMINAL, Parameters
from biglide.ts_model import (
    GAMMA_MAX,
    QDOT_MAX,
    LambdaBounds,
    compute_lambda_bounds,
    lambda_coefficients,
    lambda_extremes_at,
    legs_matrices,
    memberships,
    ts_vertex_matrices,
    vertex_lambdas,
)

P = NOMINAL
# a robot unlike the nominal one (every mass and friction changed): what depends on the
# parameters shows it
Q = P.with_(
    m_a=0.4, m_L1=0.1, m_L2=0.09, m1=0.5, m2=0.49, ms1=0.006, ms2=0.0035, b1=1.3, b2=2.1, m=0.3
)


def closed_form_Mq(p: Parameters):
    """M_q of the module docstring: [[m1 - ms1/(2a), ms1/(2a)], [ms2/(2a), m2 - ms2/(2a)]]."""
    e1, e2 = p.ms1 / (2 * p.a), p.ms2 / (2 * p.a)
    return (p.m1 - e1, e1, e2, p.m2 - e2)


# -- the legs matrices ----------------------------------------------------------------------------


@pytest.mark.parametrize("p", [P, Q, Q.with_(delta_m=0.7)])
def test_legs_matrices_are_the_closed_form_of_the_nominal_model(p):
    """M_q and b of the nominal model (no payload: delta_m plays no part), row-major."""
    Mq, b = legs_matrices(p)
    assert Mq == pytest.approx(closed_form_Mq(p), rel=1e-12, abs=1e-15)
    assert b == (p.b1, p.b2)
    assert isinstance(Mq, tuple) and len(Mq) == 4


def test_legs_matrices_are_taken_at_rest_in_the_workspace(monkeypatch):
    """The legs model is read at the workspace centre, at rest, of the nominal body."""
    seen = []

    def spy(body, q1, q2, dq1, dq2):
        seen.append((body, q1, q2, dq1, dq2))
        return legs_model(body, q1, q2, dq1, dq2)

    monkeypatch.setattr(ts, "legs_model", spy)
    legs_matrices(Q.with_(delta_m=0.7))
    (body, q1, q2, dq1, dq2), *more = seen
    assert not more
    assert body == nominal_body(Q.nominal())
    assert (q1, q2, dq1, dq2) == pytest.approx(
        (sum(WORKSPACE_Q1) / 2, sum(WORKSPACE_Q2) / 2, 0.0, 0.0), abs=1e-15
    )


def _spy_legs_model(monkeypatch, bump=None):
    """Record every legs_model call of the check; ``bump`` (q1, q2, dq1, dq2, dm, i, value) adds
    ``value`` to entry i of M_q (i < 4) or N_q (i >= 4) at that one grid point."""
    calls = []

    def spy(body, q1, q2, dq1, dq2):
        dm = round(body.mX - P.m, 12)
        calls.append((round(q1, 12), round(q2, 12), dq1, dq2, dm))
        lm = legs_model(body, q1, q2, dq1, dq2)
        if bump is not None and calls[-1] == bump[:5]:
            M, N = list(lm.M_q), list(lm.N_q)
            i, v = bump[5], bump[6]
            (M if i < 4 else N)[i % 4] += v
            lm = lm._replace(M_q=tuple(M), N_q=tuple(N))
        return lm

    monkeypatch.setattr(ts, "legs_model", spy)
    return calls


def test_constant_legs_check_covers_the_workspace_velocity_and_payload_grid(monkeypatch):
    """n x n slider positions from corner to corner, four velocities (rest, both signs, a mixed
    one), payloads 0 and the total mass: every point visited once (after the one of
    legs_matrices), and the model's matrices are constant to round-off over it."""
    calls = _spy_legs_model(monkeypatch)
    qd = 0.3
    worst = ts.check_constant_legs_matrices(P, n=3, qdot_max=qd)
    assert 0.0 <= worst < 1e-12
    first, grid = calls[0], calls[1:]
    assert first[2:4] == (0.0, 0.0)
    q1s = [round(v, 12) for v in (WORKSPACE_Q1[0], sum(WORKSPACE_Q1) / 2, WORKSPACE_Q1[1])]
    q2s = [round(v, 12) for v in (WORKSPACE_Q2[0], sum(WORKSPACE_Q2) / 2, WORKSPACE_Q2[1])]
    vel = [(0.0, 0.0), (qd, qd), (qd, -qd), (-qd, 0.3 * qd)]
    want = [
        (q1, q2, d1, d2, dm)
        for dm in (0.0, round(P.total_mass, 12))
        for q1 in q1s
        for q2 in q2s
        for d1, d2 in vel
    ]
    assert grid == want


@pytest.mark.parametrize("entry", range(8))
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_constant_legs_check_reports_a_deviation_anywhere(monkeypatch, entry, sign):
    """A deviation of any entry of M_q or N_q at one grid point (the last one visited: the
    largest payload, far corner, mixed velocity) is what the check returns, either sign."""
    qd = QDOT_MAX
    point = (
        round(WORKSPACE_Q1[1], 12),
        round(WORKSPACE_Q2[1], 12),
        -qd,
        0.3 * qd,
        round(P.total_mass, 12),
    )
    _spy_legs_model(monkeypatch, bump=(*point, entry, sign * 0.25))
    assert ts.check_constant_legs_matrices(P, n=2) == pytest.approx(0.25, abs=1e-12)


def test_constant_legs_check_default_grid(monkeypatch):
    """Defaults: a 7 x 7 grid and the TS model's velocity bound."""
    calls = _spy_legs_model(monkeypatch)
    ts.check_constant_legs_matrices(P)
    grid = calls[1:]
    assert len(grid) == 2 * 7 * 7 * 4
    assert {c[2] for c in grid} == {0.0, QDOT_MAX, -QDOT_MAX}
    assert len({c[0] for c in grid}) == 7 and len({c[1] for c in grid}) == 7


# -- lambda as a polynomial -----------------------------------------------------------------------


def _poly(c0, K, g, H, i, dq, G):
    return (
        c0[i]
        + K[i][0] * G[0]
        + K[i][1] * G[1]
        + g[i][0] * dq[0]
        + g[i][1] * dq[1]
        + H[i][0] * dq[0] ** 2
        + 2 * H[i][1] * dq[0] * dq[1]
        + H[i][2] * dq[1] ** 2
    )


@pytest.mark.parametrize("scale", [QDOT_MAX, 0.05, 1.7])
def test_lambda_coefficients_reproduce_eq17(scale):
    """c0 + K Gamma + g qdot + qdot^T H qdot equals lambda of eq. 17 at random states, whatever
    velocity the polarisation uses."""
    rng = random.Random(7)
    for _ in range(12):
        q1, q2 = rng.uniform(*WORKSPACE_Q1), rng.uniform(*WORKSPACE_Q2)
        body = nominal_body(Q.with_(delta_m=rng.uniform(0, 1.6)))
        coeffs = lambda_coefficients(body, q1, q2, scale)
        for _ in range(3):
            dq = (rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5))
            G = (rng.uniform(-60, 60), rng.uniform(-60, 60))
            lam = internal_forces(body, q1, q2, *dq, *G)
            for i in range(2):
                assert _poly(*coeffs, i, dq, G) == pytest.approx(lam[i], rel=1e-9, abs=1e-9)


def test_lambda_coefficients_shapes_and_terms():
    """Each coefficient is its own term: K from unit forces, g from the odd part, H from the even
    part (checked against eq. 17 at single-term inputs)."""
    body = nominal_body(P.with_(delta_m=0.4))
    q1, q2 = 0.07, 0.135
    c0, K, g, H = lambda_coefficients(body, q1, q2)
    assert [len(x) for x in (c0, K, g, H)] == [2, 2, 2, 2]
    assert [len(k) for k in K] == [2, 2] and [len(h) for h in H] == [3, 3]
    f = lambda *a: internal_forces(body, q1, q2, *a)  # noqa: E731
    base = f(0, 0, 0, 0)
    for i in range(2):
        assert c0[i] == pytest.approx(base[i], rel=1e-12)
        assert K[i][0] == pytest.approx((f(0, 0, 3.0, 0)[i] - base[i]) / 3.0, rel=1e-9)
        assert K[i][1] == pytest.approx((f(0, 0, 0, 3.0)[i] - base[i]) / 3.0, rel=1e-9)
        v = 0.2
        assert g[i][0] == pytest.approx((f(v, 0, 0, 0)[i] - f(-v, 0, 0, 0)[i]) / (2 * v), rel=1e-7)
        assert g[i][1] == pytest.approx((f(0, v, 0, 0)[i] - f(0, -v, 0, 0)[i]) / (2 * v), rel=1e-7)
        even1 = (f(v, 0, 0, 0)[i] + f(-v, 0, 0, 0)[i] - 2 * base[i]) / (2 * v * v)
        even2 = (f(0, v, 0, 0)[i] + f(0, -v, 0, 0)[i] - 2 * base[i]) / (2 * v * v)
        assert H[i][0] == pytest.approx(even1, rel=1e-7)
        assert H[i][2] == pytest.approx(even2, rel=1e-7)
        cross = (f(v, v, 0, 0)[i] - f(v, -v, 0, 0)[i] - f(-v, v, 0, 0)[i] + f(-v, -v, 0, 0)[i]) / (
            8 * v * v
        )
        assert H[i][1] == pytest.approx(cross, rel=1e-6, abs=1e-9)


def test_lambda_coefficients_default_scale_is_the_velocity_bound(monkeypatch):
    """The polarisation uses the box's velocity by default (seen in the velocities evaluated)."""
    speeds = set()

    def spy(body, q1, q2, dq1, dq2, G1, G2):
        speeds.update((abs(dq1), abs(dq2)))
        return internal_forces(body, q1, q2, dq1, dq2, G1, G2)

    monkeypatch.setattr(ts, "internal_forces", spy)
    lambda_coefficients(nominal_body(P), 0.07, 0.13)
    assert speeds == {0.0, QDOT_MAX}


# -- extremes of a quadratic over a square --------------------------------------------------------


def _dense_extremes(g, H, d, n=401):
    v = np.linspace(-d, d, n)
    v1, v2 = np.meshgrid(v, v)
    phi = g[0] * v1 + g[1] * v2 + H[0] * v1 * v1 + 2 * H[1] * v1 * v2 + H[2] * v2 * v2
    return float(phi.min()), float(phi.max())


def _quadratic_cases():
    cases = [
        ((0.0, 0.0), (0.0, 0.0, 0.0), 1.0),  # nothing: 0 both
        ((-1.0, 0.0), (1.0, 0.0, 1.0), 1.0),  # interior minimum -1/4 at (1/2, 0)
        ((0.0, 0.3), (0.0, 0.0, -2.0), 0.8),  # no dq1 term: edge stationary points only
        ((0.2, 0.0), (-2.0, 0.0, 0.0), 0.8),  # no dq2 term
        ((0.5, -0.4), (1.0, 1.0, 1.0), 1.0),  # singular H (det 0)
        ((0.1, 0.2), (1.0, 0.3, -2.0), 0.5),  # saddle: extremes on edges
        ((1.0, 1.0), (0.0, 0.0, 0.0), 2.0),  # linear: vertices
        ((0.05, -0.02), (-1.0, 0.2, -0.5), 0.428),  # concave: interior maximum
    ]
    rng = random.Random(11)
    for _ in range(40):
        g = (rng.uniform(-1, 1), rng.uniform(-1, 1))
        H = (rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-2, 2))
        cases.append((g, H, rng.choice((0.3, 0.428, 1.0))))
    return cases


@pytest.mark.parametrize("g, H, d", _quadratic_cases())
def test_quadratic_extremes_match_a_dense_search(g, H, d):
    """The exact extremes bracket a dense grid's and are within its resolution of them."""
    lo, hi = ts._quadratic_extremes(g, H, d)
    dlo, dhi = _dense_extremes(g, H, d)
    h = 2 * d / 400
    slack = (abs(H[0]) + 2 * abs(H[1]) + abs(H[2])) * h * h + 1e-12
    assert dlo - slack <= lo <= dlo + 1e-12
    assert dhi - 1e-12 <= hi <= dhi + slack


def test_quadratic_extremes_exact_values():
    """Hand-solved cases: an interior minimum, an edge stationary point, the vertices."""
    assert ts._quadratic_extremes((-1.0, 0.0), (1.0, 0.0, 1.0), 1.0) == pytest.approx((-0.25, 3.0))
    # phi = v1 - v2^2 over |v| <= 1: min -2 at (-1, +-1), max 1 at (1, 0) (edge v1 = 1)
    assert ts._quadratic_extremes((1.0, 0.0), (0.0, 0.0, -1.0), 1.0) == pytest.approx((-2.0, 1.0))
    # phi = v2 - v1^2: max 1 at (0, 1) (edge v2 = 1)
    assert ts._quadratic_extremes((0.0, 1.0), (-1.0, 0.0, 0.0), 1.0) == pytest.approx((-2.0, 1.0))
    # phi = v1 + 2 v1 v2 (a saddle): max 3 at (1, 1), min -3 at (-1, 1)
    assert ts._quadratic_extremes((1.0, 0.0), (0.0, 1.0, 0.0), 1.0) == pytest.approx((-3.0, 3.0))
    # phi = -(v1 - 0.5)^2 - (v2 + 0.25)^2 + c: interior maximum at (0.5, -0.25)
    g, H = (1.0, -0.5), (-1.0, 0.0, -1.0)
    assert ts._quadratic_extremes(g, H, 1.0)[1] == pytest.approx(0.25 + 0.0625)
    # an off-diagonal H: phi = v1^2 + v1 v2 + v2^2 - v1, interior minimum at (2/3, -1/3)
    lo, _ = ts._quadratic_extremes((-1.0, 0.0), (1.0, 0.5, 1.0), 1.0)
    assert lo == pytest.approx(-1.0 / 3.0)


# -- extremes of lambda at one configuration ------------------------------------------------------


@pytest.mark.parametrize(
    "q1, q2, dm, qdot_max, Gamma_max",
    [
        (0.06, 0.14, 0.816, QDOT_MAX, GAMMA_MAX),
        (0.0895, 0.1295, 0.0, 0.2, 12.0),
        (0.072, 0.147, 1.632, 0.6, 80.0),
    ],
)
def test_lambda_extremes_at_match_a_dense_search(q1, q2, dm, qdot_max, Gamma_max):
    """Over the (qdot, Gamma) box: the force vertices (affine) times a dense velocity grid of
    eq. 17's polynomial, for bounds other than the defaults too."""
    body = nominal_body(Q.with_(delta_m=dm))
    ext = lambda_extremes_at(body, q1, q2, qdot_max, Gamma_max)
    assert len(ext) == 4
    c0, K, g, H = lambda_coefficients(body, q1, q2, qdot_max)
    v = np.linspace(-qdot_max, qdot_max, 201)
    v1, v2 = np.meshgrid(v, v)
    slack_h = (2 * qdot_max / 200) ** 2
    for i in range(2):
        vals = []
        for G1 in (-Gamma_max, Gamma_max):
            for G2 in (-Gamma_max, Gamma_max):
                vals.append(_poly(c0, K, g, H, i, (v1, v2), (G1, G2)))
        vals = np.array(vals)
        slack = (abs(H[i][0]) + 2 * abs(H[i][1]) + abs(H[i][2])) * slack_h + 1e-9
        assert vals.min() - slack <= ext[2 * i] <= vals.min() + 1e-9
        assert vals.max() - 1e-9 <= ext[2 * i + 1] <= vals.max() + slack
    # and the corners themselves from eq. 17 (not the polynomial) lie inside
    for d1 in (-qdot_max, qdot_max):
        for d2 in (-qdot_max, qdot_max):
            lam = internal_forces(body, q1, q2, d1, d2, Gamma_max, -Gamma_max)
            assert ext[0] - 1e-9 <= lam[0] <= ext[1] + 1e-9
            assert ext[2] - 1e-9 <= lam[1] <= ext[3] + 1e-9


def test_lambda_extremes_at_defaults_are_the_papers_box():
    body = nominal_body(P)
    assert lambda_extremes_at(body, 0.07, 0.13) == lambda_extremes_at(body, 0.07, 0.13, 0.428, 50.0)
    assert (QDOT_MAX, GAMMA_MAX) == (0.428, 50.0)


# -- LambdaBounds ---------------------------------------------------------------------------------


def test_lambda_bounds_defaults():
    """Defaults a design relies on: the paper's workspace, velocity and force box, payloads up
    to the total mass, a 2 % margin."""
    lb = LambdaBounds(-1.0, 2.0, -3.0, 4.0)
    assert (lb.q1_range, lb.q2_range) == (WORKSPACE_Q1, WORKSPACE_Q2)
    assert (lb.qdot_max, lb.Gamma_max, lb.delta_m_range, lb.margin) == (
        0.428,
        50.0,
        (0.0, 1.632),
        0.02,
    )
    assert (lb.raw, lb.method, lb.where) == ((), "", {})


def test_lambda_bounds_round_trip_through_json():
    """as_dict gives JSON data (tuples as lists); from_dict gives the same bounds back."""
    lb = LambdaBounds(
        -1.5,
        2.5,
        -3.5,
        4.5,
        (0.05, 0.09),
        (0.12, 0.15),
        0.3,
        40.0,
        (0.0, 0.9),
        0.05,
        (-1.0, 2.0, -3.0, 4.0),
        "a method",
        {"lo1": (0.05, 0.12, 0.0), "hi2": (0.09, 0.15, 0.9)},
    )
    d = lb.as_dict()
    for k in ("q1_range", "q2_range", "delta_m_range", "raw"):
        assert isinstance(d[k], list)
    assert d["where"] == {"lo1": [0.05, 0.12, 0.0], "hi2": [0.09, 0.15, 0.9]}
    assert d["lo1"] == -1.5 and d["method"] == "a method" and d["margin"] == 0.05
    back = LambdaBounds.from_dict(json.loads(json.dumps(d)))
    assert back == lb
    assert isinstance(back.where["lo1"], tuple) and isinstance(back.raw, tuple)
    assert d == lb.as_dict()  # as_dict does not change the bounds it reads
    # from_dict does not change the dict it is given
    src = json.loads(json.dumps(d))
    LambdaBounds.from_dict(src)
    assert src == json.loads(json.dumps(d))


def test_lambda_bounds_from_a_partial_dict_takes_the_defaults():
    back = LambdaBounds.from_dict({"lo1": -1.0, "hi1": 1.0, "lo2": -2.0, "hi2": 2.0})
    assert back == LambdaBounds(-1.0, 1.0, -2.0, 2.0)
    back = LambdaBounds.from_dict(
        {"lo1": -1.0, "hi1": 1.0, "lo2": -2.0, "hi2": 2.0, "q2_range": [0.1, 0.2]}
    )
    assert back.q2_range == (0.1, 0.2) and back.q1_range == WORKSPACE_Q1


@pytest.mark.parametrize(
    "lam1, lam2, inside",
    [
        (-1.0, -3.0, True),
        (2.0, 4.0, True),
        (0.5, 0.5, True),
        (-1.0 - 1e-12, 0.0, False),
        (2.0 + 1e-12, 0.0, False),
        (0.0, -3.0 - 1e-12, False),
        (0.0, 4.0 + 1e-12, False),
    ],
)
def test_lambda_bounds_contains_is_closed(lam1, lam2, inside):
    assert LambdaBounds(-1.0, 2.0, -3.0, 4.0).contains(lam1, lam2) is inside


def test_lambda_bounds_leg_forces():
    """Leg forces are a lambda [N] (lambda in N/m)."""
    assert LambdaBounds(-1.0, 2.0, -3.0, 4.0).leg_forces(0.5) == (-0.5, 1.0, -1.5, 2.0)


# -- the search over the workspace ----------------------------------------------------------------


def _fake_premise(peak=(0.071, 0.137, 0.5), m=P.m):
    """A cheap stand-in for lambda_extremes_at whose extremes over (q1, q2, delta_m) are known:
    lambda1 linear (extremes at corners), lambda2 a smooth bump whose peak is off the grid. It
    reads the payload from the body it is given (mX = m + delta_m)."""
    seen = []

    def fake(body, q1, q2, qdot_max, Gamma_max):
        dm = body.mX - m
        seen.append((q1, q2, dm, qdot_max, Gamma_max))
        l1 = 100.0 * q1 - 50.0 * q2 + 3.0 * dm
        bump = -((q1 - peak[0]) ** 2) * 1e4 - ((q2 - peak[1]) ** 2) * 1e4 - (dm - peak[2]) ** 2
        return (l1 - 1.0, l1 + 1.0, bump - 2.0, bump + 2.0)

    return fake, seen


def _expected_fake(q1r, q2r, dmr, peak=(0.071, 0.137, 0.5)):
    l1 = lambda q1, q2, dm: 100.0 * q1 - 50.0 * q2 + 3.0 * dm  # noqa: E731
    lo1 = l1(q1r[0], q2r[1], dmr[0]) - 1.0
    hi1 = l1(q1r[1], q2r[0], dmr[1]) + 1.0

    def bump(q1, q2, dm):
        return -((q1 - peak[0]) ** 2) * 1e4 - ((q2 - peak[1]) ** 2) * 1e4 - (dm - peak[2]) ** 2

    corners = [bump(a, b, c) for a in q1r for b in q2r for c in dmr]
    lo2 = min(corners) - 2.0
    hi2 = bump(*peak) + 2.0
    return lo1, hi1, lo2, hi2


def test_bounds_search_finds_the_known_extremes(monkeypatch):
    """Grid then refinement: the corners of a linear premise, the off-grid peak of a smooth one;
    the margin pushes each bound out by margin x range; where each extreme lies is recorded."""
    fake, seen = _fake_premise()
    monkeypatch.setattr(ts, "lambda_extremes_at", fake)
    q1r, q2r = (0.055, 0.085), (0.125, 0.15)
    lb = compute_lambda_bounds(
        P,
        q1_range=q1r,
        q2_range=q2r,
        qdot_max=0.3,
        Gamma_max=20.0,
        delta_m_max=1.2,
        grid=4,
        n_payload=3,
        refine=2,
        margin=0.1,
    )
    raw = _expected_fake(q1r, q2r, (0.0, 1.2))
    assert lb.raw == pytest.approx(raw, rel=1e-7, abs=1e-7)
    w1, w2 = raw[1] - raw[0], raw[3] - raw[2]
    assert (lb.lo1, lb.hi1, lb.lo2, lb.hi2) == pytest.approx(
        (raw[0] - 0.1 * w1, raw[1] + 0.1 * w1, raw[2] - 0.1 * w2, raw[3] + 0.1 * w2), rel=1e-7
    )
    assert (lb.q1_range, lb.q2_range, lb.delta_m_range) == (q1r, q2r, (0.0, 1.2))
    assert (lb.qdot_max, lb.Gamma_max, lb.margin) == (0.3, 20.0, 0.1)
    assert lb.where["lo1"] == pytest.approx((0.055, 0.15, 0.0), abs=1e-9)
    assert lb.where["hi1"] == pytest.approx((0.085, 0.125, 1.2), abs=1e-9)
    assert lb.where["hi2"] == pytest.approx((0.071, 0.137, 0.5), abs=1e-4)
    assert set(lb.where) == {"lo1", "hi1", "lo2", "hi2"}
    assert all(isinstance(v, float) for w in lb.where.values() for v in w)
    # the premise is evaluated with the box's bounds, on the grid first (4 x 4 x 3, payload
    # outer), then only inside the box
    assert {(s[3], s[4]) for s in seen} == {(0.3, 20.0)}
    grid = seen[: 4 * 4 * 3]
    assert [round(s[2], 12) for s in grid[::16]] == [0.0, 0.6, 1.2]
    assert [round(s[0], 12) for s in grid[:16:4]] == pytest.approx(list(np.linspace(*q1r, 4)))
    assert [round(s[1], 12) for s in grid[:4]] == pytest.approx(list(np.linspace(*q2r, 4)))
    for q1, q2, dm, _, _ in seen:
        assert q1r[0] - 1e-12 <= q1 <= q1r[1] + 1e-12 and q2r[0] - 1e-12 <= q2 <= q2r[1] + 1e-12
        assert -1e-12 <= dm <= 1.2 + 1e-12
    assert "grid 4x4 over q x 3 payloads in [0, 1.2] kg" in lb.method
    assert "from the 2 best grid points" in lb.method
    assert "|Gamma_k| <= 20 N" in lb.method and "|qdot_k| <= 0.3 m/s" in lb.method
    assert "margin 0.1 x range on each side" in lb.method


def test_bounds_search_records_the_refinement_gain(monkeypatch):
    """The method says how far the refinement moved the grid's best, relative to the range: the
    peak of the bump off the grid is worth (a known) gain."""
    fake, _ = _fake_premise()
    monkeypatch.setattr(ts, "lambda_extremes_at", fake)
    q1r, q2r = (0.055, 0.085), (0.125, 0.15)
    lb = compute_lambda_bounds(
        P, q1_range=q1r, q2_range=q2r, delta_m_max=1.0, grid=3, n_payload=2, refine=1
    )
    # grid best of the bump: q1 = 0.07 (off the peak by 1e-3), q2 = 0.1375 (5e-4), dm 0 or 1
    # (off by 0.5): bump = -1e-2 - 2.5e-3 - 0.25; refined: 0 (the peak)
    gain = 1e-2 + 2.5e-3 + 0.25
    w2 = lb.raw[3] - lb.raw[2]
    txt = lb.method.split("largest refinement gain ")[1].split(" ")[0]
    assert float(txt) == pytest.approx(gain / w2, rel=1e-2)


def test_bounds_search_default_payloads_and_grid(monkeypatch):
    """Defaults: payloads 0 .. the robot's total mass, a 25 x 25 grid over the paper's workspace
    with 5 payloads, 4 refinements, a 2 % margin, the paper's velocity and force box."""
    fake, seen = _fake_premise(m=Q.m)
    monkeypatch.setattr(ts, "lambda_extremes_at", fake)
    lb = compute_lambda_bounds(Q)
    assert lb.delta_m_range == (0.0, Q.total_mass)
    assert (lb.q1_range, lb.q2_range) == (WORKSPACE_Q1, WORKSPACE_Q2)
    assert (lb.qdot_max, lb.Gamma_max, lb.margin) == (QDOT_MAX, GAMMA_MAX, 0.02)
    assert "grid 25x25 over q x 5 payloads" in lb.method
    assert "from the 4 best grid points" in lb.method
    assert len({round(s[2], 12) for s in seen[: 25 * 25 * 5]}) == 5
    raw = _expected_fake(WORKSPACE_Q1, WORKSPACE_Q2, (0.0, Q.total_mass))
    assert lb.raw[:2] == pytest.approx(raw[:2], rel=1e-7)


def test_bounds_search_with_one_payload_uses_the_largest(monkeypatch):
    fake, seen = _fake_premise()
    monkeypatch.setattr(ts, "lambda_extremes_at", fake)
    lb = compute_lambda_bounds(P, delta_m_max=0.8, grid=2, n_payload=1, refine=1)
    assert {round(s[2], 12) for s in seen[:4]} == {0.8}
    assert "x 1 payloads in [0, 0.8] kg" in lb.method
    assert lb.delta_m_range == (0.0, 0.8)


def test_bounds_search_builds_each_payloads_body_once_from_the_nominal_model(monkeypatch):
    """Each payload's body is the nominal model (the parameters' own delta_m ignored) with that
    payload, built once; a payload the optimiser steps just below 0 is taken as 0."""
    built = []

    def spy(p):
        built.append(p.delta_m)
        return nominal_body(p)

    fake, seen = _fake_premise()
    monkeypatch.setattr(ts, "lambda_extremes_at", fake)
    monkeypatch.setattr(ts, "nominal_body", spy)
    compute_lambda_bounds(P.with_(delta_m=0.9), delta_m_max=1.0, grid=2, n_payload=3, refine=1)
    assert built[:3] == [0.0, 0.5, 1.0]
    assert len(built) == len(set(round(b, 12) for b in built))
    assert min(built) >= 0.0
    assert {round(s[2], 12) for s in seen[:12]} == {0.0, 0.5, 1.0}


def test_bounds_of_the_real_premises_contain_eq17_at_the_box_corners():
    """A coarse search of the real lambda: the bounds hold eq. 17 at the corners of the whole
    box, and the raw extremes are reached there (the lambdas are extreme at the workspace's
    corners, largest payload or none)."""
    lb = compute_lambda_bounds(P, grid=2, n_payload=2, refine=1, margin=0.0)
    assert (lb.lo1, lb.hi1, lb.lo2, lb.hi2) == lb.raw
    corner_ext = [math.inf, -math.inf, math.inf, -math.inf]
    for dm in (0.0, P.total_mass):
        body = nominal_body(P.with_(delta_m=dm))
        for q1 in WORKSPACE_Q1:
            for q2 in WORKSPACE_Q2:
                e = lambda_extremes_at(body, q1, q2)
                corner_ext = [min(corner_ext[0], e[0]), max(corner_ext[1], e[1])] + [
                    min(corner_ext[2], e[2]),
                    max(corner_ext[3], e[3]),
                ]
    assert lb.lo1 <= corner_ext[0] + 1e-9 and lb.hi1 >= corner_ext[1] - 1e-9
    assert lb.lo2 <= corner_ext[2] + 1e-9 and lb.hi2 >= corner_ext[3] - 1e-9


@pytest.mark.parametrize(
    "kwargs, got",
    [
        ({"qdot_max": 0.0}, "(got 0.0, 50.0, {tm}, 0.02)"),
        ({"qdot_max": -0.1}, "(got -0.1, 50.0, {tm}, 0.02)"),
        ({"Gamma_max": 0.0}, "(got 0.428, 0.0, {tm}, 0.02)"),
        ({"delta_m_max": -0.01}, "(got 0.428, 50.0, -0.01, 0.02)"),
        ({"margin": -0.01}, "(got 0.428, 50.0, {tm}, -0.01)"),
        ({"margin": 1.0}, "(got 0.428, 50.0, {tm}, 1.0)"),
        ({"qdot_max": math.nan}, "(got nan, 50.0, {tm}, 0.02)"),
    ],
)
def test_bounds_search_refuses_a_bad_box(monkeypatch, kwargs, got):
    """Refused before any evaluation, the message naming every rule and the values given."""
    fake, seen = _fake_premise()
    monkeypatch.setattr(ts, "lambda_extremes_at", fake)
    with pytest.raises(ValueError) as err:
        compute_lambda_bounds(P, **kwargs)
    assert str(err.value) == (
        "lambda bounds: need qdot_max > 0, Gamma_max > 0, delta_m_max >= 0 and "
        "0 <= margin < 1 " + got.format(tm=P.total_mass)
    )
    assert seen == []


@pytest.mark.parametrize("kwargs", [{"delta_m_max": 0.0}, {"margin": 0.0}])
def test_bounds_search_accepts_the_edges(monkeypatch, kwargs):
    fake, _ = _fake_premise()
    monkeypatch.setattr(ts, "lambda_extremes_at", fake)
    lb = compute_lambda_bounds(P, grid=2, n_payload=2, refine=1, **kwargs)
    assert lb.lo1 < lb.hi1


# -- the TS model ---------------------------------------------------------------------------------


def test_vertex_lambdas_in_rule_order():
    lb = LambdaBounds(-1.0, 2.0, -3.0, 4.0)
    assert vertex_lambdas(lb) == ((-1.0, -3.0), (-1.0, 4.0), (2.0, -3.0), (2.0, 4.0))
    assert ts.RULE_NAMES == ("(lo1, lo2)", "(lo1, hi2)", "(hi1, lo2)", "(hi1, hi2)")


@pytest.mark.parametrize("p", [P, Q])
def test_ts_vertex_matrices_are_eq24(p):
    """A_i = [[0, I], [-M_q^-1 psi(lambda_i), -M_q^-1 diag(b)]], B = [[0], [M_q^-1]], C = [I, 0],
    with M_q in closed form and psi = [[-l1/2, l1/2], [l2/2, -l2/2]] (eq. 23)."""
    lb = LambdaBounds(-30.0, 45.0, -20.0, 60.0)
    A_list, B, C = ts_vertex_matrices(p, lb)
    M = np.array(closed_form_Mq(p)).reshape(2, 2)
    iM = np.linalg.inv(M)
    assert len(A_list) == 4
    for A, (l1, l2) in zip(A_list, ((-30, -20), (-30, 60), (45, -20), (45, 60))):
        psi = np.array([[-l1 / 2, l1 / 2], [l2 / 2, -l2 / 2]])
        want = np.block([[np.zeros((2, 2)), np.eye(2)], [-iM @ psi, -iM @ np.diag([p.b1, p.b2])]])
        assert A.shape == (4, 4)
        np.testing.assert_allclose(A, want, rtol=1e-12, atol=1e-12)
        # the model of eq. 24 with that lambda: M_q qdd = Gamma - N_q qd - psi q
        x, G = np.array([0.07, 0.13, 0.1, -0.2]), np.array([3.0, -4.0])
        qdd = np.linalg.solve(M, G - np.diag([p.b1, p.b2]) @ x[2:] - psi @ x[:2])
        np.testing.assert_allclose((A @ x + B @ G)[2:], qdd, rtol=1e-10)
        np.testing.assert_allclose((A @ x + B @ G)[:2], x[2:], rtol=0, atol=0)
    np.testing.assert_allclose(B, np.vstack([np.zeros((2, 2)), iM]), rtol=1e-12, atol=0)
    np.testing.assert_array_equal(C, [[1, 0, 0, 0], [0, 1, 0, 0]])


@pytest.mark.parametrize(
    "lam1, lam2, want, violated",
    [
        (-10.0, -5.0, (1.0, 0.0, 0.0, 0.0), False),
        (-10.0, 15.0, (0.0, 1.0, 0.0, 0.0), False),
        (10.0, -5.0, (0.0, 0.0, 1.0, 0.0), False),
        (10.0, 15.0, (0.0, 0.0, 0.0, 1.0), False),
        (5.0, 0.0, (0.25 * 0.75, 0.25 * 0.25, 0.75 * 0.75, 0.75 * 0.25), False),
        (-30.0, 0.0, (0.75, 0.25, 0.0, 0.0), True),  # lambda1 below: clamped to lo1
        (30.0, 0.0, (0.0, 0.0, 0.75, 0.25), True),  # above: hi1
        (5.0, -9.0, (0.25, 0.0, 0.75, 0.0), True),  # lambda2 below: lo2
        (5.0, 99.0, (0.0, 0.25, 0.0, 0.75), True),  # above: hi2
        (-10.0 - 1e-9, -5.0, (1.0, 0.0, 0.0, 0.0), True),
        (10.0 + 1e-9, 15.0, (0.0, 0.0, 0.0, 1.0), True),
        (0.0, -5.0 - 1e-9, (0.5, 0.0, 0.5, 0.0), True),
        (0.0, 15.0 + 1e-9, (0.0, 0.5, 0.0, 0.5), True),
    ],
)
def test_memberships_values(lam1, lam2, want, violated):
    """h_i of eq. 25 in rule order, the premise clamped to its bounds outside them, and the
    bounds themselves inside (closed)."""
    *h, viol = memberships(lam1, lam2, -10.0, 10.0, -5.0, 15.0)
    assert h == pytest.approx(want, abs=1e-9)
    assert viol is violated
