"""The DAE solve of eq. 14 takes the end-effector state it is given (fast tier).

``dae_solve`` defaults X to the forward kinematics of q, and a caller that integrates X beside q
(a state slightly off the constraint) passes it: the constraint rows of the system are then
those of the given X. Checked here against the constraint written out (eq. 14's last rows,
``J_q qddot - J_x Xddot = -Jdot_q qdot + Jdot_x Xdot``), so that a solve that recomputed X
from q would fail."""

from __future__ import annotations

import numpy as np

from biglide import dynamics as dyn
from biglide.kinematics import forward_kinematics, inverse_kinematics
from biglide.parameters import NOMINAL


def _state():
    body = dyn.nominal_body(NOMINAL)
    a = body.a
    q = np.array(inverse_kinematics(a, 0.0, 0.7 * a))
    return body, q, np.array([0.03, -0.02]), np.array([1.5, -0.5])


def test_the_default_position_is_the_forward_kinematics_of_q():
    body, q, dq, Gamma = _state()
    X0 = forward_kinematics(body.a, *q)
    for got, want in zip(
        dyn.dae_solve(body, q, dq, Gamma), dyn.dae_solve(body, q, dq, Gamma, X=X0)
    ):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_a_given_position_sets_the_constraint_rows():
    body, q, dq, Gamma = _state()
    x0, y0 = forward_kinematics(body.a, *q)
    X = (x0 + 2e-3, y0 - 1e-3)  # an integrated state 2 mm, 1 mm off the constraint
    ddq, ddX, _ = dyn.dae_solve(body, q, dq, Gamma, X=X)
    x, y = X
    Jx = np.array([[x - q[0], y], [x - q[1], y]])
    Jq = np.diag([x - q[0], x - q[1]])
    dX = np.linalg.solve(Jx, Jq @ dq)  # the default velocity, from the given X
    dJq = np.diag([dX[0] - dq[0], dX[0] - dq[1]])
    dJx = np.array([[dX[0] - dq[0], dX[1]], [dX[0] - dq[1], dX[1]]])
    residual = Jq @ ddq - Jx @ ddX - (-dJq @ dq + dJx @ dX)
    np.testing.assert_allclose(residual, 0.0, atol=1e-12)
    # and the answer is not the one of the consistent position
    ddq0, _, _ = dyn.dae_solve(body, q, dq, Gamma)
    assert np.max(np.abs(ddq - ddq0)) > 1e-6
