"""Takagi-Sugeno model of the Biglide legs (eqs. 22-25) and the bounds of its premises.

The legs model of eq. 17 is ``M_q qddot + N_q qdot + J_q^T lambda = Gamma`` with, from eq. 23,
``J_q^T lambda = psi(lambda) q``, ``psi = [[-l1/2, l1/2], [l2/2, -l2/2]]``. In the state
``x = (q1, q2, dq1, dq2)`` this is eq. 24:

    xdot = [[0, I], [-M_q^-1 psi(lambda), -M_q^-1 N_q]] x + [[0], [M_q^-1]] Gamma.

**M_q and N_q are constant here, so eq. 24 is exact.** With the paper's definitions (eq. 16),
``M_q = M'_11 + M'_12 J_x^-1 J_q``; ``M'_12 J_x^-1 J_q = M_12 K_x J_x^-1 J_q`` evaluates to
``[[-ms1/(2a), ms1/(2a)], [ms2/(2a), -ms2/(2a)]]`` for every configuration (the ``sin theta_i``
of ``M_12`` cancels the ``y / C`` of ``K_x J_x^-1 J_q``), hence

    M_q = [[m1 - ms1/(2a), ms1/(2a)], [ms2/(2a), m2 - ms2/(2a)]]     (constant, not symmetric)

and the velocity terms of ``N_q`` cancel likewise: ``N_q = diag(b1, b2)`` identically (the lead's
:func:`biglide.dynamics.legs_model`, built term by term, gives both to round-off;
:func:`check_constant_legs_matrices` verifies it over the workspace and velocity box). The
payload does not enter M_q or N_q at all: all of the state and payload dependence of the legs
model is in the internal forces lambda. So the treatment of M_q is simply "the constant nominal
M_q" -- no approximation, no extra polytopic uncertainty is needed. (A print that reads eq. 24
as if M_q were the state-dependent joint-space inertia of the ODE model would be inconsistent;
that matrix is not the M_q of eq. 17.)

Premises: lambda1, lambda2 [N/m] (the multipliers of eq. 17; the leg forces are a*lambda [N]).
Sector nonlinearity (eq. 25) over the bounds [lo_i, hi_i] gives 4 rules; rule order (used
everywhere: the gains file, the memberships h1..h4 of the FMU)::

    rule 1: (lambda1, lambda2) = (lo1, lo2)     h1 = w0^1 w0^2
    rule 2: (lo1, hi2)                          h2 = w0^1 w1^2
    rule 3: (hi1, lo2)                          h3 = w1^1 w0^2
    rule 4: (hi1, hi2)                          h4 = w1^1 w1^2

with ``w0^i = (hi_i - lambda_i) / (hi_i - lo_i)``, ``w1^i = 1 - w0^i``.

Bounds of lambda (:func:`compute_lambda_bounds`): lambda from the algebraic equation (eq. 17,
:func:`biglide.dynamics.internal_forces`) is, at a fixed configuration q, *affine in Gamma and
quadratic in qdot*: ``lambda = c0(q) + K(q) Gamma + g(q) qdot + qdot^T H(q) qdot`` (P, W, Q q
depend on q only; L is affine in qdot). The coefficients are extracted exactly by polarisation
(7 evaluations), the extremes over the box ``|Gamma_k| <= Gamma_max`` are
``+-Gamma_max * sum_k |K_k|`` (vertex enumeration) and those over ``|qdot_k| <= qdot_max`` are the
extremes of a 2-D quadratic over a square, found exactly among the candidates vertex / edge
stationary point / interior stationary point. What remains is a smooth function of (q1, q2,
delta_m): it is sampled on a dense grid, refined with a bounded local optimiser (L-BFGS-B) from
the best grid points, and widened by a relative margin (see :func:`compute_lambda_bounds`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from .dynamics import RigidBody, internal_forces, legs_model, nominal_body
from .kinematics import WORKSPACE_Q1, WORKSPACE_Q2
from .parameters import Parameters

__all__ = [
    "QDOT_MAX",
    "GAMMA_MAX",
    "LambdaBounds",
    "legs_matrices",
    "check_constant_legs_matrices",
    "lambda_coefficients",
    "lambda_extremes_at",
    "compute_lambda_bounds",
    "vertex_lambdas",
    "memberships",
    "ts_vertex_matrices",
    "RULE_NAMES",
]

#: Velocity bound of the TS model [m/s] (Simulation results: ``|qdot| <= 428 mm/s``).
QDOT_MAX = 0.428
#: Saturation used to bound lambda [N] (Simulation results: ``|Gamma| <= 50 N``).
GAMMA_MAX = 50.0

RULE_NAMES = ("(lo1, lo2)", "(lo1, hi2)", "(hi1, lo2)", "(hi1, hi2)")


def legs_matrices(params: Parameters):
    """(M_q, b) of the nominal legs model: M_q as a row-major 4-tuple [kg], b = (b1, b2) [N s/m].

    Taken from :func:`biglide.dynamics.legs_model` at the workspace centre, at rest (it is the
    same everywhere: see the module docstring and :func:`check_constant_legs_matrices`).

    Parameters
    ----------
    params : Parameters
        The robot's parameters (the nominal model is taken from them).

    Returns
    -------
    M_q : tuple of float
        Row-major 2x2 mass matrix [kg].
    b : tuple of float
        Viscous friction (b1, b2) [N s/m].
    """
    body = nominal_body(params.nominal())
    q1 = 0.5 * sum(WORKSPACE_Q1)
    q2 = 0.5 * sum(WORKSPACE_Q2)
    lm = legs_model(body, q1, q2, 0.0, 0.0)
    return tuple(lm.M_q), (lm.N_q[0], lm.N_q[3])


def check_constant_legs_matrices(
    params: Parameters, n: int = 7, qdot_max: float = QDOT_MAX
) -> float:
    """Largest deviation of M_q [kg] and N_q [kg/s] over a grid of the workspace x velocity box
    (and payloads 0 .. total mass) from the constant values of :func:`legs_matrices`.

    Parameters
    ----------
    params : Parameters
        The robot's parameters (the nominal model is taken from them).
    n : int, optional
        Grid points per slider axis.
    qdot_max : float, optional
        Velocity bound of the box [m/s].

    Returns
    -------
    float
        The largest absolute deviation (kg or kg/s).
    """
    Mq0, b = legs_matrices(params)
    N0 = (b[0], 0.0, 0.0, b[1])
    worst = 0.0
    for dm in (0.0, params.total_mass):
        body = nominal_body(params.with_(delta_m=dm))
        for i in range(n):
            q1 = WORKSPACE_Q1[0] + (WORKSPACE_Q1[1] - WORKSPACE_Q1[0]) * i / (n - 1)
            for j in range(n):
                q2 = WORKSPACE_Q2[0] + (WORKSPACE_Q2[1] - WORKSPACE_Q2[0]) * j / (n - 1)
                for dq1, dq2 in (
                    (0.0, 0.0),
                    (qdot_max, qdot_max),
                    (qdot_max, -qdot_max),
                    (-qdot_max, 0.3 * qdot_max),
                ):
                    lm = legs_model(body, q1, q2, dq1, dq2)
                    worst = max(
                        worst,
                        max(abs(u - v) for u, v in zip(lm.M_q, Mq0)),
                        max(abs(u - v) for u, v in zip(lm.N_q, N0)),
                    )
    return worst


# -- lambda as a polynomial in (qdot, Gamma) at fixed q ------------------------------------------


def lambda_coefficients(body: RigidBody, q1: float, q2: float, scale: float = QDOT_MAX):
    """Exact coefficients of ``lambda_i = c0 + K . Gamma + g . qdot + qdot^T H qdot`` at q.

    Returns ``(c0, K, g, H)`` as tuples indexed by i = 0, 1 (lambda1, lambda2):
    ``c0[i]``, ``K[i] = (K_i1, K_i2)`` [1/m^2 ... N/m per N], ``g[i] = (g_i1, g_i2)``,
    ``H[i] = (H_i11, H_i12, H_i22)`` (the quadratic form is H11 dq1^2 + 2 H12 dq1 dq2 + H22 dq2^2).
    Obtained by polarisation from :func:`biglide.dynamics.internal_forces` (exact for a
    function affine in Gamma and quadratic in qdot, up to round-off).

    Parameters
    ----------
    body : RigidBody
        Mass data of the robot (:func:`biglide.dynamics.nominal_body`).
    q1, q2 : float
        Slider positions q [m].
    scale : float, optional
        Velocity used for the polarisation [m/s] (the box's bound: well conditioned).

    Returns
    -------
    tuple
        ``(c0, K, g, H)``, as above.
    """
    f = lambda dq1, dq2, G1, G2: internal_forces(body, q1, q2, dq1, dq2, G1, G2)  # noqa: E731
    s = scale
    c0 = f(0.0, 0.0, 0.0, 0.0)
    fG1 = f(0.0, 0.0, 1.0, 0.0)
    fG2 = f(0.0, 0.0, 0.0, 1.0)
    fp1, fm1 = f(s, 0.0, 0.0, 0.0), f(-s, 0.0, 0.0, 0.0)
    fp2, fm2 = f(0.0, s, 0.0, 0.0), f(0.0, -s, 0.0, 0.0)
    fpp = f(s, s, 0.0, 0.0)
    out_K, out_g, out_H = [], [], []
    for i in range(2):
        out_K.append((fG1[i] - c0[i], fG2[i] - c0[i]))
        g1 = (fp1[i] - fm1[i]) / (2 * s)
        g2 = (fp2[i] - fm2[i]) / (2 * s)
        H11 = (fp1[i] + fm1[i] - 2 * c0[i]) / (2 * s * s)
        H22 = (fp2[i] + fm2[i] - 2 * c0[i]) / (2 * s * s)
        H12 = ((fpp[i] - c0[i]) / (s * s) - (g1 + g2) / s - H11 - H22) / 2.0
        out_g.append((g1, g2))
        out_H.append((H11, H12, H22))
    return tuple(c0), tuple(out_K), tuple(out_g), tuple(out_H)


def _quadratic_extremes(g, H, d):
    """Exact (min, max) of g.v + v^T H v over the square |v_k| <= d."""
    g1, g2 = g
    H11, H12, H22 = H

    def phi(v1, v2):
        return g1 * v1 + g2 * v2 + H11 * v1 * v1 + 2 * H12 * v1 * v2 + H22 * v2 * v2

    cands = [phi(s1 * d, s2 * d) for s1 in (-1, 1) for s2 in (-1, 1)]
    # Edges v1 = +-d (free v2) and v2 = +-d (free v1): stationary point of a 1-D quadratic.
    for s in (-d, d):
        if H22 != 0.0:
            v2 = -(g2 + 2 * H12 * s) / (2 * H22)
            if abs(v2) <= d:
                cands.append(phi(s, v2))
        if H11 != 0.0:
            v1 = -(g1 + 2 * H12 * s) / (2 * H11)
            if abs(v1) <= d:
                cands.append(phi(v1, s))
    det = H11 * H22 - H12 * H12
    if det != 0.0:  # interior stationary point: 2 H v = -g
        v1 = -(H22 * g1 - H12 * g2) / (2 * det)
        v2 = -(H11 * g2 - H12 * g1) / (2 * det)
        if abs(v1) <= d and abs(v2) <= d:
            cands.append(phi(v1, v2))
    cands.append(0.0)  # v = 0 (always in the box; covers degenerate H)
    return min(cands), max(cands)


def lambda_extremes_at(
    body: RigidBody, q1: float, q2: float, qdot_max: float = QDOT_MAX, Gamma_max: float = GAMMA_MAX
):
    """Exact (min1, max1, min2, max2) of lambda [N/m] at q over the (qdot, Gamma) box.

    Parameters
    ----------
    body : RigidBody
        Mass data of the robot (:func:`biglide.dynamics.nominal_body`).
    q1, q2 : float
        Slider positions q [m].
    qdot_max : float, optional
        Bound of ``|qdot_i|`` [m/s].
    Gamma_max : float, optional
        Bound of ``|Gamma_i|`` [N].

    Returns
    -------
    tuple of float
        (min lambda1, max lambda1, min lambda2, max lambda2) [N/m].
    """
    c0, K, g, H = lambda_coefficients(body, q1, q2, qdot_max)
    out: list[float] = []
    for i in range(2):
        gam = Gamma_max * (abs(K[i][0]) + abs(K[i][1]))
        lo, hi = _quadratic_extremes(g[i], H[i], qdot_max)
        out.extend((c0[i] - gam + lo, c0[i] + gam + hi))
    return tuple(out)


@dataclass(frozen=True)
class LambdaBounds:
    """Bounds of the premises lambda1, lambda2 [N/m] and how they were obtained.

    Parameters
    ----------
    lo1, hi1 : float
        Bounds of lambda1 [N/m].
    lo2, hi2 : float
        Bounds of lambda2 [N/m].
    q1_range, q2_range : tuple of float
        The slider intervals the bounds hold over [m].
    qdot_max : float
        Bound of ``|qdot_i|`` [m/s].
    Gamma_max : float
        Bound of ``|Gamma_i|`` [N].
    delta_m_range : tuple of float
        Payloads covered [kg].
    margin : float
        Relative margin each bound was pushed out by.
    raw : tuple of float
        (lo1, hi1, lo2, hi2) before the margin [N/m].
    method : str
        How the bounds were computed.
    where : dict
        Where each extreme was found: name -> (q1, q2, delta_m).
    """

    lo1: float
    hi1: float
    lo2: float
    hi2: float
    q1_range: tuple = WORKSPACE_Q1
    q2_range: tuple = WORKSPACE_Q2
    qdot_max: float = QDOT_MAX
    Gamma_max: float = GAMMA_MAX
    delta_m_range: tuple = (0.0, 1.632)
    margin: float = 0.02
    raw: tuple = ()  # (lo1, hi1, lo2, hi2) before the margin
    method: str = ""
    where: dict = field(default_factory=dict)  # arg-extremes: name -> (q1, q2, delta_m)

    def as_dict(self) -> dict:
        """The bounds as JSON-ready data (tuples as lists).

        Returns
        -------
        dict
        """
        d = asdict(self)
        for k in ("q1_range", "q2_range", "delta_m_range", "raw"):
            d[k] = list(d[k])
        d["where"] = {k: list(v) for k, v in self.where.items()}
        return d

    @classmethod
    def from_dict(cls, d: dict) -> LambdaBounds:
        d = dict(d)
        for k in ("q1_range", "q2_range", "delta_m_range", "raw"):
            if k in d:
                d[k] = tuple(d[k])
        if "where" in d:
            d["where"] = {k: tuple(v) for k, v in d["where"].items()}
        return cls(**d)

    def contains(self, lam1: float, lam2: float) -> bool:
        """True when both premises ``lam1, lam2`` [N/m] lie within the bounds.

        Parameters
        ----------
        lam1, lam2 : float
            Premises lambda [N/m].

        Returns
        -------
        bool
        """
        return self.lo1 <= lam1 <= self.hi1 and self.lo2 <= lam2 <= self.hi2

    def leg_forces(self, a: float):
        """The bounds as leg forces a*lambda [N]: (lo1, hi1, lo2, hi2).

        Parameters
        ----------
        a : float
            Leg length [m].

        Returns
        -------
        tuple of float
            (lo1, hi1, lo2, hi2) times a [N].
        """
        return (a * self.lo1, a * self.hi1, a * self.lo2, a * self.hi2)


def _refine_extremes(ext, pts, vals, bounds_box, refine: int):
    """The four extremes (min/max of lambda1, lambda2) over (q1, q2, delta_m): L-BFGS-B from
    the ``refine`` best grid points ``pts`` (values ``vals``) of each. Returns (the extremes
    lo1, hi1, lo2, hi2 [N/m], {name: where}, the gain of each over the grid's best)."""
    import numpy as np
    from scipy.optimize import minimize

    # objective k: 0 min l1, 1 max l1, 2 min l2, 3 max l2; sign to turn into minimisation
    signs = (1.0, -1.0, 1.0, -1.0)
    names = ("lo1", "hi1", "lo2", "hi2")
    best, where, improvement = [], {}, []
    for k in range(4):
        obj = signs[k] * vals[:, k]
        order = np.argsort(obj)[:refine]
        b_val, b_pt = obj[order[0]], pts[order[0]]
        grid_best = b_val
        for idx in order:
            res = minimize(
                lambda z, k=k: signs[k] * ext(z)[k],
                pts[idx],
                method="L-BFGS-B",
                bounds=bounds_box,
                options={"ftol": 1e-12, "gtol": 1e-10, "maxiter": 200},
            )
            if res.fun < b_val:
                b_val, b_pt = float(res.fun), res.x
        best.append(signs[k] * b_val)
        where[names[k]] = tuple(float(v) for v in b_pt)
        improvement.append(abs(b_val - grid_best))
    return best, where, improvement


def compute_lambda_bounds(
    params: Parameters,
    *,
    q1_range=WORKSPACE_Q1,
    q2_range=WORKSPACE_Q2,
    qdot_max: float = QDOT_MAX,
    Gamma_max: float = GAMMA_MAX,
    delta_m_max: float | None = None,
    grid: int = 25,
    n_payload: int = 5,
    refine: int = 4,
    margin: float = 0.02,
) -> LambdaBounds:
    """Bounds of lambda1, lambda2 [N/m] from eq. 17 over the box, for payloads 0 .. delta_m_max.

    * (qdot, Gamma): exact at each (q, delta_m) (:func:`lambda_extremes_at`).
    * (q1, q2, delta_m): a ``grid x grid x n_payload`` grid, then L-BFGS-B (bounded) from the
      ``refine`` best grid points of each of the four objectives (min/max of lambda1/lambda2).
    * ``margin``: each bound is pushed out by ``margin * (hi - lo)``. 2 % by default: the
      refinement changes the grid extremes by far less (recorded in ``method``), the functions
      are smooth (no singularity in the box: y >= 44 mm), so the margin only guards the premise
      scheduling against round-off and against the last digits of the optimiser; a larger margin
      costs LMI conservatism without a reason.

    ``delta_m_max`` defaults to the robot's total mass (the paper's worst case, 1.632 kg).

    Parameters
    ----------
    params : Parameters
        The robot's parameters (the nominal model is taken from them).
    q1_range, q2_range : tuple of float, optional
        Slider intervals [m] (the paper's workspace).
    qdot_max : float, optional
        Bound of ``|qdot_i|`` [m/s].
    Gamma_max : float, optional
        Bound of ``|Gamma_i|`` [N].
    delta_m_max : float, optional
        Largest payload [kg]; default the total mass.
    grid : int, optional
        Grid points per slider axis.
    n_payload : int, optional
        Payloads on the grid.
    refine : int, optional
        Best grid points refined per objective.
    margin : float, optional
        Relative margin.

    Returns
    -------
    LambdaBounds
    """
    import numpy as np

    if delta_m_max is None:
        delta_m_max = params.total_mass
    if not (qdot_max > 0 and Gamma_max > 0 and delta_m_max >= 0 and 0 <= margin < 1):
        raise ValueError(
            f"lambda bounds: need qdot_max > 0, Gamma_max > 0, delta_m_max >= 0 and "
            f"0 <= margin < 1 (got {qdot_max}, {Gamma_max}, {delta_m_max}, {margin})"
        )
    base = params.nominal()
    bodies: dict[float, RigidBody] = {}

    def body_of(dm):
        key = round(float(dm), 12)
        b = bodies.get(key)
        if b is None:
            b = bodies[key] = nominal_body(base.with_(delta_m=max(0.0, float(dm))))
        return b

    def ext(z):
        q1, q2, dm = z
        return lambda_extremes_at(body_of(dm), q1, q2, qdot_max, Gamma_max)

    q1s = np.linspace(q1_range[0], q1_range[1], grid)
    q2s = np.linspace(q2_range[0], q2_range[1], grid)
    dms = np.linspace(0.0, delta_m_max, n_payload) if n_payload > 1 else np.array([delta_m_max])
    pts, vals = [], []
    for dm in dms:
        for q1 in q1s:
            for q2 in q2s:
                pts.append((q1, q2, dm))
                vals.append(ext((q1, q2, dm)))
    bounds_box = [tuple(q1_range), tuple(q2_range), (0.0, delta_m_max)]
    best, where, improvement = _refine_extremes(
        ext, np.array(pts), np.array(vals), bounds_box, refine
    )
    lo1, hi1, lo2, hi2 = best
    w1, w2 = hi1 - lo1, hi2 - lo2
    rel_impr = max(
        improvement[0] / w1, improvement[1] / w1, improvement[2] / w2, improvement[3] / w2
    )
    method = (
        f"lambda from eq. 17 (biglide.dynamics.internal_forces, nominal model with payload "
        f"delta_m); exact extremes over |Gamma_k| <= {Gamma_max:g} N (affine: vertex "
        f"enumeration) and |qdot_k| <= {qdot_max:g} m/s (quadratic: vertices, edge and interior "
        f"stationary points); grid {grid}x{grid} over q x {len(dms)} payloads in [0, "
        f"{delta_m_max:g}] kg, refined by L-BFGS-B from the {refine} best grid points of each "
        f"extreme (largest refinement gain {rel_impr:.2e} of the range); margin "
        f"{margin:g} x range on each side"
    )
    return LambdaBounds(
        lo1 - margin * w1,
        hi1 + margin * w1,
        lo2 - margin * w2,
        hi2 + margin * w2,
        tuple(q1_range),
        tuple(q2_range),
        qdot_max,
        Gamma_max,
        (0.0, delta_m_max),
        margin,
        (lo1, hi1, lo2, hi2),
        method,
        where,
    )


# -- the TS model ---------------------------------------------------------------------------------


def vertex_lambdas(bounds: LambdaBounds):
    """(lambda1, lambda2) of the four rules, in rule order (see the module docstring).

    Parameters
    ----------
    bounds : LambdaBounds
        Premise bounds.

    Returns
    -------
    tuple of tuple of float
        Four (lambda1, lambda2) pairs [N/m].
    """
    return (
        (bounds.lo1, bounds.lo2),
        (bounds.lo1, bounds.hi2),
        (bounds.hi1, bounds.lo2),
        (bounds.hi1, bounds.hi2),
    )


def memberships(lam1: float, lam2: float, lo1: float, hi1: float, lo2: float, hi2: float):
    """(h1, h2, h3, h4, violated): sector-nonlinearity memberships (eq. 25), clamped.

    Outside the premise bounds the lambda is clamped to them (memberships stay in [0, 1] and sum
    to 1) and ``violated`` is True: the TS model is then not exact any more.

    Parameters
    ----------
    lam1, lam2 : float
        Premises lambda [N/m].
    lo1, hi1, lo2, hi2 : float
        Their bounds [N/m].

    Returns
    -------
    tuple
        (h1, h2, h3, h4) in [0, 1], summing to 1, and ``violated`` (bool).
    """
    violated = not (lo1 <= lam1 <= hi1 and lo2 <= lam2 <= hi2)
    w11 = (lam1 - lo1) / (hi1 - lo1)
    w12 = (lam2 - lo2) / (hi2 - lo2)
    w11 = 0.0 if w11 < 0.0 else (1.0 if w11 > 1.0 else w11)
    w12 = 0.0 if w12 < 0.0 else (1.0 if w12 > 1.0 else w12)
    w01 = 1.0 - w11
    w02 = 1.0 - w12
    return w01 * w02, w01 * w12, w11 * w02, w11 * w12, violated


def ts_vertex_matrices(params: Parameters, bounds: LambdaBounds):
    """The four vertex models of eq. 24 (numpy): ``(A_list, B, C)``, x = (q1, q2, dq1, dq2).

    ``A_i = [[0, I], [-M_q^-1 psi(lambda_i), -M_q^-1 diag(b)]]``, ``B = [[0], [M_q^-1]]``,
    ``C = [I, 0]`` (the controlled output is q).

    Parameters
    ----------
    params : Parameters
        The robot's parameters (the nominal model is taken from them).
    bounds : LambdaBounds
        Premise bounds (the vertices' lambdas).

    Returns
    -------
    A_list : list of numpy.ndarray, shape (4, 4)
        The vertex state matrices.
    B : numpy.ndarray, shape (4, 2)
        Input matrix.
    C : numpy.ndarray, shape (2, 4)
        Output matrix.
    """
    import numpy as np

    Mq, b = legs_matrices(params)
    iM = np.linalg.inv(np.array(Mq, float).reshape(2, 2))
    Bn = np.diag(b)
    A_list = []
    for l1, l2 in vertex_lambdas(bounds):
        psi = np.array([[-l1 / 2, l1 / 2], [l2 / 2, -l2 / 2]])
        A = np.zeros((4, 4))
        A[0:2, 2:4] = np.eye(2)
        A[2:4, 0:2] = -iM @ psi
        A[2:4, 2:4] = -iM @ Bn
        A_list.append(A)
    B = np.zeros((4, 2))
    B[2:4, :] = iM
    C = np.hstack([np.eye(2), np.zeros((2, 2))])
    return A_list, B, C
