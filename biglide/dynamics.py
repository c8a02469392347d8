"""Nominal rigid dynamics of the Biglide (eqs. 5-20), on plain floats.

Three formulations of the same mechanics, kept separate so that they check each other:

* :func:`dae_solve` -- the index-1 DAE (eq. 14) in (q, X, lambda), assembled from the leg and
  end-effector blocks of eqs. 5-9 and solved as one 6x6 linear system (numpy; a reference).
* :func:`legs_model` / :func:`internal_forces` -- the legs model with the algebraic equation for
  the internal forces (eq. 17): ``P lambda + L qdot - Q q - W Gamma = 0``, built term by term as
  the paper writes P, L, Q, W. This is what the PDC controller evaluates at run time.
* :func:`joint_accelerations` -- the same mechanics reduced by hand to joint space
  (``M_J(q) qddot = f(q, qdot, Gamma)``, lambda recovered from the leg equations). It is the
  fast kernel of the augmented plant (about ten times cheaper than the DAE).
* :func:`operational_model` -- the operational-space ODE (eq. 20), ``Gamma = M(X) Xddot +
  N(X, Xdot) Xdot + G(X) X``, with its closed forms corrected (see docs/model.md).

Conventions (see :mod:`biglide.kinematics`): J_x = [[x-q1, y], [x-q2, y]], J_q = diag(x-q1,
x-q2), both in m, so that the paper's Lagrange multipliers ``lambda`` are in N/m; the axial
compressive force of leg i is ``a * lambda_i`` [N] (:func:`leg_forces`), which is what the FMUs
output as ``lambda1``/``lambda2``.

Corrections to the print used here (derivations in docs/model.md):

* eq. 5/9: the centrifugal term of the slider equation is ``-ms_i cos(theta_i) thetadot_i^2``,
  so N12 = diag(-ms_i cos th_i thetadot_i) (the print has +).
* eq. 7: theta1 = atan2(y, C), theta2 = pi - theta1 (the print gives the angle from the vertical).
* eq. 20: with eta_i = ms_i / a (the OCR'd definition is ambiguous) M(X) and G(X) are as
  printed; the ydot terms of n12 and n22 have the opposite sign (see :func:`operational_model`).

Every function takes the model's masses explicitly through a :class:`RigidBody` so that the
augmented plant's linkage (link-side masses m_Li, payload, no viscous friction) and the
controllers' nominal model (m_i, b_i, no payload) use one code path.
"""

from __future__ import annotations

import math
from typing import NamedTuple

try:
    import cython
except ImportError:  # no Cython: the declarations below are no-ops (biglide.cython_shim)
    from . import cython_shim as cython
if cython.compiled:  # C's sqrt (the libm function Python's math.sqrt calls, without the call)
    from cython.cimports.libc.math import sqrt
else:
    from math import sqrt

from .kinematics import KinematicsError, forward_kinematics
from .parameters import Parameters

__all__ = [
    "RigidBody",
    "JointMass",
    "nominal_body",
    "linkage_body",
    "mass_matrix",
    "forward_dynamics",
    "joint_forces",
    "joint_mass_matrix",
    "joint_accelerations",
    "dae_solve",
    "legs_model",
    "LegsModel",
    "internal_forces",
    "internal_forces_eq17",
    "legs_accelerations",
    "leg_forces",
    "inverse_dynamics",
    "holding_forces",
    "energy",
    "operational_model",
    "operational_state",
]


class RigidBody(NamedTuple):
    """Mass data of the rigid Biglide (one code path for the nominal model and the plant linkage).

    m1, m2 [kg]: sliders plus legs; ms1, ms2 [kg m]: first moments; J1, J2 [kg m^2]: second
    moments about the slider joints; mX [kg]: end effector plus payload; b1, b2 [N s/m]: viscous
    friction on the sliders; a [m]; g [m/s^2].
    """

    a: float
    m1: float
    m2: float
    ms1: float
    ms2: float
    J1: float
    J2: float
    mX: float
    b1: float
    b2: float
    g: float


def nominal_body(p: Parameters) -> RigidBody:
    """The rigid robot of the nominal model: m_i, b_i, end effector m + delta_m.

    The controllers' model is ``nominal_body(p.nominal())`` (no payload knowledge).

    Parameters
    ----------
    p : Parameters
        The robot's parameters (for the controllers' model, ``p.nominal()``).

    Returns
    -------
    RigidBody
        Sliders plus legs m_i, viscous friction b_i, end effector m + delta_m.
    """
    return RigidBody(p.a, p.m1, p.m2, p.ms1, p.ms2, p.J1, p.J2, p.m + p.delta_m, p.b1, p.b2, p.g)


def linkage_body(p: Parameters) -> RigidBody:
    """The link side of the augmented plant (eq. 34): link-side slider masses m_Li, the payload on
    the end effector (inertia and weight), no viscous friction (it acts on the actuators, eq. 31).

    Parameters
    ----------
    p : Parameters
        The augmented plant's parameters (link-side masses m_Li, payload delta_m).

    Returns
    -------
    RigidBody
        The linkage: masses m_Li, end effector m + delta_m, b1 = b2 = 0.
    """
    return RigidBody(p.a, p.m_L1, p.m_L2, p.ms1, p.ms2, p.J1, p.J2, p.m + p.delta_m, 0.0, 0.0, p.g)


def _geometry(a: float, q1: float, q2: float):
    c = 0.5 * (q2 - q1)
    y2 = a * a - c * c
    if not (c > 0.0 and y2 > 0.0):
        raise KinematicsError(
            f"q=({q1!r}, {q2!r}) m: q2 - q1 must lie in (0, 2a) = (0, {2 * a!r}) m"
        )
    return c, sqrt(y2)  # y2 > 0 here: C's sqrt compiled, the same correctly rounded value


class JointMass(NamedTuple):
    """The joint-space mass matrix ``M_J(q) = [[M11, M12], [M12, M22]]`` [kg]."""

    M11: float
    M12: float
    M22: float


def _mass(a, m1, m2, ms1, ms2, mX, r, D2):
    """(M11, M12, M22) of ``M_J(q)`` [kg], written once for the three functions that need it.

    With C = (q2 - q1)/2, r = C/(2y), e_i = ms_i/(2a) (half the print's eta_i) and
    D2 = mX + (J1 + J2)/C^2 (the end effector's vertical inertia seen through the legs):
    ``M11 = m1 - 2 e1 + mX/4 + r^2 D2``, ``M22 = m2 - 2 e2 + mX/4 + r^2 D2``,
    ``M12 = e1 + e2 + mX/4 - r^2 D2``. Compiled, an inline C function (dynamics.pxd): the
    kernels pay nothing for the call.
    """
    e1 = ms1 / (2.0 * a)
    e2 = ms2 / (2.0 * a)
    quarter = 0.25 * mX
    rrD = r * r * D2
    return m1 - 2.0 * e1 + quarter + rrD, e1 + e2 + quarter - rrD, m2 - 2.0 * e2 + quarter + rrD


def joint_mass_matrix(body: RigidBody, q1: float, q2: float) -> JointMass:
    """The joint-space mass matrix of the reduced model ``M_J(q) qddot = f`` [kg] at q [m].

    ``M_J = [[M11, M12], [M12, M22]]`` (:func:`_mass` gives the entries); the same one
    :func:`joint_accelerations` inverts and :func:`inverse_dynamics` multiplies.
    :func:`mass_matrix` is this as a 2x2 array.

    Parameters
    ----------
    body : RigidBody
        Mass data of the robot (:func:`nominal_body` or :func:`linkage_body`).
    q1, q2 : float
        Slider positions q [m].

    Returns
    -------
    JointMass
        (M11, M12, M22) [kg].
    """
    a, m1, m2, ms1, ms2, J1, J2, mX, b1, b2, g = body
    c, y = _geometry(a, q1, q2)
    return JointMass(*_mass(a, m1, m2, ms1, ms2, mX, c / (2.0 * y), mX + (J1 + J2) / (c * c)))


def joint_accelerations(
    body: RigidBody, q1: float, q2: float, dq1: float, dq2: float, G1: float, G2: float
) -> tuple[float, float, float, float]:
    """Forward dynamics in joint space: the accelerations and the internal forces.

    The virtual-power projection of eq. 14 onto the independent velocities q_dot (X_dot = R q_dot,
    R = J_x^-1 J_q = [[1/2, 1/2], [r, -r]], r = C / (2y)) eliminates lambda:
    ``M_J qddot = f`` (``M_J``: :func:`joint_mass_matrix`); lambda then follows from the slider
    equations (first row of eq. 14).

    Parameters
    ----------
    body : RigidBody
        The masses (the plant's linkage or the controllers' nominal model).
    q1, q2 : float
        Slider positions [m], ``0 < q2 - q1 < 2a``.
    dq1, dq2 : float
        Slider velocities [m/s].
    G1, G2 : float
        Forces on the sliders [N].

    Returns
    -------
    qdd1, qdd2 : float
        Slider accelerations [m/s^2].
    lambda1, lambda2 : float
        Lagrange multipliers of the leg constraints [N/m]; the legs' axial forces are
        ``a * lambda`` [N] (:func:`leg_forces`).

    Raises
    ------
    KinematicsError
        If q is outside the assembly range.
    """
    a, m1, m2, ms1, ms2, J1, J2, mX, b1, b2, g = body
    c, y = _geometry(a, q1, q2)
    r = c / (2.0 * y)
    u = dq1 - dq2
    dy = r * u  # y_dot
    d_y = -a * a * u * u / (4.0 * y * y * y)  # y_ddot = r (qdd1 - qdd2) + d_y
    Jt = J1 + J2
    c2 = c * c
    D2 = mX + Jt / c2  # (M_x + K_x^T M22 K_x)_22
    M11, M12, M22 = _mass(a, m1, m2, ms1, ms2, mX, r, D2)
    cent = a * dy * dy / (c2 * c)  # a ydot^2 / C^3
    k = y * d_y / (a * c)
    w = Jt * y * dy * dy / (c2 * c2) + g * (mX + (ms1 + ms2) / a) + D2 * d_y
    f1 = G1 - b1 * dq1 + ms1 * (cent + k) - r * w
    f2 = G2 - b2 * dq2 - ms2 * (cent + k) + r * w
    det = M11 * M22 - M12 * M12
    qdd1 = (M22 * f1 - M12 * f2) / det
    qdd2 = (M11 * f2 - M12 * f1) / det
    ydd = r * (qdd1 - qdd2) + d_y
    s = y / (a * c)
    lam1 = (G1 - m1 * qdd1 + ms1 * s * ydd - b1 * dq1 + ms1 * cent) / c
    lam2 = -(G2 - m2 * qdd2 - ms2 * s * ydd - b2 * dq2 - ms2 * cent) / c
    return qdd1, qdd2, lam1, lam2


def inverse_dynamics(
    body: RigidBody, q1: float, q2: float, dq1: float, dq2: float, ddq1: float, ddq2: float
) -> tuple[float, float]:
    """Inverse dynamics in joint space: ``Gamma = M_J(q) qddot + n(q, qdot)``.

    Parameters
    ----------
    body : RigidBody
        The masses (the CTC uses the nominal model, no payload).
    q1, q2 : float
        Slider positions [m].
    dq1, dq2 : float
        Slider velocities [m/s].
    ddq1, ddq2 : float
        The slider accelerations wanted [m/s^2].

    Returns
    -------
    Gamma1, Gamma2 : float
        Forces on the sliders [N] that produce them (the exact inverse of
        :func:`joint_accelerations`).
    """
    a, m1, m2, ms1, ms2, J1, J2, mX, b1, b2, g = body
    c, y = _geometry(a, q1, q2)
    r = c / (2.0 * y)
    u = dq1 - dq2
    dy = r * u
    d_y = -a * a * u * u / (4.0 * y * y * y)
    Jt = J1 + J2
    c2 = c * c
    D2 = mX + Jt / c2
    M11, M12, M22 = _mass(a, m1, m2, ms1, ms2, mX, r, D2)
    cent = a * dy * dy / (c2 * c)
    k = y * d_y / (a * c)
    w = Jt * y * dy * dy / (c2 * c2) + g * (mX + (ms1 + ms2) / a) + D2 * d_y
    G1 = M11 * ddq1 + M12 * ddq2 + b1 * dq1 - ms1 * (cent + k) + r * w
    G2 = M12 * ddq1 + M22 * ddq2 + b2 * dq2 + ms2 * (cent + k) - r * w
    return G1, G2


def holding_forces(body: RigidBody, q1: float, q2: float) -> tuple[float, float]:
    """Static slider forces (Gamma1, Gamma2) [N] that hold the robot at rest at q [m] under
    gravity (:func:`inverse_dynamics` with zero velocity and acceleration).

    Parameters
    ----------
    body : RigidBody
        Mass data of the robot (:func:`nominal_body` or :func:`linkage_body`).
    q1, q2 : float
        Slider positions q [m].

    Returns
    -------
    tuple of float
        (Gamma1, Gamma2) [N].
    """
    return inverse_dynamics(body, q1, q2, 0.0, 0.0, 0.0, 0.0)


def leg_forces(a: float, lam1: float, lam2: float) -> tuple[float, float]:
    """Axial compressive forces of the legs [N] from the multipliers lambda [N/m]: f_i = a lambda_i.

    The constraint force on slider i is -J_q,ii lambda_i along the rail; leg i's axial force has
    that x component times a / C, hence f_i = a lambda_i (positive in compression).

    Parameters
    ----------
    a : float
        Leg length [m].
    lam1, lam2 : float
        Lagrange multipliers lambda [N/m].

    Returns
    -------
    tuple of float
        (f1, f2), the legs' axial forces [N], positive in compression.
    """
    return a * lam1, a * lam2


def energy(body: RigidBody, q1: float, q2: float, dq1: float, dq2: float) -> tuple[float, float]:
    """(kinetic, potential) energy [J] of the rigid robot; potential is zero at y = 0.

    Parameters
    ----------
    body : RigidBody
        Mass data of the robot (:func:`nominal_body` or :func:`linkage_body`).
    q1, q2 : float
        Slider positions q [m].
    dq1, dq2 : float
        Slider velocities qdot [m/s].

    Returns
    -------
    tuple of float
        (T, V): kinetic and potential energy [J].
    """
    a, m1, m2, ms1, ms2, J1, J2, mX, _b1, _b2, g = body
    c, y = _geometry(a, q1, q2)
    dx = 0.5 * (dq1 + dq2)
    dy = c * (dq1 - dq2) / (2.0 * y)
    st = y / a
    w1 = dy / c  # theta1_dot
    w2 = -w1  # theta2_dot
    T = (
        0.5 * (m1 * dq1 * dq1 + m2 * dq2 * dq2 + J1 * w1 * w1 + J2 * w2 * w2)
        - ms1 * st * dq1 * w1
        - ms2 * st * dq2 * w2
        + 0.5 * mX * (dx * dx + dy * dy)
    )
    V = g * y * (mX + (ms1 + ms2) / a)
    return T, V


# -- the vector-valued API over the scalar kernels ------------------------------------------------
# The kernels above take and return scalars (compiled, C doubles: no array is built at each
# evaluation); these are the same arithmetic on the paper's vectors q, qdot, Gamma, lambda and
# the matrix M_J, for analysis, tests and notebooks (numpy, imported on use: the FMUs' model
# runs without it).


def _vector(name: str, v, unit: str):
    """``v`` as a float array of shape (2,), or ValueError naming it, its unit and its shape."""
    import numpy as np

    a = np.asarray(v, dtype=float)
    if a.shape != (2,):
        raise ValueError(f"{name}: expected shape (2,) [{unit}], got {a.shape}")
    return a


def mass_matrix(body: RigidBody, q):
    """The joint-space mass matrix ``M_J(q)`` of the reduced model ``M_J qddot = f``.

    Parameters
    ----------
    body : RigidBody
        The masses (the plant's linkage or the controllers' nominal model).
    q : array_like, shape (2,)
        Slider positions [m], ``0 < q2 - q1 < 2a``.

    Returns
    -------
    M_J : ndarray, shape (2, 2)
        Symmetric, positive definite over the workspace [kg]: the legs and the end effector
        reduced to the sliders (:func:`joint_mass_matrix` as a matrix).

    Raises
    ------
    ValueError
        If ``q`` is not a 2-vector.
    KinematicsError
        If q is outside the assembly range.
    """
    import numpy as np

    q = _vector("q", q, "m")
    M11, M12, M22 = joint_mass_matrix(body, float(q[0]), float(q[1]))
    return np.array([[M11, M12], [M12, M22]])


def forward_dynamics(body: RigidBody, q, dq, Gamma):
    """Slider accelerations and leg multipliers for the forces ``Gamma`` (eq. 14 reduced).

    Parameters
    ----------
    body : RigidBody
        The masses.
    q : array_like, shape (2,)
        Slider positions [m].
    dq : array_like, shape (2,)
        Slider velocities [m/s].
    Gamma : array_like, shape (2,)
        Forces on the sliders [N].

    Returns
    -------
    ddq : ndarray, shape (2,)
        Slider accelerations [m/s^2].
    lambda_ : ndarray, shape (2,)
        Lagrange multipliers of the leg constraints [N/m]; the legs' axial forces are
        ``a * lambda_`` [N] (:func:`leg_forces`).

    Raises
    ------
    ValueError
        If an argument is not a 2-vector (the message names it).
    KinematicsError
        If q is outside the assembly range.

    See Also
    --------
    joint_accelerations : the scalar kernel this evaluates, bit for bit.
    """
    import numpy as np

    q, dq, Gamma = _vector("q", q, "m"), _vector("dq", dq, "m/s"), _vector("Gamma", Gamma, "N")
    qdd1, qdd2, lam1, lam2 = joint_accelerations(body, *q.tolist(), *dq.tolist(), *Gamma.tolist())
    return np.array([qdd1, qdd2]), np.array([lam1, lam2])


def joint_forces(body: RigidBody, q, dq, ddq):
    """Inverse dynamics: the slider forces ``Gamma = M_J(q) qddot + n(q, qdot)``.

    Parameters
    ----------
    body : RigidBody
        The masses (the CTC uses the nominal model, no payload).
    q : array_like, shape (2,)
        Slider positions [m].
    dq : array_like, shape (2,)
        Slider velocities [m/s].
    ddq : array_like, shape (2,)
        The slider accelerations wanted [m/s^2].

    Returns
    -------
    Gamma : ndarray, shape (2,)
        Forces on the sliders [N], the exact inverse of :func:`forward_dynamics`.

    Raises
    ------
    ValueError
        If an argument is not a 2-vector (the message names it).
    KinematicsError
        If q is outside the assembly range.

    See Also
    --------
    inverse_dynamics : the scalar kernel this evaluates, bit for bit.
    """
    import numpy as np

    q, dq, ddq = _vector("q", q, "m"), _vector("dq", dq, "m/s"), _vector("ddq", ddq, "m/s^2")
    return np.array(inverse_dynamics(body, *q.tolist(), *dq.tolist(), *ddq.tolist()))


# -- the DAE (eq. 14) as one linear system -------------------------------------------------------


def dae_solve(body: RigidBody, q, dq, Gamma, X=None, dX=None):
    """Solve eq. 14 (with eq. 15) for (qddot, Xddot, lambda) as one 6x6 linear system.

    Built from the blocks of eqs. 5-9 (M11, M12, M22, N11, N12, G22, K_x, K_x_dot, M_x) exactly as
    the paper composes them into M'_11 ... G'_22; numpy, for reference and tests. ``X`` and
    ``dX`` default to the consistent values FK(q) and J_x^-1 J_q qdot; pass them to integrate the
    DAE in all four coordinates (the constraint is then only kept by eq. 15, and drifts).
    Returns three numpy arrays of shape (2,).

    Parameters
    ----------
    body : RigidBody
        Mass data of the robot (:func:`nominal_body` or :func:`linkage_body`).
    q : array_like, shape (2,)
        Slider positions [m].
    dq : array_like, shape (2,)
        Slider velocities [m/s].
    Gamma : array_like, shape (2,)
        Slider forces [N].
    X : array_like, shape (2,), optional
        End-effector position (x, y) [m]; default FK(q).
    dX : array_like, shape (2,), optional
        End-effector velocity [m/s]; default J_x^-1 J_q qdot.

    Returns
    -------
    qddot : numpy.ndarray, shape (2,)
        Slider accelerations [m/s^2].
    Xddot : numpy.ndarray, shape (2,)
        End-effector acceleration [m/s^2].
    lambda : numpy.ndarray, shape (2,)
        Lagrange multipliers [N/m].
    """
    import numpy as np

    a, m1, m2, ms1, ms2, J1, J2, mX, b1, b2, g = body
    q1, q2 = q
    dq1, dq2 = dq
    x, y = forward_kinematics(a, q1, q2) if X is None else X
    c = math.sqrt(a * a - y * y)
    Jx = np.array([[x - q1, y], [x - q2, y]])
    Jq = np.diag([x - q1, x - q2])
    if dX is None:
        dX = np.linalg.solve(Jx, Jq @ np.array([dq1, dq2]))
    dX = np.asarray(dX, float)
    dx, dy = dX
    th = np.array([math.atan2(y, c), math.pi - math.atan2(y, c)])
    Kx = np.array([[0.0, 1.0 / c], [0.0, -1.0 / c]])
    dKx = np.array([[0.0, y * dy / c**3], [0.0, -y * dy / c**3]])
    dth = Kx @ dX
    M11 = np.diag([m1, m2])
    M12 = np.diag([-ms1 * math.sin(th[0]), -ms2 * math.sin(th[1])])
    M22 = np.diag([J1, J2])
    N11 = np.diag([b1, b2])
    N12 = np.diag([-ms1 * math.cos(th[0]) * dth[0], -ms2 * math.cos(th[1]) * dth[1]])
    G22 = np.array([ms1 * g * math.cos(th[0]), ms2 * g * math.cos(th[1])])  # gravity torques
    Mx = np.diag([mX, mX])
    Gx = np.array([0.0, mX * g])
    M11p, M12p, M21p = M11, M12 @ Kx, Kx.T @ M12
    M22p = Mx + Kx.T @ M22 @ Kx
    N12p = M12 @ dKx + N12 @ Kx
    N22p = Kx.T @ M22 @ dKx
    G22p = Gx + Kx.T @ G22
    dJq = np.diag([dx - dq1, dx - dq2])
    dJx = np.array([[dx - dq1, dy], [dx - dq2, dy]])
    A = np.zeros((6, 6))
    b = np.zeros(6)
    A[0:2, 0:2] = M11p
    A[0:2, 2:4] = M12p
    A[0:2, 4:6] = Jq.T
    b[0:2] = np.asarray(Gamma, float) - N11 @ np.array([dq1, dq2]) - N12p @ dX
    A[2:4, 0:2] = M21p
    A[2:4, 2:4] = M22p
    A[2:4, 4:6] = -Jx.T
    b[2:4] = -N22p @ dX - G22p
    A[4:6, 0:2] = Jq
    A[4:6, 2:4] = -Jx
    b[4:6] = -dJq @ np.array([dq1, dq2]) + dJx @ dX
    z = np.linalg.solve(A, b)
    return z[0:2], z[2:4], z[4:6]


# -- the legs model with the algebraic equation (eqs. 16-17) --------------------------------------


def _mul(A, B):
    a11, a12, a21, a22 = A
    b11, b12, b21, b22 = B
    return (
        a11 * b11 + a12 * b21,
        a11 * b12 + a12 * b22,
        a21 * b11 + a22 * b21,
        a21 * b12 + a22 * b22,
    )


def _add(A, B):
    return (A[0] + B[0], A[1] + B[1], A[2] + B[2], A[3] + B[3])


def _sub(A, B):
    return (A[0] - B[0], A[1] - B[1], A[2] - B[2], A[3] - B[3])


def _inv(A):
    a11, a12, a21, a22 = A
    det = a11 * a22 - a12 * a21
    return (a22 / det, -a12 / det, -a21 / det, a11 / det)


def _T(A):
    return (A[0], A[2], A[1], A[3])


def _mv(A, v):
    return (A[0] * v[0] + A[1] * v[1], A[2] * v[0] + A[3] * v[1])


class LegsModel(NamedTuple):
    """The legs model of eq. 17 at one state; 2x2 matrices as row-major 4-tuples.

    ``M_q qddot + N_q qdot + J_q^T lambda = Gamma`` and
    ``P lambda + L qdot - Qq - W Gamma = 0`` where ``Qq`` is the vector ``Q q = Q' X``
    (the print's ``Q = Q' g^-1`` is an operator on q: the gravity load mapped through the
    end-effector model). Units: M_q [kg], N_q [kg/s], J_q [m], P [m^2/kg], L [m/s],
    Qq [m^2/s^2], W [m/kg]: every term of eq. 17 is in m^2/s^2 and lambda in N/m.
    """

    M_q: tuple
    N_q: tuple
    J_q: tuple
    P: tuple
    L: tuple
    Qq: tuple
    W: tuple


def legs_model(body: RigidBody, q1: float, q2: float, dq1: float, dq2: float) -> LegsModel:
    """Build M_q, N_q, P, L, Q q and W of eqs. 16-17 term by term as the paper defines them.

    Parameters
    ----------
    body : RigidBody
        Mass data of the robot (:func:`nominal_body` or :func:`linkage_body`).
    q1, q2 : float
        Slider positions q [m].
    dq1, dq2 : float
        Slider velocities qdot [m/s].

    Returns
    -------
    LegsModel
        The matrices of eq. 17 at (q, qdot).
    """
    a, m1, m2, ms1, ms2, J1, J2, mX, b1, b2, g = body
    c, y = _geometry(a, q1, q2)
    x = 0.5 * (q1 + q2)
    Jx = (x - q1, y, x - q2, y)
    Jq = (x - q1, 0.0, 0.0, x - q2)
    iJx = _inv(Jx)
    iJq = _inv(Jq)
    dX = _mv(_mul(iJx, Jq), (dq1, dq2))
    dx, dy = dX
    st = y / a  # sin theta_1 = sin theta_2
    ct1, ct2 = c / a, -c / a  # cos theta_i
    w1 = dy / c  # theta_dot_1 = -theta_dot_2
    Kx = (0.0, 1.0 / c, 0.0, -1.0 / c)
    k = y * dy / (c * c * c)
    dKx = (0.0, k, 0.0, -k)
    M11 = (m1, 0.0, 0.0, m2)
    M12 = (-ms1 * st, 0.0, 0.0, -ms2 * st)
    M22 = (J1, 0.0, 0.0, J2)
    N11 = (b1, 0.0, 0.0, b2)
    N12 = (-ms1 * ct1 * w1, 0.0, 0.0, ms2 * ct2 * w1)  # -ms_i cos th_i thdot_i, thdot_2 = -w1
    Mx = (mX, 0.0, 0.0, mX)
    M12p = _mul(M12, Kx)
    M21p = _mul(_T(Kx), M12)
    M22p = _add(Mx, _mul(_mul(_T(Kx), M22), Kx))
    N12p = _add(_mul(M12, dKx), _mul(N12, Kx))
    N22p = _mul(_mul(_T(Kx), M22), dKx)
    G22p = (0.0, mX * g + (ms1 * g * ct1 - ms2 * g * ct2) / c)  # G_x X + K_x^T G22 mu
    dJq = (dx - dq1, 0.0, 0.0, dx - dq2)
    dJx = (dx - dq1, dy, dx - dq2, dy)
    R = _mul(iJx, Jq)  # J_x^-1 J_q
    Rinv = _mul(iJq, Jx)  # J_q^-1 J_x
    M_q = _add(M11, _mul(M12p, R))
    N_q = _add(
        _add(N11, _mul(N12p, R)),
        _sub(_mul(M12p, _mul(iJx, dJq)), _mul(M12p, _mul(_mul(iJx, dJx), R))),
    )
    M_xp = _add(M22p, _mul(M21p, Rinv))
    N_xp = _add(N22p, _sub(_mul(M21p, _mul(iJq, dJx)), _mul(M21p, _mul(_mul(iJq, dJq), Rinv))))
    iMq = _inv(M_q)
    iMxp = _inv(M_xp)
    W = _mul(Jq, iMq)
    P = _add(_mul(W, _T(Jq)), _mul(_mul(Jx, iMxp), _T(Jx)))
    L = _add(_sub(_mul(W, N_q), dJq), _sub(_mul(dJx, R), _mul(_mul(_mul(Jx, iMxp), N_xp), R)))
    Qq = _mv(_mul(Jx, iMxp), G22p)
    return LegsModel(M_q, N_q, Jq, P, L, Qq, W)


def internal_forces(
    body: RigidBody, q1: float, q2: float, dq1: float, dq2: float, G1: float, G2: float
) -> tuple[float, float]:
    """(lambda1, lambda2) [N/m], the solution of the algebraic equation (eq. 17):
    ``P lambda + L qdot - Q q - W Gamma = 0`` at q [m], qdot [m/s] and Gamma [N].

    Evaluated through the joint-space reduction (:func:`joint_accelerations`), which solves the
    same equations in closed form about eight times faster than P, L, Q, W assembled term
    by term (:func:`internal_forces_eq17`); the two agree to round-off (tests/test_dynamics.py).

    Parameters
    ----------
    body : RigidBody
        Mass data of the robot (:func:`nominal_body` or :func:`linkage_body`).
    q1, q2 : float
        Slider positions q [m].
    dq1, dq2 : float
        Slider velocities qdot [m/s].
    G1, G2 : float
        Slider forces Gamma [N].

    Returns
    -------
    tuple of float
        (lambda1, lambda2) [N/m].
    """
    _, _, lam1, lam2 = joint_accelerations(body, q1, q2, dq1, dq2, G1, G2)
    return lam1, lam2


def internal_forces_eq17(
    body: RigidBody, q1: float, q2: float, dq1: float, dq2: float, G1: float, G2: float
) -> tuple[float, float]:
    """lambda [N/m] from eq. 17 literally: ``lambda = P^-1 (W Gamma - L qdot + Q q)``.

    Parameters
    ----------
    body : RigidBody
        Mass data of the robot (:func:`nominal_body` or :func:`linkage_body`).
    q1, q2 : float
        Slider positions q [m].
    dq1, dq2 : float
        Slider velocities qdot [m/s].
    G1, G2 : float
        Slider forces Gamma [N].

    Returns
    -------
    tuple of float
        (lambda1, lambda2) [N/m].
    """
    lm = legs_model(body, q1, q2, dq1, dq2)
    wG = _mv(lm.W, (G1, G2))
    Lq = _mv(lm.L, (dq1, dq2))
    rhs = (wG[0] - Lq[0] + lm.Qq[0], wG[1] - Lq[1] + lm.Qq[1])
    return _mv(_inv(lm.P), rhs)


def legs_accelerations(
    body: RigidBody, q1: float, q2: float, dq1: float, dq2: float, G1: float, G2: float
) -> tuple[float, float, float, float]:
    """(qddot1, qddot2 [m/s^2], lambda1, lambda2 [N/m]) from the legs model: lambda by eq. 17, then
    qddot = M_q^-1 (Gamma - N_q qdot - J_q^T lambda).

    Parameters
    ----------
    body : RigidBody
        Mass data of the robot (:func:`nominal_body` or :func:`linkage_body`).
    q1, q2 : float
        Slider positions q [m].
    dq1, dq2 : float
        Slider velocities qdot [m/s].
    G1, G2 : float
        Slider forces Gamma [N].

    Returns
    -------
    tuple of float
        (qddot1, qddot2, lambda1, lambda2).
    """
    lm = legs_model(body, q1, q2, dq1, dq2)
    wG = _mv(lm.W, (G1, G2))
    Lq = _mv(lm.L, (dq1, dq2))
    lam = _mv(_inv(lm.P), (wG[0] - Lq[0] + lm.Qq[0], wG[1] - Lq[1] + lm.Qq[1]))
    Nq = _mv(lm.N_q, (dq1, dq2))
    Jl = (lm.J_q[0] * lam[0], lm.J_q[3] * lam[1])
    qdd = _mv(_inv(lm.M_q), (G1 - Nq[0] - Jl[0], G2 - Nq[1] - Jl[1]))
    return qdd[0], qdd[1], lam[0], lam[1]


# -- the operational-space ODE (eq. 20) ----------------------------------------------------------


def operational_model(body: RigidBody, x: float, y: float, dx: float, dy: float):
    """M(X), N(X, Xdot) (row-major 4-tuples) and the gravity vector G(X) X [N] of eq. 20.

    ``Gamma = M Xddot + N Xdot + G X`` with eta_i = ms_i / a, C = C(y), J = J1 + J2,
    mX = m + delta_m, k1 = 2 m1 - 3 eta1 - eta2, k2 = 2 m2 - 3 eta2 - eta1:

    * M = [[m1 + (mX - eta1 + eta2)/2, (k1 y^2 + mX C^2 + J) / (2 y C)],
           [m2 + (mX - eta2 + eta1)/2, -(k2 y^2 + mX C^2 + J) / (2 y C)]]   (as printed)
    * N = [[b1, b1 y / C + (k1 a^2 + J) ydot / (2 C^3)],
           [b2, -b2 y / C - (k2 a^2 + J) ydot / (2 C^3)]]   (print: opposite sign of the ydot terms)
    * G X = (g C (mX + eta1 + eta2) / (2 y), -g C (mX + eta1 + eta2) / (2 y))   (as printed)

    Derived with sympy from the Lagrangian (tests/test_dynamics.py re-derives it). The print's
    definition of eta reads "ms/2, a" (OCR); only eta = ms / a makes M and G right, and with it
    the print differs from the derivation only in the sign of the ydot terms of n12 and n22
    (note k1 a^2 = k1 y^2 + k1 C^2, the form the print uses). ``x``, ``dx`` do not enter.

    Parameters
    ----------
    body : RigidBody
        Mass data of the robot (:func:`nominal_body` or :func:`linkage_body`).
    x, y : float
        End-effector position X [m] (``x`` does not enter).
    dx, dy : float
        End-effector velocity Xdot [m/s] (``dx`` does not enter).

    Returns
    -------
    M : tuple of float
        M(X), row-major 2x2 [kg].
    N : tuple of float
        N(X, Xdot), row-major 2x2 [kg/s].
    GX : tuple of float
        G(X) X [N].
    """
    a, m1, m2, ms1, ms2, J1, J2, mX, b1, b2, g = body
    c = math.sqrt(a * a - y * y)
    eta1 = ms1 / a
    eta2 = ms2 / a
    Jt = J1 + J2
    k1 = 2.0 * m1 - 3.0 * eta1 - eta2
    k2 = 2.0 * m2 - 3.0 * eta2 - eta1
    M = (
        m1 + 0.5 * (mX - eta1 + eta2),
        (k1 * y * y + mX * c * c + Jt) / (2.0 * y * c),
        m2 + 0.5 * (mX - eta2 + eta1),
        -(k2 * y * y + mX * c * c + Jt) / (2.0 * y * c),
    )
    c3 = 2.0 * c * c * c
    N = (
        b1,
        b1 * y / c + (k1 * a * a + Jt) * dy / c3,
        b2,
        -b2 * y / c - (k2 * a * a + Jt) * dy / c3,
    )
    gX = g * c * (mX + eta1 + eta2) / (2.0 * y)
    return M, N, (gX, -gX)


def operational_state(
    a: float, q1: float, q2: float, dq1: float, dq2: float
) -> tuple[float, float, float, float]:
    """(x, y, dx, dy) from the joint state [m, m/s].

    Parameters
    ----------
    a : float
        Leg length [m].
    q1, q2 : float
        Slider positions q [m].
    dq1, dq2 : float
        Slider velocities qdot [m/s].

    Returns
    -------
    tuple of float
        (x, y) [m] and (dx, dy) [m/s] of the end effector.
    """
    x, y = forward_kinematics(a, q1, q2)
    c = 0.5 * (q2 - q1)
    return x, y, 0.5 * (dq1 + dq2), c * (dq1 - dq2) / (2.0 * y)
