"""Algebraic loops: found from the modelDescriptions' output dependencies and the connections,
and (``[coupling] algebraic_loops = "iterate"``) solved at every communication point by
``fmi2Set*``/``fmi2Get*`` calls only (no ``fmi2DoStep``).

Finding them
    A graph of variables ``instance.variable``: an edge from each connection's output to its
    input, and inside each instance from an input to every output that depends on it directly
    (``<ModelStructure><Outputs>``; an output without a ``dependencies`` attribute depends on
    every input, as FMI 2.0 says). A strongly connected component (Tarjan) of more than one
    variable is an algebraic loop; its *variables* are the inputs of the connections inside it.

Solving one
    The loop is torn at its feedback connections (source not before the target in the order);
    for a guess ``u`` of the torn inputs, one *evaluation* ``G(u)`` sets them, passes the
    values along the loop's forward connections in order (get, set), and gets the torn
    connections' sources. The solution is a fixed point ``u = G(u)``, reached to
    ``|G(u) - u| <= tolerance * (1 + |u|)`` (max norms) by fixed-point iteration (with Aitken's
    dynamic relaxation, Irons-Tuck form) or Newton's method with a forward-difference Jacobian
    (``method = "auto"``: fixed point first, Newton from the same start when it fails). The
    start is the delay mode's value (the sources' outputs before the loop is solved).

In a run
    At a base step where the loop's instances are due, when the first of them in the order is
    about to step, every instance of the loop reads its inputs as the algorithm says (Gauss-
    Seidel: the sources' current outputs), the loop is solved, and then each loop instance
    steps in its turn with those inputs (the loop's own connections are not read again: the
    values are the solution at the communication point). So, for the paper's PDC,
    ``controller.Gamma*_prev`` is the force the plant applies over the same step.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from ctypes import c_double, c_uint
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from ..fmi.status import ERROR, FMI2_WARNING, Stop, failure, step_failure
from ..scenario import Connection, Scenario, ScenarioError
from .connections import Connections, check_finite, feedthrough, put, read
from .schedule import Schedule
from .timegrid import clean_time

if TYPE_CHECKING:
    from .rollback import RollbackStats
    from .waveform import WaveformStats

__all__ = [
    "AlgebraicLoop",
    "find_loops",
    "LoopStats",
    "LoopSolver",
    "LoopFailed",
    "loop_stepper",
    "loop_summary",
    "check_iterable",
]


# ---------------------------------------------------------------------------------------------
# finding the loops


@dataclass
class AlgebraicLoop:
    instances: list[str]
    """in the scenario's order"""
    connections: list[Connection]
    """the connections inside the loop"""
    torn: list[Connection]
    """the feedback connections the loop is torn at (their inputs are the unknowns)"""

    @property
    def variables(self) -> list[str]:
        """the loop's inputs (``instance.variable``)"""
        return [c.target_name for c in self.connections]

    def __str__(self) -> str:
        return " -> ".join(
            dict.fromkeys(n for c in self.connections for n in (c.source_name, c.target_name))
        )

    def as_dict(self) -> dict:
        return {
            "instances": self.instances,
            "variables": self.variables,
            "torn": [c.target_name for c in self.torn],
            "connections": [f"{c.source_name} -> {c.target_name}" for c in self.connections],
        }


def _tarjan(nodes: list[str], edges: dict[str, list[str]]) -> list[list[str]]:
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = 0
    for root in nodes:
        if root in index:
            continue
        work = [(root, iter(edges.get(root, ())))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            advanced = False
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(edges.get(w, ()))))
                    advanced = True
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                out.append(comp)
    return out


def find_loops(s: Scenario, models: dict | None = None) -> list[AlgebraicLoop]:
    """The algebraic loops of a validated scenario (``models``: instance -> ModelDescription,
    default the ones :func:`cosim.scenario.validate` keeps)."""
    models = models if models is not None else s._models
    edges: dict[str, list[str]] = {}
    nodes: list[str] = []
    for name in s.fmus:
        md = models[name]
        for out, deps in feedthrough(md).items():
            for d in deps:
                edges.setdefault(f"{name}.{d}", []).append(f"{name}.{out}")
                nodes.append(f"{name}.{d}")
    for c in s.connections:
        edges.setdefault(c.source_name, []).append(c.target_name)
        nodes.append(c.source_name)
    nodes = list(dict.fromkeys(nodes))
    pos = {n: k for k, n in enumerate(s.effective_order)}
    loops = []
    for comp in _tarjan(nodes, edges):
        members = set(comp)
        inside = [c for c in s.connections if c.source_name in members and c.target_name in members]
        if len(comp) < 2 and not inside:
            continue
        instances = sorted(
            {c.target for c in inside} | {c.source for c in inside}, key=pos.__getitem__
        )
        torn = [c for c in inside if pos[c.source] >= pos[c.target]]
        loops.append(AlgebraicLoop(instances, inside, torn))
    loops.sort(key=lambda lp: min(pos[i] for i in lp.instances))
    return loops


def check_iterable(s: Scenario, loops: list[AlgebraicLoop]) -> None:
    """Refuse (ScenarioError) loops "iterate" cannot solve: other than Real, or whose
    instances do not share one communication step."""
    models = s._models
    problems = []
    for lp in loops:
        for c in lp.connections:
            v = {x.name: x for x in models[c.target].modelVariables}[c.target_var]
            if v.type not in ("Real", "Float64"):  # FMI 2.0 Real, FMI 3.0 Float64
                problems.append(
                    f"algebraic loop {lp}: {c.target_name} is {v.type}; "
                    f'coupling.algebraic_loops = "iterate" solves Real loops only'
                )
        steps = {s.steps_multiple(i) for i in lp.instances}
        if len(steps) > 1:
            problems.append(
                f"algebraic loop {lp}: its instances {', '.join(lp.instances)} "
                f'have different communication steps; "iterate" needs one step'
            )
    if problems:
        raise ScenarioError("coupling: " + "; ".join(problems))


def loop_summary(s: Scenario) -> list[dict]:
    """For ``cosim check``: every loop and how it is treated."""
    out = []
    for lp in find_loops(s):
        d = lp.as_dict()
        if s.coupling.iterate:
            d["treatment"] = (
                f"iterate ({s.coupling.method}, tolerance {s.coupling.tolerance:g}"
                f", at most {s.coupling.max_iterations} iterations)"
            )
        else:
            d["treatment"] = "delay (broken by the algorithm: see the connections' delays)"
        out.append(d)
    return out


# ---------------------------------------------------------------------------------------------
# solving one


class _Statistics(Protocol):
    """What :class:`LoopStats` asks of the adaptive step's statistics (the class itself is not
    imported here: cosim.algorithm.adaptive imports the algorithm interface, which imports this
    module)."""

    def as_dict(self) -> dict: ...


@dataclass
class LoopStats:
    """Loop evaluations per solved communication point."""

    points: int = 0
    total: int = 0
    max: int = 0
    newton_points: int = 0
    iterated: bool = False
    """loops are iterated (else only rollback statistics are kept)"""
    rollback: RollbackStats | None = None
    """:class:`cosim.algorithm.rollback.RollbackStats` with ``on_discard = "retry"``"""
    waveform: WaveformStats | None = None
    """:class:`cosim.algorithm.waveform.WaveformStats` with ``waveform = true``"""
    adaptive: _Statistics | None = None
    """:class:`cosim.algorithm.adaptive.AdaptiveStats` with ``step_control = "adaptive"``"""

    def metrics(self) -> dict:
        out = {}
        if self.adaptive is not None:
            out["adaptive_step"] = self.adaptive.as_dict()
        if self.waveform is not None:
            out["waveform_iterations"] = self.waveform.as_dict()
        if self.iterated:
            out["loop_iterations"] = self.as_dict()
        if self.rollback is not None:
            out["step_rejection"] = self.rollback.as_dict()
        return out

    def add(self, n: int) -> None:
        self.points += 1
        self.total += n
        if n > self.max:
            self.max = n

    def as_dict(self) -> dict:
        return {
            "points": self.points,
            "mean": self.total / self.points if self.points else 0.0,
            "max": self.max,
            "newton_points": self.newton_points,
        }


class LoopFailed(Exception):
    def __init__(self, residual: float, iterations: int, how: str):
        super().__init__(how)
        self.residual, self.iterations, self.how = residual, iterations, how


class LoopSolver:
    """One loop on live instances: ``solve()`` at a communication point (raises
    :class:`Stop`); ``evaluate(u)`` is G."""

    def __init__(self, loop: AlgebraicLoop, conns: Connections, coupling, stats: LoopStats):
        self.loop, self.coupling, self.stats = loop, coupling, stats
        idx = conns.idx
        self.conns = conns
        insts = conns.insts
        self.members = [idx[n] for n in loop.instances]
        torn = {(c.source_name, c.target_name) for c in loop.torn}
        pos_of = {}  # (target, target_var) -> (j, pos) in the target's input buffers
        for t in self.members:
            for j, group in enumerate(conns.conns[t]):
                for pos, c in enumerate(group):
                    pos_of[(t, c.target_var)] = (j, pos)
        # per member, in order: one fmi2SetReal of its loop inputs (own arrays), preceded by one
        # fmi2GetReal per forward source straight into that array; the torn sources are read at
        # the end, one fmi2GetReal per source into `out` (the value of G)
        self.u_where: list[tuple[int, int]] = []  # torn input k: (member m, slot in its array)
        self.plan = []  # per member: (set, comp, vrs, n, values, [(get, comp, vrs, n, view, src)])
        self.slots: list[list[tuple[int, int, int]]] = []  # per member: (slot, j, pos)
        loop_conns = [c for c in loop.connections]
        for m, t in enumerate(self.members):
            mine = [c for c in loop_conns if idx[c.target] == t]
            fwd = [c for c in mine if (c.source_name, c.target_name) not in torn]
            back = [c for c in mine if (c.source_name, c.target_name) in torn]
            fwd_srcs = list(dict.fromkeys(idx[c.source] for c in fwd))
            ordered = [c for si in fwd_srcs for c in fwd if idx[c.source] == si] + back
            k = len(ordered)
            values = (c_double * k)()
            vrs = (c_uint * k)(*[insts[t].variables[c.target_var].valueReference for c in ordered])
            gets, off = [], 0
            for si in fwd_srcs:
                group = [c for c in fwd if idx[c.source] == si]
                view = (c_double * len(group)).from_buffer(values, off * 8)
                svrs = (c_uint * len(group))(
                    *[insts[si].variables[c.source_var].valueReference for c in group]
                )
                gets.append(
                    (insts[si].raw("fmi2GetReal"), insts[si].component, svrs, len(group), view, si)
                )
                off += len(group)
            for slot in range(off, k):
                self.u_where.append((m, slot))
            self.slots.append(
                [(slot, *pos_of[(t, c.target_var)]) for slot, c in enumerate(ordered)]
            )
            self.plan.append(
                (insts[t].raw("fmi2SetReal"), insts[t].component, vrs, k, values, gets, t)
            )
        self.torn_conns = [
            c
            for m, t in enumerate(self.members)
            for c in (
                [
                    c
                    for c in loop_conns
                    if idx[c.target] == t and (c.source_name, c.target_name) in torn
                ]
            )
        ]
        self.n = len(self.u_where)
        out_srcs = list(dict.fromkeys(idx[c.source] for c in self.torn_conns))
        self.out = (c_double * self.n)()
        self.out_gets = []
        self.out_order = []  # position in `out` of torn input k
        off = 0
        for si in out_srcs:
            group = [k for k, c in enumerate(self.torn_conns) if idx[c.source] == si]
            view = (c_double * len(group)).from_buffer(self.out, off * 8)
            svrs = (c_uint * len(group))(
                *[insts[si].variables[self.torn_conns[k].source_var].valueReference for k in group]
            )
            self.out_gets.append(
                (insts[si].raw("fmi2GetReal"), insts[si].component, svrs, len(group), view, si)
            )
            self.out_order.extend(group)
            off += len(group)
        self.perm_list = (
            [int(k) for k in np.argsort(np.array(self.out_order, dtype=int))] if self.n else []
        )
        self.names = [c.target_name for c in self.torn_conns]
        self.omega = 1.0
        self.history: list[list[float]] = []
        # transfers the solve makes anyway: the loop's forward connections (reading them before
        # the solve would only evaluate the source at a value the solve replaces)
        fwd_vrs: dict[tuple[int, int], set[int]] = {}
        for c in loop_conns:
            if (c.source_name, c.target_name) not in torn:
                key = (idx[c.source], idx[c.target])
                fwd_vrs.setdefault(key, set()).add(
                    insts[idx[c.source]].variables[c.source_var].valueReference
                )
        self.skip: set[int] = set()
        for t in self.members:
            for tr in conns.into[t]:
                forward = fwd_vrs.get((tr.source, t))
                if forward and set(tr.vrs) <= forward:
                    self.skip.add(id(tr))

    def current(self) -> np.ndarray:
        """The torn inputs as the algorithm left them (the delay mode's values)."""
        inputs = self.conns.inputs
        u = np.empty(self.n)
        for k, (m, slot) in enumerate(self.u_where):
            _slot, j, pos = self.slots[m][slot]
            u[k] = inputs[self.members[m]][j].buffer[pos]
        return u

    def start(self) -> list[float]:
        """The first guess: the solutions of the last three points extrapolated (quadratic),
        or, before there are three, the algorithm's values (the delay mode's)."""
        h = self.history
        if len(h) == 3:
            return [3.0 * c - 3.0 * b + a for a, b, c in zip(h[0], h[1], h[2])]
        return self.current().tolist()

    def remember(self, u) -> None:
        h = self.history
        h.append(list(u))
        if len(h) > 3:
            del h[0]

    def evaluate(self, u) -> np.ndarray:
        """G(u): set the torn inputs to u, pass the values along the loop (get, set, in
        order), get the torn connections' sources."""
        return np.array(self._g(u))

    def _g(self, u) -> list[float]:
        """:meth:`evaluate` as a list (the fixed point's arithmetic is on lists: the loops
        are small, and numpy's per-call cost would dominate)."""
        plan = self.plan
        for k, (m, slot) in enumerate(self.u_where):
            plan[m][4][slot] = u[k]
        for set_, comp, vrs, k, values, gets, t in plan:
            for get, gcomp, gvrs, gk, view, si in gets:
                st = get(gcomp, gvrs, gk, view)
                if st > FMI2_WARNING:
                    raise failure(st, si, "getting outputs (algebraic loop)")
            st = set_(comp, vrs, k, values)
            if st > FMI2_WARNING:
                raise failure(st, t, "setting inputs (algebraic loop)")
        for get, gcomp, gvrs, gk, view, si in self.out_gets:
            st = get(gcomp, gvrs, gk, view)
            if st > FMI2_WARNING:
                raise failure(st, si, "getting outputs (algebraic loop)")
        out = self.out
        return [out[k] for k in self.perm_list]

    def sync(self) -> None:
        """Copy the values last set into the algorithm's input buffers (checks, reports)."""
        inputs = self.conns.inputs
        for m, t in enumerate(self.members):
            values = self.plan[m][4]
            for slot, j, pos in self.slots[m]:
                inputs[t][j].buffer[pos] = values[slot]

    # -- the iterations ----------------------------------------------------------------------
    def _converged(self, r, u) -> bool:
        return float(np.max(np.abs(r))) <= self.coupling.tolerance * (
            1.0 + float(np.max(np.abs(u)))
        )

    def fixed_point(self, u, cap: int, aitken: bool) -> tuple[list[float], int]:
        n_eval = 0
        omega = self.omega if aitken else 1.0  # the last point's relaxation: a warm start
        tol = self.coupling.tolerance
        r_prev = None
        r0 = None
        res = math.inf
        fabs, isfinite = math.fabs, math.isfinite
        while n_eval < cap:
            g = self._g(u)
            n_eval += 1
            r = [a - b for a, b in zip(g, u)]
            res = max(map(fabs, r))
            if not isfinite(res):
                raise LoopFailed(math.inf, n_eval, "fixed-point iteration: non-finite values")
            if res <= tol * (1.0 + max(map(fabs, u))):
                if aitken and 0.0 < omega < 10.0:
                    self.omega = omega
                return u, n_eval
            if r0 is None:
                r0 = res
            elif res > 1e6 * (1.0 + r0):
                raise LoopFailed(res, n_eval, "fixed-point iteration diverges")
            if aitken and r_prev is not None:
                dr = [a - b for a, b in zip(r, r_prev)]
                den = sum(d * d for d in dr)
                if den > 0.0:
                    omega = -omega * sum(a * d for a, d in zip(r_prev, dr)) / den
            u = [a + omega * b for a, b in zip(u, r)]
            r_prev = r
        raise LoopFailed(res, n_eval, "fixed-point iteration: iteration cap reached")

    def newton(self, u, cap: int) -> tuple[np.ndarray, int]:
        u = np.array(u, dtype=float)
        n_eval = 0
        n = self.n
        res = math.inf
        while n_eval < cap:
            g = self.evaluate(u)
            n_eval += 1
            r = g - u
            res = float(np.max(np.abs(r)))
            if not math.isfinite(res):
                raise LoopFailed(res, n_eval, "Newton: non-finite values")
            if self._converged(r, u):
                return u, n_eval
            if n_eval + n > cap:
                break
            J = np.empty((n, n))
            for j in range(n):
                d = 1.4901161193847656e-08 * max(1.0, abs(u[j]))
                up = u.copy()
                up[j] += d
                J[:, j] = ((self.evaluate(up) - up) - r) / d
                n_eval += 1
            try:
                du = np.linalg.solve(J, -r)
            except np.linalg.LinAlgError:
                raise LoopFailed(res, n_eval, "Newton: singular Jacobian") from None
            u = u + du
        raise LoopFailed(res, n_eval, "Newton: iteration cap reached")

    def solve(self, t: float) -> list[float] | np.ndarray:
        """Solve the loop at communication point t (its inputs are left set to the solution);
        raises :class:`Stop` (status error) when it does not converge."""
        k = self.coupling
        u0 = self.start()
        cap = k.max_iterations
        spent = 0
        tried = []
        u: list[float] | np.ndarray  # the fixed point's list, or Newton's array
        try:
            if k.method != "newton":
                try:
                    u, used = self.fixed_point(u0, cap, k.acceleration == "aitken")
                    self.stats.add(used)
                    self.sync()
                    self.remember(u)
                    return u
                except LoopFailed as e:
                    if k.method != "auto":
                        raise
                    spent, tried = e.iterations, [e.how]
            u, used = self.newton(u0, cap)
            self.stats.newton_points += 1
            self.stats.add(spent + used)
            self.sync()
            self.remember(u)
            return u
        except LoopFailed as e:
            how = "; then ".join(tried + [e.how])
            raise Stop(
                ERROR,
                None,
                f"algebraic loop [{', '.join(self.loop.variables)}] did not converge at "
                f"t = {clean_time(t)!r}: residual {e.residual:.3g} after "
                f"{spent + e.iterations} iterations ({how}; tolerance {k.tolerance:g}, "
                f"at most {k.max_iterations} iterations per method, method "
                f"{k.method})",
            ) from None


# ---------------------------------------------------------------------------------------------
# in a run


def loop_stepper(
    algorithm, schedule: Schedule, conns: Connections, solvers: list[LoopSolver]
) -> Callable[[int, float, tuple[int, ...]], None]:
    """:func:`cosim.algorithm.fixed_step.stepper` with the loops solved: the same transfers,
    checks and ``fmi2DoStep``, but an instance of a loop takes its inputs when the loop is
    solved (just before the loop's first instance steps), not again before its own step."""
    before_all, before_step = algorithm.before_all, algorithm.before_step
    inputs = conns.inputs
    comps = [inst.component for inst in conns.insts]
    dostep = [inst.raw("fmi2DoStep") for inst in conns.insts]
    N, M, H, base = schedule.n_steps, schedule.multiples, schedule.steps, schedule.base_step
    nonfinite_input = conns.nonfinite_input
    solver_of: dict[int, LoopSolver] = {}
    skip: set[int] = set()
    for sv in solvers:
        skip |= sv.skip
        for i in sv.members:
            solver_of[i] = sv
    before_all = [[tr for tr in trs if id(tr) not in skip] for trs in before_all]
    read_first = [[tr for tr in trs if id(tr) not in skip] for trs in before_step]

    def read_and_set(i: int) -> None:
        read(read_first[i])
        put(inputs[i], i)

    def check(i: int) -> None:
        check_finite(inputs[i], i, nonfinite_input)

    def step(n: int, t: float, due: tuple[int, ...]) -> None:
        for i in due:
            read(before_all[i])
        solved = set()
        for i in due:
            sv = solver_of.get(i)
            if sv is None:
                read(before_step[i])
                put(inputs[i], i, nonfinite_input)
            elif id(sv) not in solved:
                solved.add(id(sv))
                for m in sv.members:
                    read_and_set(m)
                sv.solve(t)
                for m in sv.members:
                    check(m)
            h = H[i] if n + M[i] <= N else (N - n) * base
            st = dostep[i](comps[i], t, h, 1)
            if st > FMI2_WARNING:
                raise step_failure(st, i, t, h)

    return step
