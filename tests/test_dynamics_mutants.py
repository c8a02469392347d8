"""The rigid dynamics' statements that mutation testing found unstated (docs/mutation.md): the
three formulations (joint space, the legs model of eq. 17, the DAE of eq. 14) agree with
each other on a robot whose two sides differ in every mass (a swapped index shows), the
energy is the reduced kinetic energy and its rate the power of the forces, the operational
form (eq. 20) reproduces the forces, and the refusal messages name the value."""

import math

import numpy as np
import pytest

from biglide import dynamics as dyn
from biglide.dynamics import RigidBody
from biglide.kinematics import KinematicsError, forward_kinematics
from biglide.parameters import NOMINAL

# both sides differ in every mass, viscous friction on both sliders
BODY = RigidBody(0.07, 0.80, 0.75, 0.0045, 0.0061, 2.6e-4, 3.1e-4, 0.05, 2.0, 0.7, 9.81)

# (q1, q2, dq1, dq2, G1, G2): moving states inside the assembly range
STATES = [
    (0.070, 0.148, 0.12, -0.07, 6.0, -3.0),
    (0.060, 0.160, -0.25, 0.31, -2.0, 9.0),
    (0.085, 0.135, 0.05, 0.40, 1.5, 0.5),
]


def _dae(body, s):
    q1, q2, dq1, dq2, G1, G2 = s
    qdd, Xdd, lam = dyn.dae_solve(body, (q1, q2), (dq1, dq2), (G1, G2))
    return qdd, Xdd, lam


@pytest.mark.parametrize("s", STATES)
def test_joint_space_kernel_is_the_dae(s):
    qdd, _, lam = _dae(BODY, s)
    got = dyn.joint_accelerations(BODY, *s)
    assert got == pytest.approx((*qdd, *lam), rel=1e-9)
    assert dyn.internal_forces(BODY, *s) == pytest.approx(tuple(lam), rel=1e-9)


@pytest.mark.parametrize("s", STATES)
def test_legs_model_is_the_dae(s):
    """Eq. 17 assembled term by term gives the same lambda and accelerations."""
    qdd, _, lam = _dae(BODY, s)
    assert dyn.internal_forces_eq17(BODY, *s) == pytest.approx(tuple(lam), rel=1e-9)
    assert dyn.legs_accelerations(BODY, *s) == pytest.approx((*qdd, *lam), rel=1e-9)


@pytest.mark.parametrize("s", STATES)
def test_legs_model_equations_hold(s):
    """M_q qdd + N_q qd + J_q^T lambda = Gamma and P lambda + L qd - Qq - W Gamma = 0."""
    q1, q2, dq1, dq2, G1, G2 = s
    lm = dyn.legs_model(BODY, q1, q2, dq1, dq2)
    qdd, _, lam = _dae(BODY, s)

    def m(A):
        return np.array(A).reshape(2, 2)

    qd = np.array([dq1, dq2])
    G = np.array([G1, G2])
    assert m(lm.M_q) @ qdd + m(lm.N_q) @ qd + m(lm.J_q).T @ lam == pytest.approx(G, rel=1e-9)
    r = m(lm.P) @ lam + m(lm.L) @ qd - np.array(lm.Qq) - m(lm.W) @ G
    assert r == pytest.approx(np.zeros(2), abs=1e-9 * np.abs(m(lm.P) @ lam).max())
    x, y = forward_kinematics(BODY.a, q1, q2)
    assert m(lm.J_q) == pytest.approx(np.diag([x - q1, x - q2]), rel=1e-15)
    assert m(lm.W) == pytest.approx(m(lm.J_q) @ np.linalg.inv(m(lm.M_q)), rel=1e-12)


@pytest.mark.parametrize("s", STATES)
def test_inverse_dynamics_inverts_the_dae(s):
    q1, q2, dq1, dq2, G1, G2 = s
    qdd, _, _ = _dae(BODY, s)
    assert dyn.inverse_dynamics(BODY, q1, q2, dq1, dq2, *qdd) == pytest.approx((G1, G2), rel=1e-9)
    G = dyn.joint_forces(BODY, (q1, q2), (dq1, dq2), qdd)
    assert G.tolist() == list(dyn.inverse_dynamics(BODY, q1, q2, dq1, dq2, *qdd))


@pytest.mark.parametrize("s", STATES)
def test_mass_matrix_is_the_dae_response(s):
    """M_J's columns: the force change per unit acceleration (inverse dynamics is affine in
    qdd), the same matrix as the vector form and as the kernel's tuple."""
    q1, q2, dq1, dq2, _, _ = s
    base = np.array(dyn.inverse_dynamics(BODY, q1, q2, dq1, dq2, 0.0, 0.0))
    cols = [
        np.array(dyn.inverse_dynamics(BODY, q1, q2, dq1, dq2, *e)) - base
        for e in ((1.0, 0.0), (0.0, 1.0))
    ]
    M = np.column_stack(cols)
    # and from the DAE: qdd = M^-1 (Gamma - n)
    qdd0, _, _ = dyn.dae_solve(BODY, (q1, q2), (dq1, dq2), base + np.array([1.0, 0.0]))
    assert M @ qdd0 == pytest.approx(np.array([1.0, 0.0]), abs=1e-9)
    M11, M12, M22 = dyn.joint_mass_matrix(BODY, q1, q2)
    assert np.array([[M11, M12], [M12, M22]]) == pytest.approx(M, rel=1e-9)
    assert dyn.mass_matrix(BODY, (q1, q2)).tolist() == [[M11, M12], [M12, M22]]


def test_holding_forces_hold():
    q1, q2 = 0.07, 0.148
    G = dyn.holding_forces(BODY, q1, q2)
    qdd, Xdd, _ = dyn.dae_solve(BODY, (q1, q2), (0.0, 0.0), G)
    assert qdd == pytest.approx(np.zeros(2), abs=1e-9)
    assert G == dyn.inverse_dynamics(BODY, q1, q2, 0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("s", STATES)
def test_energy_is_the_reduced_kinetic_energy_and_its_rate_the_power(s):
    """T = qd^T M_J qd / 2; V = g y (mX + (ms1 + ms2)/a); d(T + V)/dt = Gamma.qd - b qd^2."""
    q1, q2, dq1, dq2, G1, G2 = s
    T, V = dyn.energy(BODY, q1, q2, dq1, dq2)
    M = dyn.mass_matrix(BODY, (q1, q2))
    qd = np.array([dq1, dq2])
    assert T == pytest.approx(0.5 * qd @ M @ qd, rel=1e-12)
    _, y = forward_kinematics(BODY.a, q1, q2)
    assert V == pytest.approx(BODY.g * y * (BODY.mX + (BODY.ms1 + BODY.ms2) / BODY.a), rel=1e-14)
    qdd, _, _ = _dae(BODY, s)
    eps = 1e-6

    def E(t):
        return sum(
            dyn.energy(
                BODY,
                q1 + dq1 * t + 0.5 * qdd[0] * t * t,
                q2 + dq2 * t + 0.5 * qdd[1] * t * t,
                dq1 + qdd[0] * t,
                dq2 + qdd[1] * t,
            )
        )

    rate = (E(eps) - E(-eps)) / (2 * eps)
    power = G1 * dq1 + G2 * dq2 - BODY.b1 * dq1**2 - BODY.b2 * dq2**2
    assert rate == pytest.approx(power, rel=1e-6, abs=1e-9)


@pytest.mark.parametrize("s", STATES)
def test_operational_model_reproduces_the_forces(s):
    """Eq. 20 with its corrected signs: Gamma = M Xdd + N Xd + G X on the DAE's motion."""
    q1, q2, dq1, dq2, G1, G2 = s
    x, y, dx, dy = dyn.operational_state(BODY.a, q1, q2, dq1, dq2)
    _, Xdd, _ = _dae(BODY, s)
    M, N, GX = dyn.operational_model(BODY, x, y, dx, dy)
    Gam = np.array(M).reshape(2, 2) @ Xdd + np.array(N).reshape(2, 2) @ np.array([dx, dy])
    assert Gam + np.array(GX) == pytest.approx(np.array([G1, G2]), rel=1e-9)


@pytest.mark.parametrize("s", STATES)
def test_operational_state_is_forward_kinematics_and_its_rate(s):
    q1, q2, dq1, dq2, _, _ = s
    x, y, dx, dy = dyn.operational_state(BODY.a, q1, q2, dq1, dq2)
    assert (x, y) == forward_kinematics(BODY.a, q1, q2)
    e = 1e-7
    p = np.array(forward_kinematics(BODY.a, q1 + e * dq1, q2 + e * dq2))
    m = np.array(forward_kinematics(BODY.a, q1 - e * dq1, q2 - e * dq2))
    assert (dx, dy) == pytest.approx(tuple((p - m) / (2 * e)), rel=1e-6)
    _, Xdd, _ = _dae(BODY, s)
    # the DAE's own end-effector velocity default is the same J_x^-1 J_q qd
    qdd2, Xdd2, lam2 = dyn.dae_solve(BODY, (q1, q2), (dq1, dq2), s[4:], X=(x, y), dX=(dx, dy))
    assert Xdd2 == pytest.approx(Xdd, rel=1e-12)


@pytest.mark.parametrize("s", STATES)
def test_forward_dynamics_is_the_kernel_on_vectors(s):
    q1, q2, dq1, dq2, G1, G2 = s
    ddq, lam = dyn.forward_dynamics(BODY, (q1, q2), (dq1, dq2), (G1, G2))
    k = dyn.joint_accelerations(BODY, *s)
    assert ddq.tolist() == list(k[:2]) and lam.tolist() == list(k[2:])


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: dyn.mass_matrix(BODY, (0.07,)), "q: expected shape (2,) [m], got (1,)"),
        (
            lambda: dyn.forward_dynamics(BODY, (0.07, 0.148), (0.0, 0.0, 0.0), (0.0, 0.0)),
            "dq: expected shape (2,) [m/s], got (3,)",
        ),
        (
            lambda: dyn.forward_dynamics(BODY, (0.07, 0.148), (0.0, 0.0), [[0.0, 0.0]]),
            "Gamma: expected shape (2,) [N], got (1, 2)",
        ),
        (
            lambda: dyn.joint_forces(BODY, (0.07, 0.148), (0.0, 0.0), 1.0),
            "ddq: expected shape (2,) [m/s^2], got ()",
        ),
        (
            lambda: dyn.joint_forces(BODY, (0.07, 0.148, 1.0), (0.0, 0.0), (0.0, 0.0)),
            "q: expected shape (2,) [m], got (3,)",
        ),
    ],
)
def test_vector_api_names_a_wrong_shape(call, message):
    with pytest.raises(ValueError) as err:
        call()
    assert str(err.value) == message


@pytest.mark.parametrize("q1, q2", [(0.1, 0.1), (0.1, 0.09), (0.0, 0.14), (0.0, 0.15)])
def test_geometry_refuses_outside_the_assembly_range(q1, q2):
    """0 < q2 - q1 < 2a, both ends open; the message gives q and 2a."""
    with pytest.raises(KinematicsError) as err:
        dyn.joint_mass_matrix(BODY, q1, q2)
    assert str(err.value) == f"q=({q1!r}, {q2!r}) m: q2 - q1 must lie in (0, 2a) = (0, 0.14) m"


def test_geometry_just_inside_the_range():
    c, y = dyn._geometry(0.07, 0.0, 0.14 - 1e-9)
    assert c == pytest.approx(0.07, rel=1e-8)
    assert y == pytest.approx(math.sqrt(0.07**2 - c**2), rel=1e-12)


def test_bodies_take_their_masses_from_the_parameters():
    p = NOMINAL.with_(delta_m=0.3)
    n = dyn.nominal_body(p)
    assert n == RigidBody(p.a, p.m1, p.m2, p.ms1, p.ms2, p.J1, p.J2, p.m + 0.3, p.b1, p.b2, p.g)
    k = dyn.linkage_body(p)
    assert k == RigidBody(p.a, p.m_L1, p.m_L2, p.ms1, p.ms2, p.J1, p.J2, p.m + 0.3, 0.0, 0.0, p.g)


def test_leg_forces_are_a_times_lambda():
    assert dyn.leg_forces(0.07, 100.0, -50.0) == (0.07 * 100.0, 0.07 * -50.0)


def test_two_by_two_helpers_are_the_matrix_algebra():
    rng = np.random.default_rng(3)
    A, B = rng.normal(size=(2, 2)), rng.normal(size=(2, 2))
    v = rng.normal(size=2)
    t = tuple(A.ravel())
    u = tuple(B.ravel())
    assert dyn._mul(t, u) == pytest.approx(tuple((A @ B).ravel()), rel=1e-13)
    assert dyn._add(t, u) == pytest.approx(tuple((A + B).ravel()), rel=1e-15)
    assert dyn._sub(t, u) == pytest.approx(tuple((A - B).ravel()), rel=1e-15)
    assert dyn._inv(t) == pytest.approx(tuple(np.linalg.inv(A).ravel()), rel=1e-12)
    assert dyn._T(t) == tuple(A.T.ravel())
    assert dyn._mv(t, tuple(v)) == pytest.approx(tuple(A @ v), rel=1e-13)
