"""The kinematics' edges that mutation testing found unstated (docs/mutation.md): the refusal
boundaries of eqs. 2-3 (open intervals, the tolerance excluded), the refusal messages (the
field and its value), the workspace box (closed on both sides) and the distance to a
singularity past reach."""

import math

import pytest

from biglide import kinematics as kin
from biglide.kinematics import KinematicsError

A = 0.07
TOL = kin.SINGULARITY_TOLERANCE


def test_c_refuses_the_fully_stretched_leg():
    """C(y) at y = a is the singular point (C = 0): refused, naming y and a."""
    with pytest.raises(KinematicsError, match=r"y=0\.07 m: \|y\| must be < a=0\.07 m"):
        kin.C(A, A)
    assert kin.C(A, 0.0) == A


@pytest.mark.parametrize("x, y", [(math.nan, 0.03), (0.1, math.inf), (-math.inf, 0.03)])
def test_inverse_kinematics_refuses_one_non_finite_coordinate(x, y):
    """One non-finite coordinate is enough to refuse, with both in the message."""
    with pytest.raises(KinematicsError, match="coordinates must be finite") as err:
        kin.inverse_kinematics(A, x, y)
    assert f"X=({x!r}, {y!r}) m" in str(err.value)


@pytest.mark.parametrize("y", [TOL, A - TOL])
def test_inverse_kinematics_interval_is_open_at_the_tolerance(y):
    """y must lie strictly inside (tol, a - tol): the bounds themselves are refused."""
    with pytest.raises(KinematicsError, match="away from the singularities"):
        kin.inverse_kinematics(A, 0.1, y)
    # just inside is accepted, and IK then satisfies the loop closure (eq. 1)
    inside = y + TOL / 2 if y == TOL else y - TOL / 2
    q1, q2 = kin.inverse_kinematics(A, 0.1, inside)
    assert (0.1 - q1) ** 2 + inside**2 == pytest.approx(A * A, rel=1e-12)


@pytest.mark.parametrize("c", [TOL, A - TOL, A - TOL / 2])
def test_forward_kinematics_interval_is_open_at_the_tolerance(c):
    """Half the slider spacing must lie strictly inside (tol, a - tol)."""
    with pytest.raises(KinematicsError, match="away from the singularities"):
        kin.forward_kinematics(A, 0.0, 2 * c)


def test_forward_kinematics_message_gives_the_spacing_and_2a():
    """The refusal states q2 - q1 and the allowed (0, 2a)."""
    q1, q2 = 0.05, 0.21
    with pytest.raises(KinematicsError) as err:
        kin.forward_kinematics(A, q1, q2)
    msg = str(err.value)
    assert f"q2 - q1 = {q2 - q1!r} m" in msg
    assert f"(0, {2 * A!r}) m" in msg


def test_singularity_distance_past_reach_is_the_overshoot():
    """Sliders 3a apart: half-spacing 1.5 a, a/2 beyond reach: the distance is -a/2."""
    assert kin.singularity_distance(A, 0.0, 3 * A) == pytest.approx(-A / 2, rel=1e-12)
    assert kin.singularity_distance(A, 3 * A, 0.0) == pytest.approx(-A / 2, rel=1e-12)


def test_in_workspace_is_the_closed_box():
    """The paper's box, bounds included, each coordinate checked against its own range."""
    (l1, h1), (l2, h2) = kin.WORKSPACE_Q1, kin.WORKSPACE_Q2
    assert kin.in_workspace(0.5 * (l1 + h1), 0.5 * (l2 + h2))
    for q1, q2 in [(l1, l2), (h1, h2), (l1, h2), (h1, l2)]:
        assert kin.in_workspace(q1, q2), (q1, q2)
    eps = 1e-9
    for q1, q2 in [(l1 - eps, l2), (h1 + eps, l2), (l1, l2 - eps), (l1, h2 + eps)]:
        assert not kin.in_workspace(q1, q2), (q1, q2)
    # the ranges are not interchangeable: q1's range is left of q2's
    assert not kin.in_workspace(l2, l1)


def test_check_workspace_accepts_the_bounds_and_names_the_coordinate():
    """Closed box; a refusal names the coordinate as q1 or q2, with its value."""
    (l1, h1), (l2, h2) = kin.WORKSPACE_Q1, kin.WORKSPACE_Q2
    for q1, q2 in [(l1, l2), (h1, h2)]:
        kin.check_workspace(q1, q2)
    with pytest.raises(
        KinematicsError, match=r"^q1=0\.05 m: allowed range is \[0\.0545, 0\.0895\]"
    ):
        kin.check_workspace(0.05, l2)
    with pytest.raises(KinematicsError, match=r"^q2=0\.2 m: allowed range is \[0\.1295, 0\.1645\]"):
        kin.check_workspace(l1, 0.2)
