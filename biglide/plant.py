"""The augmented plant of Appendix 2, and its stepping with located stick/slip events.

State (SI): link-side slider positions/velocities ``q1, q2, dq1, dq2`` [m, m/s], actuator-side
``qa1, qa2, dqa1, dqa2`` [m, m/s], and per actuator a friction mode: stuck (velocity held at
exactly zero) or slipping in direction +1/-1.

* Actuators (eq. 31): ``m_a qa_ddot = Gamma_applied - b qa_dot - Gamma_t - Gamma_f``.
* Transmission (eq. 32): ``Gamma_t = k_t (qa - q) + b_t (qa_dot - q_dot)``.
* Stribeck friction (eq. 33): slipping, ``Gamma_f = s [Gamma_fc + (Gamma_fs - Gamma_fc)
  exp(-(v/v_s)^2)]``; stuck, ``Gamma_f = Gamma_applied - Gamma_t`` while that stays within
  Gamma_fs. The sign ``s`` is the mode's, not sign(v): a velocity reaching zero is an event,
  located in the step, where the actuator sticks (``|Gamma - Gamma_t|`` <= Gamma_fs) or reverses.
  Break-away (``|Gamma - Gamma_t|`` crossing Gamma_fs while stuck) is located the same way.
* Linkage and effector (eq. 34): the rigid Biglide driven by Gamma_t, with link-side slider
  masses m_Li, the payload delta_m added to the end effector's inertia *and* weight (the print
  puts it in the gravity term only; a carried mass is accelerated too), and no viscous term (it
  acts on the actuator, eq. 31).
* Saturation: ``Gamma_applied = clip(Gamma, -Gamma_max, Gamma_max)``.

Integration: classical RK4 on equal sub-steps no longer than :attr:`AugmentedPlant.h_max`
(chosen from the transmission's frequency), with friction events located by bisection to
:data:`EVENT_TOL` seconds. Everything on plain floats: the 2x2 algebra of the linkage costs a few
microseconds this way, about ten times less than with numpy.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import NamedTuple

try:
    import cython
except ImportError:  # no Cython: the declarations below are no-ops (biglide.cython_shim)
    from . import cython_shim as cython
if cython.compiled:  # C's exp (the libm function Python's math.exp calls, without the call)
    from cython.cimports.libc.math import exp
else:
    from math import exp

from .dynamics import (
    RigidBody,
    energy as rigid_energy,
    holding_forces,
    joint_accelerations,
    joint_mass_matrix,
    leg_forces,
    linkage_body,
)
from .kinematics import (
    WORKSPACE_Q1,
    WORKSPACE_Q2,
    KinematicsError,
    forward_kinematics,
    inverse_kinematics,
    singularity_distance,
)
from .parameters import Parameters

__all__ = [
    "AugmentedPlant",
    "PlantState",
    "FrictionMode",
    "PlantError",
    "InputError",
    "WorkspaceError",
    "StepRejected",
    "STUCK",
    "EVENT_TOL",
    "STROKE_MARGIN",
    "MIN_SINGULARITY_DISTANCE",
    "MAX_SUBSTEPS_PER_STEP",
    "OUTPUT_NAMES",
    "linearised_eigenvalues",
]


class FrictionMode(IntEnum):
    """An actuator's friction mode (eq. 33): stuck, or slipping forwards or backwards. The
    sign of the Coulomb and Stribeck force is the mode's, not sign(v)."""

    BACKWARD = -1
    STUCK = 0
    FORWARD = 1


STUCK = FrictionMode.STUCK
# The integrator works on plain ints (a comparison with an IntEnum member costs more, and
# _rhs makes eight per sub-step); :meth:`AugmentedPlant._set` names them for the attributes.
_STUCK = 0
_MODES = (FrictionMode.BACKWARD, FrictionMode.STUCK, FrictionMode.FORWARD)  # by mode + 1


class PlantState(NamedTuple):
    """The plant's complete state (:meth:`AugmentedPlant.get_state`): everything the next step
    depends on. SI units."""

    t: float
    """[s]"""
    q1: float
    """link-side slider positions [m] and velocities [m/s]"""
    q2: float
    dq1: float
    dq2: float
    qa1: float
    """actuator-side positions [m] and velocities [m/s]"""
    qa2: float
    dqa1: float
    dqa2: float
    mode1: int
    """friction modes (:class:`FrictionMode` values)"""
    mode2: int
    W_in: float
    """work of the applied forces since t = 0 [J]"""
    E_diss: float
    """energy dissipated since t = 0 [J]"""
    Gamma1_applied: float
    """forces applied over the last step [N]"""
    Gamma2_applied: float


#: Friction events are located to this many seconds.
EVENT_TOL = 1e-10
#: The rails' stroke: the paper's workspace box widened by this much on each side [m].
STROKE_MARGIN = 0.010
#: Closest allowed approach to a singularity, in end-effector height [m].
MIN_SINGULARITY_DISTANCE = 0.002
#: More friction events than this inside one sub-step means chattering: the step is rejected.
MAX_EVENTS_PER_SUBSTEP = 16
#: Bounded work: a step that would need more RK4 sub-steps than this (100 s at the default 1 ms
#: sub-step) is rejected at once, before any work (StepRejected: fmi2Discard, a smaller step
#: may succeed).
MAX_SUBSTEPS_PER_STEP = 100_000


#: The smallest RK4 sub-step the plant accepts [s]: 1e6 sub-steps per 1 ms communication step.
#: A stiffer transmission is refused at construction instead of rejecting every step.
MIN_SUBSTEP = 1e-9


class PlantError(Exception):
    """A step that cannot be taken. ``time`` [s], ``cause`` (text), ``state`` (text summary)."""

    def __init__(self, time: float, cause: str, state: str):
        """The error of a step at ``time``.

        Parameters
        ----------
        time : float
            Time the step started from [s].
        cause : str
            What went wrong.
        state : str
            The plant's state, summarised as text.
        """
        super().__init__(f"t={time:.9g} s: {cause} (state: {state})")
        self.time = time
        self.cause = cause
        self.state = state


class InputError(PlantError):
    """A non-finite input force."""


class WorkspaceError(PlantError):
    """The robot left the rails' stroke, or reached a singularity."""


class StepRejected(PlantError):
    """The integrator could not take the step; a smaller communication step may succeed."""


def _summary(s, q1, q2) -> str:
    if s is None:
        return f"q=({q1:.6g}, {q2:.6g}) m, at rest"
    return (
        "q=({:.6g}, {:.6g}) m, dq=({:.6g}, {:.6g}) m/s, qa=({:.6g}, {:.6g}) m, "
        "dqa=({:.6g}, {:.6g}) m/s"
    ).format(*s)


#: The plant FMU's Real outputs, in the order of :meth:`AugmentedPlant.outputs`.
OUTPUT_NAMES = (
    "Gamma1_applied",
    "Gamma2_applied",
    "q1",
    "q2",
    "dq1",
    "dq2",
    "qa1",
    "qa2",
    "dqa1",
    "dqa2",
    "x",
    "y",
    "dx",
    "dy",
    "lambda1",
    "lambda2",
    "E_stored",
    "W_in",
    "E_diss",
)


def _all_finite(s):
    """All the (float) items of s are finite (x - x is 0 exactly for finite x, NaN otherwise):
    compiled, a C loop where ``all(math.isfinite(v) for v in s)`` was a generator."""
    for x in s:
        if not x - x == 0.0:
            return False
    return True


def _pair(v1: float, v2: float):
    import numpy as np

    return np.array((v1, v2))


def _saturate(G: float, Gmax: float) -> float:
    return Gmax if G > Gmax else (-Gmax if G < -Gmax else G)


class AugmentedPlant:
    """The Biglide augmented plant, at rest at (x0, y0) at t = 0.

    Attributes after construction and after each :meth:`step` (SI): ``t``, ``q1 q2 dq1 dq2``,
    ``qa1 qa2 dqa1 dqa2``, ``x y dx dy``, ``lambda1 lambda2`` (leg forces a*lambda [N], from the
    linkage's own dynamics), ``Gamma1_applied Gamma2_applied`` (of the last step), the friction
    modes ``mode1 mode2`` (:class:`FrictionMode`: 0 stuck, +1/-1 slipping), and the energy accounts ``W_in`` (work of
    the applied forces on the actuators) and ``E_diss`` (dissipated in b, b_t and friction) [J].
    The same as the paper's vectors (numpy arrays of shape (2,)): :attr:`q`, :attr:`dq`,
    :attr:`qa`, :attr:`dqa`, :attr:`X`, :attr:`dX`, :attr:`lambda_`, :attr:`Gamma_applied`. The
    parameters the integrator reads, under :class:`Parameters`' names: ``k_t b_t m_a b1 b2
    Gamma_fs Gamma_fc v_s Gamma_max``.

    Parameters
    ----------
    params : Parameters
        The plant's parameters (checked: the sub-step they need, m_i = m_a + m_Li).
    x0, y0 : float
        End-effector position X at rest at t = 0 [m], inside the workspace.
    """

    # Compiled (docs/performance.md, "Compiled models"), the class is an extension type whose
    # attributes are C fields, declared in plant.pxd beside this file.

    def __init__(self, params: Parameters, x0: float, y0: float):
        self.params = params
        self.body: RigidBody = linkage_body(params)
        p = params
        # the integrator's parameters as the extension type's C fields (plant.pxd): compiled,
        # reading one is a load, where p.k_t is an attribute look-up and an unboxing
        self.k_t, self.b_t, self.m_a = p.k_t, p.b_t, p.m_a
        self.b1, self.b2 = p.b1, p.b2
        self.Gamma_fs, self.Gamma_fc, self.v_s = p.Gamma_fs, p.Gamma_fc, p.v_s
        self.friction = p.Gamma_fs > 0.0
        self.Gamma_max = p.Gamma_max
        lo1, hi1 = WORKSPACE_Q1
        lo2, hi2 = WORKSPACE_Q2
        self.stroke = (
            (lo1 - STROKE_MARGIN, hi1 + STROKE_MARGIN),
            (lo2 - STROKE_MARGIN, hi2 + STROKE_MARGIN),
        )
        q1, q2 = inverse_kinematics(p.a, x0, y0)
        self._check_position(0.0, q1, q2, None)
        # Springs pre-loaded with the static load so that the linkage is in equilibrium.
        Gt1, Gt2 = holding_forces(self.body, q1, q2)
        self._check_preload(Gt1, Gt2)
        self.h_max = self._max_substep()
        self._set(
            0.0,
            (q1, q2, 0.0, 0.0, q1 + Gt1 / self.k_t, q2 + Gt2 / self.k_t, 0.0, 0.0),
            _STUCK,
            _STUCK,
            0.0,
            0.0,
            0.0,
            0.0,
        )

    # -- public API --------------------------------------------------------------------------
    def applied_forces(self, G1: float, G2: float):
        """The forces the actuators apply for commanded G [N]: saturated at +-Gamma_max.

        Parameters
        ----------
        G1, G2 : float
            Commanded forces Gamma [N].

        Returns
        -------
        tuple of float
            The applied forces [N].
        """
        return _saturate(G1, self.Gamma_max), _saturate(G2, self.Gamma_max)

    def step(self, h, G1, G2):
        """Advance by ``h`` with the commanded forces held (C types in plant.pxd).

        Parameters
        ----------
        h : float
            The communication step [s], > 0 and finite.
        G1, G2 : float
            The commanded forces [N], finite; applied saturated at +-Gamma_max.

        Raises
        ------
        InputError, WorkspaceError, StepRejected
            The step cannot be taken (:class:`PlantError`); the state is then unchanged.
        """
        t0 = self.t
        if not (math.isfinite(G1) and math.isfinite(G2)):
            raise InputError(t0, f"non-finite input force Gamma=({G1!r}, {G2!r}) N", self.summary())
        if not (h > 0.0 and math.isfinite(h)):
            raise StepRejected(
                t0, f"communication step h={h!r} s must be positive and finite", self.summary()
            )
        n_needed = h / self.h_max
        if n_needed > MAX_SUBSTEPS_PER_STEP:
            raise StepRejected(
                t0,
                f"communication step h={h!r} s needs {math.ceil(n_needed)} "
                f"sub-steps of at most {self.h_max!r} s; allowed at most "
                f"{MAX_SUBSTEPS_PER_STEP} (h <= "
                f"{MAX_SUBSTEPS_PER_STEP * self.h_max!r} s): take a smaller "
                f"step",
                self.summary(),
            )
        Ga1, Ga2 = self.applied_forces(G1, G2)
        n = max(1, math.ceil(n_needed - 1e-9))
        hs = h / n
        s = self._s
        m1, m2 = self._modes
        W, E = self.W_in, self.E_diss
        t = t0
        try:
            for i in range(n):
                s, m1, m2, W, E = self._substep(t, hs, s, m1, m2, W, E, Ga1, Ga2)
                t = t0 + (i + 1) * hs
                self._check_position(t, s[0], s[1], s)
        except (ZeroDivisionError, OverflowError, ValueError, KinematicsError) as exc:
            if isinstance(exc, PlantError):
                raise
            raise StepRejected(t, f"integration failed ({exc})", self.summary()) from None
        if not _all_finite(s):
            raise StepRejected(t, "integration produced a non-finite state", self.summary())
        self._set(t0 + h, s, m1, m2, W, E, Ga1, Ga2)

    def outputs(self, G1, G2):
        """The values of :data:`OUTPUT_NAMES` for the commanded forces G [N] (one call for the
        FMU's batch read of its Real outputs): the applied forces, the state, the energies.

        Parameters
        ----------
        G1, G2 : float
            Commanded forces Gamma [N] (the outputs give them saturated).

        Returns
        -------
        list of float
            One value per name of :data:`OUTPUT_NAMES`, in its order (SI units).
        """
        return [
            _saturate(G1, self.Gamma_max),
            _saturate(G2, self.Gamma_max),
            self.q1,
            self.q2,
            self.dq1,
            self.dq2,
            self.qa1,
            self.qa2,
            self.dqa1,
            self.dqa2,
            self.x,
            self.y,
            self.dx,
            self.dy,
            self.lambda1,
            self.lambda2,
            self._stored_energy(),
            self.W_in,
            self.E_diss,
        ]

    def get_state(self) -> PlantState:
        """The complete state: everything the next step depends on (a tuple of 15 numbers,
        JSON-able).

        Returns
        -------
        PlantState
        """
        # (_make: mypy cannot count the fields two unpacked tuples of unknown length fill)
        return PlantState._make(
            (
                self.t,
                *self._s,
                *self._modes,
                self.W_in,
                self.E_diss,
                self.Gamma1_applied,
                self.Gamma2_applied,
            )
        )

    def set_state(self, state) -> None:
        """Restore a state from :meth:`get_state` (or any sequence of its 15 values).

        Parameters
        ----------
        state : sequence of float
            The 15 values of a :class:`PlantState` (t, q, qdot, q_a, qdot_a, friction modes,
            W_in, E_diss, the applied forces).

        Raises
        ------
        ValueError
            Not 15 values, or a friction mode other than -1, 0, 1.
        """
        state = tuple(state)
        if len(state) != len(PlantState._fields):
            raise ValueError(f"plant state: expected 15 values, got {len(state)}")
        t = float(state[0])
        s = tuple(float(v) for v in state[1:9])
        m1, m2 = int(state[9]), int(state[10])
        if m1 not in (-1, 0, 1) or m2 not in (-1, 0, 1):
            raise ValueError(f"plant state: friction modes must be -1, 0 or 1, got {m1}, {m2}")
        self._set(
            t, s, m1, m2, float(state[11]), float(state[12]), float(state[13]), float(state[14])
        )

    def energy(self):
        """(stored, W_in, E_diss) [J]: kinetic + gravity + spring energy; work in; dissipated.

        With no friction, ``stored - stored(0) = W_in - E_diss`` up to the integration error.

        Returns
        -------
        tuple of float
            (stored, W_in, E_diss) [J].
        """
        return self._stored_energy(), self.W_in, self.E_diss

    def _stored_energy(self):
        T, V = rigid_energy(self.body, self.q1, self.q2, self.dq1, self.dq2)
        d1, d2 = self.qa1 - self.q1, self.qa2 - self.q2
        Ta = 0.5 * self.m_a * (self.dqa1 * self.dqa1 + self.dqa2 * self.dqa2)
        return T + V + Ta + 0.5 * self.k_t * (d1 * d1 + d2 * d2)

    # -- the state as the paper's vectors (numpy, imported on use: the FMU runs without it) ----
    @property
    def q(self):
        """ndarray, shape (2,): link-side slider positions ``(q1, q2)`` [m]."""
        return _pair(self.q1, self.q2)

    @property
    def dq(self):
        """ndarray, shape (2,): link-side slider velocities ``(dq1, dq2)`` [m/s]."""
        return _pair(self.dq1, self.dq2)

    @property
    def qa(self):
        """ndarray, shape (2,): actuator positions ``(qa1, qa2)`` [m]."""
        return _pair(self.qa1, self.qa2)

    @property
    def dqa(self):
        """ndarray, shape (2,): actuator velocities ``(dqa1, dqa2)`` [m/s]."""
        return _pair(self.dqa1, self.dqa2)

    @property
    def X(self):
        """ndarray, shape (2,): end-effector position ``(x, y)`` [m]."""
        return _pair(self.x, self.y)

    @property
    def dX(self):
        """ndarray, shape (2,): end-effector velocity ``(dx, dy)`` [m/s]."""
        return _pair(self.dx, self.dy)

    @property
    def lambda_(self):
        """ndarray, shape (2,): the legs' axial forces ``a * lambda`` [N] (compression
        positive; the multipliers lambda of eq. 14 are in N/m), ``(lambda1, lambda2)``."""
        return _pair(self.lambda1, self.lambda2)

    @property
    def Gamma_applied(self):
        """ndarray, shape (2,): the forces applied over the last step [N], saturated."""
        return _pair(self.Gamma1_applied, self.Gamma2_applied)

    def summary(self) -> str:
        """One line with the positions, velocities and contact modes, for messages.

        Returns
        -------
        str
        """
        return (
            f"q=({self.q1:.6g}, {self.q2:.6g}) m, dq=({self.dq1:.6g}, {self.dq2:.6g}) m/s, "
            f"qa=({self.qa1:.6g}, {self.qa2:.6g}) m, dqa=({self.dqa1:.6g}, {self.dqa2:.6g}) m/s, "
            f"modes=({self.mode1}, {self.mode2})"
        )

    # -- internals ---------------------------------------------------------------------------
    def _check_preload(self, Gt1: float, Gt2: float) -> None:
        """The transmission's static deflection under the holding force must stay within a rail's
        stroke: a softer spring would start the actuators metres (or 1e299 m) away."""
        for i, Gt in enumerate((Gt1, Gt2)):
            lo, hi = self.stroke[i]
            if abs(Gt) > self.k_t * (hi - lo):
                raise ValueError(
                    f"parameter k_t={self.k_t!r} N/m: the transmission's static deflection under actuator "
                    f"{i + 1}'s holding force {Gt:.6g} N at the start is {abs(Gt) / self.k_t:.6g} m, more than "
                    f"the rail's stroke {hi - lo:.6g} m; allowed: k_t >= {abs(Gt) / (hi - lo):.6g} N/m here"
                )

    def _max_substep(self) -> float:
        """Sub-step bound from the fastest transmission mode: h * omega_max <= 1.25.

        With the default parameters that admits 1 ms sub-steps (omega_max = 1044 rad/s, a bound:
        the fastest mode is 277 rad/s), where RK4 keeps the position error below 1e-9 m over
        0.3 s of a forced motion (docs/model.md, "Integration"); RK4's stability limit is
        h * omega = 2.8.

        omega_max^2 <= k_t (1/m_a + 1/mu), mu the smallest eigenvalue of the linkage's
        joint-space inertia over the stroke (bounded below by its value at the extreme corners).
        """
        mu = math.inf
        for q1 in self.stroke[0]:
            for q2 in self.stroke[1]:
                M11, M12, M22 = joint_mass_matrix(self.body, q1, q2)
                tr, det = M11 + M22, M11 * M22 - M12 * M12
                mu_here = 0.5 * (tr - math.sqrt(max(tr * tr - 4 * det, 0.0)))
                if not mu_here > 0.0:  # the legs' inertia cannot carry their first moments
                    b = self.body
                    raise ValueError(
                        f"parameters J1={b.J1!r}, J2={b.J2!r} kg.m2 with ms1={b.ms1!r}, ms2={b.ms2!r} kg.m: the "
                        f"joint-space mass matrix M_q is not positive definite at q=({q1:.4g}, {q2:.4g}) m "
                        f"(smallest eigenvalue {mu_here:.6g} kg); allowed: J1, J2 large enough for M_q > 0 over "
                        f"the stroke, as a physical leg's J_i >= ms_i^2 / (its mass) ensures"
                    )
                mu = min(mu, mu_here)
        c = 1.0 / self.m_a + 1.0 / mu
        w = math.sqrt(self.k_t * c) + self.b_t * c
        if not 1.25 / w >= MIN_SUBSTEP:  # no step could ever be taken: say which parameters
            w_max = 1.25 / MIN_SUBSTEP
            hint = (
                f"with this b_t, k_t <= {(w_max - self.b_t * c) ** 2 / c:.6g} N/m"
                if w_max > self.b_t * c
                else f"b_t alone exceeds it: b_t < {w_max / c:.6g} N.s/m"
            )
            raise ValueError(
                f"parameters k_t={self.k_t!r} N/m, b_t={self.b_t!r} N.s/m: the transmission's fastest mode "
                f"(omega_max = {w:.6g} rad/s) needs sub-steps under {MIN_SUBSTEP:g} s; allowed: k_t and b_t "
                f"with omega_max <= {w_max:g} rad/s ({hint})"
            )
        return min(1e-3, 1.25 / w)

    def _set(self, t, s, m1, m2, W, E, Ga1, Ga2):
        self.t = t
        self._s = s
        (self.q1, self.q2, self.dq1, self.dq2, self.qa1, self.qa2, self.dqa1, self.dqa2) = s
        self._modes = (m1, m2)
        self.mode1, self.mode2 = _MODES[m1 + 1], _MODES[m2 + 1]
        self.W_in, self.E_diss = W, E
        self.Gamma1_applied, self.Gamma2_applied = Ga1, Ga2
        a = self.body.a
        self.x, self.y = forward_kinematics(a, self.q1, self.q2)
        c = 0.5 * (self.q2 - self.q1)
        self.dx = 0.5 * (self.dq1 + self.dq2)
        self.dy = c * (self.dq1 - self.dq2) / (2.0 * self.y)
        Gt1 = self.k_t * (self.qa1 - self.q1) + self.b_t * (self.dqa1 - self.dq1)
        Gt2 = self.k_t * (self.qa2 - self.q2) + self.b_t * (self.dqa2 - self.dq2)
        _, _, l1, l2 = joint_accelerations(
            self.body, self.q1, self.q2, self.dq1, self.dq2, Gt1, Gt2
        )
        self.lambda1, self.lambda2 = leg_forces(a, l1, l2)

    def _check_position(self, t, q1, q2, s):
        (lo1, hi1), (lo2, hi2) = self.stroke
        if not (lo1 <= q1 <= hi1 and lo2 <= q2 <= hi2):
            raise WorkspaceError(
                t,
                f"left the rails' stroke q1 in [{lo1:.4f}, {hi1:.4f}] m, q2 in "
                f"[{lo2:.4f}, {hi2:.4f}] m (q=({q1:.6g}, {q2:.6g}) m)",
                _summary(s, q1, q2),
            )
        d = singularity_distance(self.body.a, q1, q2)
        if d < MIN_SINGULARITY_DISTANCE:
            raise WorkspaceError(
                t,
                f"reached a singularity (distance {d:.3g} m < {MIN_SINGULARITY_DISTANCE} m)",
                _summary(s, q1, q2),
            )

    def _rhs(self, s, m1, m2, Ga1, Ga2):
        """Derivatives of the 8 states plus input power and dissipated power."""
        q1, q2, dq1, dq2, qa1, qa2, v1, v2 = s
        d = self._derivatives(q1, q2, dq1, dq2, qa1, qa2, v1, v2, m1, m2, Ga1, Ga2)
        return d[:8], d[8], d[9]

    def _derivatives(self, q1, q2, dq1, dq2, qa1, qa2, v1, v2, m1, m2, Ga1, Ga2):
        """:meth:`_rhs` on the state's 8 values: the 8 derivatives, P_in, P_d."""
        # locals: plain Python reads an attribute at each use (this runs four times per RK4 step)
        k_t, b_t = self.k_t, self.b_t
        Gt1 = k_t * (qa1 - q1) + b_t * (v1 - dq1)  # eq. 32
        Gt2 = k_t * (qa2 - q2) + b_t * (v2 - dq2)
        qdd1, qdd2, _, _ = joint_accelerations(self.body, q1, q2, dq1, dq2, Gt1, Gt2)  # eq. 34
        fs, fc, vs = self.Gamma_fs, self.Gamma_fc, self.v_s
        if m1 == _STUCK:
            a1 = 0.0
            f1 = 0.0
        else:
            f1 = m1 * (fc + (fs - fc) * exp(-((v1 / vs) ** 2))) if self.friction else 0.0
            a1 = (Ga1 - self.b1 * v1 - Gt1 - f1) / self.m_a
        if m2 == _STUCK:
            a2 = 0.0
            f2 = 0.0
        else:
            f2 = m2 * (fc + (fs - fc) * exp(-((v2 / vs) ** 2))) if self.friction else 0.0
            a2 = (Ga2 - self.b2 * v2 - Gt2 - f2) / self.m_a
        w1 = v1 - dq1
        w2 = v2 - dq2
        P_in = Ga1 * v1 + Ga2 * v2
        P_d = b_t * (w1 * w1 + w2 * w2) + self.b1 * v1 * v1 + self.b2 * v2 * v2 + f1 * v1 + f2 * v2
        return dq1, dq2, qdd1, qdd2, v1, v2, a1, a2, P_in, P_d

    def _rk4(self, s, h, m1, m2, W, E, Ga1, Ga2):
        # Unrolled on scalars: tuple comprehensions cost as much as the dynamics at this size.
        x0, x1, x2, x3, x4, x5, x6, x7 = s
        a0, a1, a2, a3, a4, a5, a6, a7, p1, d1 = self._derivatives(
            x0, x1, x2, x3, x4, x5, x6, x7, m1, m2, Ga1, Ga2
        )
        h2 = 0.5 * h
        b0, b1, b2, b3, b4, b5, b6, b7, p2, d2 = self._derivatives(
            x0 + h2 * a0,
            x1 + h2 * a1,
            x2 + h2 * a2,
            x3 + h2 * a3,
            x4 + h2 * a4,
            x5 + h2 * a5,
            x6 + h2 * a6,
            x7 + h2 * a7,
            m1,
            m2,
            Ga1,
            Ga2,
        )
        c0, c1, c2, c3, c4, c5, c6, c7, p3, d3 = self._derivatives(
            x0 + h2 * b0,
            x1 + h2 * b1,
            x2 + h2 * b2,
            x3 + h2 * b3,
            x4 + h2 * b4,
            x5 + h2 * b5,
            x6 + h2 * b6,
            x7 + h2 * b7,
            m1,
            m2,
            Ga1,
            Ga2,
        )
        e0, e1, e2, e3, e4, e5, e6, e7, p4, d4 = self._derivatives(
            x0 + h * c0,
            x1 + h * c1,
            x2 + h * c2,
            x3 + h * c3,
            x4 + h * c4,
            x5 + h * c5,
            x6 + h * c6,
            x7 + h * c7,
            m1,
            m2,
            Ga1,
            Ga2,
        )
        h6 = h / 6.0
        out = (
            x0 + h6 * (a0 + 2.0 * (b0 + c0) + e0),
            x1 + h6 * (a1 + 2.0 * (b1 + c1) + e1),
            x2 + h6 * (a2 + 2.0 * (b2 + c2) + e2),
            x3 + h6 * (a3 + 2.0 * (b3 + c3) + e3),
            x4 + h6 * (a4 + 2.0 * (b4 + c4) + e4),
            x5 + h6 * (a5 + 2.0 * (b5 + c5) + e5),
            x6 + h6 * (a6 + 2.0 * (b6 + c6) + e6),
            x7 + h6 * (a7 + 2.0 * (b7 + c7) + e7),
        )
        return out, W + h6 * (p1 + 2.0 * (p2 + p3) + p4), E + h6 * (d1 + 2.0 * (d2 + d3) + d4)

    def _net_force(self, s, i, Ga):
        """Gamma_applied - Gamma_t on actuator i (0 or 1): what static friction must hold."""
        return Ga - (self.k_t * (s[4 + i] - s[i]) + self.b_t * (s[6 + i] - s[2 + i]))

    def _modes_at(self, s, m1, m2, Ga1, Ga2):
        """Mode changes that are due at state s: break-away of a stuck actuator."""
        if not self.friction:
            return (m1 or 1), (m2 or 1)
        if m1 == _STUCK:
            F = self._net_force(s, 0, Ga1)
            if abs(F) > self.Gamma_fs:
                m1 = 1 if F > 0 else -1
        if m2 == _STUCK:
            F = self._net_force(s, 1, Ga2)
            if abs(F) > self.Gamma_fs:
                m2 = 1 if F > 0 else -1
        return m1, m2

    def _triggered(self, s, m1, m2, Ga1, Ga2):
        """An event inside the last step: a stuck actuator's break-away, a slipping one's
        velocity against its mode (both actuators, in order)."""
        if not self.friction:
            return False
        if m1 == _STUCK:
            if abs(self._net_force(s, 0, Ga1)) > self.Gamma_fs:
                return True
        elif m1 * s[6] < 0.0:
            return True
        if m2 == _STUCK:
            if abs(self._net_force(s, 1, Ga2)) > self.Gamma_fs:
                return True
        elif m2 * s[7] < 0.0:
            return True
        return False

    def _substep(self, t, h, s, m1, m2, W, E, Ga1, Ga2):
        """One RK4 sub-step of length h with friction events located inside it."""
        remaining = h
        for _ in range(MAX_EVENTS_PER_SUBSTEP):
            m1, m2 = self._modes_at(s, m1, m2, Ga1, Ga2)
            s1, W1, E1 = self._rk4(s, remaining, m1, m2, W, E, Ga1, Ga2)
            if not self._triggered(s1, m1, m2, Ga1, Ga2):
                return s1, m1, m2, W1, E1
            # Bisection for the earliest event time tau in (lo, hi].
            lo, hi = 0.0, remaining
            s_hi, W_hi, E_hi = s1, W1, E1
            while hi - lo > EVENT_TOL:
                mid = 0.5 * (lo + hi)
                sm, Wm, Em = self._rk4(s, mid, m1, m2, W, E, Ga1, Ga2)
                if self._triggered(sm, m1, m2, Ga1, Ga2):
                    hi, s_hi, W_hi, E_hi = mid, sm, Wm, Em
                else:
                    lo = mid
            sl = list(s_hi)
            W, E = W_hi, E_hi
            # Apply the slip -> stick/reversal transitions (break-aways are applied by _modes_at).
            for i, m, Ga in ((0, m1, Ga1), (1, m2, Ga2)):
                if m != _STUCK and m * sl[6 + i] < 0.0:
                    sl[6 + i] = 0.0
                    F = self._net_force(sl, i, Ga)
                    new = _STUCK if abs(F) <= self.Gamma_fs else (1 if F > 0 else -1)
                    if i == 0:
                        m1 = new
                    else:
                        m2 = new
            s = tuple(sl)
            remaining -= hi
        raise StepRejected(
            t,
            f"more than {MAX_EVENTS_PER_SUBSTEP} friction events in one "
            f"sub-step of {h:.3g} s (chattering)",
            self.summary(),
        )


def linearised_eigenvalues(params: Parameters, x0: float, y0: float, clamped: bool = False):
    """Eigenvalues [rad/s] of the plant linearised at rest at (x0, y0) under its holding force.

    Friction is left out (its stick phase has no linearisation); ``clamped=True`` holds the
    actuators fixed (q_a constant) and returns the 4 link-side eigenvalues, else all 8.
    Central differences of the right-hand side, numpy for the eigenvalues.

    Parameters
    ----------
    params : Parameters
        The plant's parameters (friction set to zero).
    x0, y0 : float
        Rest position X of the end effector [m].
    clamped : bool, optional
        Hold the actuators fixed: the link side only.

    Returns
    -------
    numpy.ndarray
        The eigenvalues [rad/s], shape (4,) clamped, else (8,).
    """
    import numpy as np

    p = params.with_(Gamma_fs=0.0, Gamma_fc=0.0)
    plant = AugmentedPlant(p, x0, y0)
    s0 = np.array(plant._s)
    G1 = p.k_t * (s0[4] - s0[0])
    G2 = p.k_t * (s0[5] - s0[1])

    def f(s):
        return np.array(plant._rhs(tuple(s), 1, 1, G1, G2)[0])

    J = np.zeros((8, 8))
    for i in range(8):
        e = 1e-7 if i in (0, 1, 4, 5) else 1e-6
        d = np.zeros(8)
        d[i] = e
        J[:, i] = (f(s0 + d) - f(s0 - d)) / (2 * e)
    if clamped:
        J = J[np.ix_([0, 1, 2, 3], [0, 1, 2, 3])]
    ev = np.linalg.eigvals(J)
    return ev[np.argsort(np.abs(ev))]
