"""The circular reference trajectory (biglide.trajectory)."""

import math

import pytest
from hypothesis import given, settings, strategies as st

from biglide.kinematics import (
    WORKSPACE_Q1,
    WORKSPACE_Q2,
    inverse_kinematics,
    joint_velocities,
    workspace_centre,
)
from biglide.parameters import NOMINAL
from biglide.trajectory import QDOT_LIMIT, CircleTrajectory, TrajectoryError, profile_law

A = NOMINAL.a


def fd_check(tr, t, dt=1e-6):
    """Central finite differences of the outputs against the derivative outputs."""
    p, m, c = tr.evaluate(t + dt), tr.evaluate(t - dt), tr.evaluate(t)
    pairs = [
        ("x_ref", "dx_ref"),
        ("y_ref", "dy_ref"),
        ("dx_ref", "ddx_ref"),
        ("dy_ref", "ddy_ref"),
        ("q1_ref", "dq1_ref"),
        ("q2_ref", "dq2_ref"),
        ("dq1_ref", "ddq1_ref"),
        ("dq2_ref", "ddq2_ref"),
    ]
    for f, d in pairs:
        fd = (getattr(p, f) - getattr(m, f)) / (2 * dt)
        # abs: at the segment ends the jerk of the quintic jumps (FD error O(dt) there)
        assert fd == pytest.approx(getattr(c, d), rel=1e-5, abs=2e-5), (f, d, t)


def test_defaults_are_the_papers_circle():
    tr = CircleTrajectory()
    assert (tr.xc, tr.yc) == (0.1095, workspace_centre(A)[1])  # x: the paper's 109.5 mm, exactly
    assert tr.xc == pytest.approx(workspace_centre(A)[0], abs=1e-16)
    assert tr.radius == 0.007 and tr.period == 0.5
    q1, q2 = inverse_kinematics(A, tr.xc, tr.yc)
    assert q1 == pytest.approx(0.072) and q2 == pytest.approx(0.147)


@pytest.mark.parametrize("profile", [5, 7])
def test_profile_law_rest_to_rest(profile):
    assert profile_law(profile, 0.0) == (0.0, 0.0, 0.0)
    assert profile_law(profile, 1.0) == (1.0, 0.0, 0.0)
    for tau in (1e-9, 1 - 1e-9):
        s, ds, dds = profile_law(profile, tau)
        assert abs(ds) < 1e-12 and abs(dds) < 1e-6
    # monotone
    prev = 0.0
    for i in range(1, 101):
        s = profile_law(profile, i / 100)[0]
        assert s >= prev
        prev = s


def test_starts_and_ends_at_rest_on_the_circle():
    tr = CircleTrajectory()
    for t in (0.0, tr.t_end, tr.t_end + 0.1, -0.1):
        p = tr.evaluate(t)
        for v in (
            p.dx_ref,
            p.dy_ref,
            p.ddx_ref,
            p.ddy_ref,
            p.dq1_ref,
            p.dq2_ref,
            p.ddq1_ref,
            p.ddq2_ref,
        ):
            assert abs(v) < 1e-12
        assert p.x_ref == pytest.approx(tr.xc + tr.radius, abs=1e-12)
        assert p.y_ref == pytest.approx(tr.yc, abs=1e-12)
    # on the circle all the way, one full revolution
    for i in range(101):
        p = tr.evaluate(0.005 * i)
        assert math.hypot(p.x_ref - tr.xc, p.y_ref - tr.yc) == pytest.approx(tr.radius, abs=1e-12)


def test_derivatives_consistent_default():
    tr = CircleTrajectory()
    for i in range(1, 50):
        fd_check(tr, 0.01 * i + 0.0003)


def test_joint_space_is_the_kinematics():
    tr = CircleTrajectory(t_approach=0.1, t_start=0.05)
    for i in range(80):
        t = 0.0087 * i
        p = tr.evaluate(t)
        q1, q2 = inverse_kinematics(A, p.x_ref, p.y_ref)
        assert (p.q1_ref, p.q2_ref) == pytest.approx((q1, q2), abs=1e-15)
        dq = joint_velocities(q1, q2, p.x_ref, p.y_ref, p.dx_ref, p.dy_ref)
        assert (p.dq1_ref, p.dq2_ref) == pytest.approx(dq, abs=1e-14)


@settings(max_examples=40, deadline=None)
@given(
    radius=st.floats(0.001, 0.0075),
    period=st.floats(0.45, 3.0),
    phase0=st.floats(-3.2, 3.2),
    direction=st.sampled_from([1, -1]),
    profile=st.sampled_from([5, 7]),
    t=st.floats(0.0, 1.0),
)
def test_derivatives_consistent_random(radius, period, phase0, direction, profile, t):
    try:
        tr = CircleTrajectory(
            radius=radius, period=period, phase0=phase0, direction=direction, profile=profile
        )
    except TrajectoryError:
        return  # a combination the validation refuses (tested below)
    fd_check(tr, t * tr.t_end)


@settings(max_examples=25, deadline=None)
@given(radius=st.floats(0.001, 0.0075), period=st.floats(0.45, 3.0), phase0=st.floats(-3.2, 3.2))
def test_accepted_trajectories_stay_in_box_and_speed_bound(radius, period, phase0):
    try:
        tr = CircleTrajectory(radius=radius, period=period, phase0=phase0)
    except TrajectoryError as exc:
        assert exc.field in ("radius", "period")
        return
    for i in range(1001):
        p = tr.evaluate(tr.t_end * i / 1000)
        assert WORKSPACE_Q1[0] <= p.q1_ref <= WORKSPACE_Q1[1]
        assert WORKSPACE_Q2[0] <= p.q2_ref <= WORKSPACE_Q2[1]
        assert abs(p.dq1_ref) <= QDOT_LIMIT and abs(p.dq2_ref) <= QDOT_LIMIT


def test_default_stays_in_box_and_speed_bound_densely():
    tr = CircleTrajectory()
    peak = 0.0
    for i in range(20001):
        p = tr.evaluate(tr.period * i / 20000)
        assert WORKSPACE_Q1[0] <= p.q1_ref <= WORKSPACE_Q1[1]
        assert WORKSPACE_Q2[0] <= p.q2_ref <= WORKSPACE_Q2[1]
        peak = max(peak, abs(p.dq1_ref), abs(p.dq2_ref))
    assert peak <= QDOT_LIMIT
    assert peak == pytest.approx(tr.peak_joint_speed(), rel=1e-3)


def test_approach_segment():
    tr = CircleTrajectory(t_start=0.1, t_approach=0.2)
    p0 = tr.evaluate(0.0)
    assert (p0.x_ref, p0.y_ref) == pytest.approx((tr.xc, tr.yc))
    assert tr.t0 == pytest.approx(0.3) and tr.t_end == pytest.approx(0.8)
    for t in (0.15, 0.2, 0.29, 0.3001, 0.5):
        fd_check(tr, t)
    p1 = tr.evaluate(0.3)
    assert (p1.x_ref, p1.y_ref) == pytest.approx((tr.xc + tr.radius, tr.yc))
    assert abs(p1.dx_ref) < 1e-12 and abs(p1.ddx_ref) < 1e-9


@pytest.mark.parametrize(
    "kwargs, field, words",
    [
        (dict(radius=0.02), "radius", ["0 < radius <= 0.0076"]),
        (dict(radius=-0.001), "radius", ["radius > 0"]),
        (dict(period=0.2), "period", ["period >= 0.432", "0.428"]),
        (dict(period=0.0), "period", ["period > 0"]),
        (dict(xc=0.3), "xc, yc", ["workspace box"]),
        (dict(yc=0.08), "xc, yc", ["workspace box"]),
        (dict(profile=3), "profile", ["5 (quintic) or 7"]),
        (dict(direction=0), "direction", ["1 (counter-clockwise)"]),
        (dict(t_approach=0.01), "t_approach", ["t_approach >="]),
        (dict(t_start=-1.0), "t_start", [">= 0"]),
        (dict(period=float("nan")), "period", ["finite"]),
        (
            dict(profile=7),
            "period",
            ["period >= 0.503"],
        ),  # septic peaks higher: needs a longer period
    ],
)
def test_validation_names_field_value_and_range(kwargs, field, words):
    with pytest.raises(TrajectoryError) as info:
        CircleTrajectory(**kwargs)
    assert info.value.field == field
    msg = str(info.value)
    assert field in msg and "allowed" in msg
    for w in words:
        assert w in msg
