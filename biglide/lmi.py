"""LMI conditions of the PDC design (Theorem 1, eq. 27, with an LMI region and a saturation bound).

One builder, :func:`lmi_blocks`, writes every LMI of the problem as ``(name, matrix)`` with the
meaning "matrix is negative definite" (or negative semidefinite for the ``sat``/``box`` sets). It
is called twice: with cvxpy variables (to solve, :func:`solve_pdc_lmis`) and with the numerical
solution (to re-check it with numpy eigenvalues, :func:`check_lmis`) -- so the checked matrices
are exactly the solved ones, not a second transcription.

Sign convention: ``u = -sum_i h_i F_i x``, ``F_i = M_i P^-1``. Then the closed loop of rule i
with gain j is ``A_i - B_i F_j`` and ``(A_i - B_i F_j) P + P (A_i - B_i F_j)^T = Y_ij`` with the
print's ``Y_ij = A_i P + P A_i^T - B_i M_j - M_j^T B_i^T``. (The print states eq. 26 as
``u = +sum h_i F_i x`` together with this Y_ij and F_i = M_i P^-1: that pair is sign-inconsistent;
keeping Y_ij as printed fixes u = -F x.)

Constraint sets (r rules, relaxation of Tuan et al. 2001, which the print's eq. 27 abbreviates):

* ``decay``: ``Y_ii + 2 alpha P < 0`` and ``(2/(r-1)) (Y_ii + 2 alpha P) + (Y_ij + 2 alpha P) +
  (Y_ji + 2 alpha P) < 0`` for i != j: ``V = x^T P^-1 x`` decreases at least as ``exp(-2 alpha t)``
  along every trajectory of the fuzzy closed loop (any time-varying memberships): decay rate alpha.
* ``disk``: D-stability in the disk of centre ``-c`` and radius ``rho``:
  ``Z_ij = [[-rho P, c P + A_i P - B_i M_j], [(.)^T, -rho P]]``, same relaxation. Every frozen
  convex combination has its eigenvalues in the disk (this bounds the poles, hence the gains,
  from the left; the decay set bounds them from the right).
* ``sat``: ``[[u_max^2, e_k^T M_i], [M_i^T e_k, P]] >= 0`` for every rule i and input k: on the
  ellipsoid ``E = {x : x^T P^-1 x <= 1}`` every rule's feedback stays within ``|u_k| <= u_max``.
* ``box``: ``P >= n D^2``: E contains the box ``|x_k| <= d_k`` (the state deviations the
  saturation bound must cover).
* ``P``: ``P > 0``.

Every strict inequality is imposed with the margin ``eps`` (``matrix <= -eps I``) so that the
solution is strictly feasible, and re-checked with numpy.

Objectives (:data:`OBJECTIVES`, the same constraint sets for all three):

* ``min_gain``: ``min t`` with ``||M_i||_F <= t`` (the smallest gains);
* ``feasibility``: no objective (the solver's interior point);
* ``matched``: ``min sum_i ||M_i - F_target,i P||_F`` for given target gains ``F_target,i``
  (the CTC's pole-placement gains of each vertex, :mod:`biglide.pdc_design`). The objective is 0
  exactly when ``F_i = M_i P^-1 = F_target,i`` is certified by the LMIs with some P; otherwise
  it is the closest certified design in this (convex) measure. ``F_i - F_target,i =
  (M_i - F_target,i P) P^-1``, so with the box set (``P >= n D^2``) the gain error is at most
  the objective divided by the smallest eigenvalue of P.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # (numpy is imported where a problem is solved)
    import numpy as np

__all__ = [
    "LmiProblemSpec",
    "LmiSolution",
    "lmi_blocks",
    "solve_pdc_lmis",
    "check_lmis",
    "LmiSolveError",
    "OBJECTIVES",
    "check_objective",
    "lmis_satisfied",
    "certify_gains",
]

#: The design objectives of :func:`solve_pdc_lmis` (docs/controllers.md, "One tuning procedure").
OBJECTIVES = ("min_gain", "feasibility", "matched")


def check_objective(objective) -> str:
    """``objective`` if it is one of :data:`OBJECTIVES`, else ValueError naming it and the allowed.

    Parameters
    ----------
    objective : str
        A design objective.

    Returns
    -------
    str
    """
    if not isinstance(objective, str) or objective not in OBJECTIVES:
        raise ValueError(
            f"PDC design parameter objective={objective!r}: allowed: "
            + ", ".join(repr(o) for o in OBJECTIVES)
        )
    return objective


class LmiSolveError(RuntimeError):
    """The solver reports the problem infeasible or failed. ``status``, ``solver``, ``sets``.

    Parameters
    ----------
    message : str
        What the solvers said.
    status : str
        The last solver's status.
    solver : str
        The last solver tried.
    sets : tuple of str
        The LMI sets of the problem (:attr:`LmiProblemSpec.sets`).
    """

    def __init__(self, message: str, status: str, solver: str, sets: tuple):
        super().__init__(message)
        self.status = status
        self.solver = solver
        self.sets = sets


@dataclass(frozen=True)
class LmiProblemSpec:
    """Numerical data of one LMI problem (all numpy arrays, any consistent scaling).

    Parameters
    ----------
    A_list : tuple of numpy.ndarray, shape (n, n)
        The vertex state matrices, one per rule.
    B_list : tuple of numpy.ndarray, shape (n, m)
        The input matrices, one per rule.
    alpha : float, optional
        Decay rate [1/s] (the decay set).
    disk : tuple of float, optional
        ``(c, rho)``: poles in the disk of centre -c, radius rho [1/s].
    u_max : float, optional
        Saturation bound of each input (the sat set).
    box : tuple, optional
        ``d_k``: the box the saturation ellipsoid must contain.
    eps : float, optional
        Strictness margin of the strict LMIs.
    """

    A_list: tuple  # r matrices n x n
    B_list: tuple  # r matrices n x m (one per rule; equal here)
    alpha: float | None = None  # decay rate
    disk: tuple | None = None  # (c, rho): disk centre -c, radius rho
    u_max: float | None = None  # saturation bound of each input
    box: tuple | None = None  # d_k, the box the saturation ellipsoid must contain
    eps: float = 1e-3  # strictness margin

    @property
    def sets(self) -> tuple:
        s = ["P"]
        if self.alpha is not None:
            s.append("decay")
        if self.disk is not None:
            s.append("disk")
        if self.u_max is not None:
            s.append("sat")
        if self.box is not None:
            s.append("box")
        return tuple(s)


@dataclass
class LmiSolution:
    """A solution of the LMIs (:func:`solve_pdc_lmis`), in the coordinates of its spec.

    Parameters
    ----------
    P : numpy.ndarray, shape (n, n)
        The Lyapunov matrix (symmetric, positive definite).
    M_list : list of numpy.ndarray, shape (m, n)
        ``M_i = F_i P``, one per rule (the gains are ``F_i = M_i P^-1``).
    solver : str
        The solver that found it.
    status : str
        Its status (``"optimal"``, ``"optimal_inaccurate"``).
    compile_time, solve_time : float
        Wall times of the problem's compilation and of the solve [s].
    checks : dict, optional
        The numpy re-check: LMI name -> largest eigenvalue (:func:`check_lmis`).
    """

    P: np.ndarray
    M_list: list
    solver: str
    status: str
    compile_time: float
    solve_time: float
    checks: dict = field(default_factory=dict)  # name -> max eigenvalue (numpy)


def lmi_blocks(spec: LmiProblemSpec, P, M_list, lib: str):
    """Every LMI as (name, set, matrix, strict); ``matrix`` must be negative (semi)definite.

    ``lib`` is ``"cvxpy"`` (P, M are cvxpy expressions) or ``"numpy"``.

    Parameters
    ----------
    spec : LmiProblemSpec
        The problem's data.
    P : array_like or cvxpy expression, shape (n, n)
        The Lyapunov matrix.
    M_list : list
        ``M_i = F_i P``, shape (m, n) each.
    lib : str
        ``"cvxpy"`` or ``"numpy"``.

    Returns
    -------
    list of tuple
    """
    import numpy as np

    if lib == "cvxpy":
        import cvxpy as cp

        bmat = cp.bmat
    else:
        bmat = np.block
    n = spec.A_list[0].shape[0]
    m = spec.B_list[0].shape[1]
    r = len(spec.A_list)
    out = []

    def sym(X):
        return 0.5 * (X + X.T)

    out.append(("P > 0", "P", -P, True))

    def relaxed(name, set_name, Y):
        for i in range(r):
            out.append((f"{name}[{i + 1},{i + 1}]", set_name, Y(i, i), True))
        if r > 1:
            for i in range(r):
                for j in range(r):
                    if i != j:
                        out.append(
                            (
                                f"{name}[{i + 1},{j + 1}]",
                                set_name,
                                (2.0 / (r - 1)) * Y(i, i) + Y(i, j) + Y(j, i),
                                True,
                            )
                        )

    if spec.alpha is not None:
        a2 = 2.0 * spec.alpha

        def Y(i, j):
            AP = spec.A_list[i] @ P - spec.B_list[i] @ M_list[j]
            return sym(AP + AP.T + a2 * P)

        relaxed("decay", "decay", Y)

    if spec.disk is not None:
        c, rho = spec.disk

        def Z(i, j):
            K = c * P + spec.A_list[i] @ P - spec.B_list[i] @ M_list[j]
            return sym(bmat([[-rho * P, K], [K.T, -rho * P]]))

        relaxed("disk", "disk", Z)

    if spec.u_max is not None:
        u2 = np.array([[spec.u_max**2]])
        for i in range(r):
            for k in range(m):
                row = M_list[i][k : k + 1, :]
                out.append(
                    (
                        f"sat[rule {i + 1}, input {k + 1}]",
                        "sat",
                        -sym(bmat([[u2, row], [row.T, P]])),
                        False,
                    )
                )
    if spec.box is not None:
        D2 = np.diag(np.asarray(spec.box, float) ** 2)
        out.append(("box: P >= n D^2", "box", sym(n * D2 - P), False))
    return out


def solve_pdc_lmis(
    spec: LmiProblemSpec, solvers=("CLARABEL", "SCS"), objective: str = "min_gain", F_target=None
) -> LmiSolution:
    """Solve the LMIs with cvxpy (Clarabel, SCS as fallback); raise LmiSolveError if infeasible.

    ``objective``: ``"min_gain"`` minimises ``t`` with ``||M_i||_F <= t`` (among the feasible
    designs, the smallest gains: less noise amplification, farther from saturation; the solution
    lies on the boundary of the feasible set, where the solver often reports
    ``optimal_inaccurate``, so the numpy re-check decides); ``"feasibility"`` returns the
    solver's interior point (larger margins, larger gains); ``"matched"`` minimises
    ``sum_i ||M_i - F_target[i] P||_F`` (``F_target``: r matrices m x n in the coordinates of
    ``spec``, required for this objective and only for it). Another objective: ValueError
    naming it and :data:`OBJECTIVES`.

    Parameters
    ----------
    spec : LmiProblemSpec
        The problem's data.
    solvers : tuple of str, optional
        cvxpy solvers, tried in order.
    objective : str, optional
        One of :data:`OBJECTIVES`.
    F_target : list of numpy.ndarray, shape (m, n), optional
        Target gains (``"matched"`` only).

    Returns
    -------
    LmiSolution

    Raises
    ------
    LmiSolveError
        Infeasible, or no solver succeeded.
    """
    import numpy as np

    check_objective(objective)
    n = spec.A_list[0].shape[0]
    m = spec.B_list[0].shape[1]
    r = len(spec.A_list)
    if objective == "matched":
        if F_target is None or len(F_target) != r:
            raise ValueError(
                f"objective='matched' needs F_target: {r} target gains of shape ({m}, {n}) "
                f"(got {None if F_target is None else len(F_target)})"
            )
        F_target = [np.asarray(Ft, float) for Ft in F_target]
        for i, Ft in enumerate(F_target):
            if Ft.shape != (m, n) or not np.all(np.isfinite(Ft)):
                raise ValueError(f"F_target[{i}]: shape {Ft.shape}, must be ({m}, {n}) and finite")
    elif F_target is not None:
        raise ValueError(f"F_target is only used by objective='matched' (objective={objective!r})")
    import cvxpy as cp

    t0 = time.perf_counter()
    P = cp.Variable((n, n), symmetric=True)
    M_list = [cp.Variable((m, n)) for _ in range(r)]
    t = cp.Variable()
    cons = []
    eps = spec.eps
    for _name, _set, X, strict in lmi_blocks(spec, P, M_list, "cvxpy"):
        k = X.shape[0]
        cons.append(X << (-eps * np.eye(k) if strict else np.zeros((k, k))))
    if objective == "min_gain":
        cons += [cp.norm(Mi, "fro") <= t for Mi in M_list]
        prob = cp.Problem(cp.Minimize(t), cons)
    elif objective == "feasibility":
        prob = cp.Problem(cp.Minimize(0), cons)
    else:  # matched
        prob = cp.Problem(
            cp.Minimize(sum(cp.norm(M_list[i] - F_target[i] @ P, "fro") for i in range(r))), cons
        )
    last = None
    installed = set(cp.installed_solvers())
    for solver in solvers:
        if solver not in installed:
            continue
        t1 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                # "Solution may be inaccurate": the numpy re-check below decides, and the status is reported
                warnings.simplefilter("ignore", UserWarning)
                prob.solve(solver=solver)
        except cp.error.SolverError as exc:
            last = (solver, f"solver error: {exc}")
            continue
        t2 = time.perf_counter()
        status = prob.status
        if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and P.value is not None:
            sol = LmiSolution(
                np.array(P.value),
                [np.array(Mi.value) for Mi in M_list],
                solver,
                status,
                compile_time=t1 - t0,
                solve_time=t2 - t1,
            )
            sol.checks = check_lmis(spec, sol.P, sol.M_list)
            if lmis_satisfied(spec, sol.checks):
                return sol
            last = (
                solver,
                f"status {status} but the numpy re-check fails "
                f"(largest eigenvalue {max(sol.checks.values()):.3g})",
            )
            continue
        last = (solver, f"status {status}")
        if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            break  # a certificate of infeasibility: another solver will not help
    solver, why = last if last else ("none", "no solver installed (need CLARABEL or SCS)")
    raise LmiSolveError(f"LMI problem not solved by {solver}: {why}", why, solver, spec.sets)


def certify_gains(spec: LmiProblemSpec, F_list, solvers=("CLARABEL", "SCS")) -> dict:
    """Are the given gains ``F_i`` (coordinates of ``spec``) certified by the LMIs with some P?

    Solves for P alone with ``M_i = F_i P`` in every set except ``sat``, and minimises ``s`` with
    ``[[s, e_k^T F_i P], [(.)^T, P]] >= 0`` in place of ``sat`` (``s`` = the square of the feedback
    budget these gains need on the ellipsoid). Returns ``{"region": bool`` (P, decay, disk and box
    feasible), ``"u_required"`` (``sqrt(s)``, None without sat or if the region fails),
    ``"certified"`` (region feasible and ``u_required <= u_max``), ``"P"``, ``"status"}``.

    Parameters
    ----------
    spec : LmiProblemSpec
        The problem's data.
    F_list : list of array_like, shape (m, n)
        The gains to certify, one per rule.
    solvers : tuple of str, optional
        cvxpy solvers, tried in order.

    Returns
    -------
    dict
    """
    import cvxpy as cp
    import numpy as np

    n = spec.A_list[0].shape[0]
    m = spec.B_list[0].shape[1]
    F_list = [np.asarray(F, float) for F in F_list]
    P = cp.Variable((n, n), symmetric=True)
    M_list = [F @ P for F in F_list]
    region = LmiProblemSpec(
        spec.A_list, spec.B_list, spec.alpha, spec.disk, None, spec.box, spec.eps
    )
    cons = []
    for _name, _set, X, strict in lmi_blocks(region, P, M_list, "cvxpy"):
        k = X.shape[0]
        cons.append(X << (-spec.eps * np.eye(k) if strict else np.zeros((k, k))))
    s = cp.Variable()
    if spec.u_max is not None:
        for M in M_list:
            for k in range(m):
                row = M[k : k + 1, :]
                cons.append(cp.bmat([[cp.reshape(s, (1, 1), order="C"), row], [row.T, P]]) >> 0)
        prob = cp.Problem(cp.Minimize(s), cons)
    else:
        prob = cp.Problem(cp.Minimize(0), cons)
    installed = set(cp.installed_solvers())
    status = "no solver"
    for solver in solvers:
        if solver not in installed:
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                prob.solve(solver=solver)
        except cp.error.SolverError:
            continue
        status = prob.status
        if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and P.value is not None:
            Pv = np.array(P.value)
            checks = check_lmis(region, Pv, [F @ Pv for F in F_list])
            if lmis_satisfied(region, checks):
                u_req = None
                if spec.u_max is not None:
                    u_req = float(
                        np.sqrt(max(float(F[k] @ Pv @ F[k]) for F in F_list for k in range(m)))
                    )
                return {
                    "region": True,
                    "u_required": u_req,
                    "certified": spec.u_max is None or (u_req is not None and u_req <= spec.u_max),
                    "P": Pv,
                    "status": status,
                }
        if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            break
    return {"region": False, "u_required": None, "certified": False, "P": None, "status": status}


def lmis_satisfied(spec: LmiProblemSpec, checks: dict) -> bool:
    """The acceptance rule of a solution's numpy re-check (:func:`check_lmis`): every strict LMI
    negative, every saturation/box LMI at most 1e-7.

    Parameters
    ----------
    spec : LmiProblemSpec
        The problem's data.
    checks : dict
        LMI name -> largest eigenvalue (:func:`check_lmis`).

    Returns
    -------
    bool
    """
    strict_ok = all(v < 0 for name, v in checks.items() if _is_strict(spec, name))
    loose_ok = all(v <= 1e-7 for name, v in checks.items() if not _is_strict(spec, name))
    return strict_ok and loose_ok


def _is_strict(spec, name: str) -> bool:
    return not (name.startswith("sat") or name.startswith("box"))


def check_lmis(spec: LmiProblemSpec, P, M_list) -> dict:
    """Largest eigenvalue (numpy ``eigvalsh``) of every LMI matrix at the given solution.

    Negative means satisfied; for the strict ones the solution was asked for ``<= -eps``.

    Parameters
    ----------
    spec : LmiProblemSpec
        The problem's data.
    P : array_like, shape (n, n)
        The Lyapunov matrix.
    M_list : list of array_like, shape (m, n)
        ``M_i = F_i P``.

    Returns
    -------
    dict
        LMI name -> largest eigenvalue.
    """
    import numpy as np

    return {
        name: float(np.linalg.eigvalsh(np.asarray(X, float)).max())
        for name, _set, X, _strict in lmi_blocks(
            spec, np.asarray(P, float), [np.asarray(Mi, float) for Mi in M_list], "numpy"
        )
    }
