"""Kinematics: IK/FK round trips over the workspace, Jacobians against finite differences."""

import math

import pytest
from hypothesis import given, settings, strategies as st

from biglide.kinematics import (
    WORKSPACE_Q1,
    WORKSPACE_Q2,
    KinematicsError,
    check_workspace,
    forward_kinematics,
    inverse_kinematics,
    jacobians,
    joint_velocities,
    operational_velocities,
    passive_angles,
    passive_rates,
    singularity_distance,
    workspace_centre,
)

A = 0.07
q1s = st.floats(*WORKSPACE_Q1)
q2s = st.floats(*WORKSPACE_Q2)


@settings(max_examples=300, deadline=None)
@given(q1s, q2s)
def test_ik_of_fk_is_identity(q1, q2):
    x, y = forward_kinematics(A, q1, q2)
    r1, r2 = inverse_kinematics(A, x, y)
    assert abs(r1 - q1) < 1e-14 and abs(r2 - q2) < 1e-14
    # loop closure (eq. 1)
    assert abs((x - q1) ** 2 + y * y - A * A) < 1e-15
    assert abs((q2 - x) ** 2 + y * y - A * A) < 1e-15


@settings(max_examples=300, deadline=None)
@given(st.floats(0.05, 0.15), st.floats(0.03, 0.068))
def test_fk_of_ik_is_identity(x, y):
    q1, q2 = inverse_kinematics(A, x, y)
    rx, ry = forward_kinematics(A, q1, q2)
    assert abs(rx - x) < 1e-14 and abs(ry - y) < 1e-13


@settings(max_examples=100, deadline=None)
@given(q1s, q2s, st.floats(-0.4, 0.4), st.floats(-0.4, 0.4))
def test_velocity_maps_against_finite_differences(q1, q2, dq1, dq2):
    h = 1e-7
    x, y = forward_kinematics(A, q1, q2)
    xp, yp = forward_kinematics(A, q1 + h * dq1, q2 + h * dq2)
    xm, ym = forward_kinematics(A, q1 - h * dq1, q2 - h * dq2)
    dx_fd, dy_fd = (xp - xm) / (2 * h), (yp - ym) / (2 * h)
    dx, dy = operational_velocities(q1, q2, x, y, dq1, dq2)
    assert abs(dx - dx_fd) < 1e-7 and abs(dy - dy_fd) < 1e-7
    # eq. 4: J_x Xdot = J_q qdot
    (jx11, jx12, jx21, jx22), (jq1, jq2) = jacobians(q1, q2, x, y)
    assert abs(jx11 * dx + jx12 * dy - jq1 * dq1) < 1e-15
    assert abs(jx21 * dx + jx22 * dy - jq2 * dq2) < 1e-15
    r1, r2 = joint_velocities(q1, q2, x, y, dx, dy)
    assert abs(r1 - dq1) < 1e-12 and abs(r2 - dq2) < 1e-12
    # eq. 8: theta_dot = K_x Xdot, against finite differences of the (corrected) eq. 7
    th = passive_angles(A, x, y)
    thp, thm = passive_angles(A, xp, yp), passive_angles(A, xm, ym)
    w = passive_rates(A, y, dy)
    for i in range(2):
        assert abs(w[i] - (thp[i] - thm[i]) / (2 * h)) < 1e-6
    # theta is the direction of leg i, slider -> end effector
    assert math.isclose(math.cos(th[0]), (x - q1) / A, abs_tol=1e-14)
    assert math.isclose(math.sin(th[0]), y / A, abs_tol=1e-14)
    assert math.isclose(math.cos(th[1]), (x - q2) / A, abs_tol=1e-14)
    assert math.isclose(math.sin(th[1]), y / A, abs_tol=1e-14)


def test_workspace_centre_and_singularity_distance():
    x, y = workspace_centre(A)
    assert math.isclose(x, 0.1095) and math.isclose(y, math.sqrt(0.07**2 - 0.0375**2))
    assert math.isclose(singularity_distance(A, 0.072, 0.147), min(y, A - y))
    # approaching y = 0 (legs on the rail) and y = a (legs vertical)
    assert singularity_distance(A, 0.0, 0.1399) < 1e-2
    assert singularity_distance(A, 0.1, 0.1001) < 1e-4
    assert singularity_distance(A, 0.0, 0.2) < 0  # unreachable


@pytest.mark.parametrize(
    "q1,q2,fragment",
    [
        (0.0, 0.15, "must lie in (0, 2a)"),  # too far apart: unreachable
        (0.10, 0.10, "must lie in (0, 2a)"),  # legs vertical: singular
        (0.12, 0.10, "must lie in (0, 2a)"),  # sliders crossed
        (float("nan"), 0.1, "finite"),
    ],
)
def test_forward_kinematics_errors(q1, q2, fragment):
    with pytest.raises(KinematicsError) as exc:
        forward_kinematics(A, q1, q2)
    assert fragment in str(exc.value)


@pytest.mark.parametrize("x,y", [(0.1, 0.0), (0.1, -0.01), (0.1, 0.07), (0.1, 0.08)])
def test_inverse_kinematics_errors(x, y):
    with pytest.raises(KinematicsError, match=r"y must lie in \(0, a\)"):
        inverse_kinematics(A, x, y)


def test_check_workspace_names_coordinate_and_range():
    check_workspace(0.072, 0.147)
    with pytest.raises(KinematicsError, match=r"q2=0.17 m: allowed range is \[0.1295, 0.1645\] m"):
        check_workspace(0.072, 0.17)
