"""The two control laws, on plain floats: TS-PDC with integral action and computed torque (CTC).

Both are used in-process (closed-loop tests with :class:`biglide.plant.AugmentedPlant`) and by
the FMUs (thin adapters). Protocol of one communication step of length h (Gauss-Seidel or
Jacobi alike)::

    out = ctrl.compute(inputs)      # pure: the outputs for the current inputs (direct feed-through)
    ...                             # the master applies out.Gamma1/out.Gamma2 to the plant
    ctrl.commit(h, out)             # advance the controller's own state (integrators) by h

``compute`` never changes the state, so it may be called any number of times per step (the FMU
getters do); ``commit`` integrates the integral states by explicit Euler with the error of the
step's start, with conditional-integration anti-windup: an axis whose command is saturated does
not integrate in the direction that drives it further into saturation.

Sign conventions: the integral state obeys the paper's eq. 28, ``xi_dot = q_ref - q``; the PDC
feedback is ``u = -sum_i h_i Fbar_i xbar`` (see :mod:`biglide.lmi` for why the minus).

PDC modes (``mode``):

* ``"tracking"`` (default; NOT in the paper): error-state feedback plus the nominal
  inverse-dynamics feed-forward, ``Gamma = Gamma_ff(q_ref, dq_ref, ddq_ref) - sum h_i Fbar_i
  [q - q_ref; dq - dq_ref; xi]``. The feed-forward is the same model information the CTC uses
  (nominal rigid model, no payload).
* ``"paper"``: eqs. 28-30 as printed, ``Gamma = -sum h_i Fbar_i [q; dq; xi]`` with the absolute
  state; the reference enters through the integrator only (``xi_dot = q_ref - q``). The
  integrator starts bumpless: xi(0) such that Gamma(0) equals the nominal holding force at the
  first measured configuration (otherwise Gamma(0) = -F q would saturate at once).

In both modes the premises are ``lambda_hat`` from the algebraic equation (eq. 17) with the
nominal model, the measured state and ``Gamma_prev`` (the applied force of the previous
communication step: that delay is the paper's epsilon_t).
"""

from __future__ import annotations

import math
from array import array
from typing import NamedTuple

from .dynamics import _vector, holding_forces, internal_forces, inverse_dynamics, nominal_body
from .parameters import NOMINAL, Parameters
from .ts_model import memberships

__all__ = [
    "PdcGains",
    "PdcController",
    "PdcOutput",
    "PdcCommand",
    "CtcController",
    "CtcOutput",
    "CtcCommand",
    "ControllerError",
    "ctc_gains",
    "MODES",
    "closed_loop",
    "ClosedLoopResult",
]

MODES = ("tracking", "paper")


class ControllerError(ValueError):
    """Invalid controller parameters or inputs."""


def _check_inputs(values, names):
    for v in values:  # fast path: exact floats, finite (x - x is 0.0 unless x is NaN or inf)
        if type(v) is not float:
            break
        x = v
        if x - x != 0.0:
            break
    else:
        return
    for v, n in zip(values, names):
        if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v)):
            raise ControllerError(f"input {n}={v!r}: must be a finite real number")


_NAMES = (
    "q1",
    "q2",
    "dq1",
    "dq2",
    "q1_ref",
    "q2_ref",
    "dq1_ref",
    "dq2_ref",
    "ddq1_ref",
    "ddq2_ref",
)
_PDC_NAMES = _NAMES + ("Gamma1_prev", "Gamma2_prev")


def _not_finite(law: str, results: dict, names, values, body) -> str:
    """The message of a law whose arithmetic overflowed (or met 0/0) on finite inputs: inputs
    or model parameters far beyond the robot's (a velocity of 1e155 m/s, a mass of 1e300 kg)."""
    got = ", ".join(f"{k}={v!r}" for k, v in results.items() if not math.isfinite(v))
    inputs = ", ".join(f"{n}={v!r}" for n, v in zip(names, values))
    model = ", ".join(
        f"{n}={getattr(body, n)!r}" for n in ("a", "m1", "m2", "ms1", "ms2", "J1", "J2")
    )
    return (
        f"{law} law: the command is not finite ({got}) at the finite inputs {inputs}, with the nominal "
        f"model {model}: inputs or parameters beyond what the law's arithmetic can hold (allowed: values of "
        f"a robot's scale, for which the command is finite)"
    )


def _sat(v, vmax):
    return vmax if v > vmax else (-vmax if v < -vmax else v)


# -- PDC -----------------------------------------------------------------------------------------


class PdcGains(NamedTuple):
    """One PDC design: the premise bounds [N/m] and the four extended gains (rule order of
    :mod:`biglide.ts_model`), each ``Fbar_i`` a 2x6 matrix as a tuple of two 6-tuples over
    ``xbar = (q1, q2, dq1, dq2, xi1, xi2)``; sign: ``u = -sum h_i Fbar_i xbar``."""

    omega: float
    lo1: float
    hi1: float
    lo2: float
    hi2: float
    F: tuple  # 4 x (2 x 6)

    @classmethod
    def from_dict(cls, d: dict) -> PdcGains:
        """From one entry of the gains JSON (see :mod:`biglide.pdc_design`)."""
        lb = d["lambda_bounds"]
        F = tuple(tuple(tuple(float(v) for v in row) for row in rule["F"]) for rule in d["rules"])
        if len(F) != 4 or any(len(Fi) != 2 or any(len(row) != 6 for row in Fi) for Fi in F):
            raise ControllerError("PDC gains: expected 4 rules of 2x6 gains")
        return cls(
            float(d["omega"]),
            float(lb["lo1"]),
            float(lb["hi1"]),
            float(lb["lo2"]),
            float(lb["hi2"]),
            F,
        )


class PdcOutput(NamedTuple):
    Gamma1: float
    Gamma2: float
    lambda1_hat: float  # leg force a*lambda [N]
    lambda2_hat: float
    h1: float
    h2: float
    h3: float
    h4: float
    premise_violation: bool
    saturated1: bool
    saturated2: bool
    xi1: float  # the integral state used (after a bumpless start, if any)
    xi2: float
    e1: float  # q_ref - q
    e2: float
    dG1: float  # d Gamma / dt from the integrator, per axis (for anti-windup)
    dG2: float


class PdcCommand(NamedTuple):
    """:meth:`PdcController.command`: the law's result as the paper's vectors."""

    Gamma: object
    """ndarray, shape (2,): the saturated command [N]"""
    lambda_hat: object
    """ndarray, shape (2,): the premises, the legs' axial forces a*lambda_hat [N] (eq. 17)"""
    h: object
    """ndarray, shape (4,): the rules' memberships [1] (sum 1)"""
    output: PdcOutput
    """the scalar result, for :meth:`PdcController.commit`"""


#: ``tuple.__new__(Output, values)``: a named tuple without its Python-level ``__new__`` (the
#: same object, a fifth of the cost: the law runs twice per communication step)
_new = tuple.__new__


class PdcController:
    """TS-PDC controller with integral action (eqs. 26-30), premises from eq. 17.

    Parameters
    ----------
    gains : PdcGains
        The four rules' gains Fbar_i and the premise bounds.
    params : Parameters, optional
        The controller's model (its ``nominal()`` is used: no payload knowledge).
    mode : str, optional
        ``"tracking"`` or ``"paper"``.
    Gamma_max : float, optional
        Force saturation [N]; default ``params.Gamma_max``.

    Raises
    ------
    ControllerError
        An unknown mode, a saturation not positive and finite, premise bounds with lo >= hi.
    """

    # compiled (cosim/fmucompile.py), an extension type whose attributes are C fields (control.pxd)

    def __init__(
        self,
        gains: PdcGains,
        params: Parameters = NOMINAL,
        mode: str = "tracking",
        Gamma_max: float | None = None,
    ):
        if mode not in MODES:
            raise ControllerError(f"PDC mode={mode!r}: allowed: {', '.join(MODES)}")
        self.gains = gains
        self.mode = mode
        self.params = params.nominal()
        self.body = nominal_body(self.params)
        self.a = self.params.a
        self.Gamma_max = float(self.params.Gamma_max if Gamma_max is None else Gamma_max)
        if not (self.Gamma_max > 0 and math.isfinite(self.Gamma_max)):
            raise ControllerError(f"Gamma_max={Gamma_max!r} N: allowed: > 0 and finite")
        g = gains
        if not (g.hi1 > g.lo1 and g.hi2 > g.lo2):
            raise ControllerError("PDC gains: premise bounds must satisfy lo < hi")
        # the four Fbar_i flat, rule i at [12 i, 12 i + 12): doubles, so that the compiled law
        # multiplies C numbers (a tuple's items are Python floats to unbox)
        self._F = array("d", [v for Fi in g.F for row in Fi for v in row])
        self.reset()

    def reset(self) -> None:
        """Back to the initial state: integral states, time and premise violations zero."""
        self.xi1 = 0.0
        self.xi2 = 0.0
        self.started = self.mode != "paper"
        self.violations = 0  # number of committed steps with a premise outside its bounds
        self.t = 0.0

    def get_state(self) -> tuple:
        """The state ``(t [s], xi1, xi2 [m*s], started, violations)``, for :meth:`set_state`.

        Returns
        -------
        tuple
        """
        return (self.t, self.xi1, self.xi2, bool(self.started), int(self.violations))

    def set_state(self, state) -> None:
        """Restore a state from :meth:`get_state`.

        Parameters
        ----------
        state : tuple
            ``(t, xi1, xi2, started, violations)``.
        """
        t, xi1, xi2, started, violations = state
        self.t, self.xi1, self.xi2 = float(t), float(xi1), float(xi2)
        self.started, self.violations = bool(started), int(violations)

    def compute(
        self,
        q1,
        q2,
        dq1,
        dq2,
        q1_ref,
        q2_ref,
        dq1_ref,
        dq2_ref,
        ddq1_ref,
        ddq2_ref,
        Gamma1_prev,
        Gamma2_prev,
    ) -> PdcOutput:
        """The command at the start of a step (eqs. 26-30); :meth:`commit` then advances.

        Parameters
        ----------
        q1, q2, dq1, dq2 : float
            Measured slider positions [m] and velocities [m/s].
        q1_ref, q2_ref, dq1_ref, dq2_ref, ddq1_ref, ddq2_ref : float
            The reference in joint space [m, m/s, m/s^2].
        Gamma1_prev, Gamma2_prev : float
            The applied forces of the previous communication step [N] (epsilon_t old): the
            premises lambda_hat are computed from them (eq. 17).

        Returns
        -------
        PdcOutput
            ``Gamma1, Gamma2`` the saturated command [N]; ``lambda1_hat, lambda2_hat`` the
            legs' axial forces a*lambda [N]; ``h1 .. h4`` the memberships [1] (sum 1);
            ``premise_violation`` a premise outside its bounds; ``saturated1/2`` the command
            hit Gamma_max; ``xi1, xi2`` the integral states used [m s]; ``e1, e2`` = q_ref - q
            [m]; ``dG1, dG2`` the integrator's d Gamma/dt [N/s] (for anti-windup).

        Raises
        ------
        ControllerError
            If an input is not finite (the message names it).
        """
        _check_inputs(
            (
                q1,
                q2,
                dq1,
                dq2,
                q1_ref,
                q2_ref,
                dq1_ref,
                dq2_ref,
                ddq1_ref,
                ddq2_ref,
                Gamma1_prev,
                Gamma2_prev,
            ),
            _PDC_NAMES,
        )
        return self._law(
            q1,
            q2,
            dq1,
            dq2,
            q1_ref,
            q2_ref,
            dq1_ref,
            dq2_ref,
            ddq1_ref,
            ddq2_ref,
            Gamma1_prev,
            Gamma2_prev,
        )

    def _law(
        self,
        q1,
        q2,
        dq1,
        dq2,
        q1_ref,
        q2_ref,
        dq1_ref,
        dq2_ref,
        ddq1_ref,
        ddq2_ref,
        Gamma1_prev,
        Gamma2_prev,
    ):
        """:meth:`compute` on checked inputs."""
        l1, l2 = internal_forces(self.body, q1, q2, dq1, dq2, Gamma1_prev, Gamma2_prev)
        g = self.gains
        h1, h2, h3, h4, viol = memberships(l1, l2, g.lo1, g.hi1, g.lo2, g.hi2)
        # Fbar(h) = sum h_i Fbar_i, unrolled (rows f1*, f2* over (q1, q2, dq1, dq2, xi1, xi2))
        F = self._F
        f10 = h1 * F[0] + h2 * F[12] + h3 * F[24] + h4 * F[36]
        f20 = h1 * F[6] + h2 * F[18] + h3 * F[30] + h4 * F[42]
        f11 = h1 * F[1] + h2 * F[13] + h3 * F[25] + h4 * F[37]
        f21 = h1 * F[7] + h2 * F[19] + h3 * F[31] + h4 * F[43]
        f12 = h1 * F[2] + h2 * F[14] + h3 * F[26] + h4 * F[38]
        f22 = h1 * F[8] + h2 * F[20] + h3 * F[32] + h4 * F[44]
        f13 = h1 * F[3] + h2 * F[15] + h3 * F[27] + h4 * F[39]
        f23 = h1 * F[9] + h2 * F[21] + h3 * F[33] + h4 * F[45]
        f14 = h1 * F[4] + h2 * F[16] + h3 * F[28] + h4 * F[40]
        f24 = h1 * F[10] + h2 * F[22] + h3 * F[34] + h4 * F[46]
        f15 = h1 * F[5] + h2 * F[17] + h3 * F[29] + h4 * F[41]
        f25 = h1 * F[11] + h2 * F[23] + h3 * F[35] + h4 * F[47]
        if self.mode == "tracking":
            x0, x1, x2, x3 = q1 - q1_ref, q2 - q2_ref, dq1 - dq1_ref, dq2 - dq2_ref
            ff1, ff2 = inverse_dynamics(
                self.body, q1_ref, q2_ref, dq1_ref, dq2_ref, ddq1_ref, ddq2_ref
            )
        else:
            x0, x1, x2, x3 = q1, q2, dq1, dq2
            ff1 = ff2 = 0.0
        xi1, xi2 = self.xi1, self.xi2
        if not self.started:
            # bumpless start: L(h) xi = -(Gamma_hold + F(h) x)  (0.0 + ...: the sum() it was)
            G01, G02 = holding_forces(self.body, q1, q2)
            r1 = -(G01 + (0.0 + f10 * x0 + f11 * x1 + f12 * x2 + f13 * x3))
            r2 = -(G02 + (0.0 + f20 * x0 + f21 * x1 + f22 * x2 + f23 * x3))
            L11, L12, L21, L22 = f14, f15, f24, f25
            det = L11 * L22 - L12 * L21
            xi1 = (L22 * r1 - L12 * r2) / det
            xi2 = (L11 * r2 - L21 * r1) / det
        u1 = ff1 - (f10 * x0 + f11 * x1 + f12 * x2 + f13 * x3 + f14 * xi1 + f15 * xi2)
        u2 = ff2 - (f20 * x0 + f21 * x1 + f22 * x2 + f23 * x3 + f24 * xi1 + f25 * xi2)
        if (u1 - u1) + (u2 - u2) + (l1 - l1) + (l2 - l2) != 0.0:  # NaN or inf from finite inputs
            raise ControllerError(
                _not_finite(
                    "PDC",
                    {
                        "Gamma1 (unsaturated)": u1,
                        "Gamma2 (unsaturated)": u2,
                        "lambda1_hat": self.a * l1,
                        "lambda2_hat": self.a * l2,
                    },
                    _PDC_NAMES,
                    (
                        q1,
                        q2,
                        dq1,
                        dq2,
                        q1_ref,
                        q2_ref,
                        dq1_ref,
                        dq2_ref,
                        ddq1_ref,
                        ddq2_ref,
                        Gamma1_prev,
                        Gamma2_prev,
                    ),
                    self.body,
                )
            )
        e1, e2 = q1_ref - q1, q2_ref - q2
        Gm = self.Gamma_max
        G1, G2 = _sat(u1, Gm), _sat(u2, Gm)
        a = self.a
        return _new(
            PdcOutput,
            (
                G1,
                G2,
                a * l1,
                a * l2,
                h1,
                h2,
                h3,
                h4,
                viol,
                G1 != u1,
                G2 != u2,
                xi1,
                xi2,
                e1,
                e2,
                -(f14 * e1 + f15 * e2),
                -(f24 * e1 + f25 * e2),
            ),
        )

    def command(self, q, dq, q_ref, dq_ref, ddq_ref, Gamma_prev) -> PdcCommand:
        """:meth:`compute` on the paper's vectors.

        Parameters
        ----------
        q, dq : array_like, shape (2,)
            Measured slider positions [m] and velocities [m/s].
        q_ref, dq_ref, ddq_ref : array_like, shape (2,)
            The reference in joint space [m, m/s, m/s^2].
        Gamma_prev : array_like, shape (2,)
            The applied forces of the previous communication step [N] (eq. 17's premises).

        Returns
        -------
        PdcCommand
            ``Gamma`` (2,) [N], ``lambda_hat`` (2,) [N], ``h`` (4,) [1], and ``output`` the
            :class:`PdcOutput` to pass to :meth:`commit`.

        Raises
        ------
        ValueError
            If an argument is not a 2-vector (the message names it).
        ControllerError
            If an input is not finite.
        """
        import numpy as np

        out = self.compute(
            *_vector("q", q, "m").tolist(),
            *_vector("dq", dq, "m/s").tolist(),
            *_vector("q_ref", q_ref, "m").tolist(),
            *_vector("dq_ref", dq_ref, "m/s").tolist(),
            *_vector("ddq_ref", ddq_ref, "m/s^2").tolist(),
            *_vector("Gamma_prev", Gamma_prev, "N").tolist(),
        )
        return PdcCommand(
            np.array((out.Gamma1, out.Gamma2)),
            np.array((out.lambda1_hat, out.lambda2_hat)),
            np.array((out.h1, out.h2, out.h3, out.h4)),
            out,
        )

    def premise_bounds(self) -> tuple:
        """The premise bounds as leg forces a*lambda [N]: (lambda1 low, high, lambda2 low, high).

        Returns
        -------
        tuple of float
            (lo1, hi1, lo2, hi2) times a [N].
        """
        a, g = self.a, self.gains
        return (a * g.lo1, a * g.hi1, a * g.lo2, a * g.hi2)

    def commit(self, h: float, out: PdcOutput) -> None:
        """Advance the integrators by h [s] from the step-start output ``out``.

        Parameters
        ----------
        h : float
            The step [s].
        out : PdcOutput
            The output of :meth:`compute` at the step's start.
        """
        d1, d2 = out.e1, out.e2
        # conditional integration: freeze an axis' integration if it pushes a saturated command out
        if (out.saturated1 and out.dG1 * out.Gamma1 > 0) or (
            out.saturated2 and out.dG2 * out.Gamma2 > 0
        ):
            # the integrator couples the axes (L is a full 2x2): freeze it as a whole
            d1 = d2 = 0.0
        self.xi1 = out.xi1 + h * d1
        self.xi2 = out.xi2 + h * d2
        self.started = True
        if out.premise_violation:
            self.violations += 1
        self.t += h


# -- CTC -----------------------------------------------------------------------------------------


def ctc_gains(omega: float):
    """(Kp, Kd, Ki) of the PID action placing a real triple pole at -omega:
    s^3 + Kd s^2 + Kp s + Ki = (s + omega)^3.

    Parameters
    ----------
    omega : float
        The closed-loop pole [rad/s], > 0 and finite.

    Returns
    -------
    tuple of float
        (Kp [1/s^2], Kd [1/s], Ki [1/s^3]).

    Raises
    ------
    ControllerError
        omega not positive and finite, or gains that overflow.
    """
    if not (omega > 0 and math.isfinite(omega)):
        raise ControllerError(f"omega={omega!r} rad/s: allowed: > 0 and finite")
    Ki = omega * omega * omega
    if not math.isfinite(Ki):  # the gains overflow: every command would be inf or NaN
        raise ControllerError(
            f"omega={omega!r} rad/s: the PID gains overflow (Ki = omega^3 = "
            f"{Ki!r}); allowed: 0 < omega <= 5e102 rad/s"
        )
    return 3.0 * omega * omega, 3.0 * omega, Ki


class CtcOutput(NamedTuple):
    Gamma1: float
    Gamma2: float
    saturated1: bool
    saturated2: bool
    e1: float
    e2: float
    dG1: float
    dG2: float


class CtcCommand(NamedTuple):
    """:meth:`CtcController.command`: the law's result as the paper's vectors."""

    Gamma: object
    """ndarray, shape (2,): the saturated command [N]"""
    output: CtcOutput
    """the scalar result, for :meth:`CtcController.commit`"""


class CtcController:
    """Computed torque control on the nominal model (no payload knowledge), PID action:

    ``Gamma = M(q) v + n(q, qdot)`` (:func:`biglide.dynamics.inverse_dynamics`) with
    ``v = ddq_ref + Kd (dq_ref - dq) + Kp (q_ref - q) + Ki z``, ``z_dot = q_ref - q``; the error
    dynamics of the nominal rigid model are ``(s + omega)^3 e = 0`` per axis.

    Parameters
    ----------
    omega : float
        The closed-loop pole [rad/s] (:func:`ctc_gains`).
    params : Parameters, optional
        The controller's model (its ``nominal()`` is used: no payload knowledge).
    Gamma_max : float, optional
        Force saturation [N]; default ``params.Gamma_max``.
    gains : tuple of float, optional
        The gains per axis ``(Kp1, Kd1, Ki1, Kp2, Kd2, Ki2)`` [1/s^2, 1/s, 1/s^3] instead of
        those of ``omega`` (each finite and >= 0).

    Raises
    ------
    ControllerError
        omega, the saturation or a gain not positive (a gain: not >= 0) and finite.
    """

    # compiled, an extension type whose attributes are C fields (control.pxd)

    def __init__(
        self,
        omega: float,
        params: Parameters = NOMINAL,
        Gamma_max: float | None = None,
        gains: tuple | None = None,
    ):
        self.omega = float(omega)
        self.Kp, self.Kd, self.Ki = ctc_gains(self.omega)
        # axis 2's gains: the same pole placement unless given per axis
        self.Kp2, self.Kd2, self.Ki2 = self.Kp, self.Kd, self.Ki
        if gains is not None:
            given = tuple(float(g) for g in gains)
            names = ("Kp[1]", "Kd[1]", "Ki[1]", "Kp[2]", "Kd[2]", "Ki[2]")
            if len(given) != 6:
                raise ControllerError(f"CTC gains: expected 6 values {names}, got {len(given)}")
            for name, g in zip(names, given):
                if not (math.isfinite(g) and g >= 0):
                    raise ControllerError(f"CTC gain {name}={g!r}: allowed: finite and >= 0")
            self.Kp, self.Kd, self.Ki, self.Kp2, self.Kd2, self.Ki2 = given
        self.params = params.nominal()
        self.body = nominal_body(self.params)
        self.Gamma_max = float(self.params.Gamma_max if Gamma_max is None else Gamma_max)
        if not (self.Gamma_max > 0 and math.isfinite(self.Gamma_max)):
            raise ControllerError(f"Gamma_max={Gamma_max!r} N: allowed: > 0 and finite")
        self.reset()

    def reset(self) -> None:
        """Back to the initial state: integral states and time zero."""
        self.z1 = 0.0
        self.z2 = 0.0
        self.t = 0.0

    def get_state(self) -> tuple:
        """The state ``(t [s], z1, z2 [m*s])``, for :meth:`set_state`.

        Returns
        -------
        tuple
        """
        return (self.t, self.z1, self.z2)

    def set_state(self, state) -> None:
        """Restore a state from :meth:`get_state`.

        Parameters
        ----------
        state : tuple
            ``(t, z1, z2)``.
        """
        self.t, self.z1, self.z2 = (float(v) for v in state)

    def compute(
        self, q1, q2, dq1, dq2, q1_ref, q2_ref, dq1_ref, dq2_ref, ddq1_ref, ddq2_ref
    ) -> CtcOutput:
        """The command at the start of a step; :meth:`commit` then advances the integrator.

        Parameters
        ----------
        q1, q2, dq1, dq2 : float
            Measured slider positions [m] and velocities [m/s].
        q1_ref, q2_ref, dq1_ref, dq2_ref, ddq1_ref, ddq2_ref : float
            The reference in joint space [m, m/s, m/s^2].

        Returns
        -------
        CtcOutput
            ``Gamma1, Gamma2`` the saturated command [N]; ``saturated1/2`` the command hit
            Gamma_max; ``e1, e2`` = q_ref - q [m]; ``dG1, dG2`` the integrator's
            d Gamma/dt [N/s] (for anti-windup).

        Raises
        ------
        ControllerError
            If an input is not finite (the message names it).
        """
        _check_inputs(
            (q1, q2, dq1, dq2, q1_ref, q2_ref, dq1_ref, dq2_ref, ddq1_ref, ddq2_ref), _NAMES
        )
        return self._law(q1, q2, dq1, dq2, q1_ref, q2_ref, dq1_ref, dq2_ref, ddq1_ref, ddq2_ref)

    def _law(self, q1, q2, dq1, dq2, q1_ref, q2_ref, dq1_ref, dq2_ref, ddq1_ref, ddq2_ref):
        """:meth:`compute` on checked inputs."""
        Kp, Kd, Ki = self.Kp, self.Kd, self.Ki
        Kp2, Kd2, Ki2 = self.Kp2, self.Kd2, self.Ki2
        e1, e2 = q1_ref - q1, q2_ref - q2
        v1 = ddq1_ref + Kd * (dq1_ref - dq1) + Kp * e1 + Ki * self.z1
        v2 = ddq2_ref + Kd2 * (dq2_ref - dq2) + Kp2 * e2 + Ki2 * self.z2
        u1, u2 = inverse_dynamics(self.body, q1, q2, dq1, dq2, v1, v2)
        # integrator's contribution to dGamma/dt: M(q) Ki e (M = the acceleration-linear part)
        m1, m2 = inverse_dynamics(self.body, q1, q2, dq1, dq2, v1 + Ki * e1, v2 + Ki2 * e2)
        if (u1 - u1) + (u2 - u2) + (m1 - m1) + (m2 - m2) != 0.0:  # NaN or inf from finite inputs
            raise ControllerError(
                _not_finite(
                    "CTC",
                    {"Gamma1 (unsaturated)": u1, "Gamma2 (unsaturated)": u2},
                    _NAMES,
                    (q1, q2, dq1, dq2, q1_ref, q2_ref, dq1_ref, dq2_ref, ddq1_ref, ddq2_ref),
                    self.body,
                )
            )
        Gm = self.Gamma_max
        G1, G2 = _sat(u1, Gm), _sat(u2, Gm)
        return _new(CtcOutput, (G1, G2, G1 != u1, G2 != u2, e1, e2, m1 - u1, m2 - u2))

    def command(self, q, dq, q_ref, dq_ref, ddq_ref) -> CtcCommand:
        """:meth:`compute` on the paper's vectors.

        Parameters
        ----------
        q, dq : array_like, shape (2,)
            Measured slider positions [m] and velocities [m/s].
        q_ref, dq_ref, ddq_ref : array_like, shape (2,)
            The reference in joint space [m, m/s, m/s^2].

        Returns
        -------
        CtcCommand
            ``Gamma`` (2,) [N], and ``output`` the :class:`CtcOutput` to pass to :meth:`commit`.

        Raises
        ------
        ValueError
            If an argument is not a 2-vector (the message names it).
        ControllerError
            If an input is not finite.
        """
        import numpy as np

        out = self.compute(
            *_vector("q", q, "m").tolist(),
            *_vector("dq", dq, "m/s").tolist(),
            *_vector("q_ref", q_ref, "m").tolist(),
            *_vector("dq_ref", dq_ref, "m/s").tolist(),
            *_vector("ddq_ref", ddq_ref, "m/s^2").tolist(),
        )
        return CtcCommand(np.array((out.Gamma1, out.Gamma2)), out)

    def commit(self, h: float, out: CtcOutput) -> None:
        """Advance the integral states by one step of ``h`` [s] with the output ``out`` of
        :meth:`compute` (anti-windup: no integration while a saturated force pushes further).

        Parameters
        ----------
        h : float
            The step [s].
        out : CtcOutput
            The output of :meth:`compute` at the step's start.
        """
        d1, d2 = out.e1, out.e2
        if (out.saturated1 and out.dG1 * out.Gamma1 > 0) or (
            out.saturated2 and out.dG2 * out.Gamma2 > 0
        ):
            d1 = d2 = 0.0
        self.z1 += h * d1
        self.z2 += h * d2
        self.t += h


# -- in-process closed loop --------------------------------------------------------------------------


class ClosedLoopResult(NamedTuple):
    t: list
    radial_error: list  # m, |X - centre| - radius
    Gamma1: list
    Gamma2: list
    memberships: list  # PDC only: (h1, h2, h3, h4) per step
    premise_violations: int
    max_radial_error: float
    IAE: float  # m s, radial
    ISV: float  # N^2 s


def closed_loop(
    controller,
    params: Parameters | None = None,
    trajectory=None,
    h: float = 1e-3,
    t_end: float | None = None,
    plant=None,
) -> ClosedLoopResult:
    """Run controller + :class:`biglide.plant.AugmentedPlant` + trajectory in-process.

    Gauss-Seidel order per step of ``h`` [s]: trajectory(t) -> controller (plant outputs at t,
    ``Gamma_prev`` = the plant's applied force of the previous step) -> plant.step -> commit.
    The plant starts at rest at the trajectory's initial point. Metrics are sampled at the
    communication points (IAE and ISV by the rectangle rule).

    Parameters
    ----------
    controller : PdcController or CtcController
        The controller (its state is advanced).
    params : Parameters, optional
        The plant's parameters; default the nominal ones.
    trajectory : CircleTrajectory, optional
        The reference; default the paper's circle.
    h : float, optional
        Communication step [s].
    t_end : float, optional
        End time [s]; default the trajectory's.
    plant : AugmentedPlant, optional
        The plant; default at rest at the trajectory's start.

    Returns
    -------
    ClosedLoopResult
    """
    from .plant import AugmentedPlant
    from .trajectory import CircleTrajectory

    params = params or NOMINAL
    trajectory = trajectory or CircleTrajectory(a=params.a)
    t_end = trajectory.t_end if t_end is None else t_end
    p0 = trajectory.evaluate(0.0)
    plant = plant or AugmentedPlant(params, p0.x_ref, p0.y_ref)
    is_pdc = isinstance(controller, PdcController)
    n = int(round(t_end / h))
    ts, er, g1s, g2s, hs = [], [], [], [], []
    iae = isv = 0.0
    for k in range(n + 1):
        t = k * h
        r = trajectory.evaluate(t)
        err = math.hypot(plant.x - trajectory.xc, plant.y - trajectory.yc) - trajectory.radius
        args = (
            plant.q1,
            plant.q2,
            plant.dq1,
            plant.dq2,
            r.q1_ref,
            r.q2_ref,
            r.dq1_ref,
            r.dq2_ref,
            r.ddq1_ref,
            r.ddq2_ref,
        )
        out = (
            controller.compute(*args, plant.Gamma1_applied, plant.Gamma2_applied)
            if is_pdc
            else controller.compute(*args)
        )
        ts.append(t)
        er.append(err)
        g1s.append(out.Gamma1)
        g2s.append(out.Gamma2)
        if is_pdc:
            hs.append((out.h1, out.h2, out.h3, out.h4))
        if k == n:
            break
        iae += abs(err) * h
        isv += (out.Gamma1**2 + out.Gamma2**2) * h
        plant.step(h, out.Gamma1, out.Gamma2)
        controller.commit(h, out)
    viol = controller.violations if is_pdc else 0
    return ClosedLoopResult(ts, er, g1s, g2s, hs, viol, max(abs(e) for e in er), iae, isv)
