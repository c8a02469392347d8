"""Algebraic loops (cosim.algorithm.loops) over fake instances whose outputs follow their
inputs at once (direct feedthrough), against docs/master.md: the loops are the strongly
connected components of the variable graph (Tarjan), torn at their feedback connections; a
loop ``y = k u + c`` closed on itself has the fixed point ``u = c / (1 - k)``, reached by
fixed-point iteration (Aitken: exactly, in three evaluations, for a linear loop), Newton or
both in turn; the iteration counts, the residual and the refusal texts are the ones the
definitions give (found lacking by mutation testing, docs/mutation.md)."""

from __future__ import annotations

import itertools
import math
import random
from types import SimpleNamespace

import numpy as np
import pytest

from cosim.algorithm.connections import Connections
from cosim.algorithm.fixed_step import ALGORITHMS
from cosim.algorithm.loops import (
    LoopFailed,
    LoopSolver,
    LoopStats,
    _tarjan,
    check_iterable,
    find_loops,
    loop_stepper,
    loop_summary,
)
from cosim.algorithm.schedule import schedule
from cosim.fmi.status import DIVERGED, ERROR, FMI2_ERROR, FMI2_WARNING, Stop
from cosim.scenario import Connection, ScenarioError
from tests.fake_instance import FakeInstance, FakeScenario

OK = 0


class LiveInstance(FakeInstance):
    """A fake instance whose outputs are recomputed from its inputs whenever they are read
    (direct feedthrough, as an FMU's getter), at the time of its last communication point.
    ``calls`` logs every typed get/set as ``("get" | "set", [names])`` and every transfer of
    the connections as ``("read" | "put", [names])``; ``get_status``, ``set_status`` and
    ``step_status`` are what those calls (and a step taken) return; ``flags``: every
    fmi2DoStep's noSetFMUStatePriorToCurrentPoint."""

    def __init__(self, *args, **kwargs):
        self.t = kwargs.get("t0", 0.0)
        self.calls: list = []
        self.get_status = self.set_status = self.step_status = OK
        self.flags: list = []
        super().__init__(*args, **kwargs)

    def raw_untyped(self, fname):
        # the connections' transfers (read, put), logged apart from the solve's calls
        inner = super().raw_untyped(fname)
        tag, status = ("read", "get_status") if fname == "fmi2GetReal" else ("put", "set_status")

        def call(comp, vrs, n, buf):
            assert comp is self.component
            self.calls.append((tag, [self._by_vr[vrs[k]] for k in range(n.value)]))
            inner(comp, vrs, n, buf)
            return getattr(self, status)

        return call

    def do_step(self, t, h):
        st = super().do_step(t, h)
        if st == OK:
            self.t = t + h
        return st

    def get_real(self, vrs):
        self._update(self.t)
        return super().get_real(vrs)

    def raw(self, fname):
        if fname == "fmi2DoStep":
            inner = super().raw(fname)

            def dostep(comp, t, h, flag):
                assert comp is self.component, "fmi2DoStep passed another component"
                self.flags.append(flag)
                return inner(comp, t, h, flag) or self.step_status

            return dostep

        def get(comp, vrs, n, out):
            assert comp is self.component
            names = [self._by_vr[vrs[k]] for k in range(n)]
            self.calls.append(("get", names))
            for k, x in enumerate(self.get_real(vrs[k] for k in range(n))):
                out[k] = x
            return self.get_status

        def set_(comp, vrs, n, buf):
            assert comp is self.component
            self.calls.append(("set", [self._by_vr[vrs[k]] for k in range(n)]))
            self.set_real([vrs[k] for k in range(n)], [buf[k] for k in range(n)])
            return self.set_status

        return {"fmi2GetReal": get, "fmi2SetReal": set_}[fname]


def md(inputs=(), outputs=(), deps=None, types=None):
    """A fake modelDescription: Real inputs and outputs; ``deps[output]``: the inputs it
    depends on directly (missing: every input, FMI 2.0's rule)."""
    deps = deps or {}
    types = types or {}
    variables = {
        n: SimpleNamespace(name=n, causality=c, type=types.get(n, "Real"))
        for c, names in (("input", inputs), ("output", outputs))
        for n in names
    }
    outs = [
        SimpleNamespace(
            variable=variables[o],
            dependencies=None if o not in deps else [variables[d] for d in deps[o]],
        )
        for o in outputs
    ]
    return SimpleNamespace(modelVariables=list(variables.values()), outputs=outs)


def coupling(method="fixed-point", acceleration="none", tolerance=1e-10, max_iterations=50):
    return SimpleNamespace(
        method=method,
        acceleration=acceleration,
        tolerance=tolerance,
        max_iterations=max_iterations,
        iterate=True,
    )


def gain_loop(k=0.5, c=1.0, extra=None, tail=False, algorithm="gauss-seidel", **kw):
    """a.y = k a.u + c, b.y = b.u, a.y -> b.u, b.y -> a.u: the solution is u = c / (1 - k).
    ``extra``: a source ``src.y`` (a function of t) into ``a.w`` (not in the loop)."""
    insts = []
    links = [Connection("a", "y", "b", "u"), Connection("b", "y", "a", "u")]
    multiples = {"a": 1, "b": 1}
    a_inputs = ["u"]
    if extra is not None:
        src = LiveInstance("src", 0, outputs={"y": extra})
        insts.append(src)
        links.append(Connection("src", "y", "a", "w"))
        multiples = {"src": 1, **multiples}
        a_inputs = ["u", "w"]
    a = LiveInstance("a", len(insts), inputs=a_inputs, outputs={"y": lambda t, u: k * u["u"] + c})
    b = LiveInstance("b", len(insts) + 1, inputs=["u"], outputs={"y": lambda t, u: u["u"]})
    insts += [a, b]
    if tail:  # d.y = d.u + d.v outside the loop, d.u from b.y, d.v from src.y
        d = LiveInstance(
            "d", len(insts), inputs=["u", "v"], outputs={"y": lambda t, u: u["u"] + u["v"]}
        )
        insts.append(d)
        links += [Connection("b", "y", "d", "u"), Connection("src", "y", "d", "v")]
        multiples = {**multiples, "d": 1}
    s = FakeScenario(multiples, links, algorithm=algorithm)
    s.coupling = coupling(**kw)
    s._models = {
        "a": md(a_inputs, ["y"], {"y": ["u"]}),
        "b": md(["u"], ["y"], {"y": ["u"]}),
        "src": md([], ["y"]),
        "d": md(["u", "v"], ["y"]),
    }
    conns = Connections(s, insts)
    [lp] = find_loops(s)
    stats = LoopStats(iterated=True)
    solver = LoopSolver(lp, conns, s.coupling, stats)
    return SimpleNamespace(
        s=s,
        a=a,
        b=b,
        insts=insts,
        conns=conns,
        lp=lp,
        sv=solver,
        st=stats,
        by={i.name: i for i in insts},
    )


def by_hand(k, c, u, tol, cap):
    """Plain fixed-point iteration u <- k u + c: (evaluations, residual) or (None, residual)."""
    res = math.inf
    for n in range(1, cap + 1):
        r = (k * u + c) - u
        res = abs(r)
        if res <= tol * (1.0 + abs(u)):
            return n, res, u
        u = u + r
    return None, res, u


# ---------------------------------------------------------------------------------------------
# finding the loops


def brute_force_components(nodes, edges):
    reach = {n: {n} for n in nodes}
    changed = True
    while changed:
        changed = False
        for n in nodes:
            new = set(reach[n])
            for m in list(reach[n]):
                new |= set(edges.get(m, ()))
            if new != reach[n]:
                reach[n], changed = new, True
    return {frozenset(m for m in reach[n] if n in reach.get(m, ())) for n in nodes}


def test_tarjan_finds_every_strongly_connected_component_in_reverse_topological_order():
    rng = random.Random(7)
    for trial in range(150):
        n = rng.randint(1, 9)
        nodes = [f"v{i}" for i in range(n)]
        edges: dict[str, list[str]] = {}
        for x, y in itertools.product(nodes, nodes):
            if x != y and rng.random() < 0.25:
                edges.setdefault(x, []).append(y)
        comps = _tarjan(nodes, edges)
        assert sorted(len(c) for c in comps) == sorted(
            len(c) for c in brute_force_components(nodes, edges)
        )
        assert {frozenset(c) for c in comps} == brute_force_components(nodes, edges), trial
        assert sorted(v for c in comps for v in c) == sorted(nodes)  # each node once
        # an edge between two components leads to one found earlier
        where = {v: k for k, c in enumerate(comps) for v in c}
        for x, ys in edges.items():
            assert all(where[y] <= where[x] for y in ys)


def test_tarjan_on_a_known_graph():
    edges = {"a": ["b"], "b": ["c"], "c": ["a", "d"], "d": ["e"], "e": ["d"], "f": ["a"]}
    comps = _tarjan(["a", "b", "c", "d", "e", "f"], edges)
    assert comps == [["e", "d"], ["c", "b", "a"], ["f"]]
    # a node reached only as an edge's target is still visited (not in `nodes`)
    assert _tarjan(["x"], {"x": ["y"], "y": ["x"]}) == [["y", "x"]]
    assert _tarjan(["x", "x"], {}) == [["x"]]


def three_instances(deps_c=None, order=None, deps_z=()):
    """a.y -> b.u, b.y -> c.u, c.y -> a.u; b.z -> c.v (c.y not fed through v)."""
    links = [
        Connection("a", "y", "b", "u"),
        Connection("b", "y", "c", "u"),
        Connection("c", "y", "a", "u"),
        Connection("b", "z", "c", "v"),
    ]
    s = FakeScenario({"a": 1, "b": 1, "c": 1}, links, order=order)
    s._models = {
        "a": md(["u"], ["y"], {"y": ["u"]}),
        "b": md(["u"], ["y", "z"], {"y": ["u"], "z": list(deps_z)}),
        "c": md(["u", "v"], ["y"], deps_c if deps_c is not None else {"y": ["u"]}),
    }
    return s, links


def test_a_loop_of_three_instances_torn_at_its_feedback_connection():
    s, links = three_instances()
    [lp] = find_loops(s)
    assert lp.instances == ["a", "b", "c"]
    assert lp.connections == links[:3]
    assert lp.torn == [links[2]]
    assert lp.variables == ["b.u", "c.u", "a.u"]
    assert str(lp) == "a.y -> b.u -> b.y -> c.u -> c.y -> a.u"
    assert lp.as_dict() == {
        "instances": ["a", "b", "c"],
        "variables": ["b.u", "c.u", "a.u"],
        "torn": ["a.u"],
        "connections": ["a.y -> b.u", "b.y -> c.u", "c.y -> a.u"],
    }
    # another order tears it elsewhere, and lists the instances in that order
    [lp] = find_loops(s.__class__(s.multiples, links, order=["b", "c", "a"]), s._models)
    assert lp.instances == ["b", "c", "a"] and lp.torn == [links[0]]


def test_no_feedthrough_no_loop_and_fmi2_without_dependencies_means_every_input():
    s, links = three_instances(deps_c={"y": []})
    assert find_loops(s) == []
    # c.y without a dependencies attribute depends on u and v: with b.z fed through from
    # b.u, b.z -> c.v joins the loop
    s, links = three_instances(deps_c={}, deps_z=["u"])
    [lp] = find_loops(s)
    assert lp.connections == links and lp.torn == [links[2]]
    assert lp.variables == ["b.u", "c.u", "a.u", "c.v"]
    s, links = three_instances(deps_c={"y": ["u"]}, deps_z=["u"])
    assert find_loops(s)[0].connections == links[:3]
    s, links = three_instances(deps_c={}, deps_z=[])
    assert find_loops(s)[0].connections == links[:3]


def test_two_loops_are_found_apart_in_the_order_of_their_first_instance():
    links = [
        Connection("c", "y", "d", "u"),
        Connection("d", "y", "c", "u"),
        Connection("a", "y", "b", "u"),
        Connection("b", "y", "a", "u"),
    ]
    s = FakeScenario({"a": 1, "b": 1, "c": 1, "d": 1}, links)
    s._models = {n: md(["u"], ["y"], {"y": ["u"]}) for n in "abcd"}
    loops = find_loops(s)
    assert [lp.instances for lp in loops] == [["a", "b"], ["c", "d"]]
    assert [[c.target_name for c in lp.torn] for lp in loops] == [["a.u"], ["c.u"]]
    # the same with the other order: d, c first
    s.order = ["d", "c", "b", "a"]
    loops = find_loops(s)
    assert [lp.instances for lp in loops] == [["d", "c"], ["b", "a"]]
    assert [[c.target_name for c in lp.torn] for lp in loops] == [["d.u"], ["b.u"]]


def test_an_instance_fed_back_onto_itself_is_a_loop():
    s = FakeScenario({"a": 1}, [Connection("a", "y", "a", "u")])
    s._models = {"a": md(["u"], ["y"], {"y": ["u"]})}
    [lp] = find_loops(s)
    assert lp.instances == ["a"] and lp.torn == s.connections
    s._models = {"a": md(["u"], ["y"], {"y": []})}
    assert find_loops(s) == []


def test_only_real_loops_on_one_step_are_iterable_and_the_refusal_names_each_problem():
    s, links = three_instances()
    loops = find_loops(s)
    check_iterable(s, loops)  # Real, one step: accepted
    s._models["c"] = md(["u", "v"], ["y"], {"y": ["u"]}, types={"u": "Integer"})
    s.multiples["b"] = 2
    with pytest.raises(ScenarioError) as e:
        check_iterable(s, loops)
    assert str(e.value) == (
        "coupling: algebraic loop a.y -> b.u -> b.y -> c.u -> c.y -> a.u: c.u is Integer; "
        'coupling.algebraic_loops = "iterate" solves Real loops only; algebraic loop '
        "a.y -> b.u -> b.y -> c.u -> c.y -> a.u: its instances a, b, c have different "
        'communication steps; "iterate" needs one step'
    )
    s._models["c"] = md(["u", "v"], ["y"], {"y": ["u"]}, types={"u": "Float64"})  # FMI 3.0
    s.multiples["b"] = 1
    check_iterable(s, loops)


def test_the_summary_says_how_each_loop_is_treated():
    s, links = three_instances()
    s.coupling = coupling(method="auto", tolerance=1e-8, max_iterations=30)
    [d] = loop_summary(s)
    assert d["treatment"] == "iterate (auto, tolerance 1e-08, at most 30 iterations)"
    assert d["variables"] == ["b.u", "c.u", "a.u"] and d["torn"] == ["a.u"]
    s.coupling.iterate = False
    [d] = loop_summary(s)
    assert d["treatment"] == "delay (broken by the algorithm: see the connections' delays)"


# ---------------------------------------------------------------------------------------------
# the statistics


def test_loop_statistics():
    st = LoopStats()
    assert st.as_dict() == {"points": 0, "mean": 0.0, "max": 0, "newton_points": 0}
    assert st.metrics() == {}
    for n in (3, 5, 4):
        st.add(n)
    st.newton_points = 1
    assert st.as_dict() == {"points": 3, "mean": 4.0, "max": 5, "newton_points": 1}
    st.iterated = True
    rollback = SimpleNamespace(as_dict=lambda: {"r": 1})
    waveform = SimpleNamespace(as_dict=lambda: {"w": 2})
    adaptive = SimpleNamespace(as_dict=lambda: {"a": 3})
    assert st.metrics() == {"loop_iterations": st.as_dict()}
    st.rollback, st.waveform, st.adaptive = rollback, waveform, adaptive
    assert st.metrics() == {
        "adaptive_step": {"a": 3},
        "waveform_iterations": {"w": 2},
        "loop_iterations": st.as_dict(),
        "step_rejection": {"r": 1},
    }
    assert list(st.metrics()) == [
        "adaptive_step",
        "waveform_iterations",
        "loop_iterations",
        "step_rejection",
    ]


# ---------------------------------------------------------------------------------------------
# solving one


def test_evaluate_is_the_map_around_the_loop_in_its_order():
    g = gain_loop(k=0.5, c=1.0)
    sv = g.sv
    assert sv.n == 1 and sv.names == ["a.u"] and sv.members == [0, 1]
    assert list(sv.evaluate([3.0])) == [2.5]
    # set a.u, get a.y into b.u and set it, get b.y (the torn source)
    assert g.a.calls == [("set", ["u"]), ("get", ["y"])]
    assert g.b.calls == [("set", ["u"]), ("get", ["y"])]
    assert g.a.values["u"] == 3.0 and g.b.values["u"] == 2.5
    assert isinstance(sv.evaluate([0.0]), np.ndarray)
    # the forward connection a.y -> b.u is the solve's: its transfer is skipped in a run
    assert sv.skip == {id(tr) for tr in g.conns.into[1]}


def test_plain_fixed_point_iteration_counts_and_solution():
    g = gain_loop(k=0.5, c=1.0, tolerance=1e-10)
    u = g.sv.solve(0.0)
    n, _, u_hand = by_hand(0.5, 1.0, 0.0, 1e-10, 50)
    assert u == [u_hand] and u[0] == pytest.approx(2.0, abs=1e-9)
    assert g.st.as_dict() == {"points": 1, "mean": float(n), "max": n, "newton_points": 0}
    # the solution is left in the instances and in the algorithm's input buffers
    assert g.a.values["u"] == u[0] and g.b.values["u"] == 0.5 * u[0] + 1.0
    assert g.conns.inputs[0][0].buffer[0] == u[0]
    assert g.conns.inputs[1][0].buffer[0] == 0.5 * u[0] + 1.0
    assert g.sv.omega == 1.0  # no relaxation without Aitken


def test_the_tolerance_is_relative_to_one_plus_the_value():
    # from u = 0, r_n = 2^-n: converged once 2^-n <= tol (1 + 2 - 2^(1-n))
    for tol in (0.1, 1e-3, 1e-6):
        g = gain_loop(k=0.5, c=1.0, tolerance=tol)
        g.sv.solve(0.0)
        n, _, _ = by_hand(0.5, 1.0, 0.0, tol, 50)
        assert g.st.max == n
    # exactly at the tolerance: converged (u = 0, r = 1 <= 1 * (1 + 0))
    g = gain_loop(k=0.5, c=1.0, tolerance=1.0)
    assert g.sv.solve(0.0) == [0.0] and g.st.max == 1
    g = gain_loop(k=0.5, c=1.0, tolerance=0.999)
    g.sv.solve(0.0)
    assert g.st.max == 2


def test_aitken_solves_a_linear_loop_in_three_evaluations_and_keeps_its_relaxation():
    for k, c in ((0.5, 1.0), (0.8, 1.0), (-3.0, 2.0), (2.0, 1.0)):
        g = gain_loop(k=k, c=c, acceleration="aitken")
        [u] = g.sv.solve(0.0)
        assert u == pytest.approx(c / (1 - k), rel=1e-12), k
        assert g.st.max == 3, k
        # the relaxation 1 / (1 - k) is kept for the next point when it is in (0, 10)
        omega = 1.0 / (1.0 - k)
        assert g.sv.omega == (pytest.approx(omega) if 0.0 < omega < 10.0 else 1.0), k
    # warm start: the next point starts with omega = 2, the exact relaxation: two evaluations
    g = gain_loop(k=0.5, c=1.0, acceleration="aitken")
    g.sv.solve(0.0)
    g.sv.history.clear()
    g.conns.inputs[0][0].buffer[0] = 0.0
    g.sv.solve(0.25)
    assert g.st.as_dict()["max"] == 3 and g.st.total == 5
    # a relaxation of 10 or more is not kept (k = 0.95: 1 / (1 - k) = 20)
    g = gain_loop(k=0.95, c=1.0, acceleration="aitken")
    g.sv.solve(0.0)
    assert g.sv.omega == 1.0 and g.st.max == 3


def test_aitken_with_two_unknowns_relaxes_along_the_residuals():
    # two torn inputs around a loop a -> b -> a, both of b's outputs fed back; linear, so
    # the Irons-Tuck relaxation reaches it in a few evaluations where the plain one needs many
    def make(acceleration):
        a = LiveInstance(
            "a",
            0,
            inputs=["p", "q"],
            outputs={"y": lambda t, u: 0.3 * u["p"] + 0.4 * u["q"] + 1.0},
        )
        b = LiveInstance(
            "b", 1, inputs=["u"], outputs={"p": lambda t, u: u["u"], "q": lambda t, u: -u["u"]}
        )
        links = [
            Connection("a", "y", "b", "u"),
            Connection("b", "p", "a", "p"),
            Connection("b", "q", "a", "q"),
        ]
        s = FakeScenario({"a": 1, "b": 1}, links)
        s.coupling = coupling(acceleration=acceleration, tolerance=1e-12)
        s._models = {"a": md(["p", "q"], ["y"]), "b": md(["u"], ["p", "q"])}
        conns = Connections(s, [a, b])
        [lp] = find_loops(s)
        stats = LoopStats()
        return LoopSolver(lp, conns, s.coupling, stats), stats

    # y = 0.3 y - 0.4 y + 1: y = 1 / 1.1, p = y, q = -y
    sv, stats = make("aitken")
    assert sv.n == 2 and sv.names == ["a.p", "a.q"]
    p, q = sv.solve(0.0)
    assert (p, q) == (pytest.approx(1 / 1.1, rel=1e-10), pytest.approx(-1 / 1.1, rel=1e-10))
    sv_plain, plain = make("none")
    sv_plain.solve(0.0)
    assert stats.max <= 4 < plain.max


def test_a_diverging_fixed_point_is_stopped_and_the_message_names_the_loop():
    # k = 2 from u = 0: r_n = 2^n, diverged once above 1e6 (1 + r_0) = 2e6: at n = 21
    g = gain_loop(k=2.0, c=1.0, max_iterations=50)
    with pytest.raises(Stop) as e:
        g.sv.solve(0.5)
    stop = e.value
    assert (stop.status, stop.instance) == (ERROR, None)
    assert stop.message == (
        "algebraic loop [b.u, a.u] did not converge at t = 0.5: residual 2.1e+06 after 22 "
        "iterations (fixed-point iteration diverges; tolerance 1e-10, at most 50 iterations "
        "per method, method fixed-point)"
    )
    assert g.st.points == 0
    # with a cap below that: the cap is named
    g = gain_loop(k=2.0, c=1.0, max_iterations=5)
    with pytest.raises(Stop) as e:
        g.sv.solve(0.0)
    assert "residual 16 after 5 iterations (fixed-point iteration: iteration cap reached;" in (
        e.value.message
    )
    # converged in exactly the last evaluation allowed, and one short of it
    n, _, _ = by_hand(0.5, 1.0, 0.0, 1e-6, 100)
    g = gain_loop(k=0.5, c=1.0, tolerance=1e-6, max_iterations=n)
    g.sv.solve(0.0)
    assert g.st.max == n
    g = gain_loop(k=0.5, c=1.0, tolerance=1e-6, max_iterations=n - 1)
    with pytest.raises(Stop, match=f"after {n - 1} iterations"):
        g.sv.solve(0.0)


def test_non_finite_values_stop_the_iteration():
    g = gain_loop(k=0.5, c=math.inf)
    with pytest.raises(Stop) as e:
        g.sv.solve(0.0)
    assert "residual inf after 1 iterations (fixed-point iteration: non-finite values;" in (
        e.value.message
    )
    g = gain_loop(k=0.5, c=math.nan, method="newton")
    with pytest.raises(Stop) as e:
        g.sv.solve(0.0)
    assert "residual nan after 1 iterations (Newton: non-finite values;" in e.value.message


def test_newton_solves_a_linear_loop_in_three_evaluations():
    for k in (0.5, 2.0, -7.0, 1e3):
        g = gain_loop(k=k, c=1.0, method="newton")
        [u] = g.sv.solve(0.0)
        assert u == pytest.approx(1.0 / (1.0 - k), rel=1e-7), k
        assert g.st.as_dict() == {"points": 1, "mean": 3.0, "max": 3, "newton_points": 1}
    # the difference step is relative above |u| = 1: a loop around u = 1e8 still converges
    g = gain_loop(k=0.5, c=5e7, method="newton", tolerance=1e-12)
    [u] = g.sv.solve(0.0)
    assert u == pytest.approx(1e8, rel=1e-10) and g.st.max == 3


def test_newton_stops_at_its_cap_and_on_a_singular_jacobian():
    # cap 2: the residual and one Jacobian column, no room for the next residual
    g = gain_loop(k=2.0, c=1.0, method="newton", max_iterations=2)
    with pytest.raises(Stop) as e:
        g.sv.solve(0.0)
    assert e.value.message == (
        "algebraic loop [b.u, a.u] did not converge at t = 0.0: residual 1 after 2 "
        "iterations (Newton: iteration cap reached; tolerance 1e-10, at most 2 iterations "
        "per method, method newton)"
    )
    g = gain_loop(k=2.0, c=1.0, method="newton", max_iterations=3)
    assert g.sv.solve(0.0) == pytest.approx([-1.0])
    # cap 1: no Jacobian is computed at all
    g = gain_loop(k=2.0, c=1.0, method="newton", max_iterations=1)
    with pytest.raises(Stop, match=r"residual 1 after 1 iterations \(Newton: iteration cap"):
        g.sv.solve(0.0)
    assert g.a.calls.count(("set", ["u"])) == 1
    # k = 1: G(u) - u = c has no zero, the Jacobian is singular
    g = gain_loop(k=1.0, c=1.0, method="newton")
    with pytest.raises(Stop) as e:
        g.sv.solve(0.0)
    assert "residual 1 after 2 iterations (Newton: singular Jacobian;" in e.value.message


def test_auto_falls_back_to_newton_from_the_same_start_and_counts_both():
    g = gain_loop(k=2.0, c=1.0, method="auto", max_iterations=10)
    [u] = g.sv.solve(0.0)
    assert u == pytest.approx(-1.0)
    # 10 fixed-point evaluations spent, then Newton's 3
    assert g.st.as_dict() == {"points": 1, "mean": 13.0, "max": 13, "newton_points": 1}
    assert g.conns.inputs[0][0].buffer[0] == u
    # auto: a fixed point that converges needs no Newton
    g = gain_loop(k=0.5, c=1.0, method="auto")
    g.sv.solve(0.0)
    assert g.st.newton_points == 0
    # both fail: the message tells both
    g = gain_loop(k=1.0, c=1.0, method="auto", max_iterations=4)
    with pytest.raises(Stop) as e:
        g.sv.solve(0.0)
    assert e.value.message == (
        "algebraic loop [b.u, a.u] did not converge at t = 0.0: residual 1 after 6 "
        "iterations (fixed-point iteration: iteration cap reached; then Newton: singular "
        "Jacobian; tolerance 1e-10, at most 4 iterations per method, method auto)"
    )


def test_the_start_is_the_delay_value_then_a_quadratic_extrapolation():
    # c = t^2 at points t = 0, 1, 2, 3 (set by hand): u* = 2 t^2
    g = gain_loop(k=0.5, c=0.0, tolerance=1e-12)
    g.conns.inputs[0][0].buffer[0] = 5.0  # the delay mode's value of a.u
    assert g.sv.current().tolist() == [5.0] and g.sv.start() == [5.0]
    counts = []
    for t in (0.0, 1.0, 2.0, 3.0):
        g.a._functions["y"] = lambda _t, u, c=t * t: 0.5 * u["u"] + c
        before = g.st.total
        [u] = g.sv.solve(t)
        counts.append(g.st.total - before)
        assert u == pytest.approx(2 * t * t, abs=1e-9)
    assert len(g.sv.history) == 3
    # the fourth start is 3 u(2) - 3 u(1) + u(0) = 18: the exact solution, one evaluation
    assert counts[3] == 1 and min(counts[:3]) > 10
    # fewer than three points: the algorithm's values are the start
    g = gain_loop(k=0.5, c=1.0)
    g.sv.remember([1.0])
    g.sv.remember([2.0])
    g.conns.inputs[0][0].buffer[0] = 7.0
    assert g.sv.start() == [7.0]
    g.sv.remember([4.0])
    assert g.sv.start() == [3 * 4.0 - 3 * 2.0 + 1.0]
    g.sv.remember([8.0])
    assert g.sv.history == [[2.0], [4.0], [8.0]]


def three_way(**kw):
    """A loop with three torn inputs from two sources and a member with two forward sources:
    a.y = 0.2 u + 0.3 v - 0.1 x + 1; b.y = p / 2, b.z = p + 2; c.y = p - q, c.w = q / 2 + 1;
    a.y -> b.p, a.y -> c.p, b.y -> c.q forward; c.y -> a.u, b.z -> a.v, c.w -> a.x torn."""
    a = LiveInstance(
        "a",
        0,
        inputs=["u", "v", "x"],
        outputs={"y": lambda t, u: 0.2 * u["u"] + 0.3 * u["v"] - 0.1 * u["x"] + 1.0},
    )
    b = LiveInstance(
        "b",
        1,
        inputs=["p"],
        outputs={"y": lambda t, u: 0.5 * u["p"], "z": lambda t, u: u["p"] + 2.0},
    )
    c = LiveInstance(
        "c",
        2,
        inputs=["p", "q"],
        outputs={"y": lambda t, u: u["p"] - u["q"], "w": lambda t, u: 0.5 * u["q"] + 1.0},
    )
    links = [
        Connection("a", "y", "b", "p"),
        Connection("a", "y", "c", "p"),
        Connection("b", "y", "c", "q"),
        Connection("c", "y", "a", "u"),
        Connection("b", "z", "a", "v"),
        Connection("c", "w", "a", "x"),
    ]
    s = FakeScenario({"a": 1, "b": 1, "c": 1}, links)
    s.coupling = coupling(**kw)
    s._models = {
        "a": md(["u", "v", "x"], ["y"]),
        "b": md(["p"], ["y", "z"]),
        "c": md(["p", "q"], ["y", "w"], {"y": ["p", "q"], "w": ["q"]}),
    }
    insts = [a, b, c]
    conns = Connections(s, insts)
    [lp] = find_loops(s)
    stats = LoopStats()
    sv = LoopSolver(lp, conns, s.coupling, stats)
    return SimpleNamespace(s=s, a=a, b=b, c=c, insts=insts, conns=conns, lp=lp, sv=sv, st=stats)


def three_way_g(u):
    """G by hand: Y = a.y; G = (c.y, b.z, c.w) = (Y / 2, Y + 2, Y / 4 + 1)."""
    y = 0.2 * u[0] + 0.3 * u[1] - 0.1 * u[2] + 1.0
    return [0.5 * y, y + 2.0, 0.25 * y + 1.0]


def test_a_loop_with_several_sources_and_torn_inputs_maps_each_value_to_its_place():
    g = three_way()
    sv = g.sv
    assert sv.names == ["a.u", "a.v", "a.x"] and sv.n == 3
    assert [c.target_name for c in g.lp.torn] == ["a.u", "a.v", "a.x"]
    for u in ([0.0, 0.0, 0.0], [1.0, -2.0, 3.5], [10.0, 0.25, -7.0]):
        assert sv.evaluate(u).tolist() == pytest.approx(three_way_g(u), rel=1e-15)
        assert (g.a.values["u"], g.a.values["v"], g.a.values["x"]) == tuple(u)
        y = three_way_g(u)[0] * 2.0
        assert (g.b.values["p"], g.c.values["p"], g.c.values["q"]) == pytest.approx((y, y, 0.5 * y))
    # in order: a's inputs set; b: a.y got, b.p set; c: a.y and b.y got (one call per
    # source), c's inputs set in one call; then the torn sources per source: c (y, w), b (z)
    assert g.a.calls[:3] == [("set", ["u", "v", "x"]), ("get", ["y"]), ("get", ["y"])]
    assert g.b.calls[:3] == [("set", ["p"]), ("get", ["y"]), ("get", ["z"])]
    assert g.c.calls[:2] == [("set", ["p", "q"]), ("get", ["y", "w"])]
    # the delay mode's values are read from the algorithm's input buffers, each in its place
    buf = g.conns.inputs[0][0].buffer
    names = [c.target_var for c in g.conns.conns[0][0]]
    for k, name in enumerate(names):
        buf[k] = {"u": 1.5, "v": -2.5, "x": 4.0}[name]
    assert sv.current().tolist() == [1.5, -2.5, 4.0]
    # the fixed point G(u) = u: linear, so Newton's three evaluations per unknown pass
    A = np.array([[0.5 * w for w in (0.2, 0.3, -0.1)], [0.2, 0.3, -0.1], [0.05, 0.075, -0.025]])
    b = np.array([0.5, 3.0, 1.25])
    want = np.linalg.solve(np.eye(3) - A, b)
    for method in ("fixed-point", "newton"):
        g = three_way(method=method, acceleration="aitken", tolerance=1e-13)
        u = g.sv.solve(0.0)
        assert list(u) == pytest.approx(list(want), rel=1e-9), method
        # left set in the instances and copied into the algorithm's buffers
        assert (g.a.values["u"], g.a.values["v"], g.a.values["x"]) == tuple(u)
        inputs = g.conns.inputs
        assert [inputs[0][0].buffer[k] for k in range(3)] == [
            {"u": u[0], "v": u[1], "x": u[2]}[n] for n in names
        ]
        y = 2.0 * u[0]
        assert [inputs[2][0].buffer[k] for k in range(2)] == pytest.approx([y, 0.5 * y])
        assert inputs[1][0].buffer[0] == pytest.approx(y)
    # Newton: per iteration a residual and 3 Jacobian columns; the forward-difference Jacobian
    # is exact to about 1e-8, so a second iteration reaches 1e-13, then the last residual
    assert g.st.max == 2 * (1 + 3) + 1


def test_newton_on_a_nonlinear_loop_converges_as_with_the_exact_derivative():
    # a.y = cos(a.u) closed through b: u = cos u; Newton by hand with the derivative
    g = gain_loop(method="newton", tolerance=1e-12)
    g.a._functions["y"] = lambda t, u: math.cos(u["u"])
    [u] = g.sv.solve(0.0)
    x, n = 0.0, 0
    while True:
        n += 1
        r = math.cos(x) - x
        if abs(r) <= 1e-12 * (1 + abs(x)):
            break
        x -= r / (-math.sin(x) - 1.0)
    assert u == pytest.approx(x, abs=1e-12) and u == pytest.approx(0.7390851332151607)
    assert g.st.max == 2 * n - 1  # per iteration a residual and a Jacobian column
    # far from 1 the difference step is relative: u = cos(u / 1e6) 1e6 near u = 1e6 (0.74)
    g = gain_loop(method="newton", tolerance=1e-12)
    g.a._functions["y"] = lambda t, u: 1e6 * math.cos(u["u"] / 1e6)
    [u] = g.sv.solve(0.0)
    assert u == pytest.approx(0.7390851332151607e6, rel=1e-11)
    assert g.st.max == 2 * n - 1


def test_a_failing_get_or_set_in_the_loop_stops_naming_the_instance():
    for who, attr, what in (
        ("a", "set_status", "setting inputs (algebraic loop)"),
        ("b", "set_status", "setting inputs (algebraic loop)"),
        ("a", "get_status", "getting outputs (algebraic loop)"),
        ("b", "get_status", "getting outputs (algebraic loop)"),
    ):
        g = gain_loop()
        inst = getattr(g, who)
        setattr(inst, attr, FMI2_ERROR)
        with pytest.raises(Stop) as e:
            g.sv.evaluate([1.0])
        assert (e.value.instance, e.value.fmi_status) == (inst.index, FMI2_ERROR), who
        assert e.value.message == f"{what} returned Error", (who, attr)
        # a warning is no failure
        setattr(inst, attr, FMI2_WARNING)
        assert list(g.sv.evaluate([1.0])) == [1.5]


# ---------------------------------------------------------------------------------------------
# in a run


def run_loop(g, n_steps=None):
    s = g.s
    sched = schedule(s, {i.name: i.index for i in g.insts})
    g.conns.propagate_initial([i.index for i in g.insts])
    for inst in g.insts:
        inst.calls.clear()  # the calls of the run only
    alg = ALGORITHMS[s.algorithm](g.conns)
    step = loop_stepper(alg, sched, g.conns, [g.sv])
    for n in range(sched.n_steps if n_steps is None else n_steps):
        step(n, n * s.base_step, sched.phases[n % sched.period].due)
    return step, sched


def test_in_a_run_each_loop_instance_steps_with_the_solution():
    g = gain_loop(k=0.5, c=1.0, acceleration="aitken", tolerance=1e-12)
    run_loop(g, 4)
    assert [(t, h) for t, h, _ in g.a.steps] == [(0.25 * n, 0.25) for n in range(4)]
    assert [(t, h) for t, h, _ in g.b.steps] == [(0.25 * n, 0.25) for n in range(4)]
    for (_, _, ua), (_, _, ub) in zip(g.a.steps, g.b.steps):
        assert ua["u"] == pytest.approx(2.0, abs=1e-12) and ub["u"] == ua["u"]
    assert g.st.points == 4
    # the loop's forward connection is not read outside the solve: every get of a.y is one
    # evaluation of the loop; the torn connection b.y -> a.u is read (its delay value)
    assert g.a.calls.count(("get", ["y"])) == g.st.total
    assert ("read", ["y"]) not in g.a.calls and g.b.calls.count(("read", ["y"])) == 4
    # every step: fmi2True (the loop instances are not rolled back), its own component
    assert g.a.flags == g.b.flags == [1] * 4 and all(type(f) is int for f in g.a.flags)


def test_an_outside_input_of_a_loop_instance_is_read_before_the_solve_and_checked():
    g = gain_loop(k=0.5, c=0.0, extra=lambda t, u: t + 1.0)
    g.a._functions["y"] = lambda t, u: 0.5 * u["u"] + u["w"]  # y = u/2 + w: u = 2 w
    run_loop(g, 3)
    # Gauss-Seidel: src steps first, a reads w at the end of src's step
    assert [u["w"] for _, _, u in g.a.steps] == [1.25, 1.5, 1.75]
    assert [u["u"] for _, _, u in g.a.steps] == pytest.approx([2.5, 3.0, 3.5], abs=1e-8)
    g = gain_loop(k=0.5, c=0.0, extra=lambda t, u: math.inf if t > 0.3 else t)
    g.a._functions["y"] = lambda t, u: 0.5 * u["u"]
    with pytest.raises(Stop) as e:
        run_loop(g, 4)
    assert (e.value.status, e.value.instance) == (DIVERGED, 0)
    assert e.value.message == "non-finite value: src.y = inf (into a.w)"
    assert len(g.a.steps) == 1  # the step at 0.25 s read inf: not taken


def test_a_failing_step_in_the_loop_stops_naming_the_step():
    g = gain_loop()
    g.b.fail_at = 0.5
    with pytest.raises(Stop) as e:
        run_loop(g)
    assert (e.value.status, e.value.instance, e.value.fmi_status) == (ERROR, 1, FMI2_ERROR)
    assert e.value.message == "fmi2DoStep(t=0.5, h=0.25) returned Error"
    assert len(g.a.steps) == 3 and len(g.b.steps) == 2


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_an_instance_after_the_loop_reads_the_solution_and_is_checked(algorithm):
    g = gain_loop(k=0.5, c=1.0, extra=lambda t, u: t, tail=True, algorithm=algorithm)
    g.a._functions["y"] = lambda t, u: 0.5 * u["u"] + 1.0
    run_loop(g, 3)
    d = g.by["d"]
    # b.y is the loop's solution 2 at every point; src.y is t at the end of its step
    # (Gauss-Seidel) or at its start (Jacobi)
    lag = 0.25 if algorithm == "gauss-seidel" else 0.0
    du = [u["u"] for _, _, u in d.steps]
    if algorithm == "gauss-seidel":
        assert du == pytest.approx([2.0] * 3, abs=1e-9)
    else:  # read before the step's solve: at 0 s the value the initialization left
        assert du[1:] == pytest.approx([2.0] * 2, abs=1e-9) and du[0] < 2.0 - 1e-3
    assert [u["v"] for _, _, u in d.steps] == [0.25 * n + lag for n in range(3)]
    # the forward connection a.y -> b.u is read by the solve only, whatever the algorithm
    assert g.a.calls.count(("get", ["y"])) == g.st.total
    g = gain_loop(extra=lambda t, u: math.nan if t > 0.3 else t, tail=True, algorithm=algorithm)
    with pytest.raises(Stop) as e:
        run_loop(g, 4)
    assert (e.value.status, e.value.instance) == (DIVERGED, 0)
    # a, the loop's first instance, is checked after the solve, before d steps
    assert e.value.message == "non-finite value: src.y = nan (into a.w)"
    assert len(g.a.steps) == (1 if algorithm == "gauss-seidel" else 2)
    # d alone: the loop's instances without src's input
    g = gain_loop(extra=lambda t, u: t, tail=True, algorithm=algorithm)
    g.s.connections.remove(Connection("src", "y", "a", "w"))
    g.conns = Connections(g.s, g.insts)
    [lp] = find_loops(g.s)
    g.sv = LoopSolver(lp, g.conns, g.s.coupling, g.st)
    g.by["src"]._functions["y"] = lambda t, u: math.inf if t > 0.3 else t
    with pytest.raises(Stop) as e:
        run_loop(g, 4)
    assert e.value.message == "non-finite value: src.y = inf (into d.v)"
    assert e.value.instance == 0


def test_warnings_from_a_step_are_no_failure_and_a_newton_solution_is_remembered():
    g = gain_loop(method="newton")
    g.a.step_status = g.b.step_status = FMI2_WARNING
    run_loop(g, 4)
    assert len(g.a.steps) == len(g.b.steps) == 4 and g.st.newton_points == 4
    assert len(g.sv.history) == 3 and g.sv.history[-1] == pytest.approx([2.0])


def test_aitken_without_a_change_of_the_residual_keeps_its_relaxation_until_the_cap():
    # G(u) = u + 1: the residual is 1 at every u; no relaxation can be computed from it
    g = gain_loop(k=1.0, c=1.0, acceleration="aitken", max_iterations=6)
    with pytest.raises(Stop) as e:
        g.sv.solve(0.0)
    assert "residual 1 after 6 iterations (fixed-point iteration: iteration cap reached;" in (
        e.value.message
    )


def test_two_loops_in_one_run_each_skip_their_forward_connections():
    a = LiveInstance("a", 0, inputs=["u"], outputs={"y": lambda t, u: 0.5 * u["u"] + 1.0})
    b = LiveInstance("b", 1, inputs=["u"], outputs={"y": lambda t, u: u["u"]})
    c = LiveInstance("c", 2, inputs=["u"], outputs={"y": lambda t, u: 0.25 * u["u"] + 3.0})
    d = LiveInstance("d", 3, inputs=["u"], outputs={"y": lambda t, u: u["u"]})
    links = [
        Connection("a", "y", "b", "u"),
        Connection("b", "y", "a", "u"),
        Connection("c", "y", "d", "u"),
        Connection("d", "y", "c", "u"),
    ]
    for algorithm in ("gauss-seidel", "jacobi"):
        s = FakeScenario({"a": 1, "b": 1, "c": 1, "d": 1}, links, algorithm=algorithm)
        s.coupling = coupling(acceleration="aitken")
        s._models = {n: md(["u"], ["y"], {"y": ["u"]}) for n in "abcd"}
        insts = [a, b, c, d]
        for inst in insts:
            inst.calls.clear()
            inst.steps.clear()
        conns = Connections(s, insts)
        stats = LoopStats()
        solvers = [LoopSolver(lp, conns, s.coupling, stats) for lp in find_loops(s)]
        sched = schedule(s, {i.name: i.index for i in insts})
        step = loop_stepper(ALGORITHMS[algorithm](conns), sched, conns, solvers)
        for n in range(3):
            step(n, n * 0.25, sched.phases[n % sched.period].due)
        assert ("read", ["y"]) not in a.calls and ("read", ["y"]) not in c.calls, algorithm
        assert b.calls.count(("read", ["y"])) == d.calls.count(("read", ["y"])) == 3
        assert [u["u"] for _, _, u in a.steps] == pytest.approx([2.0] * 3)
        assert [u["u"] for _, _, u in c.steps] == pytest.approx([4.0] * 3)
        assert stats.points == 6


def test_failures_in_a_run_name_the_instance_and_the_time():
    # a loop instance refusing its inputs before the solve (the torn connection's value)
    g = gain_loop(extra=lambda t, u: t)
    step, sched = run_loop(g, 1)
    g.a.set_status = FMI2_ERROR
    with pytest.raises(Stop) as e:
        step(1, 0.25, sched.phases[0].due)
    assert (e.value.instance, e.value.message) == (1, "setting inputs returned Error")
    assert g.a.calls[-1] == ("put", ["u", "w"])
    # an instance outside the loop refusing its inputs
    g = gain_loop(extra=lambda t, u: t, tail=True)
    step, sched = run_loop(g, 1)
    g.by["d"].set_status = FMI2_ERROR
    with pytest.raises(Stop) as e:
        step(1, 0.25, sched.phases[0].due)
    assert (e.value.instance, e.value.message) == (3, "setting inputs returned Error")
    # the loop not converging at the second point: its time is named
    g = gain_loop(k=0.5, c=1.0, max_iterations=60, tolerance=1e-12)
    step, sched = run_loop(g, 1)
    g.a._functions["y"] = lambda t, u: 2.0 * u["u"] + 1.0
    g.s.coupling.max_iterations = 3
    with pytest.raises(Stop, match=r"did not converge at t = 0\.25: residual"):
        step(1, 0.25, sched.phases[0].due)


def test_an_instance_outside_the_loop_on_a_longer_step_is_cut_at_the_stop_time():
    g = gain_loop(extra=lambda t, u: t)
    g.s.multiples["src"] = 2
    g.s.n_steps = 3
    run_loop(g)
    src = g.by["src"]
    assert [(t, h) for t, h, _ in src.steps] == [(0.0, 0.5), (0.5, 0.25)]
    assert [(t, h) for t, h, _ in g.a.steps] == [(0.25 * n, 0.25) for n in range(3)]


def test_a_loop_failure_says_how_it_failed():
    e = LoopFailed(0.5, 7, "Newton: singular Jacobian")
    assert str(e) == "Newton: singular Jacobian"
    assert (e.residual, e.iterations, e.how) == (0.5, 7, "Newton: singular Jacobian")


def test_newton_stops_at_the_tolerance_relative_to_one_plus_the_value():
    # k = 2, c = 1 from u = 3: r = 4, the bound tol (1 + 3)
    for tol, evaluations in ((1.0, 1), (0.9, 3)):
        g = gain_loop(k=2.0, c=1.0, method="newton", tolerance=tol)
        g.conns.inputs[0][0].buffer[0] = 3.0
        g.sv.solve(0.0)
        assert g.st.max == evaluations, tol


def test_a_relaxation_just_above_ten_is_not_kept():
    g = gain_loop(k=0.905, c=1.0, acceleration="aitken")  # 1 / (1 - k) = 10.5
    [u] = g.sv.solve(0.0)
    assert u == pytest.approx(1.0 / 0.095) and g.sv.omega == 1.0


def test_divergence_is_a_residual_a_million_times_the_first():
    # k = 2 from u = 0: r_n = c 2^n; with c = 20.5865, r_20 = 2.1586e7 is just above
    # 1e6 (1 + c) = 2.1586e7 (by 4e-7 relative): diverged at the 21st evaluation
    g = gain_loop(k=2.0, c=20.5865, max_iterations=50)
    with pytest.raises(Stop, match=r"after 21 iterations \(fixed-point iteration diverges"):
        g.sv.solve(0.0)


def test_torn_inputs_from_three_sources_each_read_into_their_place():
    # a.y = (u1 + 2 u2 + 4 u3) / 16 + 1 into b, c, d; b.y = u, c.y = 2 u, d.y = 3 u back into a
    a = LiveInstance(
        "a",
        0,
        inputs=["u1", "u2", "u3"],
        outputs={"y": lambda t, u: (u["u1"] + 2 * u["u2"] + 4 * u["u3"]) / 16 + 1.0},
    )
    others = [
        LiveInstance(n, i, inputs=["u"], outputs={"y": lambda t, u, f=f: f * u["u"]})
        for i, (n, f) in enumerate((("b", 1.0), ("c", 2.0), ("d", 3.0)), start=1)
    ]
    links = [Connection("a", "y", o.name, "u") for o in others] + [
        Connection(o.name, "y", "a", f"u{k}") for k, o in enumerate(others, start=1)
    ]
    s = FakeScenario({"a": 1, "b": 1, "c": 1, "d": 1}, links)
    s.coupling = coupling(method="newton", tolerance=1e-13)
    s._models = {"a": md(["u1", "u2", "u3"], ["y"]), **{o.name: md(["u"], ["y"]) for o in others}}
    conns = Connections(s, [a, *others])
    [lp] = find_loops(s)
    sv = LoopSolver(lp, conns, s.coupling, LoopStats())
    assert sv.names == ["a.u1", "a.u2", "a.u3"]
    y = (1.0 + 2 * 5.0 + 4 * 9.0) / 16 + 1.0
    assert sv.evaluate([1.0, 5.0, 9.0]).tolist() == [y, 2 * y, 3 * y]
    # the fixed point: Y = (Y + 4 Y + 12 Y) / 16 + 1 = 17 Y / 16 + 1, Y = -16
    assert list(sv.solve(0.0)) == pytest.approx([-16.0, -32.0, -48.0], rel=1e-9)
