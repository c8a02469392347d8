"""The payload-aware lambda model of the PDC against the plant's own leg forces.

The PDC's premises are ``lambda_hat`` from eq. 17 on the controller's nominal model
(:func:`biglide.dynamics.internal_forces` on ``nominal_body(params.nominal())``). "Payload-aware"
means the controller's end-effector mass ``m`` is set to ``m + delta_m`` (``controller.m = 0.85``
in studies/coupling.toml; the FMU parameter ``m`` becomes ``Parameters.m``). Setting the
controller's ``delta_m`` would do nothing: :class:`biglide.control.PdcController` takes
``params.nominal()``, which drops the payload.

The plant (:class:`biglide.plant.AugmentedPlant`) computes its leg forces ``lambda1, lambda2``
from the *linkage* alone: ``joint_accelerations(linkage_body(p), q, qdot, Gamma_t)`` with the
link-side slider masses ``m_Li``, no viscous friction, driven by the transmission force
``Gamma_t = k_t (q_a - q) + b_t (qdot_a - qdot)``. The controller's model has the whole slider
``m_i = m_a + m_Li`` with the viscous friction ``b_i``, driven by ``Gamma``. The two differ
structurally, and agree exactly when the controller's model is driven by

    Gamma_eq = Gamma_t + m_a qddot + b qdot      (qddot: the plant's link-side acceleration)

the force that a rigidly attached actuator would have to apply to produce the linkage's motion
(derivation: with ``M_J,nom = M_J,link + m_a I`` and ``f_nom = f_link + Gamma_eq - Gamma_t - b
qdot``, both models have the same qddot; the slider equation ``c lambda = Gamma - m_i qddot -
b qdot + (leg terms)`` then gives the same lambda). From the actuator's equation (eq. 31)
``Gamma_eq = Gamma_applied - Gamma_f - m_a (qddot_a - qddot) - b (qdot_a - qdot)``: with a rigid,
frictionless transmission (``q_a = q``) it is the applied force, which is what the PDC feeds in
(``Gamma_prev``). The first test checks the exact identity at random elastic states with payload
(to round-off); the second the rigid limit along a trajectory (to O(epsilon_t)).
"""

import math
import random

import pytest

from biglide.control import PdcController
from biglide.dynamics import dae_solve, holding_forces, linkage_body, nominal_body
from biglide.kinematics import WORKSPACE_Q1, WORKSPACE_Q2, forward_kinematics
from biglide.parameters import NOMINAL
from biglide.pdc_design import embedded_gains
from biglide.plant import AugmentedPlant


def payload_aware(p, delta_m):
    """The controller's model that knows the payload: end-effector mass m + delta_m (what the FMU
    gets from ``controller.m``), everything else nominal."""
    return p.nominal().with_(m=p.m + delta_m)


def random_plant_state(rng, p):
    q1 = rng.uniform(*WORKSPACE_Q1)
    q2 = rng.uniform(*WORKSPACE_Q2)
    dq1, dq2 = rng.uniform(-0.428, 0.428), rng.uniform(-0.428, 0.428)
    # transmission deflections for |k_t (q_a - q)| up to 50 N, relative speeds up to 0.2 m/s
    d1, d2 = (rng.uniform(-50, 50) / p.k_t for _ in range(2))
    w1, w2 = rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2)
    mode = (rng.choice((-1, 1)), rng.choice((-1, 1)))
    return (
        0.0,
        q1,
        q2,
        dq1,
        dq2,
        q1 + d1,
        q2 + d2,
        dq1 + w1,
        dq2 + w2,
        *mode,
        0.0,
        0.0,
        rng.uniform(-50, 50),
        rng.uniform(-50, 50),
    )


def test_payload_aware_lambda_equals_plant_leg_forces_at_states_with_payload():
    """At random elastic states with payloads 0.1 .. 1.632 kg: the payload-aware PDC's
    lambda_hat, fed Gamma_eq = Gamma_t + m_a qddot + b qdot, equals the plant's lambda outputs
    to round-off. qddot (the linkage's acceleration under Gamma_t) comes from the 6x6 DAE of
    eq. 14 (biglide.dynamics.dae_solve), not from the plant's joint-space kernel."""
    rng = random.Random(17)
    gains = embedded_gains()
    worst = 0.0
    for _ in range(60):
        dm = rng.uniform(0.1, NOMINAL.total_mass)
        p = NOMINAL.with_(delta_m=dm)
        x0, y0 = forward_kinematics(p.a, 0.072, 0.147)
        plant = AugmentedPlant(p, x0, y0)
        state = random_plant_state(rng, p)
        plant.set_state(state)
        _, q1, q2, dq1, dq2, qa1, qa2, dqa1, dqa2 = state[:9]
        Gt1 = p.k_t * (qa1 - q1) + p.b_t * (dqa1 - dq1)
        Gt2 = p.k_t * (qa2 - q2) + p.b_t * (dqa2 - dq2)
        qdd, _, lam_dae = dae_solve(linkage_body(p), (q1, q2), (dq1, dq2), (Gt1, Gt2))
        G_eq = (Gt1 + p.m_a * qdd[0] + p.b1 * dq1, Gt2 + p.m_a * qdd[1] + p.b2 * dq2)
        ctrl = PdcController(gains, payload_aware(p, dm))
        out = ctrl.compute(q1, q2, dq1, dq2, q1, q2, 0.0, 0.0, 0.0, 0.0, *G_eq)
        scale = max(abs(plant.lambda1), abs(plant.lambda2), 1.0)
        err = (
            max(abs(out.lambda1_hat - plant.lambda1), abs(out.lambda2_hat - plant.lambda2)) / scale
        )
        worst = max(worst, err)
        # the plant's outputs are the linkage's own multipliers (eq. 14) as leg forces a*lambda
        assert (plant.lambda1, plant.lambda2) == pytest.approx(
            (p.a * lam_dae[0], p.a * lam_dae[1]), rel=1e-10, abs=1e-10
        )
        # the nominal model (no payload knowledge) does not reproduce them: the test can fail
        blind = PdcController(gains, p).compute(q1, q2, dq1, dq2, q1, q2, 0.0, 0.0, 0.0, 0.0, *G_eq)
        assert (
            max(abs(blind.lambda1_hat - plant.lambda1), abs(blind.lambda2_hat - plant.lambda2))
            > 1e-3 * dm
        )
    assert worst < 1e-12, worst


def test_payload_aware_lambda_structural_difference_is_the_transmission_force():
    """Fed the transmission force Gamma_t itself (what the linkage sees), the payload-aware model
    is off by the actuator mass and viscous terms; fed Gamma_eq it is exact (above)."""
    rng = random.Random(5)
    p = NOMINAL.with_(delta_m=0.816)
    x0, y0 = forward_kinematics(p.a, 0.072, 0.147)
    plant = AugmentedPlant(p, x0, y0)
    state = random_plant_state(rng, p)
    plant.set_state(state)
    _, q1, q2, dq1, dq2, qa1, qa2, dqa1, dqa2 = state[:9]
    Gt = (p.k_t * (qa1 - q1) + p.b_t * (dqa1 - dq1), p.k_t * (qa2 - q2) + p.b_t * (dqa2 - dq2))
    out = PdcController(embedded_gains(), payload_aware(p, 0.816)).compute(
        q1, q2, dq1, dq2, q1, q2, 0.0, 0.0, 0.0, 0.0, *Gt
    )
    assert max(abs(out.lambda1_hat - plant.lambda1), abs(out.lambda2_hat - plant.lambda2)) > 1e-2


def _rigid_mismatch(h, delta_m, duration=0.1):
    """Largest |lambda_hat - lambda| [N] (payload-aware PDC, Gamma_prev = the applied force) along a
    smooth forced motion of a rigid (k_t = 1e7 N/m, b_t = 0), frictionless plant carrying delta_m."""
    p = NOMINAL.with_(k_t=1e7, b_t=0.0, Gamma_fs=0.0, Gamma_fc=0.0, delta_m=delta_m)
    x0, y0 = forward_kinematics(p.a, 0.07, 0.15)
    plant = AugmentedPlant(p, x0, y0)
    model = payload_aware(p, delta_m)
    ctrl = PdcController(embedded_gains(), model)
    G0 = holding_forces(nominal_body(model), plant.q1, plant.q2)
    worst = scale = 0.0
    for k in range(1, int(round(duration / h)) + 1):
        t = k * h
        s = math.sin(math.pi * t / 0.1) ** 2 if t < 0.05 else 1.0
        G = (G0[0] + 3.0 * s * math.sin(20 * t), G0[1] - 2.0 * s * math.cos(15 * t) + 2.0 * s)
        plant.step(h, *G)
        out = ctrl.compute(
            plant.q1,
            plant.q2,
            plant.dq1,
            plant.dq2,
            plant.q1,
            plant.q2,
            0,
            0,
            0,
            0,
            plant.Gamma1_applied,
            plant.Gamma2_applied,
        )
        worst = max(
            worst, abs(out.lambda1_hat - plant.lambda1), abs(out.lambda2_hat - plant.lambda2)
        )
        scale = max(scale, abs(plant.lambda1), abs(plant.lambda2))
    return worst, scale


@pytest.mark.parametrize("delta_m", [0.816, 1.632])
def test_payload_aware_lambda_rigid_limit_with_payload(delta_m):
    """Rigid frictionless transmission with payload: Gamma_eq -> Gamma_applied, the mismatch of the
    payload-aware lambda_hat is O(epsilon_t) (the force held over a step vs the spring's)."""
    coarse, scale = _rigid_mismatch(1e-4, delta_m)
    fine, _ = _rigid_mismatch(1e-5, delta_m)
    assert scale > 5.0
    assert coarse < 5e-4 * scale and fine < 5e-5 * scale and fine < coarse / 5
