"""Linearised closed-loop stability margin of plant + controller at rest at the workspace centre.

:func:`closed_loop_margin` linearises the augmented plant of Appendix 2 together with one of the
two controllers about rest at the circle's centre (:data:`biglide.trajectory.DEFAULT_CENTRE`)
and returns the margin ``alpha = -max Re(eig)`` [1/s] of the closed loop (negative: unstable).

What is linearised (SI units):

* Plant, elastic (10 states with the controller's two integrators:
  ``x = (q1, q2, dq1, dq2, qa1, qa2, dqa1, dqa2, xi1, xi2)``): the linkage (eq. 34: link-side
  slider masses m_Li, end effector ``m + delta_m``, joint-space inertia ``M_J(q)`` of
  :func:`biglide.dynamics.joint_mass_matrix`) driven by the transmission force
  ``Gamma_t = k_t (qa - q) + b_t (dqa - dq)`` (eq. 32), the actuators
  ``m_a qa_ddot = Gamma - b qa_dot - Gamma_t`` (eq. 31, viscous friction b). **Coulomb and
  Stribeck friction are excluded** (``Gamma_fs``, ``Gamma_fc`` ignored): the stick phase has no
  linearisation and the slip force is discontinuous at rest. Saturation: the equilibrium force
  must lie inside ``Gamma_max`` (checked), the linearisation is the unsaturated loop.
* Plant, rigid (``rigid=True``, 6 states ``(q1, q2, dq1, dq2, xi1, xi2)``): the limit
  ``k_t -> inf`` of the above, the nominal model's structure with the payload: sliders of mass
  ``m_i = m_a + m_Li`` with viscous friction b_i, driven by Gamma directly (no m_a split). The
  plant itself has no rigid mode (:class:`biglide.plant.AugmentedPlant` integrates the spring
  for any ``k_t > 0``; its sub-step shrinks as ``1/sqrt(k_t)``): this is the analytic limit.
* Equilibrium: ``q = IK(centre)``, every velocity 0, ``q_ref = q`` (integral action: no steady
  error), the applied force ``Gamma*`` = the linkage's holding force (gravity; the sliders are
  horizontal), ``qa = q + Gamma*/k_t``, and the integral state that makes the controller
  command ``Gamma*`` (nonzero when the controller's model differs from the plant, e.g. payload).
* CTC (:class:`biglide.control.CtcController`): ``Gamma = M_N(q) v + n_N(q, dq)`` on the
  controller's model (nominal, no payload unless ``model`` says otherwise), ``v = Kp (q_ref - q)
  + Kd (dq_ref - dq) + Ki z``, ``z_dot = q_ref - q``; linearised with the derivative of ``M_N(q)``
  times the equilibrium ``v* = Ki z*`` and of the gravity term.
* PDC (:class:`biglide.control.PdcController`): ``Gamma = Gamma_ff - sum_i h_i Fbar_i
  (q - q_ref, dq - dq_ref, xi)``, ``xi_dot = q_ref - q``, with the memberships **frozen** at the
  operating point (``h*`` from ``lambda_hat`` of eq. 17 on the controller's model at
  ``(q*, 0, Gamma*)``): the mixed gain ``F(h*) = sum h*_i Fbar_i`` is a constant linear feedback
  (the paper mode linearises to the same matrix: only its equilibrium integral state differs).
  The memberships' own dependence on the state (through lambda_hat and Gamma_prev) is left out.
* Continuous time: the communication step (the controller's sample-and-hold, the one-step-old
  ``Gamma_prev``) is not modelled.

:func:`closed_loop_margin` with ``method="numeric"`` differentiates the actual code instead (the
plant's right-hand side ``AugmentedPlant._rhs`` and the controller's ``compute``, by central
differences): the two methods check each other (tests/test_stability.py).

Rigid transmission for a study (docs/controllers.md, section 12). The plant has no rigid mode:
``k_t`` is any value > 0, and the RK4 sub-step shrinks as ``1/sqrt(k_t)`` (``h_max``). Raising
``k_t`` with ``b_t`` fixed does **not** approach the rigid plant: the transmission mode keeps a
damping rate of about ``b_t (1/m_a + 1/m_link) / 2`` while its frequency grows, and the
controllers' velocity feedback, measured on the link side and applied on the actuator
(non-collocated), destabilises it (the CTC at omega = 50 rad/s: alpha -> 14 rad/s instead of 50 at
no payload, unstable with payload, for any k_t). Raising ``k_t`` at a constant damping ratio of
the transmission (:func:`stiff_transmission`: ``b_t`` scaled by ``sqrt(k_t / k_t0)``) converges
to the rigid limit, the distance about halved per decade of k_t: :data:`RIGID_K_T` = 1e7 N/m (``b_t`` = 887 N s/m) is within
4 % of the rigid margin for both controllers at omega 20..90 rad/s and payloads 0..1.632 kg.
"""

from __future__ import annotations

import math

from .dynamics import (
    RigidBody,
    holding_forces,
    internal_forces,
    inverse_dynamics,
    joint_accelerations,
    joint_mass_matrix,
    linkage_body,
    nominal_body,
)
from .kinematics import inverse_kinematics
from .parameters import NOMINAL, Parameters

__all__ = [
    "closed_loop_margin",
    "StabilityError",
    "ELASTIC_STATES",
    "RIGID_STATES",
    "CONTROLLERS",
    "RIGID_K_T",
    "operating_point",
    "stiff_transmission",
]

ELASTIC_STATES = ("q1", "q2", "dq1", "dq2", "qa1", "qa2", "dqa1", "dqa2", "xi1", "xi2")
RIGID_STATES = ("q1", "q2", "dq1", "dq2", "xi1", "xi2")
CONTROLLERS = ("pdc", "ctc")
#: The transmission stiffness [N/m] that stands for "rigid" in a study, with b_t scaled by
#: :func:`stiff_transmission` (margin within 4 % of the rigid limit for both controllers at omega
#: 20..90 rad/s, payloads 0..1.632 kg; 8 % at 1e6 N/m, 1.9 % at 1e8 N/m; docs/controllers.md).
RIGID_K_T = 1e7


class StabilityError(ValueError):
    """Bad input to the stability analysis (the message names the field, the value, the allowed)."""


def _bad(name, value, allowed):
    raise StabilityError(f"closed_loop_margin: {name}={value!r}: allowed: {allowed}")


def stiff_transmission(params: Parameters, k_t: float = RIGID_K_T) -> Parameters:
    """``params`` with the transmission stiffness ``k_t`` [N/m] and the damping ``b_t`` [N s/m]
    scaled by ``sqrt(k_t / params.k_t)``: the transmission's damping ratio is kept (Table IA:
    k_t = 3.88e3 N/m, b_t = 17.48 N s/m), so that its mode recedes as k_t grows.

    Parameters
    ----------
    params : Parameters
        The plant's parameters.
    k_t : float, optional
        The new stiffness [N/m], finite and > 0.

    Returns
    -------
    Parameters

    Raises
    ------
    StabilityError
        k_t not a finite number > 0.
    """
    if (
        isinstance(k_t, bool)
        or not isinstance(k_t, (int, float))
        or not (math.isfinite(k_t) and k_t > 0)
    ):
        raise StabilityError(f"stiff_transmission: k_t={k_t!r}: allowed: a finite number > 0 [N/m]")
    return params.with_(k_t=float(k_t), b_t=params.b_t * math.sqrt(k_t / params.k_t))


# -- derivatives of the rigid model at rest ---------------------------------------------------------


def _mass_and_gravity(body: RigidBody, q1: float, q2: float):
    """At q [m]: M_J (2x2) [kg], dM_J/dq_j (two 2x2) [kg/m], the gravity vector g(q) [N] (the
    holding force, ``inverse_dynamics`` at rest) and its Jacobian dg/dq [N/m] (numpy).

    With C = (q2 - q1)/2, y = sqrt(a^2 - C^2), r = C/(2y): only ``r^2 D2`` (``D2 = mX + (J1 +
    J2)/C^2``) of M_J and ``r w_g`` (``w_g = g (mX + (ms1 + ms2)/a)``) of g depend on q, through
    C; ``dr/dC = a^2 / (2 y^3)``, ``dD2/dC = -2 (J1 + J2) / C^3``, ``dC/dq = (-1/2, 1/2)``.
    """
    import numpy as np

    a, m1, m2, ms1, ms2, J1, J2, mX, b1, b2, g = body
    c = 0.5 * (q2 - q1)
    y = math.sqrt(a * a - c * c)
    r = c / (2.0 * y)
    dr = a * a / (2.0 * y**3)
    Jt = J1 + J2
    D2 = mX + Jt / (c * c)
    dD2 = -2.0 * Jt / c**3
    JM = joint_mass_matrix(body, q1, q2)
    M = np.array([[JM.M11, JM.M12], [JM.M12, JM.M22]])
    d_rrD = 2.0 * r * dr * D2 + r * r * dD2  # d(r^2 D2)/dC
    dM_dC = d_rrD * np.array([[1.0, -1.0], [-1.0, 1.0]])
    dC = np.array([-0.5, 0.5])
    w_g = g * (mX + (ms1 + ms2) / a)
    gvec = w_g * r * np.array([1.0, -1.0])
    dg = w_g * dr * np.outer([1.0, -1.0], dC)
    return M, (dM_dC * dC[0], dM_dC * dC[1]), gvec, dg


def operating_point(params: Parameters, centre=None):
    """(q* [m], Gamma* [N]): the joint position of ``centre`` (default: the circle's centre,
    :data:`biglide.trajectory.DEFAULT_CENTRE`) and the force that holds the plant at rest there
    (the linkage's gravity load; equal to the rigid robot's: the sliders are horizontal).

    Parameters
    ----------
    params : Parameters
        The plant's parameters.
    centre : tuple of float, optional
        End-effector position X [m].

    Returns
    -------
    q : tuple of float
        Slider positions [m].
    Gamma : tuple of float
        Holding forces [N].
    """
    from .trajectory import DEFAULT_CENTRE

    x, y = DEFAULT_CENTRE if centre is None else centre
    q = inverse_kinematics(params.a, x, y)
    G = holding_forces(linkage_body(params), *q)
    return q, G


# -- the controller pieces -----------------------------------------------------------------------------


def _pdc_gains(omega, design, gains):
    from .pdc_design import embedded_gains

    if gains is not None:
        return gains
    return embedded_gains(float(omega), objective=design)


def _frozen_pdc(gains, model, q, G):
    """Memberships at the operating point and the mixed gain F(h*) (2x6, numpy)."""
    import numpy as np

    from .ts_model import memberships

    body = nominal_body(model.nominal())
    l1, l2 = internal_forces(body, q[0], q[1], 0.0, 0.0, G[0], G[1])
    h1, h2, h3, h4, viol = memberships(l1, l2, gains.lo1, gains.hi1, gains.lo2, gains.hi2)
    h = (h1, h2, h3, h4)
    F = sum(h[i] * np.array(gains.F[i], float) for i in range(4))
    return h, F, (model.a * l1, model.a * l2), viol


def _controller_linear(controller, omega, model, q, G, gains):
    """The controller's linearisation: (K_q, K_dq, K_xi) with dGamma = K_q dq_pos + K_dq d(dq) +
    K_xi dxi (2x2 each), the equilibrium integral state, and extra information."""
    import numpy as np

    from .control import ctc_gains

    if controller == "ctc":
        Kp, Kd, Ki = ctc_gains(omega)
        body = nominal_body(model.nominal())
        M, dM, gN, dgN = _mass_and_gravity(body, *q)
        # equilibrium: M_N (Ki z*) + g_N(q*) = Gamma*
        v = np.linalg.solve(M, np.asarray(G) - gN)
        z = v / Ki
        Kq = -Kp * M + np.column_stack([dM[0] @ v, dM[1] @ v]) + dgN
        Kdq = -Kd * M + np.diag([body.b1, body.b2])
        Kxi = Ki * M
        return Kq, Kdq, Kxi, z, {}
    h, F, lam, viol = _frozen_pdc(gains, model, q, G)
    body = nominal_body(model.nominal())
    ff = np.array(inverse_dynamics(body, q[0], q[1], 0.0, 0.0, 0.0, 0.0))
    # equilibrium: Gamma* = ff - F_xi xi*
    xi = np.linalg.solve(F[:, 4:6], ff - np.asarray(G))
    return (
        -F[:, 0:2],
        -F[:, 2:4],
        -F[:, 4:6],
        xi,
        {
            "memberships": h,
            "lambda_hat": lam,
            "premise_violation": bool(viol),
            "F_mixed": F.tolist(),
        },
    )


# -- the closed loop -----------------------------------------------------------------------------------


def _analytic(controller, omega, params, model, q, G, gains, rigid):
    import numpy as np

    Kq, Kdq, Kxi, xi0, info = _controller_linear(controller, omega, model, q, G, gains)
    I = np.eye(2)
    if rigid:
        body = nominal_body(params)  # m_i = m_a + m_Li, b_i, payload
        M, _dM, _g, dg = _mass_and_gravity(body, *q)
        Mi = np.linalg.inv(M)
        B = np.diag([body.b1, body.b2])
        A = np.zeros((6, 6))
        A[0:2, 2:4] = I
        A[2:4, 0:2] = Mi @ (Kq - dg)
        A[2:4, 2:4] = Mi @ (Kdq - B)
        A[2:4, 4:6] = Mi @ Kxi
        A[4:6, 0:2] = -I
        return A, xi0, info
    body = linkage_body(params)
    M, _dM, _g, dg = _mass_and_gravity(body, *q)
    Mi = np.linalg.inv(M)
    k, bt, ma = params.k_t, params.b_t, params.m_a
    b = np.diag([params.b1, params.b2])
    A = np.zeros((10, 10))
    A[0:2, 2:4] = I
    A[4:6, 6:8] = I
    # linkage: M_L ddq = Gamma_t - g_L(q)   (no viscous term on the link side)
    A[2:4, 0:2] = Mi @ (-k * I - dg)
    A[2:4, 2:4] = Mi @ (-bt * I)
    A[2:4, 4:6] = Mi @ (k * I)
    A[2:4, 6:8] = Mi @ (bt * I)
    # actuators: m_a ddqa = Gamma(q, dq, xi) - b dqa - Gamma_t
    A[6:8, 0:2] = (Kq + k * I) / ma
    A[6:8, 2:4] = (Kdq + bt * I) / ma
    A[6:8, 4:6] = -k * I / ma
    A[6:8, 6:8] = -(b + bt * I) / ma
    A[6:8, 8:10] = Kxi / ma
    A[8:10, 0:2] = -I
    return A, xi0, info


def _numeric(controller, omega, params, model, q, G, gains, rigid, xi0):
    """Central differences of the actual code: the plant's right-hand side (friction off) and the
    controller's ``compute`` (for the PDC with the mixed gain F(h*) in all four rules, so that
    its memberships are frozen)."""
    import numpy as np

    from .control import CtcController, PdcController, PdcGains
    from .kinematics import forward_kinematics
    from .plant import AugmentedPlant

    if controller == "ctc":
        ctrl = CtcController(omega, model, Gamma_max=1e9)  # the unsaturated loop
    else:
        h, F, _lam, _v = _frozen_pdc(gains, model, q, G)
        Fm = tuple(tuple(tuple(float(v) for v in row) for row in F) for _ in range(4))
        ctrl = PdcController(
            PdcGains(gains.omega, gains.lo1, gains.hi1, gains.lo2, gains.hi2, Fm),
            model,
            Gamma_max=1e9,
        )

    def command(qq, dq, xi):
        if controller == "ctc":
            ctrl.z1, ctrl.z2 = xi
            out = ctrl.compute(qq[0], qq[1], dq[0], dq[1], q[0], q[1], 0.0, 0.0, 0.0, 0.0)
        else:
            ctrl.xi1, ctrl.xi2 = xi
            out = ctrl.compute(
                qq[0], qq[1], dq[0], dq[1], q[0], q[1], 0.0, 0.0, 0.0, 0.0, G[0], G[1]
            )
        return out.Gamma1, out.Gamma2

    if rigid:
        body = nominal_body(params)

        def f(x):
            G1, G2 = command(x[0:2], x[2:4], x[4:6])
            qdd1, qdd2, _, _ = joint_accelerations(body, x[0], x[1], x[2], x[3], G1, G2)
            return np.array([x[2], x[3], qdd1, qdd2, q[0] - x[0], q[1] - x[1]])

        x0 = np.array([q[0], q[1], 0.0, 0.0, xi0[0], xi0[1]])
    else:
        p = params.with_(Gamma_fs=0.0, Gamma_fc=0.0, Gamma_max=1e9)
        plant = AugmentedPlant(p, *forward_kinematics(p.a, *q))

        def f(x):
            G1, G2 = command(x[0:2], x[2:4], x[8:10])
            d = plant._rhs(tuple(x[0:8]), 1, 1, G1, G2)[0]
            return np.array([*d, q[0] - x[0], q[1] - x[1]])

        x0 = np.array([*plant._s, xi0[0], xi0[1]])
    n = len(x0)
    scale = np.array(
        [
            1e-7 if name.startswith(("q", "xi")) else 1e-6
            for name in (RIGID_STATES if rigid else ELASTIC_STATES)
        ]
    )
    scale[-2:] = 1e-7 / max(1.0, omega)
    J = np.zeros((n, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = scale[i]
        J[:, i] = (f(x0 + e) - f(x0 - e)) / (2 * scale[i])
    return J, f(x0)


def closed_loop_margin(
    controller: str,
    omega: float,
    design: str = "min_gain",
    params: Parameters = NOMINAL,
    model: Parameters | None = None,
    centre=None,
    rigid: bool = False,
    gains=None,
    method: str = "analytic",
) -> dict:
    """Linearised closed-loop stability margin of plant + controller at rest at the centre.

    Parameters
    ----------
    controller : "pdc" or "ctc"
    omega : float
        Tuning frequency [rad/s] (the CTC's triple pole; the PDC's embedded design of that omega).
    design : str
        PDC only: the LMI objective of the embedded design (``min_gain``, ``feasibility``,
        ``matched``; :data:`biglide.lmi.OBJECTIVES`).
    params : Parameters
        The plant (payload ``delta_m``, ``k_t``, ``b_t``, masses ``m_a``, ``m_Li``, ``b``).
    model : Parameters, optional
        The controller's model; default ``params.nominal()`` (no payload knowledge). A
        payload-aware controller: ``params.nominal().with_(m=params.m + params.delta_m)``.
    centre : (x, y), optional
        Operating point [m]; default :data:`biglide.trajectory.DEFAULT_CENTRE`.
    rigid : bool
        The rigid-transmission limit (see the module docstring) instead of the elastic plant.
    gains : PdcGains, optional
        PDC gains to use instead of the embedded design.
    method : "analytic" or "numeric"
        Assembled derivatives, or central differences of the simulation code.

    Returns
    -------
    dict
        ``alpha`` = -max Re(eig) [1/s] (negative: unstable), ``eigenvalues`` (complex, sorted
        by real part) [1/s], ``A`` (the closed-loop matrix, numpy), ``states`` (names),
        ``q`` [m], ``Gamma`` [N] and ``integrator`` [m s] at the equilibrium, and for the PDC
        ``memberships`` (frozen h*), ``lambda_hat`` [N] and ``premise_violation``;
        ``residual``: the numeric right-hand side at the equilibrium (``method="numeric"``).

    Raises
    ------
    StabilityError
        Bad input (names the field, its value and what is allowed).
    """
    import numpy as np

    from .lmi import OBJECTIVES

    if controller not in CONTROLLERS:
        _bad("controller", controller, "'pdc' or 'ctc'")
    if (
        isinstance(omega, bool)
        or not isinstance(omega, (int, float))
        or not (math.isfinite(omega) and omega > 0)
    ):
        _bad("omega", omega, "a finite number > 0 [rad/s]")
    if controller == "pdc" and gains is None and design not in OBJECTIVES:
        _bad("design", design, ", ".join(repr(o) for o in OBJECTIVES))
    if not isinstance(params, Parameters):
        _bad("params", params, "a biglide.parameters.Parameters")
    if model is not None and not isinstance(model, Parameters):
        _bad("model", model, "a biglide.parameters.Parameters or None (the nominal model)")
    if method not in ("analytic", "numeric"):
        _bad("method", method, "'analytic' or 'numeric'")
    model = params.nominal() if model is None else model
    omega = float(omega)
    q, G = operating_point(params, centre)
    if max(abs(G[0]), abs(G[1])) >= params.Gamma_max:
        _bad(
            "params",
            f"holding force {G} N",
            f"|Gamma| < Gamma_max = {params.Gamma_max} N at the operating point",
        )
    g = None
    if controller == "pdc":
        try:
            g = _pdc_gains(omega, design, gains)
        except ValueError as exc:
            raise StabilityError(
                f"closed_loop_margin: omega={omega!r}, design={design!r}: {exc}"
            ) from None
    A, xi0, info = _analytic(controller, omega, params, model, q, G, g, rigid)
    out = {
        "controller": controller,
        "omega": omega,
        "design": design if controller == "pdc" else None,
        "rigid": bool(rigid),
        "method": method,
        "states": RIGID_STATES if rigid else ELASTIC_STATES,
        "q": tuple(q),
        "Gamma": tuple(G),
        "integrator": tuple(float(v) for v in xi0),
        **info,
    }
    if method == "numeric":
        A, res = _numeric(controller, omega, params, model, q, G, g, rigid, xi0)
        out["residual"] = res
    ev = np.linalg.eigvals(A)
    ev = ev[np.lexsort((ev.imag, ev.real))]
    out.update({"A": A, "eigenvalues": ev, "alpha": float(-ev.real.max())})
    return out
