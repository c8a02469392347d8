"""The reference trajectory: a circle in operational space, rest to rest, with exact derivatives.

Default (the paper's simulation): centre = workspace centre FK(72 mm, 147 mm), radius 7 mm, one
revolution in 0.5 s. The angle follows a smooth rest-to-rest law

    phi(t) = phase0 + direction * 2 pi s(tau),   tau = (t - t0) / period in [0, 1],

with ``s`` the quintic ``10 tau^3 - 15 tau^4 + 6 tau^5`` (zero velocity and acceleration at both
ends; default) or the septic ``35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7`` (zero jerk too).
Optional start-up shaping: hold at rest for ``t_start`` seconds, then (if ``t_approach > 0``)
move radially from the centre to the circle's start point with the same law, then the revolution
starts at ``t0 = t_start + t_approach``; after it, rest at the end point (= the start point).

Joint space, analytically through the kinematics (eqs. 2 and 4): ``q = (x - C, x + C)``,
``C = sqrt(a^2 - y^2)``; ``qdot = J_q^-1 J_x Xdot`` gives ``dq1 = dx + (y/C) dy``,
``dq2 = dx - (y/C) dy``, and differentiating once more (``d(y/C)/dt = a^2 dy / C^3``)
``ddq1 = ddx + (y/C) ddy + a^2 dy^2 / C^3``, ``ddq2 = ddx - (y/C) ddy - a^2 dy^2 / C^3``.

Parameters are validated on construction (:class:`TrajectoryError` names the field, its value
and the allowed range): the whole path must stay inside the paper's workspace box and the joint
speeds within ``|dq| <= 0.428 m/s`` (the TS model's velocity bound).
"""

from __future__ import annotations

import math
from typing import NamedTuple

try:
    import cython
except ImportError:  # no Cython: biglide.cython_shim's no-op declarations
    from . import cython_shim as cython
if cython.compiled:  # C's libm functions (the ones Python's math module calls)
    from cython.cimports.libc.math import cos, sin, sqrt
else:
    from math import cos, sin, sqrt

from .kinematics import (
    WORKSPACE_Q1,
    WORKSPACE_Q2,
    KinematicsError,
    inverse_kinematics,
    workspace_centre,
)
from .parameters import NOMINAL

__all__ = [
    "CircleTrajectory",
    "TrajectoryPoint",
    "TrajectoryError",
    "QDOT_LIMIT",
    "DEFAULT_RADIUS",
    "DEFAULT_PERIOD",
    "DEFAULT_CENTRE",
    "default_centre",
    "profile_law",
    "TrajectoryClock",
]

#: Joint speed bound [m/s] the trajectory must respect (the TS model's ``|qdot| <= 428 mm/s``).
QDOT_LIMIT = 0.428
DEFAULT_RADIUS = 0.007
DEFAULT_PERIOD = 0.5
_TWO_PI = 2.0 * math.pi


def default_centre(a: float = NOMINAL.a) -> tuple[float, float]:
    """The default circle centre [m]: the workspace centre FK(72 mm, 147 mm) for leg length a.

    y is :func:`biglide.kinematics.workspace_centre`'s; x is the mean of the box's four ends
    summed exactly (``fsum / 4`` = 0.1095, the decimal of the paper and scenarios/paper.toml),
    where ``(0.072 + 0.147) / 2`` rounds to 0.10950000000000001, one ulp off.

    Parameters
    ----------
    a : float
        Leg length [m].

    Returns
    -------
    tuple of float
        (x, y) [m].
    """
    return math.fsum(WORKSPACE_Q1 + WORKSPACE_Q2) / 4.0, workspace_centre(a)[1]


#: :func:`default_centre` for the nominal leg length (Table IA).
DEFAULT_CENTRE = default_centre()
#: Samples per revolution used by the validation (the joint-space path is smooth; see tests).
_N_CHECK = 2000


class TrajectoryError(ValueError):
    """Invalid trajectory parameters. ``field``, ``value`` and ``allowed`` name the culprit.

    Parameters
    ----------
    field : str
        The parameter's name.
    value : object
        The value refused.
    allowed : str
        What is allowed.
    why : str
        Why the value is refused (empty: ``allowed`` says it).
    """

    def __init__(self, field: str, value, allowed: str, why: str = ""):
        msg = (
            f"trajectory parameter {field}={value!r}: {why + '; ' if why else ''}allowed: {allowed}"
        )
        super().__init__(msg)
        self.field = field
        self.value = value
        self.allowed = allowed


_new = tuple.__new__
#: parameter sets that passed CircleTrajectory's checks (a pure function of them): the checks
#: run once per set and process, not at every FMU instantiation
_VALID: set = set()


class TrajectoryPoint(NamedTuple):
    x_ref: float
    y_ref: float
    dx_ref: float
    dy_ref: float
    ddx_ref: float
    ddy_ref: float
    q1_ref: float
    q2_ref: float
    dq1_ref: float
    dq2_ref: float
    ddq1_ref: float
    ddq2_ref: float


def profile_law(profile, tau: float):
    """(s, ds/dtau, d2s/dtau2) of the rest-to-rest law at tau (clamped to [0, 1]).

    Parameters
    ----------
    profile : int
        5 (quintic) or 7 (septic).
    tau : float
        Normalised time, 0 at the start and 1 at the end.

    Returns
    -------
    tuple of float
        (s, ds/dtau, d2s/dtau2).
    """
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    t2 = tau * tau
    t3 = t2 * tau
    if profile == 5:
        s = t3 * (10.0 - 15.0 * tau + 6.0 * t2)
        ds = t2 * (30.0 - 60.0 * tau + 30.0 * t2)
        dds = tau * (60.0 - 180.0 * tau + 120.0 * t2)
        return s, ds, dds
    t4 = t3 * tau
    s = t4 * (35.0 - 84.0 * tau + 70.0 * t2 - 20.0 * t3)
    ds = t3 * (140.0 - 420.0 * tau + 420.0 * t2 - 140.0 * t3)
    dds = t2 * (420.0 - 1680.0 * tau + 2100.0 * t2 - 840.0 * t3)
    return s, ds, dds


def _finite(field: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise TrajectoryError(field, value, "a finite real number")
    return float(value)


class CircleTrajectory:
    """Circle of ``radius`` about (xc, yc) [m], one revolution in ``period`` [s], rest to rest.

    ``evaluate(t)`` returns a :class:`TrajectoryPoint` (SI). Defaults reproduce the paper's
    reference. ``phase0`` [rad] is the start angle (0: start at (xc + radius, yc)), ``direction``
    +1 (counter-clockwise) or -1, ``profile`` 5 (quintic) or 7 (septic).

    Parameters
    ----------
    xc, yc : float or None
        Circle centre [m]; None: :func:`default_centre` for leg length ``a``.
    radius : float
        Circle radius [m].
    period : float
        Duration of the revolution [s].
    a : float
        Leg length [m] (the joint-space reference and the default centre).
    t_start : float
        Time the trajectory starts [s]; at rest before it.
    t_approach : float
        Duration of the approach from the centre to the circle [s] (0: none).
    phase0 : float
        Start angle on the circle [rad].
    direction : int
        +1 counter-clockwise, -1 clockwise.
    profile : int
        Degree of the rest-to-rest law: 5 (quintic) or 7 (septic).
    qdot_limit : float
        Largest joint speed allowed [m/s]; a faster trajectory is refused.
    """

    def __init__(
        self,
        xc: float | None = None,
        yc: float | None = None,
        radius: float = DEFAULT_RADIUS,
        period: float = DEFAULT_PERIOD,
        *,
        a: float = NOMINAL.a,
        t_start: float = 0.0,
        t_approach: float = 0.0,
        phase0: float = 0.0,
        direction: int = 1,
        profile: int = 5,
        qdot_limit: float = QDOT_LIMIT,
    ):
        self.a = _finite("a", a)
        if not self.a > 0.0:
            raise TrajectoryError("a", a, "a > 0 m (leg length)")
        cx, cy = default_centre(self.a)
        self.xc = _finite("xc", cx if xc is None else xc)
        self.yc = _finite("yc", cy if yc is None else yc)
        self.radius = _finite("radius", radius)
        self.period = _finite("period", period)
        self.t_start = _finite("t_start", t_start)
        self.t_approach = _finite("t_approach", t_approach)
        self.phase0 = _finite("phase0", phase0)
        self.qdot_limit = _finite("qdot_limit", qdot_limit)
        if direction not in (1, -1) or isinstance(direction, bool):
            raise TrajectoryError("direction", direction, "1 (counter-clockwise) or -1 (clockwise)")
        if profile not in (5, 7) or isinstance(profile, bool):
            raise TrajectoryError("profile", profile, "5 (quintic) or 7 (septic)")
        self.direction = int(direction)
        self.profile = int(profile)
        if not self.radius > 0.0:
            raise TrajectoryError("radius", radius, "radius > 0 m")
        if not self.period > 0.0:
            raise TrajectoryError("period", period, "period > 0 s")
        if not self.period >= 1e-150:  # below, T^2 can underflow and 1 / T^2 divide by zero
            raise TrajectoryError(
                "period",
                period,
                "period >= 1e-150 s (and long enough for the joint speed limit, checked next)",
            )
        if not self.t_start >= 0.0:
            raise TrajectoryError("t_start", t_start, "t_start >= 0 s")
        if not self.t_approach >= 0.0:
            raise TrajectoryError("t_approach", t_approach, "t_approach >= 0 s")
        if self.t_approach > 0.0 and not self.t_approach >= 1e-150:
            raise TrajectoryError(
                "t_approach",
                t_approach,
                "0 (no approach) or t_approach >= 1e-150 s (and "
                "long enough for the joint speed limit)",
            )
        if not self.qdot_limit > 0.0:
            raise TrajectoryError("qdot_limit", qdot_limit, "qdot_limit > 0 m/s")
        self.t0 = self.t_start + self.t_approach
        self.t_end = self.t0 + self.period
        self._ux, self._uy = math.cos(self.phase0), math.sin(self.phase0)
        key = (
            self.a,
            self.xc,
            self.yc,
            self.radius,
            self.period,
            self.t_start,
            self.t_approach,
            self.phase0,
            self.direction,
            self.profile,
            self.qdot_limit,
        )
        if key not in _VALID:  # the checks sample the whole path: ~5 ms, done once per set
            self._validate()  # raises for an invalid set (never remembered)
            if len(_VALID) >= 256:
                _VALID.clear()
            _VALID.add(key)

    # -- evaluation ---------------------------------------------------------------------------
    @cython.locals(
        t=cython.double,
        R=cython.double,
        s=cython.double,
        ds=cython.double,
        dds=cython.double,
        Ta=cython.double,
        r=cython.double,
        dr=cython.double,
        ddr=cython.double,
        ux=cython.double,
        uy=cython.double,
        T=cython.double,
        k=cython.double,
        phi=cython.double,
        w=cython.double,
        dw=cython.double,
        c=cython.double,
        sn=cython.double,
    )
    def operational(self, t: float):
        """(x, y, dx, dy, ddx, ddy) [m, m/s, m/s^2] at time t [s].

        Parameters
        ----------
        t : float
            Time [s].

        Returns
        -------
        tuple of float
            (x, y) [m], (dx, dy) [m/s], (ddx, ddy) [m/s^2].
        """
        R = self.radius
        if t < self.t0:
            if self.t_approach > 0.0 and t > self.t_start:
                s, ds, dds = profile_law(self.profile, (t - self.t_start) / self.t_approach)
                Ta = self.t_approach
                r, dr, ddr = R * s, R * ds / Ta, R * dds / (Ta * Ta)
            else:
                r, dr, ddr = (0.0 if self.t_approach > 0.0 else R), 0.0, 0.0
            ux, uy = self._ux, self._uy
            return (self.xc + r * ux, self.yc + r * uy, dr * ux, dr * uy, ddr * ux, ddr * uy)
        T = self.period
        s, ds, dds = profile_law(self.profile, (t - self.t0) / T)
        k = self.direction * _TWO_PI
        phi = self.phase0 + k * s
        w = k * ds / T
        dw = k * dds / (T * T)
        c, sn = cos(phi), sin(phi)
        return (
            self.xc + R * c,
            self.yc + R * sn,
            -R * sn * w,
            R * c * w,
            -R * c * w * w - R * sn * dw,
            -R * sn * w * w + R * c * dw,
        )

    @cython.locals(
        t=cython.double,
        x=cython.double,
        y=cython.double,
        dx=cython.double,
        dy=cython.double,
        ddx=cython.double,
        ddy=cython.double,
        a=cython.double,
        C=cython.double,
        r=cython.double,
        dq_y=cython.double,
        ddq_y=cython.double,
    )
    def evaluate(self, t: float) -> TrajectoryPoint:
        """Operational and joint-space reference at time t [s] (exact derivatives).

        Parameters
        ----------
        t : float
            Time [s].

        Returns
        -------
        TrajectoryPoint
        """
        x, y, dx, dy, ddx, ddy = self.operational(t)
        a = self.a
        if a * a - y * y < 0.0:  # math.sqrt's ValueError (C's sqrt would return NaN)
            raise ValueError("math domain error")
        C = sqrt(a * a - y * y)
        r = y / C
        dq_y = r * dy
        ddq_y = r * ddy + a * a * dy * dy / (C * C * C)
        # tuple.__new__: the named tuple without its Python-level __new__ (same object)
        return _new(
            TrajectoryPoint,
            (x, y, dx, dy, ddx, ddy, x - C, x + C, dx + dq_y, dx - dq_y, ddx + ddq_y, ddx - ddq_y),
        )

    def _segment_peak(self, ta: float, tb: float, n: int) -> float:
        worst = 0.0
        for i in range(n + 1):
            p = self.evaluate(ta + (tb - ta) * i / n)
            worst = max(worst, abs(p.dq1_ref), abs(p.dq2_ref))
        return worst

    def peak_joint_speed(self, n: int = _N_CHECK) -> float:
        """Largest ``|dq_i|`` [m/s] over the whole trajectory (sampled, n points per segment).

        Parameters
        ----------
        n : int
            Samples per segment (approach, revolution).

        Returns
        -------
        float
            max ``|dq_i|`` [m/s].
        """
        peak = self._segment_peak(self.t0, self.t_end, n)
        if self.t_approach > 0.0:
            peak = max(peak, self._segment_peak(self.t_start, self.t0, n))
        return peak

    # -- validation -----------------------------------------------------------------------------
    def _path_points(self, xc, yc, R, n=_N_CHECK):
        for i in range(n):
            phi = _TWO_PI * i / n
            yield xc + R * math.cos(phi), yc + R * math.sin(phi)
        if self.t_approach > 0.0:
            for i in range(n // 10 + 1):
                r = R * i / (n // 10)
                yield xc + r * self._ux, yc + r * self._uy

    def _box_violation(self, xc, yc, R):
        """None if the path stays in the box, else a text naming the worst coordinate."""
        (lo1, hi1), (lo2, hi2) = WORKSPACE_Q1, WORKSPACE_Q2
        worst = None
        for x, y in self._path_points(xc, yc, R):
            try:
                q1, q2 = inverse_kinematics(self.a, x, y)
            except KinematicsError as exc:
                return f"the path leaves the reachable set ({exc})"
            for name, v, lo, hi in (("q1", q1, lo1, hi1), ("q2", q2, lo2, hi2)):
                excess = max(lo - v, v - hi)
                if excess > 0.0 and (worst is None or excess > worst[0]):
                    worst = (
                        excess,
                        f"{name} reaches {v:.6g} m at (x, y) = ({x:.6g}, {y:.6g}) m; "
                        f"the box is {name} in [{lo}, {hi}] m",
                    )
        return None if worst is None else worst[1]

    def _validate(self) -> None:
        why = self._box_violation(self.xc, self.yc, 0.0)
        if why is not None:
            raise TrajectoryError(
                "xc, yc",
                (self.xc, self.yc),
                f"a centre inside the workspace box q1 in {list(WORKSPACE_Q1)} m, "
                f"q2 in {list(WORKSPACE_Q2)} m (default: the workspace centre "
                f"({default_centre(self.a)[0]:.6g}, {default_centre(self.a)[1]:.6g}) m)",
                "the centre is outside the workspace box: " + why,
            )
        why = self._box_violation(self.xc, self.yc, self.radius)
        if why is not None:
            lo, hi = 0.0, self.radius
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                if self._box_violation(self.xc, self.yc, mid) is None:
                    lo = mid
                else:
                    hi = mid
            raise TrajectoryError(
                "radius",
                self.radius,
                f"0 < radius <= {lo:.6g} m for the centre ({self.xc:.6g}, {self.yc:.6g}) m",
                "the circle leaves the workspace box: " + why,
            )
        if self.t_approach > 0.0:
            pa = self._segment_peak(self.t_start, self.t0, 400)
            if pa > self.qdot_limit:
                tmin = self.t_approach * pa / self.qdot_limit
                raise TrajectoryError(
                    "t_approach",
                    self.t_approach,
                    f"t_approach >= {tmin:.6g} s, or 0 (no approach)",
                    f"the approach segment's peak joint speed {pa:.6g} m/s exceeds "
                    f"|dq| <= {self.qdot_limit} m/s",
                )
        peak = self._segment_peak(self.t0, self.t_end, _N_CHECK)
        if peak > self.qdot_limit:
            # joint speeds scale as 1 / duration for a fixed path
            tmin = self.period * peak / self.qdot_limit
            raise TrajectoryError(
                "period",
                self.period,
                f"period >= {tmin:.6g} s for radius {self.radius:g} m (profile {self.profile})",
                f"the peak joint speed {peak:.6g} m/s exceeds |dq| <= {self.qdot_limit} m/s",
            )


class TrajectoryClock:
    """A trajectory and a time ``t`` [s]: the complete state of a reference source (the
    trajectory FMU's model); the point at ``t`` is evaluated once per value of ``t``.
    Compiled, ``t`` is a C field and :meth:`row` one C call for the FMU's batch read.

    Parameters
    ----------
    trajectory : CircleTrajectory
        What is evaluated.
    t : float
        The current time [s].
    """

    # compiled, an extension type whose attributes are C fields (trajectory.pxd)

    def __init__(self, trajectory, t: float):
        self.trajectory = trajectory
        self.t = float(t)
        self._cache_t = 0.0
        self._cached = False
        self._cache = None

    def point(self):
        """The :class:`TrajectoryPoint` at ``t``.

        Returns
        -------
        TrajectoryPoint
        """
        if not self._cached or self._cache_t != self.t:
            self._cache = self.trajectory.evaluate(self.t)
            self._cache_t = self.t
            self._cached = True
        return self._cache

    def row(self):
        """The point's fields at ``t`` as a list (in :class:`TrajectoryPoint`'s order).

        Returns
        -------
        list of float
        """
        return list(self.point())

    def get_state(self) -> tuple:
        """The state ``(t [s],)``, for :meth:`set_state`.

        Returns
        -------
        tuple
        """
        return (self.t,)

    def set_state(self, state) -> None:
        """Restore a state from :meth:`get_state`.

        Parameters
        ----------
        state : tuple
            ``(t [s],)``.
        """
        self.t = float(state[0])
