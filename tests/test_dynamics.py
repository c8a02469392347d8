"""Nominal rigid dynamics: three formulations agree, and agree with an independent Lagrangian.

The oracle (:func:`lagrangian_oracle`) is derived here with sympy from the positions of the
bodies (slider, leg with its centre of mass, end effector), in the minimal coordinates q, without
any of the paper's block matrices: it checks the signs the paper gets wrong (eqs. 5/9, 20).
"""

import math
import random

import numpy as np
import pytest

from biglide.dynamics import (
    RigidBody,
    dae_solve,
    energy,
    holding_forces,
    internal_forces,
    internal_forces_eq17,
    inverse_dynamics,
    joint_accelerations,
    legs_accelerations,
    nominal_body,
    operational_model,
    operational_state,
)
from biglide.kinematics import WORKSPACE_Q1, WORKSPACE_Q2, forward_kinematics
from biglide.parameters import Parameters

P = Parameters()


def random_states(n, seed, delta_m=0.0):
    rng = random.Random(seed)
    for _ in range(n):
        yield (
            rng.uniform(*WORKSPACE_Q1),
            rng.uniform(*WORKSPACE_Q2),
            rng.uniform(-0.428, 0.428),
            rng.uniform(-0.428, 0.428),
            rng.uniform(-50, 50),
            rng.uniform(-50, 50),
        )


def rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)


@pytest.mark.parametrize("delta_m", [0.0, 1.632])
def test_dae_legs_and_ode_agree_at_random_states(delta_m):
    body = nominal_body(P.with_(delta_m=delta_m))
    for q1, q2, dq1, dq2, G1, G2 in random_states(120, seed=int(delta_m * 1000) + 1):
        qdd_dae, Xdd_dae, lam_dae = dae_solve(body, (q1, q2), (dq1, dq2), (G1, G2))
        a_legs = legs_accelerations(body, q1, q2, dq1, dq2, G1, G2)
        a_fast = joint_accelerations(body, q1, q2, dq1, dq2, G1, G2)
        lam17 = internal_forces_eq17(body, q1, q2, dq1, dq2, G1, G2)
        assert rel(a_legs[:2], qdd_dae) < 1e-9 and rel(a_legs[2:], lam_dae) < 1e-9
        assert rel(internal_forces(body, q1, q2, dq1, dq2, G1, G2), lam17) < 1e-9
        assert rel(a_fast[:2], qdd_dae) < 1e-9 and rel(a_fast[2:], lam_dae) < 1e-9
        assert rel(lam17, lam_dae) < 1e-9
        # the operational-space ODE (eq. 20) reproduces Gamma from the DAE's Xddot
        x, y, dx, dy = operational_state(body.a, q1, q2, dq1, dq2)
        M, N, G = operational_model(body, x, y, dx, dy)
        M = np.array(M).reshape(2, 2)
        N = np.array(N).reshape(2, 2)
        Gamma = M @ Xdd_dae + N @ np.array([dx, dy]) + np.array(G)
        assert rel(Gamma, (G1, G2)) < 1e-9
        # inverse dynamics inverts the forward dynamics
        assert rel(inverse_dynamics(body, q1, q2, dq1, dq2, *a_fast[:2]), (G1, G2)) < 1e-9


@pytest.fixture(scope="module")
def lagrangian_oracle():
    """qddot(q, qdot, Gamma) from T and V written from the bodies' positions (sympy)."""
    sp = pytest.importorskip("sympy")
    q1, q2, dq1, dq2 = sp.symbols("q1 q2 dq1 dq2", real=True)
    a, ms_1, ms_2, mb1, mb2, Ic1, Ic2, m_1, m_2, mX, g, b1, b2 = sp.symbols(
        "a ms1 ms2 mb1 mb2 Ic1 Ic2 m1 m2 mX g b1 b2", positive=True
    )
    c = (q2 - q1) / 2
    x, y = (q1 + q2) / 2, sp.sqrt(a**2 - c**2)
    qv, dqv = sp.Matrix([q1, q2]), sp.Matrix([dq1, dq2])

    def ddt(expr):
        return (sp.Matrix([expr]).jacobian(qv) * dqv)[0]

    T = sp.Rational(1, 2) * mX * (ddt(x) ** 2 + ddt(y) ** 2)
    V = mX * g * y
    for qi, mi, msi, mbi, Ici, _sgn in (
        (q1, m_1, ms_1, mb1, Ic1, 1),
        (q2, m_2, ms_2, mb2, Ic2, -1),
    ):
        s = msi / mbi  # centre of mass distance on the leg
        ux, uy = (x - qi) / a, y / a  # unit vector slider -> end effector
        px, py = qi + s * ux, s * uy
        th_dot = ddt(sp.atan2(y, x - qi))
        T += sp.Rational(1, 2) * (mi - mbi) * ddt(qi) ** 2  # slider
        T += (
            sp.Rational(1, 2) * mbi * (ddt(px) ** 2 + ddt(py) ** 2)
            + sp.Rational(1, 2) * Ici * th_dot**2
        )
        V += mbi * g * py
    dTdqd = sp.Matrix([T]).jacobian(dqv).T
    M = dTdqd.jacobian(dqv)
    h = (
        dTdqd.jacobian(qv) * dqv
        - sp.Matrix([T - V]).jacobian(qv).T
        + sp.Matrix([b1 * dq1, b2 * dq2])
    )
    syms = (q1, q2, dq1, dq2, a, ms_1, ms_2, mb1, mb2, Ic1, Ic2, m_1, m_2, mX, g, b1, b2)
    fM, fh = sp.lambdify(syms, M, "numpy"), sp.lambdify(syms, h, "numpy")

    def oracle(body: RigidBody, q1_, q2_, dq1_, dq2_, G1, G2):
        # any split of (m_i, ms_i, J_i) into slider + leg gives the same dynamics; take a leg
        # of mass 0.15 kg: s = ms / 0.15, I_c = J - ms^2 / 0.15
        mb = 0.15
        args = (
            q1_,
            q2_,
            dq1_,
            dq2_,
            body.a,
            body.ms1,
            body.ms2,
            mb,
            mb,
            body.J1 - body.ms1**2 / mb,
            body.J2 - body.ms2**2 / mb,
            body.m1,
            body.m2,
            body.mX,
            body.g,
            body.b1,
            body.b2,
        )
        Mn = np.array(fM(*args), float)
        hn = np.array(fh(*args), float).ravel()
        return np.linalg.solve(Mn, np.array([G1, G2]) - hn)

    return oracle


def test_fast_dynamics_match_independent_lagrangian(lagrangian_oracle):
    for delta_m in (0.0, 0.816):
        body = nominal_body(P.with_(delta_m=delta_m))
        for q1, q2, dq1, dq2, G1, G2 in random_states(25, seed=7):
            ref = lagrangian_oracle(body, q1, q2, dq1, dq2, G1, G2)
            got = joint_accelerations(body, q1, q2, dq1, dq2, G1, G2)[:2]
            assert rel(got, ref) < 1e-9


def test_print_sign_of_centrifugal_term_is_wrong(lagrangian_oracle):
    """With eq. 5's printed N12 = +ms cos(th) thdot the slider equation disagrees with the
    Lagrangian by exactly 2 ms_i cos(th_i) thdot_i^2 (the term whose sign we corrected)."""
    body = nominal_body(P)
    q1, q2, dq1, dq2 = 0.07, 0.15, 0.3, -0.2
    x, y, dx, dy = operational_state(body.a, q1, q2, dq1, dq2)
    c = math.sqrt(body.a**2 - y**2)
    thd = dy / c
    ref = lagrangian_oracle(body, q1, q2, dq1, dq2, 0.0, 0.0)
    G_from_print = np.array(inverse_dynamics(body, q1, q2, dq1, dq2, *ref))
    G_from_print += 2 * np.array(
        [body.ms1 * (c / body.a) * thd**2, body.ms2 * (-c / body.a) * thd**2]
    )
    assert np.max(np.abs(G_from_print)) > 1e-4  # the printed sign would need a non-zero force


def test_operational_model_against_the_print():
    """M(X) and G(X) of eq. 20 are as printed with eta = ms / a; n12, n22 have flipped ydot terms."""
    body = nominal_body(P)
    a, m1, m2, ms1, ms2, J1, J2, m, b1, b2, g = body
    e1, e2, J = ms1 / a, ms2 / a, J1 + J2
    for q1, q2, dq1, dq2, _, _ in random_states(20, seed=3):
        x, y, dx, dy = operational_state(a, q1, q2, dq1, dq2)
        C = math.sqrt(a * a - y * y)
        M, N, G = operational_model(body, x, y, dx, dy)
        f1 = ((2 * m1 - 3 * e1 - e2) * y**2 + m * C**2 + J) / (2 * y * C)
        f2 = -((2 * m2 - 3 * e2 - e1) * y**2 + m * C**2 + J) / (2 * y * C)
        printed_M = (m1 + 0.5 * (m - e1 + e2), f1, m2 + 0.5 * (m - e2 + e1), f2)
        assert rel(M, printed_M) < 1e-12
        assert rel(G, (g * C * (m + e1 + e2) / (2 * y), -g * C * (m + e1 + e2) / (2 * y))) < 1e-12
        n12_print = b1 * y / C - ((2 * m1 - 3 * e1 - e2) * (y**2 + C**2) + J) * dy / (2 * C**3)
        n22_print = -b2 * y / C + ((2 * m2 - 3 * e2 - e1) * (y**2 + C**2) + J) * dy / (2 * C**3)
        assert math.isclose(N[1] - b1 * y / C, -(n12_print - b1 * y / C), rel_tol=1e-12)
        assert math.isclose(N[3] + b2 * y / C, -(n22_print + b2 * y / C), rel_tol=1e-12)


def test_free_motion_conserves_energy_and_constraint():
    """The DAE integrated in all four coordinates (q, X): energy T + V - Gamma.q is conserved for
    a constant force with no friction; the loop-closure residual stays below 1e-10 m^2."""
    body = nominal_body(P.with_(b1=0.0, b2=0.0))
    q = np.array([0.072, 0.147])
    G = np.array(holding_forces(body, *q))  # an unstable equilibrium: it drifts away
    X = np.array(forward_kinematics(body.a, *q))
    dq = np.array([0.004, -0.002])
    R = np.linalg.solve(
        np.array([[X[0] - q[0], X[1]], [X[0] - q[1], X[1]]]), np.diag([X[0] - q[0], X[0] - q[1]])
    )
    z = np.concatenate([q, X, dq, R @ dq])

    def f(z):
        qdd, Xdd, _ = dae_solve(body, z[0:2], z[4:6], G, X=z[2:4], dX=z[6:8])
        return np.concatenate([z[4:8], qdd, Xdd])

    def H(z):
        T, V = energy(body, z[0], z[1], z[4], z[5])
        return T + V - G @ z[0:2]

    H0, h = H(z), 1e-4
    worst_phi = 0.0
    for _ in range(5000):  # 0.5 s
        k1 = f(z)
        k2 = f(z + h / 2 * k1)
        k3 = f(z + h / 2 * k2)
        k4 = f(z + h * k3)
        z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        q1, q2, x, y = z[0:4]
        phi = max(abs((x - q1) ** 2 + y * y - body.a**2), abs((q2 - x) ** 2 + y * y - body.a**2))
        worst_phi = max(worst_phi, phi)
    assert abs(H(z) - H0) / abs(H0) < 1e-8
    assert worst_phi < 1e-10
    assert abs(z[0] - 0.072) > 1e-3  # it really moved


def test_static_equilibrium_at_workspace_centre():
    """The holding force is the gradient of the potential (virtual work), gives zero
    acceleration, and its lambda balances the end effector's weight (J_x^T lambda = G'_22)."""
    p = P.with_(delta_m=0.816)
    body = nominal_body(p)
    q1, q2 = 0.072, 0.147
    G = holding_forces(body, q1, q2)
    h = 1e-7
    for i in range(2):
        dq = [0.0, 0.0]
        dq[i] = h
        Vp = energy(body, q1 + dq[0], q2 + dq[1], 0, 0)[1]
        Vm = energy(body, q1 - dq[0], q2 - dq[1], 0, 0)[1]
        assert math.isclose(G[i], (Vp - Vm) / (2 * h), rel_tol=1e-6)
    qdd1, qdd2, lam1, lam2 = joint_accelerations(body, q1, q2, 0, 0, *G)
    assert abs(qdd1) < 1e-12 and abs(qdd2) < 1e-12
    x, y = forward_kinematics(body.a, q1, q2)
    # slider equations: Gamma = J_q^T lambda; end effector: J_x^T lambda = total weight on it
    assert math.isclose(G[0], (x - q1) * lam1, rel_tol=1e-12)
    assert math.isclose(G[1], (x - q2) * lam2, rel_tol=1e-12)
    assert abs((x - q1) * lam1 + (x - q2) * lam2) < 1e-12
    weight = p.g * (p.m + p.delta_m + (p.ms1 + p.ms2) / p.a)
    assert math.isclose(y * (lam1 + lam2), weight, rel_tol=1e-12)
    assert lam1 > 0 and lam2 > 0  # legs in compression


def test_joint_mass_matrix_is_the_one_inside_the_kernels():
    """joint_accelerations, inverse_dynamics and joint_mass_matrix share one M_J (dynamics._mass):
    the columns of inverse_dynamics are M_J's, and M_J qddot = f at rest."""
    from biglide.dynamics import joint_mass_matrix, linkage_body, nominal_body
    from biglide.parameters import Parameters

    for body in (nominal_body(Parameters()), linkage_body(Parameters(delta_m=0.816))):
        for q1, q2 in ((0.072, 0.147), (0.06, 0.13), (0.09, 0.16)):
            M11, M12, M22 = joint_mass_matrix(body, q1, q2)
            g0 = inverse_dynamics(body, q1, q2, 0.0, 0.0, 0.0, 0.0)
            g1 = inverse_dynamics(body, q1, q2, 0.0, 0.0, 1.0, 0.0)
            g2 = inverse_dynamics(body, q1, q2, 0.0, 0.0, 0.0, 1.0)
            assert (g1[0] - g0[0], g1[1] - g0[1]) == pytest.approx((M11, M12), rel=1e-12)
            assert (g2[0] - g0[0], g2[1] - g0[1]) == pytest.approx((M12, M22), rel=1e-12)
            G = (g0[0] + 2.0 * M11 - 1.0 * M12, g0[1] + 2.0 * M12 - 1.0 * M22)
            qdd = joint_accelerations(body, q1, q2, 0.0, 0.0, *G)[:2]
            assert qdd == pytest.approx((2.0, -1.0), rel=1e-10)
