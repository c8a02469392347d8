"""Biglide kinematics (eqs. 1-4, 7-8), on plain floats.

Coordinates: the rail is the x axis, gravity is -g j, the end effector X = (x, y) is above the rail
(y > 0), slider 1 is left of it (q1 < x) and slider 2 right (q2 > x): the assembly mode of Fig. 1
and of the paper's workspace box. All lengths in m.

Passive angles ``theta_i`` are measured from the +x axis to leg i (slider -> end effector), the
convention under which eq. 5's inertia matrix ``[[m_i, -ms_i sin th_i], [-ms_i sin th_i, J_i]]``
holds. Then cos th1 = C/a, sin th1 = y/a, th2 = pi - th1. The print's eq. 7,
``theta = atan(C/y) [1, -1]``, is the angle from the vertical and contradicts eq. 5; eq. 8
(``K_x``) is right in our convention. See docs/model.md.
"""

from __future__ import annotations

import math

try:
    import cython
except ImportError:  # no Cython: biglide.cython_shim's no-op declarations
    from . import cython_shim as cython
if cython.compiled:  # C's sqrt (the libm function Python's math.sqrt calls, without the call)
    from cython.cimports.libc.math import sqrt
else:
    from math import sqrt

__all__ = [
    "WORKSPACE_Q1",
    "WORKSPACE_Q2",
    "KinematicsError",
    "C",
    "inverse_kinematics",
    "forward_kinematics",
    "jacobians",
    "passive_angles",
    "passive_rates",
    "joint_velocities",
    "operational_velocities",
    "singularity_distance",
    "in_workspace",
    "check_workspace",
    "workspace_centre",
]

#: Paper's workspace box for the joint positions [m] (Simulation results section).
WORKSPACE_Q1 = (0.0545, 0.0895)
WORKSPACE_Q2 = (0.1295, 0.1645)

#: Below this distance to a singularity [m] a configuration is refused (y -> 0 or y -> a).
SINGULARITY_TOLERANCE = 1e-6


class KinematicsError(ValueError):
    """A position outside the reachable set, at a singularity, or outside the workspace."""


def C(a: float, y: float) -> float:
    """C(y) = sqrt(a^2 - y^2) [m] (eq. 2): half the slider spacing.

    Parameters
    ----------
    a : float
        Leg length [m].
    y : float
        End-effector height above the rail [m].

    Returns
    -------
    float
        C [m].
    """
    d = a * a - y * y
    if d <= 0.0:
        raise KinematicsError(f"y={y!r} m: |y| must be < a={a!r} m (leg fully stretched)")
    return math.sqrt(d)


def inverse_kinematics(a: float, x: float, y: float) -> tuple[float, float]:
    """q = g(X) = (x - C(y), x + C(y)) [m] (eq. 2).

    Raises KinematicsError if y is not in (0, a) (outside the reachable set of this assembly
    mode, or at one of its singularities y = 0 and y = a).

    Parameters
    ----------
    a : float
        Leg length [m].
    x, y : float
        End-effector position [m].

    Returns
    -------
    tuple of float
        q = (q1, q2) [m].
    """
    if not (math.isfinite(x) and math.isfinite(y)):
        raise KinematicsError(f"X=({x!r}, {y!r}) m: coordinates must be finite")
    if not (SINGULARITY_TOLERANCE < y < a - SINGULARITY_TOLERANCE):
        raise KinematicsError(
            f"X=({x!r}, {y!r}) m: y must lie in (0, a) = (0, {a!r}) m, away from the "
            f"singularities y = 0 (legs aligned with the rail) and y = a (legs vertical)"
        )
    c = math.sqrt(a * a - y * y)
    return x - c, x + c


def forward_kinematics(a: float, q1: float, q2: float) -> tuple[float, float]:
    """X = ((q1 + q2)/2, sqrt(a^2 - (q2 - q1)^2/4)) [m] (eq. 3), the y > 0 assembly mode.

    Raises KinematicsError if the sliders are too far apart (q2 - q1 >= 2a: unreachable) or not
    in order (q2 - q1 <= 0: the other assembly mode / the y = a singularity).

    Parameters
    ----------
    a : float
        Leg length [m].
    q1, q2 : float
        Slider positions on the rail [m].

    Returns
    -------
    tuple of float
        X = (x, y) [m].
    """
    if not (math.isfinite(q1) and math.isfinite(q2)):
        raise KinematicsError(f"q=({q1!r}, {q2!r}) m: coordinates must be finite")
    c = 0.5 * (q2 - q1)
    if not (SINGULARITY_TOLERANCE < c < a - SINGULARITY_TOLERANCE):
        raise KinematicsError(
            f"q=({q1!r}, {q2!r}) m: q2 - q1 = {q2 - q1!r} m must lie in (0, 2a) = (0, {2 * a!r}) m, "
            f"away from the singularities (legs vertical at 0, aligned with the rail at 2a)"
        )
    return 0.5 * (q1 + q2), sqrt(a * a - c * c)  # > 0: checked above


def jacobians(q1: float, q2: float, x: float, y: float):
    """J_x and J_q of eq. 4, with J_x Xdot = J_q qdot.

    Parameters
    ----------
    q1, q2 : float
        Slider positions on the rail [m].
    x, y : float
        End-effector position [m].

    Returns
    -------
    tuple
        ``((jx11, jx12, jx21, jx22), (jq1, jq2))``: J_x = [[x - q1, y], [x - q2, y]] [m] and
        J_q = diag(x - q1, x - q2) [m].
    """
    return (x - q1, y, x - q2, y), (x - q1, x - q2)


def passive_angles(a: float, x: float, y: float) -> tuple[float, float]:
    """theta = mu(X) [rad]: theta1 = atan2(y, C), theta2 = pi - theta1 (corrected eq. 7).

    Parameters
    ----------
    a : float
        Leg length [m].
    x, y : float
        End-effector position [m].

    Returns
    -------
    tuple of float
        (theta1, theta2) [rad].
    """
    th1 = math.atan2(y, C(a, y))
    return th1, math.pi - th1


def passive_rates(a: float, y: float, dy: float) -> tuple[float, float]:
    """theta_dot = K_x(X) X_dot = (dy / C, -dy / C) [rad/s] (eq. 8).

    Parameters
    ----------
    a : float
        Leg length [m].
    y : float
        End-effector height [m].
    dy : float
        End-effector vertical velocity [m/s].

    Returns
    -------
    tuple of float
        (dtheta1, dtheta2) [rad/s].
    """
    w = dy / C(a, y)
    return w, -w


def operational_velocities(q1: float, q2: float, x: float, y: float, dq1: float, dq2: float):
    """X_dot = J_x^-1 J_q q_dot [m/s] (eq. 4).

    Parameters
    ----------
    q1, q2 : float
        Slider positions on the rail [m].
    x, y : float
        End-effector position [m].
    dq1, dq2 : float
        Slider velocities [m/s].

    Returns
    -------
    tuple of float
        Xdot = (dx, dy) [m/s].
    """
    c1, c2 = x - q1, x - q2
    # J_x = [[c1, y], [c2, y]]: det = y (c1 - c2)
    det = y * (c1 - c2)
    r1, r2 = c1 * dq1, c2 * dq2
    return (y * r1 - y * r2) / det, (c1 * r2 - c2 * r1) / det


def joint_velocities(q1: float, q2: float, x: float, y: float, dx: float, dy: float):
    """q_dot = J_q^-1 J_x X_dot [m/s] (eq. 4).

    Parameters
    ----------
    q1, q2 : float
        Slider positions on the rail [m].
    x, y : float
        End-effector position [m].
    dx, dy : float
        End-effector velocity [m/s].

    Returns
    -------
    tuple of float
        qdot = (dq1, dq2) [m/s].
    """
    c1, c2 = x - q1, x - q2
    return dx + y * dy / c1, dx + y * dy / c2


def singularity_distance(a: float, q1: float, q2: float) -> float:
    """Distance to the nearest singularity, in metres of end-effector height.

    The Biglide (this assembly mode) is singular at y = 0 (legs aligned with the rail: J_x
    singular, a parallel/type-2 singularity) and y = a (legs vertical, q1 = q2: J_q singular, a
    serial/type-1 singularity). The measure is min(y, a - y) with y from eq. 3; it is negative
    when the configuration is unreachable (``|q2 - q1|`` > 2a) or in the other assembly mode.

    Parameters
    ----------
    a : float
        Leg length [m].
    q1, q2 : float
        Slider positions on the rail [m].

    Returns
    -------
    float
        The distance [m].
    """
    c = 0.5 * (q2 - q1)
    if abs(c) >= a:
        return -(abs(c) - a)
    if c <= 0.0:
        return c  # sliders crossed: past the y = a singularity
    y = math.sqrt(a * a - c * c)
    return min(y, a - y)


def in_workspace(q1: float, q2: float) -> bool:
    """True when q lies in the paper's workspace box.

    Parameters
    ----------
    q1, q2 : float
        Slider positions on the rail [m].

    Returns
    -------
    bool
    """
    return WORKSPACE_Q1[0] <= q1 <= WORKSPACE_Q1[1] and WORKSPACE_Q2[0] <= q2 <= WORKSPACE_Q2[1]


def check_workspace(q1: float, q2: float) -> None:
    """Raise KinematicsError naming the coordinate if q is outside the paper's workspace box.

    Parameters
    ----------
    q1, q2 : float
        Slider positions on the rail [m].
    """
    for name, v, (lo, hi) in (("q1", q1, WORKSPACE_Q1), ("q2", q2, WORKSPACE_Q2)):
        if not (lo <= v <= hi):
            raise KinematicsError(
                f"{name}={v!r} m: allowed range is [{lo}, {hi}] m (workspace box)"
            )


def workspace_centre(a: float) -> tuple[float, float]:
    """End-effector position at the centre of the workspace box, FK(72 mm, 147 mm) [m].

    Parameters
    ----------
    a : float
        Leg length [m].

    Returns
    -------
    tuple of float
        X = (x, y) [m].
    """
    return forward_kinematics(a, 0.5 * sum(WORKSPACE_Q1), 0.5 * sum(WORKSPACE_Q2))
