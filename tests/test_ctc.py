"""Computed torque control with PID action (biglide.control.CtcController)."""

import json

import numpy as np
import pytest

from biglide.control import ControllerError, CtcController, closed_loop, ctc_gains
from biglide.dynamics import inverse_dynamics, joint_accelerations, nominal_body
from biglide.parameters import NOMINAL as P


@pytest.mark.parametrize("omega", [10.0, 50.0, 90.0])
def test_gains_place_a_real_triple_pole(omega):
    Kp, Kd, Ki = ctc_gains(omega)
    roots = np.roots([1.0, Kd, Kp, Ki])
    assert roots == pytest.approx([-omega] * 3, rel=1e-4)  # a triple root is ill-conditioned: 1e-4


def test_invalid_omega():
    for w in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ControllerError, match="omega"):
            CtcController(w)


def test_output_is_computed_torque():
    c = CtcController(50.0)
    args = (0.071, 0.148, 0.05, -0.02, 0.072, 0.147, 0.01, 0.0, 0.3, -0.2)
    out = c.compute(*args)
    Kp, Kd, Ki = ctc_gains(50.0)
    v = [
        args[8 + i] + Kd * (args[6 + i] - args[2 + i]) + Kp * (args[4 + i] - args[i])
        for i in range(2)
    ]
    assert (out.Gamma1, out.Gamma2) == pytest.approx(
        inverse_dynamics(nominal_body(P), *args[:4], *v)
    )


def test_error_dynamics_on_the_nominal_model_are_the_triple_pole():
    """On the nominal rigid model the error obeys e''' + 3w e'' + 3w^2 e' + w^3 e = 0 exactly
    (up to the Euler integration of the integrator and the sampling)."""
    from scipy.linalg import expm

    w = 50.0
    c = CtcController(w, Gamma_max=1e9)
    body = nominal_body(P)
    q = [0.073, 0.146]  # 1 mm errors on both axes, at rest
    dq = [0.0, 0.0]
    qr = (0.072, 0.147)
    h = 1e-5
    Kp, Kd, Ki = ctc_gains(w)
    A = np.array([[0, 1, 0], [0, 0, 1], [-Ki, -Kp, -Kd]])  # state (z, e, e')
    for k in range(1, 20001):
        out = c.compute(q[0], q[1], dq[0], dq[1], qr[0], qr[1], 0, 0, 0, 0)

        # integrate the rigid nominal model over h (RK2 with the force held)
        def f(qq, vv, out=out):  # the force of this step, bound now
            a1, a2, _, _ = joint_accelerations(
                body, qq[0], qq[1], vv[0], vv[1], out.Gamma1, out.Gamma2
            )
            return vv, [a1, a2]

        v1, a1 = f(q, dq)
        qm = [q[i] + 0.5 * h * v1[i] for i in range(2)]
        vm = [dq[i] + 0.5 * h * a1[i] for i in range(2)]
        v2, a2 = f(qm, vm)
        q = [q[i] + h * v2[i] for i in range(2)]
        dq = [dq[i] + h * a2[i] for i in range(2)]
        c.commit(h, out)
        if k % 5000 == 0:
            t = k * h
            expected = expm(A * t) @ np.array([0.0, -0.001, 0.0])
            assert qr[0] - q[0] == pytest.approx(expected[1], abs=2e-6)
            assert qr[1] - q[1] == pytest.approx(-expected[1], abs=2e-6)


def test_saturation_and_anti_windup():
    c = CtcController(50.0, Gamma_max=2.0)
    out = c.compute(0.060, 0.160, 0, 0, 0.072, 0.147, 0, 0, 0, 0)
    assert abs(out.Gamma1) == 2.0 and abs(out.Gamma2) == 2.0 and out.saturated1 and out.saturated2
    c.commit(1e-3, out)
    assert (c.z1, c.z2) == (0.0, 0.0)
    out = c.compute(0.0721, 0.1469, 0, 0, 0.072, 0.147, 0, 0, 0, 0)
    assert not (out.saturated1 or out.saturated2)
    c.commit(1e-3, out)
    assert (c.z1, c.z2) == pytest.approx((-1e-7, 1e-7))


def test_invalid_inputs():
    c = CtcController(50.0)
    with pytest.raises(ControllerError, match="dq1"):
        c.compute(0.07, 0.15, float("nan"), 0, 0.07, 0.15, 0, 0, 0, 0)


def test_state_roundtrip():
    c = CtcController(50.0)
    args = (0.071, 0.148, 0.05, -0.02, 0.072, 0.147, 0.01, 0.0, 0.3, -0.2)
    c.commit(1e-3, c.compute(*args))
    d = CtcController(50.0)
    d.set_state(json.loads(json.dumps(c.get_state())))
    assert d.compute(*args) == c.compute(*args)


def test_closed_loop_nominal_tracks():
    r = closed_loop(CtcController(50.0), P)
    assert r.max_radial_error < 1e-3
