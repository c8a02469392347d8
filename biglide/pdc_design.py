"""PDC design: TS model of the legs, integral extension (eqs. 28-29), LMIs of Theorem 1 (eq. 27).

``design_pdc(spec)`` returns a :class:`PdcDesign` (gains, LMI solution, numpy re-checks,
closed-loop eigenvalues); :func:`write_gains_file` / :func:`load_gains_file` store designs as
JSON (``biglide/data/pdc_gains.json`` is the file embedded in the PDC FMU);
:func:`design_main` is the ``cosim design pdc`` command.

Design (all choices are documented in docs/controllers.md):

* Plant: eq. 24 with the constant nominal M_q and N_q = diag(b) (exact, see
  :mod:`biglide.ts_model`), premises lambda1, lambda2 bounded over the workspace box x
  ``|qdot| <= 0.428 m/s`` x ``|Gamma| <= 50 N`` x payload ``0 .. 1.632 kg``; 4 rules.
* Integral extension: ``xbar = (q, qdot, xi)``, ``xi_dot = q_ref - q`` (``C = [I 0]``).
* Control ``u = -sum h_i Fbar_i xbar``, ``Fbar_i = M_i P^-1`` (see :mod:`biglide.lmi`).
* Tuning "in the same manner as the CTC" (whose error poles are a triple pole at -omega): every
  vertex and every convex combination has its poles in the disk of centre ``-omega`` and radius
  ``disk_ratio * omega`` and the fuzzy closed loop has the decay rate ``decay_ratio * omega``
  (common quadratic Lyapunov function). Among the feasible gains, the objective picks one
  (``spec.objective``, :data:`biglide.lmi.OBJECTIVES`): ``min_gain`` the smallest (Frobenius
  norm of the M_i), ``feasibility`` the solver's interior point, ``matched`` the design closest
  to the CTC's pole placement of each vertex (:func:`ctc_target_gains`: the extended vertex
  closed loops ``Abar_i - Bbar F_i`` with the CTC's triple pole at -omega per actuator). Every
  design reports how far its vertex poles are from the CTC's (:func:`ctc_distance`).
* Saturation: on an ellipsoid containing the error box ``|e_q| <= e_max``,
  ``|e_qdot| <= omega e_max``, ``|xi| <= e_max / omega``, each rule's feedback stays within
  ``u_max`` (the rest of Gamma_max is left to the feed-forward).
* Numerics: the LMIs are solved in scaled coordinates (state / error box, time * omega,
  input / u_max) so that every matrix is O(1); the gains are mapped back to SI.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

# lmi imports cvxpy and numpy only when a problem is solved: importing it here is cheap
from .lmi import (
    OBJECTIVES,
    LmiProblemSpec,
    LmiSolveError,
    certify_gains,
    check_lmis,
    check_objective,
    lmi_blocks,
    lmis_satisfied,
    solve_pdc_lmis,
)
from .parameters import MODEL_NAMES, NOMINAL, Parameters, controller_model
from .ts_model import (
    GAMMA_MAX,
    QDOT_MAX,
    RULE_NAMES,
    LambdaBounds,
    compute_lambda_bounds,
    legs_matrices,
    ts_vertex_matrices,
)

if TYPE_CHECKING:  # (numpy is imported where a design needs it)
    import numpy as np

    from .control import PdcGains

__all__ = [
    "DEFAULT_OMEGA",
    "EMBEDDED_OMEGAS",
    "PdcDesignSpec",
    "PdcDesign",
    "PdcInfeasibleError",
    "design_pdc",
    "gains_to_dict",
    "write_gains_file",
    "load_gains_file",
    "embedded_gains",
    "GAINS_FILE",
    "design_main",
    "report_markdown",
    "build_embedded_gains",
    "OBJECTIVES",
    "DESIGN_CODES",
    "objective_of_code",
    "ctc_target_gains",
    "ctc_distance",
    "infeasible_entry",
    "embedded_entry",
    "design_parameters",
    "ctc_design_parameters",
    "fmu_parameters",
    "entry_parameters",
    "spec_for_plant",
    "check_parameters",
    "certificate_violations",
    "gains_of_parameters",
    "gain_name",
    "lyapunov_name",
    "CertificateViolation",
    "CertificateError",
    "STATE",
    "GAIN_UNITS",
    "GAIN_NAMES",
    "LYAPUNOV_NAMES",
    "PREMISE_NAMES",
    "SPEC_PARAMETERS",
    "GAINS_SOURCES",
    "CERTIFICATE_MODES",
    "PLANT_NAMES",
    "CTC_GAIN_NAMES",
    "CTC_GAIN_UNITS",
    "ctc_design_main",
    "certificate_markdown",
    "certificate_margins",
    "SSV_SUFFIX",
]

#: Default tuning frequency of both controllers [rad/s] (docs/controllers.md, "Choice of omega").
DEFAULT_OMEGA = 50.0
#: Designs embedded in the PDC FMU (omega may be set at run time to one of these), for each of
#: the objectives :data:`OBJECTIVES` (an infeasible one is stored as such, with its reason).
EMBEDDED_OMEGAS = (20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0)
#: The PDC FMU's Integer parameter ``design``: code -> objective (0 = min_gain, the default).
DESIGN_CODES = dict(enumerate(OBJECTIVES))
GAINS_FILE = Path(__file__).resolve().parent / "data" / "pdc_gains.json"
FORMAT = "biglide-pdc-gains/1"


class PdcInfeasibleError(RuntimeError):
    """The LMI design is infeasible. ``failed`` names the culprit constraint set(s), ``advice``
    says what to relax, ``spec`` is the request.

    Parameters
    ----------
    message : str
        The diagnosis.
    failed : tuple of str
        The constraint sets that fail.
    advice : str
        What to relax.
    spec : PdcDesignSpec, optional
        The request.
    """

    def __init__(self, message: str, failed: tuple, advice: str, spec=None):
        super().__init__(message)
        self.failed = failed
        self.advice = advice
        self.spec = spec


@dataclass(frozen=True)
class PdcDesignSpec:
    """Inputs of one PDC design (everything the result depends on).

    Parameters
    ----------
    omega : float, optional
        Tuning frequency [rad/s] (the CTC's triple pole).
    decay_ratio : float or None, optional
        Decay rate / omega (None: no decay set).
    disk_ratio : float or None, optional
        Radius of the pole disk centred at -omega, / omega (None: no disk).
    u_max : float or None, optional
        Feedback budget per actuator on the error ellipsoid [N] (None: no saturation set).
    e_max : float, optional
        Position error box of the saturation set [m].
    eps : float, optional
        Strictness margin of the LMIs (scaled coordinates).
    qdot_max : float, optional
        Velocity box of the lambda bounds [m/s].
    Gamma_max : float, optional
        Force saturation of the lambda bounds [N].
    delta_m_max : float or None, optional
        Worst-case payload of the lambda bounds [kg] (None: the total mass).
    bounds_margin : float, optional
        Relative margin added to the lambda bounds.
    lambda_bounds : tuple of float or None, optional
        ``(lo1, hi1, lo2, hi2)`` [N/m] imposed instead of computed.
    objective : str, optional
        One of :data:`biglide.lmi.OBJECTIVES`.
    params : dict, optional
        The controller's model (:meth:`biglide.parameters.Parameters.as_dict`).
    """

    omega: float = DEFAULT_OMEGA  # rad/s: tuning frequency (the CTC's triple pole)
    decay_ratio: float | None = 0.5  # decay rate / omega (None: no decay set)
    disk_ratio: float | None = (
        0.6  # radius of the pole disk centred at -omega, / omega (None: no disk)
    )
    u_max: float | None = (
        40.0  # N: feedback budget per actuator on the error ellipsoid (None: no saturation set)
    )
    e_max: float = 0.0005  # m: position error box of the saturation set
    eps: float = 1e-3  # strictness margin of the LMIs (scaled coordinates)
    qdot_max: float = QDOT_MAX  # m/s: velocity box of the lambda bounds
    Gamma_max: float = GAMMA_MAX  # N: saturation of the lambda bounds
    delta_m_max: float | None = (
        None  # kg: worst-case payload of the lambda bounds (None: total mass)
    )
    bounds_margin: float = 0.02  # relative margin added to the lambda bounds
    lambda_bounds: tuple | None = (
        None  # (lo1, hi1, lo2, hi2) N/m to impose instead of computing them
    )
    objective: str = "min_gain"  # one of biglide.lmi.OBJECTIVES: "min_gain" (smallest gains),
    # "feasibility" (solver's interior point), "matched" (closest to the CTC's poles, per vertex)
    params: dict = field(default_factory=lambda: NOMINAL.nominal().as_dict())

    def validate(self) -> None:
        """Raise ValueError naming the first field outside its allowed values."""

        def bad(name, value, allowed):
            raise ValueError(f"PDC design parameter {name}={value!r}: allowed: {allowed}")

        for name in ("omega", "e_max", "eps", "qdot_max", "Gamma_max"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                bad(name, v, "a finite number > 0")
        if self.decay_ratio is not None and not (
            math.isfinite(self.decay_ratio) and self.decay_ratio > 0
        ):
            bad("decay_ratio", self.decay_ratio, "> 0, or None (no decay-rate set)")
        if self.disk_ratio is not None and not (
            math.isfinite(self.disk_ratio) and self.disk_ratio > 0
        ):
            bad("disk_ratio", self.disk_ratio, "> 0, or None (no disk)")
        if self.u_max is not None and not (math.isfinite(self.u_max) and self.u_max > 0):
            bad("u_max", self.u_max, "> 0 N, or None (no saturation set)")
        if self.lambda_bounds is not None:
            lb = self.lambda_bounds
            if (
                len(lb) != 4
                or not all(math.isfinite(v) for v in lb)
                or not (lb[1] > lb[0] and lb[3] > lb[2])
            ):
                bad("lambda_bounds", lb, "(lo1, hi1, lo2, hi2) finite with lo < hi")
        check_objective(self.objective)
        if not (0 <= self.bounds_margin < 1):
            bad("bounds_margin", self.bounds_margin, "0 <= margin < 1")
        Parameters(**self.params)

    def as_dict(self) -> dict:
        """The specification as JSON-ready data (tuples as lists).

        Returns
        -------
        dict
        """
        d = asdict(self)
        if d["lambda_bounds"] is not None:
            d["lambda_bounds"] = list(d["lambda_bounds"])
        return d

    @classmethod
    def from_dict(cls, d: dict) -> PdcDesignSpec:
        d = dict(d)
        if d.get("lambda_bounds") is not None:
            d["lambda_bounds"] = tuple(d["lambda_bounds"])
        return cls(**d)


@dataclass
class PdcDesign:
    """A PDC design (:func:`design_pdc`): the gains, the certificate and the report's numbers.

    Parameters
    ----------
    spec : PdcDesignSpec
        The request.
    bounds : LambdaBounds
        The premise bounds the design holds over.
    F : list of numpy.ndarray, shape (2, 6)
        The gains Fbar_i of the four rules (SI, ``u = -F xbar``).
    P : numpy.ndarray, shape (6, 6)
        The Lyapunov matrix, scaled coordinates.
    P_si : numpy.ndarray, shape (6, 6)
        The same in SI coordinates (``xbar^T P_si^-1 xbar <= 1`` is the ellipsoid).
    solver : str
        The solver that found it.
    status : str
        Its status.
    checks : dict
        LMI name -> largest eigenvalue (numpy re-check).
    eigenvalues : list
        Per vertex, the closed-loop eigenvalues of ``Abar_i - Bbar Fbar_i`` [rad/s].
    cross_eigenvalues : dict
        ``"i,j"`` -> the eigenvalues of ``Abar_i - Bbar Fbar_j`` [rad/s].
    times : dict
        Wall times [s]: bounds, lmi (compile + solve), total.
    Mq : tuple of float
        The legs model's mass matrix M_q, row-major [kg].
    b : tuple of float
        Viscous friction (b1, b2) [N s/m].
    ctc : dict, optional
        Distance of the vertex poles to the CTC's (:func:`ctc_distance`).
    matching : dict, optional
        Objective ``"matched"`` only: exact or not, the residual, what blocks it.
    """

    spec: PdcDesignSpec
    bounds: LambdaBounds
    F: list  # 4 numpy arrays 2x6 (SI, u = -F xbar)
    P: np.ndarray  # numpy 6x6, scaled coordinates
    P_si: np.ndarray  # numpy 6x6, SI coordinates (xbar^T P_si^-1 xbar <= 1 is the ellipsoid)
    solver: str
    status: str
    checks: dict  # LMI name -> largest eigenvalue (numpy)
    eigenvalues: list  # per vertex: closed-loop eigenvalues of Abar_i - Bbar Fbar_i (rad/s)
    cross_eigenvalues: dict  # "i,j" -> eigenvalues of Abar_i - Bbar Fbar_j
    times: dict  # s: bounds, lmi (compile+solve), total
    Mq: tuple
    b: tuple
    ctc: dict = field(
        default_factory=dict
    )  # distance of the vertex poles to the CTC's (ctc_distance)
    matching: dict = field(
        default_factory=dict
    )  # objective "matched" only: exact?, residual, what blocks it

    @property
    def cond_P(self) -> float:
        import numpy as np

        return float(np.linalg.cond(self.P))

    @property
    def cond_P_si(self) -> float:
        import numpy as np

        return float(np.linalg.cond(self.P_si))

    def worst_margin(self) -> float:
        """Largest eigenvalue over the strict LMIs (negative: satisfied).

        Returns
        -------
        float
        """
        return max(
            v for k, v in self.checks.items() if not (k.startswith("sat") or k.startswith("box"))
        )

    def gains(self):
        """The design as :class:`biglide.control.PdcGains`.

        Returns
        -------
        biglide.control.PdcGains
        """
        from .control import PdcGains

        return PdcGains.from_dict(gains_to_dict(self))


def _extended(A_list, B, C):
    import numpy as np

    n, m = A_list[0].shape[0], C.shape[0]
    Abar = []
    for A in A_list:
        Ab = np.zeros((n + m, n + m))
        Ab[:n, :n] = A
        Ab[n:, :n] = -C
        Abar.append(Ab)
    Bbar = np.vstack([B, np.zeros((m, B.shape[1]))])
    return Abar, Bbar


def objective_of_code(code) -> str:
    """The objective of the PDC FMU's ``design`` code (:data:`DESIGN_CODES`); ValueError naming
    the value and the allowed codes otherwise.

    Parameters
    ----------
    code : int
        A design code (:data:`DESIGN_CODES`).

    Returns
    -------
    str
    """
    allowed = ", ".join(f"{k} ({v})" for k, v in DESIGN_CODES.items())
    if isinstance(code, bool) or not isinstance(code, int) or code not in DESIGN_CODES:
        raise ValueError(f"parameter design={code!r}: allowed: {allowed}")
    return DESIGN_CODES[code]


def _ctc_closed_loop(omega: float):
    """The CTC's error dynamics in the extended state xbar = (q, qdot, xi), xi_dot = -q (q_ref = 0):
    ``qddot = -Kp q - Kd qdot + Ki xi`` per actuator; characteristic polynomial (s + omega)^3 per
    actuator (:func:`biglide.control.ctc_gains`)."""
    import numpy as np

    from .control import ctc_gains

    Kp, Kd, Ki = ctc_gains(omega)
    I, Z = np.eye(2), np.zeros((2, 2))
    return np.block([[Z, I, Z], [-Kp * I, -Kd * I, Ki * I], [-I, Z, Z]])


def ctc_target_gains(params: Parameters, bounds: LambdaBounds, omega: float) -> list:
    """The pole-placement gains of the four extended vertex models that give the CTC's poles.

    ``F_i`` (2x6, SI: N/m, N s/m, N/(m s); ``u = -F_i xbar``) solves
    ``Abar_i - Bbar F_i = A_ctc`` with ``A_ctc`` the CTC's error dynamics (``qddot = -Kp q -
    Kd qdot + Ki xi``, ``(Kp, Kd, Ki) = (3 omega^2, 3 omega, omega^3)``): exactly solvable since
    ``Abar_i - A_ctc`` lies in the range of ``Bbar = [0; M_q^-1; 0]``, so
    ``F_i = M_q [(Abar_i - A_ctc)]_(qddot rows) = [Kp M_q - psi(lambda_i), Kd M_q - N_q, -Ki M_q]``.
    All four vertex closed loops are then the same matrix ``A_ctc``, and so is every frozen
    convex combination (A and F are both affine in psi(lambda), B is constant).

    Parameters
    ----------
    params : Parameters
        The controller's model.
    bounds : LambdaBounds
        The premise bounds (the vertices' lambdas).
    omega : float
        The CTC's pole [rad/s].

    Returns
    -------
    list of numpy.ndarray, shape (2, 6)
    """
    import numpy as np

    A_list, B, C = ts_vertex_matrices(params.nominal(), bounds)
    Abar, Bbar = _extended(A_list, B, C)
    Acl = _ctc_closed_loop(float(omega))
    Mq = np.linalg.inv(Bbar[2:4, :])
    F = [Mq @ (Ab - Acl)[2:4, :] for Ab in Abar]
    for Ab, Fi in zip(Abar, F):  # the residual outside the qddot rows is zero by construction
        assert np.array_equal((Ab - Bbar @ Fi)[[0, 1, 4, 5]], Acl[[0, 1, 4, 5]])
    return F


def ctc_distance(F_list, params: Parameters, bounds: LambdaBounds, omega: float) -> dict:
    """How far the vertex closed loops ``Abar_i - Bbar F_i`` are from the CTC's (triple pole at
    -omega per actuator, :func:`ctc_target_gains`).

    ``max_pole_distance`` [rad/s] = max over vertices and poles of ``|s + omega|`` (a relative
    figure: ``/ omega`` as ``relative_pole_distance``); ``charpoly_rel_error`` = the largest
    relative difference of the characteristic polynomial's coefficients from those of
    ``(s + omega)^6`` (well conditioned, unlike the poles of a triple root: a relative gain error
    d moves them by about d^(1/3)); ``gain_rel_distance`` = max_i ``||F_i - F_ctc,i||_F /
    ||F_ctc,i||_F``; ``vertex_poles``: the poles per vertex as [re, im] [rad/s].

    Parameters
    ----------
    F_list : list of array_like, shape (2, 6)
        The gains of the four rules (SI).
    params : Parameters
        The controller's model.
    bounds : LambdaBounds
        The premise bounds (the vertices' lambdas).
    omega : float
        The CTC's pole [rad/s].

    Returns
    -------
    dict
    """
    from math import comb

    import numpy as np

    A_list, B, C = ts_vertex_matrices(params.nominal(), bounds)
    Abar, Bbar = _extended(A_list, B, C)
    w = float(omega)
    Ft = ctc_target_gains(params, bounds, w)
    target = np.array([comb(6, k) * w**k for k in range(7)])
    poles, dist, cp_err, g_err = [], 0.0, 0.0, 0.0
    for i, Fi in enumerate(F_list):
        Fi = np.asarray(Fi, float)
        Acl = Abar[i] - Bbar @ Fi
        ev = np.linalg.eigvals(Acl)
        poles.append([_c(z) for z in sorted(ev, key=lambda z: (z.real, z.imag))])
        dist = max(dist, float(np.max(np.abs(ev + w))))
        cp_err = max(cp_err, float(np.max(np.abs(np.real(np.poly(Acl)) - target) / target)))
        g_err = max(g_err, float(np.linalg.norm(Fi - Ft[i]) / np.linalg.norm(Ft[i])))
    return {
        "omega": w,
        "max_pole_distance": dist,
        "relative_pole_distance": dist / w,
        "charpoly_rel_error": cp_err,
        "gain_rel_distance": g_err,
        "vertex_poles": poles,
    }


def _bounds_for(spec: PdcDesignSpec, params: Parameters) -> tuple[LambdaBounds, float]:
    t0 = time.perf_counter()
    if spec.lambda_bounds is not None:
        lo1, hi1, lo2, hi2 = spec.lambda_bounds
        b = LambdaBounds(
            float(lo1),
            float(hi1),
            float(lo2),
            float(hi2),
            qdot_max=spec.qdot_max,
            Gamma_max=spec.Gamma_max,
            margin=0.0,
            raw=tuple(spec.lambda_bounds),
            method="imposed by the design request (not computed)",
        )
    else:
        key = (
            tuple(sorted(params.as_dict().items())),
            spec.qdot_max,
            spec.Gamma_max,
            spec.delta_m_max,
            spec.bounds_margin,
        )
        cached = _BOUNDS_CACHE.get(key)
        if cached is None:
            cached = _BOUNDS_CACHE[key] = compute_lambda_bounds(
                params,
                qdot_max=spec.qdot_max,
                Gamma_max=spec.Gamma_max,
                delta_m_max=spec.delta_m_max,
                margin=spec.bounds_margin,
            )
        b = cached
    return b, time.perf_counter() - t0


#: Premise bounds computed in this process, by their inputs (a pure cache: the FMUs never design,
#: they load the embedded gains, so no FMU depends on it).
_BOUNDS_CACHE: dict[tuple, LambdaBounds] = {}


class _Scaling(NamedTuple):
    """The scaled coordinates the LMIs are solved (and checked) in: state / error box
    ``D = (e_max, e_max, omega e_max, omega e_max, e_max / omega, e_max / omega)``, time * omega,
    input / ``us`` (the feedback budget u_max, or the bounds' Gamma_max without a saturation set):
    ``A_s = T^-1 Abar T / omega``, ``B_s = T^-1 Bbar us / omega``, ``T = diag(D)``."""

    As: tuple
    Bs: tuple
    T: Any
    Ti: Any
    us: float

    @classmethod
    def of(cls, Abar, Bbar, omega: float, e_max: float, us: float) -> _Scaling:
        import numpy as np

        w, d = omega, e_max
        D = np.array([d, d, w * d, w * d, d / w, d / w])
        T, Ti = np.diag(D), np.diag(1.0 / D)
        As = tuple(Ti @ A @ T / w for A in Abar)
        Bs = tuple(Ti @ Bbar * (us / w) for _ in Abar)
        return cls(As, Bs, T, Ti, us)

    def problem(self, decay_ratio, disk_ratio, sat: bool, eps: float) -> LmiProblemSpec:
        """The LMI problem in these coordinates: decay rate ``decay_ratio`` (None: no decay
        set), the disk of centre -1 and radius ``disk_ratio`` (None: none), the saturation
        and box sets if ``sat`` (budget 1, box of ones)."""
        import numpy as np

        return LmiProblemSpec(
            self.As,
            self.Bs,
            alpha=decay_ratio,
            disk=(1.0, disk_ratio) if disk_ratio is not None else None,
            u_max=1.0 if sat else None,
            box=tuple(np.ones(6)) if sat else None,
            eps=eps,
        )


def design_pdc(
    spec: PdcDesignSpec | None = None,
    *,
    bounds: LambdaBounds | None = None,
    solvers=("CLARABEL", "SCS"),
) -> PdcDesign:
    """Solve the PDC design; raise :class:`PdcInfeasibleError` (with a diagnosis) if infeasible.

    ``bounds``: premise bounds to reuse (e.g. from an earlier design with the same bound
    settings); computed from ``spec`` otherwise.

    Parameters
    ----------
    spec : PdcDesignSpec, optional
        The request; default the default design.
    bounds : LambdaBounds, optional
        Premise bounds to reuse.
    solvers : tuple of str, optional
        cvxpy solvers, tried in order.

    Returns
    -------
    PdcDesign
    """
    import numpy as np

    spec = spec or PdcDesignSpec()
    spec.validate()
    t_start = time.perf_counter()
    params = Parameters(**spec.params).nominal()
    t_bounds = 0.0
    if bounds is None:
        bounds, t_bounds = _bounds_for(spec, params)
    Abar, Bbar = _extended(*ts_vertex_matrices(params, bounds))
    w = spec.omega
    us = spec.u_max if spec.u_max is not None else spec.Gamma_max
    scaled = _Scaling.of(Abar, Bbar, w, spec.e_max, us)
    T, Ti = scaled.T, scaled.Ti

    def problem(decay=True, disk=True, sat=True):
        return scaled.problem(
            spec.decay_ratio if decay else None,
            spec.disk_ratio if disk else None,
            sat and spec.u_max is not None,
            spec.eps,
        )

    lmi = problem()
    matched = spec.objective == "matched"
    F_ctc = ctc_target_gains(params, bounds, w)
    Fs_ctc = [Fc @ T / us for Fc in F_ctc]  # the targets in the scaled coordinates of the LMIs
    t1 = time.perf_counter()
    try:
        sol = solve_pdc_lmis(lmi, solvers, spec.objective, F_target=Fs_ctc if matched else None)
    except LmiSolveError as exc:
        raise _diagnose(spec, bounds, problem, exc, solvers) from None
    t_lmi = time.perf_counter() - t1
    Pi = np.linalg.inv(sol.P)
    F = [us * (Mi @ Pi) @ Ti for Mi in sol.M_list]
    matching: dict[str, Any] = {}
    if matched:
        residual = float(sum(np.linalg.norm(sol.M_list[i] - Fs_ctc[i] @ sol.P) for i in range(4)))
        # exact matching: the CTC's gains themselves, certified by the solver's P (numpy re-check)
        M_exact = [Fs @ sol.P for Fs in Fs_ctc]
        checks = check_lmis(lmi, sol.P, M_exact)
        exact = lmis_satisfied(lmi, checks)
        matching = {"exact": exact, "objective_value": residual}
        if exact:
            sol.M_list, sol.checks = M_exact, checks
            F = [np.array(Fc) for Fc in F_ctc]
        else:
            # what keeps the CTC's gains out: the region, or the feedback budget they need
            cert = certify_gains(lmi, Fs_ctc, solvers)
            u_req = None if cert["u_required"] is None else cert["u_required"] * us
            matching.update(
                {
                    "region_feasible": cert["region"],
                    "u_required": u_req,
                    "blocking": ("decay/disk/box" if not cert["region"] else "sat"),
                    "why": (
                        f"the CTC's vertex gains need a feedback budget of {u_req:.4g} N on the "
                        f"error ellipsoid (u_max = {spec.u_max:g} N)"
                        if cert["region"]
                        else "no common P puts the CTC's vertex closed loops in the region"
                    ),
                }
            )
    P_si = T @ sol.P @ T
    eig = [np.linalg.eigvals(Abar[i] - Bbar @ F[i]) for i in range(4)]
    cross = {
        f"{i + 1},{j + 1}": np.linalg.eigvals(Abar[i] - Bbar @ F[j])
        for i in range(4)
        for j in range(4)
        if i != j
    }
    Mq, b = legs_matrices(params)
    return PdcDesign(
        spec,
        bounds,
        F,
        sol.P,
        P_si,
        sol.solver,
        sol.status,
        sol.checks,
        eig,
        cross,
        {"bounds": t_bounds, "lmi": t_lmi, "total": time.perf_counter() - t_start},
        Mq,
        b,
        ctc_distance(F, params, bounds, w),
        matching,
    )


def _diagnose(spec, bounds, problem, exc, solvers) -> PdcInfeasibleError:
    """Find which constraint set makes the problem infeasible, by dropping one set at a time."""
    from .lmi import LmiSolveError, solve_pdc_lmis

    # feasibility does not depend on the objective; "matched" needs targets: ask for a point
    objective = "feasibility" if spec.objective == "matched" else spec.objective

    def feasible(**kw):
        try:
            solve_pdc_lmis(problem(**kw), solvers, objective)
            return True
        except LmiSolveError:
            return False

    w = spec.omega
    region = (
        f"decay rate {spec.decay_ratio} x omega = {(spec.decay_ratio or 0) * w:g} rad/s"
        if spec.decay_ratio
        else "no decay set"
    )
    disk = (
        f"disk of centre -{w:g} rad/s, radius {spec.disk_ratio} x omega = {(spec.disk_ratio or 0) * w:g} rad/s"
        if spec.disk_ratio
        else "no disk"
    )
    sat = (
        f"|u_fb| <= u_max = {spec.u_max:g} N on the ellipsoid containing |e_q| <= e_max = {spec.e_max:g} m, "
        f"|e_dq| <= omega e_max, |xi| <= e_max / omega"
        if spec.u_max is not None
        else "no saturation set"
    )
    lam = (
        f"premise bounds lambda1 in [{bounds.lo1:.6g}, {bounds.hi1:.6g}], lambda2 in "
        f"[{bounds.lo2:.6g}, {bounds.hi2:.6g}] N/m"
    )
    head = (
        f"PDC design infeasible at omega = {w:g} rad/s, objective {spec.objective!r} "
        f"({exc.solver}: {exc.status}). Requested: "
        f"{region}; {disk}; {sat}; {lam}. "
    )
    geometric = (
        spec.decay_ratio is not None
        and spec.disk_ratio is not None
        and spec.decay_ratio >= 1.0 + spec.disk_ratio
    )
    if geometric:
        return PdcInfeasibleError(
            head + f"Failed set: 'decay' with 'disk' -- the disk lies entirely right of -decay "
            f"(decay_ratio {spec.decay_ratio} >= 1 + disk_ratio {spec.disk_ratio}). Relax: lower "
            f"decay_ratio below {1.0 + spec.disk_ratio:g} or enlarge disk_ratio.",
            ("decay", "disk"),
            "lower decay_ratio or raise disk_ratio",
            spec,
        )
    if spec.u_max is not None and feasible(sat=False):
        return PdcInfeasibleError(
            head
            + "Failed set: 'sat'/'box' (saturation): without it the region is reachable, so the "
            "gains that place the poles there exceed the actuator budget. Relax: raise u_max "
            f"(<= Gamma_max = {spec.Gamma_max:g} N), shrink e_max, or lower omega / decay_ratio.",
            ("sat", "box"),
            "raise u_max, shrink e_max, or lower omega / decay_ratio",
            spec,
        )
    if spec.disk_ratio is not None and feasible(disk=False, sat=False):
        return PdcInfeasibleError(
            head
            + "Failed set: 'disk' (pole region): no common Lyapunov matrix places every vertex and "
            "cross term in the disk (the premise range is too wide for it). Relax: raise "
            "disk_ratio, narrow the premise bounds (smaller Gamma_max / qdot_max / payload in the "
            "bounds), or drop the disk.",
            ("disk",),
            "raise disk_ratio or narrow the premise bounds",
            spec,
        )
    if spec.decay_ratio is not None and feasible(decay=False, disk=False, sat=False):
        return PdcInfeasibleError(
            head + "Failed set: 'decay' (decay rate). Relax: lower decay_ratio.",
            ("decay",),
            "lower decay_ratio",
            spec,
        )
    return PdcInfeasibleError(
        head + "Even the bare stabilisation conditions of Theorem 1 fail: the premise bounds are "
        "unusable (check lambda_bounds / the bounding box).",
        ("P",),
        "check the premise bounds",
        spec,
    )


# -- gains file ------------------------------------------------------------------------------------


def _c(z):
    return [float(z.real), float(z.imag)]


def gains_to_dict(design: PdcDesign) -> dict:
    """One design as a JSON-ready dict (the gains and the report's numbers).

    Parameters
    ----------
    design : PdcDesign

    Returns
    -------
    dict
    """
    import numpy as np

    from .ts_model import vertex_lambdas

    strict = {
        k: v for k, v in design.checks.items() if not (k.startswith("sat") or k.startswith("box"))
    }
    loose = {k: v for k, v in design.checks.items() if k not in strict}
    return {
        "omega": float(design.spec.omega),
        "spec": design.spec.as_dict(),
        "state": ["q1", "q2", "dq1", "dq2", "xi1", "xi2"],
        "sign_convention": "Gamma = -sum_i h_i F_i xbar (paper mode, xbar = (q, dq, xi)); "
        "Gamma = Gamma_ff - sum_i h_i F_i (q - q_ref, dq - dq_ref, xi) (tracking mode); "
        "xi_dot = q_ref - q",
        "units": "F columns: N/m (q), N.s/m (dq), N/(m.s) (xi); lambda in N/m (leg force = a*lambda N)",
        "lambda_bounds": design.bounds.as_dict(),
        "M_q": list(design.Mq),
        "b": list(design.b),
        "rules": [
            {
                "name": RULE_NAMES[i],
                "lambda": list(vertex_lambdas(design.bounds)[i]),
                "F": np.asarray(design.F[i]).tolist(),
            }
            for i in range(4)
        ],
        "lmi": {
            "solver": design.solver,
            "status": design.status,
            "max_eig_strict": float(max(strict.values())),
            "max_eig_nonstrict": float(max(loose.values())) if loose else None,
            "eigenvalue_checks": {k: float(v) for k, v in design.checks.items()},
            "cond_P_scaled": design.cond_P,
            "cond_P_SI": design.cond_P_si,
            "P_scaled": np.asarray(design.P).tolist(),
        },
        "closed_loop_eigenvalues": [
            [_c(z) for z in sorted(ev, key=lambda z: (z.real, z.imag))] for ev in design.eigenvalues
        ],
        "cross_max_real_part": {
            k: float(max(ev.real)) for k, ev in design.cross_eigenvalues.items()
        },
        "times_s": {k: float(v) for k, v in design.times.items()},
        "objective": design.spec.objective,
        "feasible": True,
        "ctc_poles": _ctc_summary(design.ctc),
        **(
            {
                "ctc_matching": {
                    k: (float(v) if isinstance(v, float) else v) for k, v in design.matching.items()
                }
            }
            if design.matching
            else {}
        ),
    }


def _ctc_summary(ctc: dict) -> dict:
    return {k: v for k, v in ctc.items() if k != "vertex_poles"}


def infeasible_entry(exc: PdcInfeasibleError, bounds: LambdaBounds) -> dict:
    """A gains-file entry recording that the design of ``exc.spec`` is infeasible: the request
    (spec, premise bounds), ``feasible: false``, the reason (the diagnosis) and the failed sets.
    The PDC FMU refuses such a design at initialisation with this reason.

    Parameters
    ----------
    exc : PdcInfeasibleError
        The failed design (its ``spec``, ``failed``, ``advice``).
    bounds : LambdaBounds
        The premise bounds (the vertices' lambdas).

    Returns
    -------
    dict
    """
    spec = exc.spec
    return {
        "omega": float(spec.omega),
        "spec": spec.as_dict(),
        "lambda_bounds": bounds.as_dict(),
        "objective": spec.objective,
        "feasible": False,
        "reason": str(exc),
        "failed": list(exc.failed),
        "advice": exc.advice,
    }


def _entry_objective(d: dict) -> str:
    return d.get("objective") or d.get("spec", {}).get("objective", "min_gain")


def _entry_key(d: dict):
    return (OBJECTIVES.index(_entry_objective(d)), float(d["omega"]))


def write_gains_file(designs, path: str | Path, default_omega: float | None = None) -> Path:
    """Write designs (one or several omegas; :class:`PdcDesign` objects or entries already as
    dicts, e.g. :func:`infeasible_entry`) as the gains JSON; return the path. Entries are
    ordered by (objective in :data:`OBJECTIVES` order, omega): the min_gain designs come first,
    so a reader that picks the first entry of an omega gets today's default design.

    Parameters
    ----------
    designs : iterable of PdcDesign or dict
        The designs, or their entries (at least one).
    path : path
        The file written.
    default_omega : float, optional
        The file's default omega [rad/s].

    Returns
    -------
    pathlib.Path
    """
    entries = [d if isinstance(d, dict) else gains_to_dict(d) for d in designs]
    if not entries:
        raise ValueError("write_gains_file: no design")
    entries.sort(key=_entry_key)
    default_omega = float(default_omega if default_omega is not None else entries[0]["omega"])
    data = {
        "format": FORMAT,
        "default_omega": default_omega,
        "generated_by": "biglide.pdc_design (cosim design pdc); reproducible from 'spec' of each design",
        "designs": entries,
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=1))
    tmp.replace(path)
    return path


def load_gains_file(path: str | Path = GAINS_FILE) -> dict:
    """Read a gains JSON (checks the format).

    Parameters
    ----------
    path : path, optional
        A gains file; default the one embedded in the PDC FMU.

    Returns
    -------
    dict
    """
    data = json.loads(Path(path).read_text())
    if data.get("format") != FORMAT:
        raise ValueError(f"{path}: not a {FORMAT} file (format={data.get('format')!r})")
    return data


def embedded_entry(
    omega: float | None = None,
    objective: str = "min_gain",
    path: str | Path = GAINS_FILE,
    data: dict | None = None,
) -> dict:
    """The gains-file entry (dict) for ``omega`` and ``objective`` (default: the embedded file
    and its default omega); it may be an infeasible one (``feasible: false``). ValueError
    naming the omegas available for that objective otherwise.

    Parameters
    ----------
    omega : float, optional
        Tuning frequency [rad/s]; default the file's default.
    objective : str, optional
        Design objective.
    path : path, optional
        A gains file; default the one embedded in the PDC FMU.
    data : dict, optional
        The file's content, already read.

    Returns
    -------
    dict
    """
    check_objective(objective)
    data = load_gains_file(path) if data is None else data
    if omega is None:
        omega = data["default_omega"]
    mine = [d for d in data["designs"] if _entry_objective(d) == objective]
    for d in mine:
        # (an infinite omega would match the first entry: inf <= inf)
        if math.isfinite(omega) and abs(d["omega"] - omega) <= 1e-9 * max(1.0, abs(omega)):
            return d
    avail = ", ".join(f"{d['omega']:g}" for d in mine if d.get("feasible", True))
    bad = ", ".join(f"{d['omega']:g}" for d in mine if not d.get("feasible", True))
    raise ValueError(
        f"omega={omega!r} rad/s: no PDC design for it (objective {objective!r}) in {Path(path).name}; "
        f"designed for omega in {{{avail}}} rad/s"
        + (f" (stored as infeasible: {bad} rad/s)" if bad else "")
        + ". Pick one of those, or design one with "
        f"`cosim design pdc --omega {omega:g} --objective {objective} --output DESIGN.ssv` and "
        f"give its values as the controller's parameters (gains_source = 1; docs/controllers.md, "
        f"section 14)"
    )


def embedded_gains(
    omega: float | None = None, path: str | Path = GAINS_FILE, objective: str = "min_gain"
):
    """The :class:`biglide.control.PdcGains` for ``omega`` and ``objective`` from a gains file
    (default: the embedded one, its default omega, objective min_gain). ValueError naming the
    available omegas if there is no design for them, or naming omega, objective and the reason
    if the stored design is infeasible.

    Parameters
    ----------
    omega : float, optional
        Tuning frequency [rad/s]; default the file's default.
    path : path, optional
        A gains file; default the one embedded in the PDC FMU.
    objective : str, optional
        Design objective.

    Returns
    -------
    biglide.control.PdcGains
    """
    try:  # the file's identity: a changed file is read again
        st = os.stat(path)
    except OSError:
        return _embedded_gains(omega, path, objective)
    return _cached_gains(str(Path(path).resolve()), st.st_mtime_ns, st.st_size, omega, objective)


@functools.lru_cache(maxsize=64)
def _cached_gains(path: str, _mtime_ns: int, _size: int, omega, objective):
    """embedded_gains' result (an immutable PdcGains) by file identity, omega and objective:
    parsing the 250 kB gains file took ~4 ms of every PDC FMU's instantiation (an error is
    not cached)."""
    return _embedded_gains(omega, path, objective)


def _embedded_gains(omega, path, objective):
    from .control import PdcGains

    d = embedded_entry(omega, objective, path)
    if d.get("feasible", True) is False:
        code = OBJECTIVES.index(objective)
        raise ValueError(
            f"omega={d['omega']:g} rad/s, objective {objective!r} (design={code}): the PDC design is "
            f"infeasible (failed set {'/'.join(d.get('failed', ()))}): {d.get('reason', '')}"
        )
    return PdcGains.from_dict(d)


def build_embedded_gains(
    omegas=EMBEDDED_OMEGAS,
    path: str | Path = GAINS_FILE,
    default_omega: float = DEFAULT_OMEGA,
    objectives=OBJECTIVES,
    reuse: bool = True,
    log=None,
    **spec_kw,
) -> Path:
    """(Re)generate the gains file embedded in the PDC FMU: one entry per (objective, omega),
    an infeasible design stored as such (:func:`infeasible_entry`).

    ``reuse``: an entry of the existing file at ``path`` whose ``spec`` equals the request is
    kept as stored (its gains bit for bit: re-solving a min-gain design reproduces it only to
    the solver's accuracy, ~1e-5, since its optimum lies on the boundary of the feasible set;
    the premise bounds are reused likewise, from the stored default design). Entries gain the
    keys they lack (``objective``, ``feasible``, ``ctc_poles``), computed from the stored gains.
    ``reuse=False`` designs everything afresh.

    Parameters
    ----------
    omegas : sequence of float, optional
        The tuning frequencies designed [rad/s].
    path : path, optional
        The gains file written (and read with ``reuse``).
    default_omega : float, optional
        The file's default omega [rad/s].
    objectives : sequence of str, optional
        The design objectives (:data:`biglide.lmi.OBJECTIVES`).
    reuse : bool, optional
        Keep the stored entries whose request is unchanged.
    log : callable, optional
        Called with a line of progress text.
    **spec_kw
        Further :class:`PdcDesignSpec` fields of every design.

    Returns
    -------
    pathlib.Path
    """
    for o in objectives:
        check_objective(o)
    old = {}
    if reuse and Path(path).is_file():
        for d in load_gains_file(path)["designs"]:
            old[json.dumps(d["spec"], sort_keys=True)] = d
    base = PdcDesignSpec(omega=float(default_omega), **spec_kw)
    base.validate()

    def key(spec):
        return json.dumps(spec.as_dict(), sort_keys=True)

    stored = old.get(key(base))
    if stored is not None and stored.get("feasible", True):
        bounds = LambdaBounds.from_dict(stored["lambda_bounds"])
    else:
        bounds = design_pdc(base).bounds
    params = Parameters(**base.params).nominal()
    entries = []
    for objective in objectives:
        for w in sorted(set(float(v) for v in omegas) | {float(default_omega)}):
            spec = replace(base, omega=w, objective=objective)
            d = old.get(key(spec))
            if d is not None and LambdaBounds.from_dict(d["lambda_bounds"]) == bounds:
                d = dict(d)
                d.setdefault("objective", objective)
                d.setdefault("feasible", True)
                if d["feasible"] and "ctc_poles" not in d:
                    F = [rule["F"] for rule in d["rules"]]
                    d["ctc_poles"] = _ctc_summary(ctc_distance(F, params, bounds, w))
                how = "kept"
            else:
                try:
                    d = gains_to_dict(design_pdc(spec, bounds=bounds))
                    how = "designed"
                except PdcInfeasibleError as exc:
                    d = infeasible_entry(exc, bounds)
                    how = "infeasible"
            if log:
                log(f"{objective} omega {w:g}: {how}")
            entries.append(d)
    return write_gains_file(entries, path, default_omega)


# -- the design as FMU parameters, and its certificate ----------------------------------------------

#: The extended state the gains act on: the columns c = 1..6 of ``K[i,r,c]``.
STATE = ("q1", "q2", "dq1", "dq2", "xi1", "xi2")
#: The unit of each column of the gains (u = -F xbar in N).
GAIN_UNITS = ("N/m", "N/m", "N.s/m", "N.s/m", "N/m.s", "N/m.s")
RULES = 4
"""the number of rules (premises lambda1, lambda2: low/high each)"""


def gain_name(i: int, r: int, c: int) -> str:
    """The PDC FMU's parameter of one gain entry.

    Parameters
    ----------
    i : int
        The rule, 1 to 4.
    r : int
        The row (actuator), 1 or 2.
    c : int
        The column (state q1, q2, dq1, dq2, xi1, xi2), 1 to 6.

    Returns
    -------
    str
        ``"K[i,r,c]"``.
    """
    return f"K[{i},{r},{c}]"


def lyapunov_name(r: int, c: int) -> str:
    """The PDC FMU's parameter of one entry of the Lyapunov matrix.

    Parameters
    ----------
    r, c : int
        Row and column, 1 to 6.

    Returns
    -------
    str
        ``"P[r,c]"``.
    """
    return f"P[{r},{c}]"


#: Every gain parameter, rule by rule, row by row (the FMU declares them in this order).
GAIN_NAMES = tuple(
    gain_name(i, r, c) for i in range(1, RULES + 1) for r in (1, 2) for c in range(1, 7)
)
#: Every entry of the Lyapunov matrix, row by row.
LYAPUNOV_NAMES = tuple(lyapunov_name(r, c) for r in range(1, 7) for c in range(1, 7))
#: The premise bounds [N/m] (lo1, hi1, lo2, hi2) as FMU parameters.
PREMISE_NAMES = ("lambda_lo[1]", "lambda_hi[1]", "lambda_lo[2]", "lambda_hi[2]")
#: The design's description the certificate needs: FMU parameter -> (:class:`PdcDesignSpec`
#: field, unit, meaning); 0 for a set the design does not have.
SPEC_PARAMETERS = {
    "decay_ratio": (
        "decay_ratio",
        "1",
        "decay rate of the fuzzy closed loop / omega (0: no decay set)",
    ),
    "disk_ratio": (
        "disk_ratio",
        "1",
        "radius of the pole disk centred at -omega, / omega (0: no disk)",
    ),
    "u_max": (
        "u_max",
        "N",
        "feedback budget per actuator on the error ellipsoid (0: no saturation set)",
    ),
    "e_max": (
        "e_max",
        "m",
        "position error box of the saturation set; scales the certificate's coordinates",
    ),
}
#: The PDC FMU's Integer parameter ``gains_source``.
GAINS_SOURCES = {0: "embedded", 1: "given"}
#: The PDC FMU's Integer parameter ``certificate``: what a violated LMI does at initialisation.
CERTIFICATE_MODES = {0: "refuse", 1: "warn"}
#: The plant a design may be made for (``--set plant.NAME=VALUE``): the controllers' nominal
#: model and the payload range of the premise bounds [kg].
PLANT_NAMES = (*MODEL_NAMES, "delta_m_max")
#: The CTC FMU's gains per axis (the PID of :func:`biglide.control.ctc_gains`).
CTC_GAIN_NAMES = ("Kp[1]", "Kd[1]", "Ki[1]", "Kp[2]", "Kd[2]", "Ki[2]")
CTC_GAIN_UNITS = ("1/s2", "1/s", "1/s3", "1/s2", "1/s", "1/s3")
"""units of :data:`CTC_GAIN_NAMES` (they act on the acceleration: v = ddq_ref + Kd de + Kp e + Ki z)"""


class CertificateViolation(NamedTuple):
    """One LMI of Theorem 1 that the given gains and Lyapunov matrix do not satisfy."""

    condition: str  # the LMI's name (biglide.lmi.lmi_blocks): "decay[1,2]", "sat[rule 3, input 1]"
    meaning: str  # what it guarantees
    rules: tuple  # the rules (1-based) it involves
    largest: float  # largest eigenvalue of the matrix that must be negative (semi)definite
    allowed: float  # the largest eigenvalue allowed (strict: below 0; sat/box: 1e-7)

    @property
    def margin(self) -> float:
        """``allowed - largest``: negative, by how much the condition fails."""
        return self.allowed - self.largest

    def message(self) -> str:
        """The violation in one sentence.

        Returns
        -------
        str
            The condition, the rules and the margin.
        """
        rules = (
            ("rule " if len(self.rules) == 1 else "rules ") + " and ".join(map(str, self.rules))
            if self.rules
            else "all rules"
        )
        bound = "< 0" if self.allowed == 0.0 else f"<= {self.allowed:g}"
        return (
            f"LMI {self.condition} ({self.meaning}; {rules}) violated: largest eigenvalue "
            f"{self.largest:.4g}, must be {bound} (margin {self.margin:.4g})"
        )


class CertificateError(ValueError):
    """Given gains that Theorem 1's LMIs do not certify.

    Parameters
    ----------
    violations : list of CertificateViolation
        The violated conditions, worst first (at least one).
    """

    def __init__(self, violations: list):
        self.violations = violations
        worst = violations[0]
        more = f"; {len(violations) - 1} more violated" if len(violations) > 1 else ""
        super().__init__(f"the PDC certificate fails: {worst.message()}{more}")


_STRICT_ALLOWED, _LOOSE_ALLOWED = 0.0, 1e-7  # lmis_satisfied's acceptance rule


def _meaning(set_name: str, decay_ratio, disk_ratio, u_max) -> str:
    return {
        "P": "Lyapunov matrix positive definite",
        "decay": f"stability with decay rate {decay_ratio:g} omega (Theorem 1, eq. 27)",
        "disk": f"pole region: disk of centre -omega, radius {disk_ratio:g} omega",
        "sat": f"saturation: feedback within u_max = {u_max:g} N on the ellipsoid",
        "box": "saturation: the ellipsoid contains the error box",
    }[set_name]


def _rules_of(name: str) -> tuple:
    """The rules an LMI's name involves: ``decay[1,2]`` -> (1, 2), ``disk[3,3]`` -> (3,),
    ``sat[rule 4, input 1]`` -> (4,), ``P > 0`` -> ()."""
    import re

    pair = re.match(r"^\w+\[(\d+),(\d+)\]$", name)
    if pair:
        i, j = int(pair[1]), int(pair[2])
        return (i,) if i == j else (i, j)
    rule = re.match(r"^sat\[rule (\d+)", name)
    return (int(rule[1]),) if rule else ()


def certificate_violations(
    F, P, params: Parameters, bounds, *, omega, e_max, u_max=None, decay_ratio=None, disk_ratio=None
) -> list:
    """The LMIs of Theorem 1 that gains ``F`` and Lyapunov matrix ``P`` violate (numpy only).

    Parameters
    ----------
    F : array_like, shape (4, 2, 6)
        The rules' gains [SI, :data:`GAIN_UNITS`], ``u = -sum h_i F_i xbar``.
    P : array_like, shape (6, 6)
        The Lyapunov matrix in the design's scaled coordinates (:class:`_Scaling`: state / error
        box, time * omega, input / u_max), as the design solved it (``lmi.P_scaled``).
    params : Parameters
        The controller's nominal model: the TS model is built from it.
    bounds : tuple of float
        The premise bounds (lo1, hi1, lo2, hi2) [N/m].
    omega, e_max : float
        Tuning frequency [rad/s] and error box [m] (the coordinates).
    u_max, decay_ratio, disk_ratio : float or None
        The feedback budget [N] and the region; None: the design has no such set.

    Returns
    -------
    list of CertificateViolation
        Worst first (empty: certified): every rule pair's stability conditions, the pole
        region, the saturation conditions, and P symmetric and positive definite.
    """
    import numpy as np

    F = np.asarray(F, float)
    P = np.asarray(P, float)
    if F.shape != (RULES, 2, 6) or P.shape != (6, 6):
        raise ValueError(f"certificate: F must be 4 x 2 x 6 and P 6 x 6 (got {F.shape}, {P.shape})")
    asym = float(np.max(np.abs(P - P.T)))
    if not np.all(np.isfinite(P)) or not np.all(np.isfinite(F)):
        raise ValueError("certificate: the gains and the Lyapunov matrix must be finite")
    out = []
    if asym > 1e-9 * max(1.0, float(np.max(np.abs(P)))):
        out.append(CertificateViolation("P = P^T", "Lyapunov matrix symmetric", (), asym, 0.0))
    rows = _certificate_rows(F, P, params, bounds, omega, e_max, u_max, decay_ratio, disk_ratio)
    for name, set_name, largest, allowed in rows:
        if (largest >= allowed) if _is_strict_name(name) else (largest > allowed):
            meaning = _meaning(set_name, decay_ratio, disk_ratio, u_max)
            out.append(CertificateViolation(name, meaning, _rules_of(name), largest, allowed))
    return sorted(out, key=lambda v: v.margin)


def _certificate_rows(F, P, params, bounds, omega, e_max, u_max, decay_ratio, disk_ratio) -> list:
    """(name, set, largest eigenvalue, allowed) of every LMI of :func:`biglide.lmi.lmi_blocks`
    (the matrices the design solved) for SI gains F and the scaled P: the TS model of
    ``params`` with premise ``bounds``, in the coordinates of :class:`_Scaling`."""
    import numpy as np

    lo1, hi1, lo2, hi2 = (float(v) for v in bounds)
    lb = LambdaBounds(lo1, hi1, lo2, hi2)
    Abar, Bbar = _extended(*ts_vertex_matrices(params.nominal(), lb))
    us = float(u_max) if u_max is not None else GAMMA_MAX
    scaled = _Scaling.of(Abar, Bbar, float(omega), float(e_max), us)
    lmi = scaled.problem(decay_ratio, disk_ratio, u_max is not None, 0.0)
    P = np.asarray(P, float)
    M = [(np.asarray(Fi, float) @ scaled.T / us) @ P for Fi in F]
    return [
        (
            name,
            set_name,
            float(np.linalg.eigvalsh(np.asarray(X, float)).max()),
            _STRICT_ALLOWED if strict else _LOOSE_ALLOWED,
        )
        for name, set_name, X, strict in lmi_blocks(lmi, P, M, "numpy")
    ]


def _is_strict_name(name: str) -> bool:
    return not (name.startswith("sat") or name.startswith("box"))


def _none_if_zero(value) -> float | None:
    return None if float(value) == 0.0 else float(value)


def gains_of_parameters(values) -> PdcGains:
    """The :class:`biglide.control.PdcGains` of the PDC FMU's given design.

    Parameters
    ----------
    values : mapping of str to float
        At least ``omega``, :data:`PREMISE_NAMES` and :data:`GAIN_NAMES`.

    Returns
    -------
    PdcGains
        The premise bounds [N/m] and the four 2 x 6 gains.
    """
    from .control import PdcGains

    F = tuple(
        tuple(tuple(float(values[gain_name(i, r, c)]) for c in range(1, 7)) for r in (1, 2))
        for i in range(1, RULES + 1)
    )
    lo1, hi1, lo2, hi2 = (float(values[n]) for n in PREMISE_NAMES)
    return PdcGains(float(values["omega"]), lo1, hi1, lo2, hi2, F)


def check_parameters(values, params: Parameters) -> list:
    """:func:`certificate_violations` of the PDC FMU's given design (its parameter values).

    Parameters
    ----------
    values : mapping of str to float
        ``omega``, :data:`SPEC_PARAMETERS`, :data:`PREMISE_NAMES`, :data:`GAIN_NAMES` and
        :data:`LYAPUNOV_NAMES`.
    params : Parameters
        The controller's nominal model.

    Returns
    -------
    list of CertificateViolation
        Worst first; empty when Theorem 1's LMIs hold.

    Raises
    ------
    ValueError
        A description value outside its range (the message names the parameter).
    """
    for name in ("omega", "e_max"):
        v = float(values[name])
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"parameter {name}={v!r}: allowed: a finite number > 0")
    for name in ("decay_ratio", "disk_ratio", "u_max"):
        v = float(values[name])
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(
                f"parameter {name}={v!r}: allowed: a finite number >= 0 (0: no such set)"
            )
    g = gains_of_parameters(values)
    P = [[float(values[lyapunov_name(r, c)]) for c in range(1, 7)] for r in range(1, 7)]
    return certificate_violations(
        g.F,
        P,
        params,
        (g.lo1, g.hi1, g.lo2, g.hi2),
        omega=g.omega,
        e_max=float(values["e_max"]),
        u_max=_none_if_zero(values["u_max"]),
        decay_ratio=_none_if_zero(values["decay_ratio"]),
        disk_ratio=_none_if_zero(values["disk_ratio"]),
    )


def entry_parameters(entry: dict) -> dict[str, float | int]:
    """The PDC FMU's parameter values (``gains_source`` = 1) of one feasible gains-file entry.

    Parameters
    ----------
    entry : dict
        A design of the gains JSON (:func:`gains_to_dict`, or one of the embedded file's).

    Returns
    -------
    dict of str to float or int
        ``gains_source``, ``omega``, ``design`` (the objective's code), :data:`SPEC_PARAMETERS`,
        :data:`PREMISE_NAMES`, :data:`GAIN_NAMES`, :data:`LYAPUNOV_NAMES` and the nominal model
        (:data:`biglide.parameters.MODEL_NAMES`) the design was made for.
    """
    if entry.get("feasible", True) is False:
        raise ValueError(f"omega={entry['omega']:g} rad/s: the stored design is infeasible")
    spec = entry["spec"]
    values: dict[str, float | int] = {
        "gains_source": 1,
        "omega": float(entry["omega"]),
        "design": OBJECTIVES.index(_entry_objective(entry)),
    }
    for name, (field_name, _unit, _meaning) in SPEC_PARAMETERS.items():
        v = spec[field_name]
        values[name] = 0.0 if v is None else float(v)
    lb = entry["lambda_bounds"]
    values.update(zip(PREMISE_NAMES, (float(lb[k]) for k in ("lo1", "hi1", "lo2", "hi2"))))
    for i, rule in enumerate(entry["rules"], start=1):
        for r, row in enumerate(rule["F"], start=1):
            for c, v in enumerate(row, start=1):
                values[gain_name(i, r, c)] = float(v)
    for r, row in enumerate(entry["lmi"]["P_scaled"], start=1):
        for c, v in enumerate(row, start=1):
            values[lyapunov_name(r, c)] = float(v)
    model = Parameters(**spec["params"])
    values.update({n: float(getattr(model, n)) for n in MODEL_NAMES})
    return values


def fmu_parameters(design: PdcDesign) -> dict[str, float | int]:
    """:func:`entry_parameters` of a design just computed (the same values as its gains-file entry).

    Parameters
    ----------
    design : PdcDesign
        From :func:`design_pdc`.

    Returns
    -------
    dict of str to float or int
        The PDC FMU's parameter values for it.
    """
    return entry_parameters(gains_to_dict(design))


def spec_for_plant(spec: PdcDesignSpec, plant: dict | None = None) -> PdcDesignSpec:
    """``spec`` designed for another plant: the nominal model with ``plant``'s values.

    Parameters
    ----------
    spec : PdcDesignSpec
        The design request.
    plant : dict of str to float, optional
        Some of :data:`PLANT_NAMES` [SI]: the model's parameters (a slider mass ``m1``, ``m2``
        keeps the actuator mass and moves the link-side one, as
        :func:`biglide.parameters.controller_model`) and ``delta_m_max``, the payload range of
        the premise bounds [kg].

    Returns
    -------
    PdcDesignSpec
        With ``params`` (and ``delta_m_max``) changed.

    Raises
    ------
    ValueError
        An unknown name or a value outside its range (the message names it).
    """
    if not plant:
        return spec
    for name, value in plant.items():
        if name not in PLANT_NAMES:
            raise ValueError(
                f"plant.{name}={value!r}: unknown plant parameter; allowed: "
                + ", ".join(f"plant.{n}" for n in PLANT_NAMES)
            )
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"plant.{name}={value!r}: allowed: a number")
    model = {k: float(v) for k, v in plant.items() if k in MODEL_NAMES}
    params = controller_model(model, Parameters(**spec.params)).as_dict()
    changes: dict[str, Any] = {"params": params}
    if "delta_m_max" in plant:
        dm = float(plant["delta_m_max"])
        if not (math.isfinite(dm) and dm >= 0):
            raise ValueError(f"plant.delta_m_max={dm!r} kg: allowed: a finite payload >= 0 kg")
        changes["delta_m_max"] = dm
    out = replace(spec, **changes)
    out.validate()
    return out


def design_parameters(
    spec: PdcDesignSpec, plant: dict[str, float] | None = None
) -> dict[str, float | int]:
    """The PDC FMU's parameter values (``gains_source`` = 1 included) for one design.

    Parameters
    ----------
    spec : PdcDesignSpec
        The design request.
    plant : dict of str to float, optional
        The plant it is for (:func:`spec_for_plant`); default the spec's own (nominal).

    Returns
    -------
    dict of str to float or int
        FMU parameter name -> value (:func:`entry_parameters`).

    Raises
    ------
    PdcInfeasibleError
        The LMIs are infeasible (as :func:`design_pdc`).
    ValueError
        A bad request (the message names the field).
    """
    return fmu_parameters(design_pdc(spec_for_plant(spec, plant)))


def ctc_design_parameters(
    omega: float, plant: dict[str, float] | None = None
) -> dict[str, float | int]:
    """The CTC FMU's parameter values (``gains_source`` = 1) for tuning frequency ``omega``.

    Parameters
    ----------
    omega : float
        The triple pole at -omega [rad/s] of each axis' error dynamics.
    plant : dict of str to float, optional
        The CTC's nominal model (some of :data:`biglide.parameters.MODEL_NAMES`).

    Returns
    -------
    dict of str to float or int
        ``gains_source``, ``omega``, :data:`CTC_GAIN_NAMES` and the nominal model.
    """
    from .control import ctc_gains

    Kp, Kd, Ki = ctc_gains(float(omega))
    values: dict[str, float | int] = {"gains_source": 1, "omega": float(omega)}
    values.update(zip(CTC_GAIN_NAMES, (Kp, Kd, Ki, Kp, Kd, Ki)))
    for name, value in (plant or {}).items():
        if name not in MODEL_NAMES:
            raise ValueError(
                f"plant.{name}={value!r}: unknown CTC model parameter; allowed: "
                + ", ".join(f"plant.{n}" for n in MODEL_NAMES)
            )
    model = controller_model({k: float(v) for k, v in (plant or {}).items()})
    values.update({n: float(getattr(model, n)) for n in MODEL_NAMES})
    return values


# -- report ---------------------------------------------------------------------------------------------


def report_markdown(design: PdcDesign) -> str:
    """A Markdown report of a design: inputs, premise bounds, gains and checks.

    Parameters
    ----------
    design : PdcDesign

    Returns
    -------
    str
    """
    import numpy as np

    s, b = design.spec, design.bounds
    a = Parameters(**s.params).a
    lines = [f"# PDC design report (omega = {s.omega:g} rad/s)", ""]
    lines += ["## Inputs", "", "```json", json.dumps(s.as_dict(), indent=1), "```", ""]
    lines += [
        "## Premise bounds (lambda, eq. 17)",
        "",
        "| premise | lower [N/m] | upper [N/m] | lower, leg force a*lambda [N] | upper [N] |",
        "|---|---|---|---|---|",
        f"| lambda1 | {b.lo1:.6g} | {b.hi1:.6g} | {a * b.lo1:.6g} | {a * b.hi1:.6g} |",
        f"| lambda2 | {b.lo2:.6g} | {b.hi2:.6g} | {a * b.lo2:.6g} | {a * b.hi2:.6g} |",
        "",
        f"Before the margin: {tuple(round(float(v), 6) for v in b.raw)} N/m. Method: {b.method}.",
        f"Arg-extremes (q1, q2, delta_m): {b.where}.",
        "",
    ]
    lines += [
        "## TS model",
        "",
        f"M_q = {np.round(np.array(design.Mq).reshape(2, 2), 6).tolist()} kg (constant: exact), "
        f"N_q = diag{tuple(design.b)} N s/m (exact).",
        "",
    ]
    strict = {
        k: v for k, v in design.checks.items() if not (k.startswith("sat") or k.startswith("box"))
    }
    loose = {k: v for k, v in design.checks.items() if k not in strict}
    lines += [
        "## LMIs",
        "",
        f"Solver {design.solver}, status {design.status}; compile+solve {design.times['lmi']:.3f} s, "
        f"bounds {design.times['bounds']:.3f} s. cond(P) = {design.cond_P:.4g} (scaled coordinates), "
        f"{design.cond_P_si:.4g} (SI).",
        "",
        f"Largest eigenvalue (numpy eigvalsh) over the strict LMIs: {max(strict.values()):.4g} "
        f"(required <= -eps = {-s.eps:g}); over the saturation/box LMIs: "
        f"{max(loose.values()) if loose else float('nan'):.4g} (required <= 0).",
        "",
        "| LMI | largest eigenvalue |",
        "|---|---|",
    ]
    lines += [f"| {k} | {v:.4g} |" for k, v in design.checks.items()]
    lines += ["", "## Closed-loop eigenvalues per vertex (Abar_i - Bbar Fbar_i) [rad/s]", ""]
    for i, ev in enumerate(design.eigenvalues):
        evs = ", ".join(
            f"{z.real:.2f}{z.imag:+.2f}j" for z in sorted(ev, key=lambda z: (z.real, z.imag))
        )
        lines.append(f"- rule {i + 1} {RULE_NAMES[i]}: {evs}  (max Re {max(ev.real):.2f})")
    lines += [
        "",
        "Largest real part of the cross terms Abar_i - Bbar Fbar_j (i != j; not required to "
        "be stable individually): "
        + ", ".join(f"{k}: {max(ev.real):.1f}" for k, ev in design.cross_eigenvalues.items()),
        "",
    ]
    c = design.ctc
    if c:
        lines += [
            f"## Distance to the CTC's poles (triple pole at -{s.omega:g} rad/s per actuator)",
            "",
            f"Objective {s.objective!r}: max |s + omega| over the vertex poles {c['max_pole_distance']:.4g} "
            f"rad/s ({c['relative_pole_distance']:.3g} omega); characteristic polynomial vs "
            f"(s + omega)^6: largest relative coefficient error {c['charpoly_rel_error']:.3g}; gains vs the "
            f"CTC's pole-placement gains of each vertex: {c['gain_rel_distance']:.3g} (relative, Frobenius).",
            "",
        ]
    if design.matching:
        m = design.matching
        lines += [
            (
                "Exact matching: the PDC's gains are the CTC's pole-placement gains of each vertex, "
                "certified by the LMIs."
                if m["exact"]
                else f"Exact matching is not feasible: {m.get('why', '')}; the design minimises "
                f"sum_i ||M_i - F_ctc,i P||_F = {m['objective_value']:.4g} (scaled coordinates)."
            ),
            "",
        ]
    lines += ["## Gains (u = -sum h_i Fbar_i xbar, xbar = (q1, q2, dq1, dq2, xi1, xi2))", ""]
    for i, Fi in enumerate(design.F):
        lines.append(
            f"- rule {i + 1}: `{np.array2string(np.asarray(Fi), precision=5, max_line_width=200)}`"
        )
    return "\n".join(lines) + "\n"


# -- CLI ---------------------------------------------------------------------------------------------------

DEFAULT_OUTPUT = "pdc_design.json"

#: The options of one design (``dest``, flag): not allowed with ``--embedded``, which designs
#: the embedded file's fixed set with the default parameters.
_DESIGN_OPTIONS = (
    ("omega", "--omega"),
    ("output", "--output"),
    ("decay_ratio", "--decay-ratio"),
    ("disk_ratio", "--disk-ratio"),
    ("u_max", "--u-max"),
    ("e_max", "--e-max"),
    ("delta_m_max", "--delta-m-max"),
    ("objective", "--objective"),
    ("set", "--set"),
)
#: The output suffix that writes an SSP parameter set for the FMU instead of the gains JSON.
SSV_SUFFIX = ".ssv"
#: The name of the parameter set a ``.ssv`` output holds (the instance it is for).
SSV_NAME = {"pdc": "controller", "ctc": "controller"}


def _parser() -> argparse.ArgumentParser:
    s = PdcDesignSpec
    p = argparse.ArgumentParser(
        prog="cosim design pdc",
        description="Design the TS-PDC gains (LMIs of Theorem 1) and write the report.",
    )
    p.add_argument(
        "--omega",
        type=float,
        action="append",
        help=f"tuning frequency [rad/s] (default {DEFAULT_OMEGA:g}); repeat for several designs in one "
        f"file (each omega once)",
    )
    p.add_argument(
        "--output",
        "-o",
        default=None,
        help=f"gains/report JSON to write (default {DEFAULT_OUTPUT}; a markdown report is written "
        f"beside it, .md); a path ending in {SSV_SUFFIX}: an SSP 1.0 parameter set of the PDC FMU "
        "(gains_source = 1, the gains, the Lyapunov matrix, the design's description and plant)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=None,
        metavar="plant.NAME=VALUE",
        help="the plant the design is for (repeatable): NAME one of "
        + ", ".join(PLANT_NAMES)
        + " [SI]; default the nominal robot",
    )
    p.add_argument(
        "--decay-ratio",
        type=float,
        default=None,
        help=f"decay rate / omega (default {s.decay_ratio:g})",
    )
    p.add_argument(
        "--disk-ratio",
        type=float,
        default=None,
        help=f"radius of the pole disk / omega (default {s.disk_ratio:g})",
    )
    p.add_argument(
        "--u-max", type=float, default=None, help=f"feedback budget [N] (default {s.u_max:g})"
    )
    p.add_argument(
        "--e-max",
        type=float,
        default=None,
        help=f"error box of the saturation set [m] (default {s.e_max:g})",
    )
    p.add_argument(
        "--delta-m-max", type=float, default=None, help="worst-case payload of the bounds [kg]"
    )
    p.add_argument(
        "--objective",
        default=None,
        help="LMI objective: "
        + ", ".join(OBJECTIVES)
        + f" (default {s.objective}; docs/controllers.md)",
    )
    p.add_argument(
        "--embedded",
        action="store_true",
        help=f"regenerate the gains file embedded in the PDC FMU ({GAINS_FILE}): omega in "
        f"{', '.join(f'{w:g}' for w in EMBEDDED_OMEGAS)} rad/s for each objective, the default "
        f"design parameters (no other option but --fresh)",
    )
    p.add_argument(
        "--fresh",
        action="store_true",
        help="with --embedded: design every entry afresh (default: keep the stored entries whose "
        "spec is unchanged, bit for bit)",
    )
    return p


def _check_output(text: str) -> Path:
    """Refuse an ``--output`` the design could not be written to (before designing)."""
    where, path = f"--output {text!r}", Path(text)
    if not text.strip():
        raise ValueError(f"{where}: empty; allowed: a file path, e.g. {DEFAULT_OUTPUT}")
    if path.is_dir():
        raise ValueError(
            f"{where}: is a directory; allowed: a file path, e.g. {path / DEFAULT_OUTPUT}"
        )
    md, tmp = path.with_suffix(".md"), path.with_name(path.name + ".tmp")
    if md == path:
        raise ValueError(
            f"{where}: the markdown report is written beside the JSON with the suffix .md, here the "
            f"same file; allowed: a path not ending in .md, e.g. {path.with_suffix('.json')}"
        )
    for p, what in ((md, "the markdown report"), (tmp, "the temporary file")):
        if p.is_dir():
            raise ValueError(
                f"{where}: {what} would be written to {p}, which is a directory; allowed: "
                f"another --output"
            )
    probe = path.parent
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise ValueError(
            f"{where}: cannot be created: {probe} is a file, not a directory; allowed: a path "
            f"in a directory"
        )
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ValueError(f"{where}: cannot be written: {probe}: permission denied")
    return path


def _plant_of(settings, names=PLANT_NAMES) -> dict[str, float]:
    """The ``--set plant.NAME=VALUE`` options as {NAME: VALUE}; ValueError naming a bad one."""
    plant: dict[str, float] = {}
    for text in settings or ():
        key, eq, value = text.partition("=")
        name = key.strip().removeprefix("plant.")
        allowed = ", ".join(f"plant.{n}" for n in names)
        if not eq or not key.strip().startswith("plant.") or name not in names:
            raise ValueError(
                f"--set {text!r}: allowed: plant.NAME=VALUE with NAME one of {allowed}"
            )
        try:
            number = float(value)
        except ValueError:
            raise ValueError(f"--set {text!r}: {value!r} is not a number") from None
        if not math.isfinite(number):
            raise ValueError(f"--set {text!r}: allowed: a finite number")
        if name in plant:
            raise ValueError(f"--set plant.{name} given twice; allowed: each name once")
        plant[name] = number
    return plant


def _check_args(args) -> tuple[list[PdcDesignSpec], Path | None]:
    """Every option checked before any design (ValueError naming it); the specs and output."""
    if args.embedded:
        flags = [flag for dest, flag in _DESIGN_OPTIONS if getattr(args, dest) is not None]
        if flags:
            raise ValueError(
                f"--embedded with {', '.join(flags)}: --embedded regenerates {GAINS_FILE} (the fixed "
                f"omegas, every objective, the default parameters) and takes no other option but "
                f"--fresh; allowed: --embedded [--fresh], or {', '.join(flags)} without --embedded"
            )
        return [], None
    if args.fresh:
        raise ValueError(
            "--fresh: allowed only with --embedded (it re-solves the embedded file's entries)"
        )
    omegas = args.omega or [DEFAULT_OMEGA]
    for i, w in enumerate(omegas):
        if w in omegas[:i]:
            raise ValueError(
                f"--omega {w:g} given twice; allowed: each omega once (one design each)"
            )
    if args.delta_m_max is not None and not (
        math.isfinite(args.delta_m_max) and args.delta_m_max >= 0
    ):
        raise ValueError(f"--delta-m-max {args.delta_m_max!r}: allowed: a finite payload >= 0 kg")
    given = {
        k: getattr(args, k)
        for k in ("decay_ratio", "disk_ratio", "u_max", "e_max", "delta_m_max", "objective")
        if getattr(args, k) is not None
    }
    plant = _plant_of(args.set)
    if "delta_m_max" in plant and args.delta_m_max is not None:
        raise ValueError(
            "--delta-m-max and --set plant.delta_m_max: the same payload range twice; allowed: one"
        )
    specs = [spec_for_plant(PdcDesignSpec(omega=w, **given), plant) for w in omegas]
    for spec in specs:
        spec.validate()
    out = _check_output(DEFAULT_OUTPUT if args.output is None else args.output)
    if out.suffix == SSV_SUFFIX and len(specs) > 1:
        raise ValueError(
            f"--output {str(out)!r} with {len(specs)} values of --omega: a parameter set holds one "
            f"design; allowed: one --omega, or a .json output"
        )
    return specs, out


def certificate_markdown(values: dict, params: Parameters) -> str:
    """The report's section on the certificate the PDC FMU checks at initialisation.

    Parameters
    ----------
    values : dict of str to float or int
        The FMU's parameter values of the design (:func:`fmu_parameters`).
    params : Parameters
        The nominal model the FMU builds its TS model from.

    Returns
    -------
    str
        Markdown: the LMIs checked, whether all hold, and the tightest ones.
    """
    violations = check_parameters(values, params)
    g = gains_of_parameters(values)
    F = g.F
    P = [[float(values[lyapunov_name(r, c)]) for c in range(1, 7)] for r in range(1, 7)]
    near = certificate_margins(F, P, params, (g.lo1, g.hi1, g.lo2, g.hi2), values)
    lines = ["## Certificate (what the PDC FMU checks at initialisation)", ""]
    lines.append(
        f"The FMU rebuilds the TS model from its nominal-model parameters and the premise bounds "
        f"lambda_lo/hi, and evaluates the {len(near)} LMIs of Theorem 1 (every rule pair's decay "
        f"conditions, the disk, the saturation and box sets, P > 0) for the given K and P "
        f"with numpy eigenvalues: "
        + (
            "all hold."
            if not violations
            else f"{len(violations)} FAIL: " + "; ".join(v.message() for v in violations[:3])
        )
    )
    lines += ["", "| tightest LMIs | largest eigenvalue | allowed | margin |", "|---|---|---|---|"]
    for name, largest, allowed in near[:8]:
        lines.append(f"| {name} | {largest:.4g} | {allowed:g} | {allowed - largest:.4g} |")
    return "\n".join(lines) + "\n"


def certificate_margins(F, P, params: Parameters, bounds, values: dict) -> list:
    """Every LMI of the certificate as (name, largest eigenvalue, allowed), tightest first.

    Parameters
    ----------
    F, P, params, bounds
        As :func:`certificate_violations`.
    values : dict
        The description parameters (``omega``, :data:`SPEC_PARAMETERS`).

    Returns
    -------
    list of tuple
        ``(name, largest, allowed)`` sorted by the margin ``allowed - largest``.
    """

    rows = _certificate_rows(
        F,
        P,
        params,
        bounds,
        float(values["omega"]),
        float(values["e_max"]),
        _none_if_zero(values["u_max"]),
        _none_if_zero(values["decay_ratio"]),
        _none_if_zero(values["disk_ratio"]),
    )
    return sorted(
        ((name, largest, allowed) for name, _set, largest, allowed in rows),
        key=lambda row: row[2] - row[1],
    )


def _write_ssv(designs, out: Path, write_ssv) -> list:
    """The parameter set and its report; returns what was written. For a design made for
    another plant than the nominal one, the report and a printed line say what the nominal
    design's certificate says on that plant."""
    design = designs[0]
    values = fmu_parameters(design)
    params = Parameters(**design.spec.params)
    nominal_section = ""
    if params.nominal() != NOMINAL.nominal():
        nominal_section = _nominal_on_this_plant(design, params)
    write_ssv(out, SSV_NAME["pdc"], values)
    md = out.with_suffix(".md")
    md.write_text(
        report_markdown(design) + "\n" + certificate_markdown(values, params) + nominal_section
    )
    return [str(out), str(md)]


def usability(design: PdcDesign) -> str:
    """Whether a design can be used, in one line: its certificate (Theorem 1's LMIs for its
    gains and Lyapunov matrix, on its plant), checked as the PDC FMU checks it at
    initialisation, whatever the solver's status said (``optimal_inaccurate`` included).

    Parameters
    ----------
    design : PdcDesign
        A design of :func:`design_pdc`.

    Returns
    -------
    str
        ``"usable: ..."`` or ``"NOT usable: the certificate fails: ..."``.
    """
    values = fmu_parameters(design)
    violations = check_parameters(values, Parameters(**design.spec.params))
    if not violations:
        return "usable: the certificate holds (Theorem 1's LMIs, checked as the PDC FMU will)"
    return f"NOT usable: the certificate fails: {violations[0].message()}"


def _nominal_on_this_plant(design: PdcDesign, params: Parameters) -> str:
    """The same request designed for the nominal plant, and its certificate on ``params``'s
    plant (printed in one line; returned as the report's section): what designing for the
    plant changes."""
    nominal_spec = replace(design.spec, params=NOMINAL.nominal().as_dict())
    try:
        nominal_values = design_parameters(nominal_spec)
    except PdcInfeasibleError as exc:
        line = f"the nominal plant's design is infeasible ({exc})"
    else:
        v = check_parameters(nominal_values, params)
        line = (
            "the nominal plant's design is certified on this plant too"
            if not v
            else f"the nominal plant's design is NOT certified on this plant: {v[0].message()}"
            + (f"; {len(v) - 1} more violated" if len(v) > 1 else "")
        )
    print(f"beside it: {line}")
    changed = {
        k: (getattr(NOMINAL.nominal(), k), getattr(params.nominal(), k))
        for k in NOMINAL.nominal().as_dict()
        if getattr(NOMINAL.nominal(), k) != getattr(params.nominal(), k)
    }
    rows = "".join(f"| {k} | {a!r} | {b!r} |\n" for k, (a, b) in changed.items())
    return (
        "\n## The nominal design on this plant\n\n"
        f"This design is for a plant that differs from the nominal one:\n\n"
        f"| parameter | nominal | this plant |\n|---|---:|---:|\n{rows}\n"
        f"The same request designed for the nominal plant, checked on this plant: {line}.\n"
    )


def _write_design(designs, out: Path, write_ssv=None) -> int:
    """The gains JSON (or the .ssv) and the markdown report; a failure is a message (exit 1), no
    temporary file left."""
    md = out.with_suffix(".md")
    written = []
    try:
        if out.suffix == SSV_SUFFIX:
            written = _write_ssv(designs, out, write_ssv)
        else:
            write_gains_file(designs, out)
            written.append(str(out))
            md.write_text("\n".join(report_markdown(d) for d in designs))
    except OSError as exc:
        try:
            out.with_name(out.name + ".tmp").unlink(missing_ok=True)
        except OSError:
            pass
        target = exc.filename or (md if written else out)
        print(
            f"cosim design pdc: cannot write {target}: {exc.strerror or exc} (the design was computed; "
            + (f"{written[0]} was written)" if written else "nothing was written)"),
            file=sys.stderr,
        )
        return 1
    for d in designs:
        print(
            f"omega {d.spec.omega:g} rad/s: {d.solver} {d.status}, worst strict LMI eigenvalue "
            f"{d.worst_margin():.3g}, cond(P) {d.cond_P:.3g}, vertex max Re "
            f"{max(max(ev.real) for ev in d.eigenvalues):.2f} rad/s, {d.times['total']:.2f} s"
        )
        print(f"omega {d.spec.omega:g} rad/s: {usability(d)}")
    print(f"wrote {out} and {md}")
    return 0


def design_main(argv=None, write_ssv=None) -> int:
    """``cosim design pdc [--omega W] [--output FILE] [--set plant.NAME=VALUE]`` (and ``cosim
    design ctc``, :func:`ctc_design_main`): 0 designed, 1 infeasible (or the output could not be
    written), 2 bad input (checked before any design).

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``), optionally after ``pdc`` or ``ctc``.
    write_ssv : callable, optional
        ``write_ssv(path, name, values)`` writes an SSP parameter set: required for an output
        ending in ``.ssv`` (the application passes :func:`cosim.ssp.write.write_parameter_set`).

    Returns
    -------
    int
        The exit status.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "ctc":
        return ctc_design_main(argv[1:], write_ssv)
    if argv and argv[0] == "pdc":
        argv = argv[1:]
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:
        return 0 if exc.code == 0 else 2
    try:
        specs, out = _check_args(args)
        if out is not None and out.suffix == SSV_SUFFIX and write_ssv is None:
            raise ValueError(
                f"--output {str(out)!r}: writing an SSP parameter set needs the cosim command "
                f"(`cosim design pdc ... --output {out.name}`)"
            )
    except ValueError as exc:
        print(f"cosim design pdc: {exc}", file=sys.stderr)
        return 2
    try:
        if args.embedded:
            path = build_embedded_gains(reuse=not args.fresh, log=print)
            print(f"wrote {path}")
            return 0
        designs = [design_pdc(specs[0])]
        for spec in specs[1:]:
            designs.append(design_pdc(spec, bounds=designs[0].bounds))
    except PdcInfeasibleError as exc:
        print(f"cosim design pdc: {exc}", file=sys.stderr)
        return 1
    except ValueError as exc:
        print(f"cosim design pdc: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # --embedded: the gains file could not be written
        print(
            f"cosim design pdc: cannot write {exc.filename or GAINS_FILE}: {exc.strerror or exc}",
            file=sys.stderr,
        )
        return 1
    assert out is not None  # (None only with --embedded, which returned above)
    return _write_design(designs, out, write_ssv)


def _ctc_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="cosim design ctc",
        description="The CTC's PID gains (a real triple pole at -omega per axis) as an SSP "
        "parameter set of the CTC FMU.",
    )
    p.add_argument(
        "--omega",
        type=float,
        default=DEFAULT_OMEGA,
        help=f"tuning frequency [rad/s] (default {DEFAULT_OMEGA:g})",
    )
    p.add_argument(
        "--output", "-o", required=True, help=f"the parameter set to write (ending in {SSV_SUFFIX})"
    )
    p.add_argument(
        "--set",
        action="append",
        default=None,
        metavar="plant.NAME=VALUE",
        help="the CTC's nominal model (repeatable): NAME one of " + ", ".join(MODEL_NAMES),
    )
    return p


def ctc_design_main(argv, write_ssv=None) -> int:
    """``cosim design ctc --omega W --output CTC.ssv [--set plant.NAME=VALUE]``: 0 written,
    1 the output could not be written, 2 bad input.

    Parameters
    ----------
    argv : list of str
        The arguments after ``ctc``.
    write_ssv : callable, optional
        As :func:`design_main` (required).

    Returns
    -------
    int
        The exit status.
    """
    try:
        args = _ctc_parser().parse_args(list(argv))
    except SystemExit as exc:
        return 0 if exc.code == 0 else 2
    try:
        if not (math.isfinite(args.omega) and args.omega > 0):
            raise ValueError(f"--omega {args.omega!r}: allowed: a finite frequency > 0 rad/s")
        out = _check_output(args.output)
        if out.suffix != SSV_SUFFIX or write_ssv is None:
            raise ValueError(
                f"--output {args.output!r}: allowed: a path ending in {SSV_SUFFIX}, written by the "
                "cosim command"
            )
        values = ctc_design_parameters(args.omega, _plant_of(args.set, MODEL_NAMES))
    except ValueError as exc:
        print(f"cosim design ctc: {exc}", file=sys.stderr)
        return 2
    md = out.with_suffix(".md")
    try:
        write_ssv(out, SSV_NAME["ctc"], values)
        md.write_text(
            f"# CTC design (omega = {args.omega:g} rad/s)\n\nThe error dynamics of the nominal "
            f"model have a real triple pole at -{args.omega:g} rad/s per axis: (s + omega)^3 = s^3 "
            "+ Kd s^2 + Kp s + Ki.\n\n| parameter | value |\n|---|---|\n"
            + "".join(f"| {k} | {v!r} |\n" for k, v in values.items())
        )
    except OSError as exc:
        print(
            f"cosim design ctc: cannot write {exc.filename or out}: {exc.strerror or exc}",
            file=sys.stderr,
        )
        return 1
    print(f"wrote {out} and {md}")
    return 0


if __name__ == "__main__":
    sys.exit(design_main())
