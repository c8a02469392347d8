"""The data paths between instances (cosim.algorithm.connections) against what docs/master.md
says of them: one input buffer per target and variable kind, filled by one get per source in
the order the sources first appear; a failed get or set stops the run naming the instance and
the call; a NaN or inf in a Real input stops it as diverged naming the connection; the initial
values pass in dependency order, or, with a cycle, until they settle (found lacking by
mutation testing, docs/mutation.md)."""

from __future__ import annotations

import math
from ctypes import c_double, c_size_t
from types import SimpleNamespace

import pytest

from cosim.algorithm.connections import (
    Connections,
    InputSet,
    Transfer,
    check_finite,
    feedthrough,
    put,
    read,
)
from cosim.fmi.status import DIVERGED, ERROR, FMI2_ERROR, FMI2_WARNING, Stop
from cosim.scenario import Connection

OK = 0


class Var(SimpleNamespace):
    pass


class DirectInstance:
    """An instance whose outputs are functions of its current inputs (direct feedthrough, as
    in initialization mode): ``outputs[name](u) -> value``; variables of any kind; every get
    and set is logged, and ``get_status`` / ``set_status`` are what those calls return."""

    def __init__(self, name, index, inputs=(), outputs=None, kinds=None):
        self.name, self.index = name, index
        self.component = ("component of", name)
        outputs = dict(outputs or {})
        kinds = dict(kinds or {})
        names = [*inputs, *outputs]
        self.variables = {
            n: Var(name=n, valueReference=10 * index + vr, type=kinds.get(n, "Real"))
            for vr, n in enumerate(names)
        }
        self._by_vr = {v.valueReference: n for n, v in self.variables.items()}
        self.inputs = {n: 0.0 for n in inputs}
        self.outputs = outputs
        self.log: list[tuple] = []
        self.get_status = OK
        self.set_status = OK

    def value(self, name):
        return self.inputs[name] if name in self.inputs else self.outputs[name](self.inputs)

    def raw_untyped(self, fname):
        def get(comp, vrs, n, out):
            assert comp is self.component
            names = [self._by_vr[vrs[k]] for k in range(n.value)]
            self.log.append((fname, names))
            for k, name in enumerate(names):
                out[k] = self.value(name)
            return self.get_status

        def set_(comp, vrs, n, buf):
            assert comp is self.component
            names = [self._by_vr[vrs[k]] for k in range(n.value)]
            self.log.append((fname, names, [buf[k] for k in range(n.value)]))
            for k, name in enumerate(names):
                self.inputs[name] = buf[k]
            return self.set_status

        return get if "Get" in fname else set_


def conn(text):
    """``"a.y -> b.u"`` as a scenario connection."""
    src, dst = (p.strip() for p in text.split("->"))
    s, sv = src.split(".")
    t, tv = dst.split(".")
    return Connection(s, sv, t, tv)


def wire(insts, *links):
    return Connections(SimpleNamespace(connections=[conn(x) for x in links]), insts)


# -- read / put / check_finite ---------------------------------------------------------------


def transfer(status, source, log):
    def get(comp, vrs, n, view):
        log.append(source)
        return status

    return Transfer(get, None, None, c_size_t(1), None, source)


def test_read_goes_on_after_a_warning_and_stops_at_the_first_failed_get():
    log: list[int] = []
    read([transfer(OK, 0, log), transfer(FMI2_WARNING, 1, log), transfer(OK, 2, log)])
    assert log == [0, 1, 2]
    log.clear()
    with pytest.raises(Stop) as e:
        read([transfer(OK, 0, log), transfer(FMI2_ERROR, 4, log), transfer(OK, 2, log)])
    assert log == [0, 4]  # nothing read after the failure
    stop = e.value
    assert (stop.status, stop.instance, stop.fmi_status) == (ERROR, 4, FMI2_ERROR)
    assert stop.message == "getting outputs returned Error"


def input_set(values, status=OK, position=0, log=None, real=True):
    buf = (c_double * len(values))(*values)
    check = memoryview(buf).cast("B").cast("d") if real else None

    def set_(comp, vrs, n, b):
        if log is not None:
            log.append((position, list(b)))
        return status

    return InputSet(set_, None, None, c_size_t(len(values)), buf, check, position)


def namer(calls):
    def nonfinite_input(i, j):
        calls.append((i, j))
        return 7, f"connection {j} of {i}"

    return nonfinite_input


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_put_checks_real_inputs_only_when_asked_and_names_the_connection(bad):
    log: list = []
    calls: list = []
    sets = [input_set([1.0, 2.0], position=0, log=log), input_set([3.0, bad], position=1, log=log)]
    put(sets, 5)  # no check asked: the values are set as they are
    assert [p for p, _ in log] == [0, 1] and log[1][1][0] == 3.0
    log.clear()
    with pytest.raises(Stop) as e:
        put(sets, 5, namer(calls))
    assert calls == [(5, 1)]
    assert [p for p, _ in log] == [0]  # the bad buffer is not set
    assert (e.value.status, e.value.instance) == (DIVERGED, 7)
    assert e.value.message == "non-finite value: connection 1 of 5"
    # an Integer or Boolean buffer has no check
    log.clear()
    put([input_set([bad], real=False, log=log)], 5, namer(calls))
    assert len(log) == 1


def test_put_goes_on_after_a_warning_and_stops_at_the_first_failed_set():
    log: list = []
    put([input_set([1.0], FMI2_WARNING, 0, log), input_set([2.0], OK, 1, log)], 3, namer([]))
    assert [p for p, _ in log] == [0, 1]
    log.clear()
    sets = [input_set([1.0], FMI2_ERROR, 0, log), input_set([2.0], OK, 1, log)]
    with pytest.raises(Stop) as e:
        put(sets, 3, namer([]))
    assert [p for p, _ in log] == [0]
    stop = e.value
    assert (stop.status, stop.instance, stop.fmi_status) == (ERROR, 3, FMI2_ERROR)
    assert stop.message == "setting inputs returned Error"


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_check_finite_stops_as_diverged_at_the_first_bad_real_buffer(bad):
    calls: list = []
    good = [
        input_set([0.0, -1e300, 1e300], position=0),  # sums to 0
        input_set([2.5, -1.0], position=1),  # sums to 1.5: finite, not zero
        input_set([bad], real=False, position=2),  # not Real: no check
    ]
    check_finite(good, 2, namer(calls))
    assert calls == []
    with pytest.raises(Stop) as e:
        check_finite([*good, input_set([1.0, bad], position=3), input_set([bad])], 2, namer(calls))
    assert calls == [(2, 3)]
    assert (e.value.status, e.value.instance) == (DIVERGED, 7)
    assert e.value.message == "non-finite value: connection 3 of 2"


# -- the tables -----------------------------------------------------------------------------


def test_one_buffer_per_target_and_kind_filled_by_one_get_per_source():
    a = DirectInstance("a", 0, outputs={"y1": lambda u: 1.0, "y2": lambda u: 2.0})
    b = DirectInstance(
        "b", 1, outputs={"z": lambda u: 30.0, "k": lambda u: 4}, kinds={"k": "Integer"}
    )
    d = DirectInstance("d", 2, outputs={"w": lambda u: 500.0})
    t = DirectInstance("t", 3, inputs=["u1", "u2", "u3", "n", "u4"], kinds={"n": "Integer"})
    links = ("b.z -> t.u1", "a.y2 -> t.u2", "b.k -> t.n", "d.w -> t.u4", "a.y1 -> t.u3")
    c = wire([a, b, d, t], *links)
    assert [len(c.inputs[i]) for i in range(4)] == [0, 0, 0, 2]
    assert c.sources_of == [set(), set(), set(), {0, 1, 2}]
    real, integer = c.inputs[3]
    assert (real.position, integer.position) == (0, 1)
    assert real.check is not None and integer.check is None
    # the Real buffer: the sources in the order they first appear (b, a, d), a's two together
    assert [str(x) for x in c.conns[3][0]] == [
        "b.z -> t.u1",
        "a.y2 -> t.u2",
        "a.y1 -> t.u3",
        "d.w -> t.u4",
    ]
    assert [str(x) for x in c.conns[3][1]] == ["b.k -> t.n"]
    assert list(real.vrs) == [30, 31, 32, 34] and real.n.value == 4
    assert list(integer.vrs) == [33] and integer.n.value == 1
    assert [op.source for op in c.into[3]] == [1, 0, 2, 1]
    assert [op.n.value for op in c.into[3]] == [1, 2, 1, 1]
    assert [list(op.vrs) for op in c.into[3]] == [[10], [1, 0], [20], [11]]
    assert c.out_of[0] == [c.into[3][1]] and c.out_of[2] == [c.into[3][2]]
    assert c.out_of[1] == [c.into[3][0], c.into[3][3]]
    c.transfer_into(3)
    assert list(real.buffer) == [30.0, 2.0, 1.0, 500.0] and list(integer.buffer) == [4]
    assert a.log == [("fmi2GetReal", ["y2", "y1"])]
    assert b.log == [("fmi2GetReal", ["z"]), ("fmi2GetInteger", ["k"])]
    assert t.log == [
        ("fmi2SetReal", ["u1", "u2", "u3", "u4"], [30.0, 2.0, 1.0, 500.0]),
        ("fmi2SetInteger", ["n"], [4]),
    ]
    assert t.inputs == {"u1": 30.0, "u2": 2.0, "u3": 1.0, "n": 4, "u4": 500.0}


def test_a_target_that_refuses_its_inputs_is_named():
    a = DirectInstance("a", 0, outputs={"y": lambda u: 1.0})
    t = DirectInstance("t", 1, inputs=["u"])
    c = wire([a, t], "a.y -> t.u")
    t.set_status = FMI2_ERROR
    with pytest.raises(Stop) as e:
        c.propagate_initial([0, 1])
    assert (e.value.instance, e.value.message) == (1, "setting inputs returned Error")


def chain(n, cycle=False):
    """x0 -> x1 -> ... (each output = its input + 1), x0's input from the last when a cycle."""
    insts = [
        DirectInstance(f"x{i}", i, inputs=["u"], outputs={"y": lambda u: u["u"] + 1.0})
        for i in range(n)
    ]
    links = [f"x{i}.y -> x{i + 1}.u" for i in range(n - 1)]
    if cycle:
        links.append(f"x{n - 1}.y -> x0.u")
    return insts, links


def test_init_order_follows_the_dependencies_and_breaks_a_cycle_in_the_configured_order():
    insts, links = chain(4)
    c = wire(insts, *links)
    assert c.init_order([3, 2, 1, 0]) == [0, 1, 2, 3]
    assert c.init_order([2, 0, 3, 1]) == [0, 1, 2, 3]
    insts, links = chain(3, cycle=True)
    c = wire(insts, *links)
    assert c.init_order([1, 2, 0]) == [1, 2, 0]  # no instance ready: the configured first
    # a self-loop is no dependency
    s = DirectInstance("s", 0, inputs=["u"], outputs={"y": lambda u: 1.0})
    r = DirectInstance("r", 1, inputs=["u"])
    c = wire([s, r], "s.y -> s.u", "s.y -> r.u")
    assert c.init_order([1, 0]) == [0, 1]


def test_initial_values_pass_in_one_sweep_without_a_cycle():
    insts, links = chain(3)
    c = wire(insts, *links)
    c.propagate_initial([2, 1, 0])
    assert [x.inputs["u"] for x in insts] == [0.0, 1.0, 2.0]
    assert [len(x.log) for x in insts] == [1, 2, 1]  # each get and set once


def test_a_cycle_sweeps_until_nothing_changes_at_most_n_plus_2_times():
    # settles: b (first in the order) reads a's initial 0 (no change), a reads b's 5, then b
    # reads a's 10 in the second sweep, and the third changes nothing
    a = DirectInstance("a", 0, inputs=["u"], outputs={"y": lambda u: 2.0 * u["u"]})
    b = DirectInstance("b", 1, inputs=["u"], outputs={"y": lambda u: 5.0})
    c = wire([a, b], "a.y -> b.u", "b.y -> a.u")
    c.propagate_initial([1, 0])
    assert (a.inputs["u"], b.inputs["u"]) == (5.0, 10.0)
    sets = [e for e in a.log + b.log if e[0] == "fmi2SetReal"]
    assert len(sets) == 6
    # never settles (each sweep adds 3 around the loop of three): n + 2 = 5 sweeps, then stops
    insts, links = chain(3, cycle=True)
    c = wire(insts, *links)
    c.propagate_initial([0, 1, 2])
    sets = [e for x in insts for e in x.log if e[0] == "fmi2SetReal"]
    assert len(sets) == 15
    assert insts[0].inputs["u"] == 1.0 + 3.0 * 4  # x2's output after the fifth sweep's start


def test_a_source_that_fails_on_non_finite_inputs_blames_where_they_came_from():
    bad = DirectInstance("bad", 0, outputs={"y": lambda u: math.nan})
    mid = DirectInstance("mid", 1, inputs=["u"], outputs={"y": lambda u: u["u"]})
    end = DirectInstance("end", 2, inputs=["u"])
    c = wire([bad, mid, end], "bad.y -> mid.u", "mid.y -> end.u")
    mid.get_status = FMI2_ERROR  # mid refuses to give outputs from a NaN input
    with pytest.raises(Stop) as e:
        c.propagate_initial([0, 1, 2])
    stop = e.value
    assert (stop.status, stop.instance, stop.fmi_status) == (ERROR, 0, FMI2_ERROR)
    assert stop.message == (
        "its initial output bad.y = nan (into mid.u) is not finite, so mid could not give its "
        "outputs (getting outputs returned Error)"
    )
    # a source with finite inputs fails on its own
    ok = DirectInstance("ok", 0, outputs={"y": lambda u: 1.0})
    mid = DirectInstance("mid", 1, inputs=["u"], outputs={"y": lambda u: u["u"]})
    end = DirectInstance("end", 2, inputs=["u"])
    c = wire([ok, mid, end], "ok.y -> mid.u", "mid.y -> end.u")
    mid.get_status = FMI2_ERROR
    with pytest.raises(Stop) as e:
        c.propagate_initial([0, 1, 2])
    assert (e.value.instance, e.value.message) == (1, "getting outputs returned Error")
    # a failure of no instance in particular is passed on as it is
    stop = Stop(ERROR, None, "no instance")
    assert c._upstream_of(stop) is stop


def test_nonfinite_input_names_the_connection_that_carries_it():
    a = DirectInstance("a", 0, outputs={"y": lambda u: 1.0, "w": lambda u: -math.inf})
    t = DirectInstance("t", 1, inputs=["u", "v"])
    c = wire([a, t], "a.y -> t.u", "a.w -> t.v")
    c.transfer_into(1)
    assert c.nonfinite_input(1, 0) == (0, "a.w = -inf (into t.v)")
    c.inputs[1][0].buffer[1] = 0.0
    assert c.nonfinite_input(1, 0) == (1, "non-finite input")
    put(c.inputs[1], 1, c.nonfinite_input)  # finite again: set
    assert t.inputs == {"u": 1.0, "v": 0.0}


def md(inputs, outputs):
    """A model description: ``outputs[name]`` = the names of its dependencies (None: no
    attribute), each a variable of any causality."""
    var = {n: SimpleNamespace(name=n, causality="input") for n in inputs}
    var["p"] = SimpleNamespace(name="p", causality="parameter")
    outs = []
    for n, deps in outputs.items():
        var[n] = SimpleNamespace(name=n, causality="output")
        d = None if deps is None else [var[x] for x in deps]
        outs.append(SimpleNamespace(variable=var[n], dependencies=d))
    return SimpleNamespace(modelVariables=list(var.values()), outputs=outs)


def test_feedthrough_reads_the_dependencies_and_defaults_to_every_input():
    d = md(["u1", "u2"], {"y": None, "z": ["u2", "p"], "w": []})
    assert feedthrough(d) == {"y": ["u1", "u2"], "z": ["u2"], "w": []}
    got = feedthrough(d)
    got["y"].append("x")  # each list is the output's own
    assert feedthrough(d)["y"] == ["u1", "u2"]
