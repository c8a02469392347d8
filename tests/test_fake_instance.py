"""The master's fixed-step algorithms over fake instances (tests/fake_instance.py): the real
schedule, connection tables and stepping function, with no FMU. Each input records what its
instance saw at every step, so the delays Gauss-Seidel and Jacobi give are measured and
checked against the delay calculation (:mod:`cosim.algorithm.delays`), multi-rate included."""

from __future__ import annotations

import pytest

from cosim.algorithm.connections import Connections
from cosim.algorithm.delays import connection_delays
from cosim.algorithm.fixed_step import ALGORITHMS, stepper
from cosim.algorithm.schedule import schedule
from cosim.fmi.status import Stop
from cosim.scenario import Connection
from tests.fake_instance import FakeInstance, FakeScenario


def clock_and_reader(s: FakeScenario, fail_at=None):
    """``src`` outputs the time its value belongs to (``y = t``); ``dst`` reads it as ``u``."""
    names = list(s.multiples)
    src = FakeInstance("src", names.index("src"), outputs={"y": lambda t, u: t})
    dst = FakeInstance(
        "dst", names.index("dst"), inputs=["u"], outputs={"v": lambda t, u: u["u"]}, fail_at=fail_at
    )
    return sorted([src, dst], key=lambda i: i.index)


def run(s: FakeScenario, insts) -> None:
    """The fixed-step loop's stepping, as the execution drives it (no recording)."""
    index = {i.name: i.index for i in insts}
    sched = schedule(s, index)
    conns = Connections(s, insts)
    conns.propagate_initial([index[n] for n in s.effective_order])
    step = stepper(ALGORITHMS[s.algorithm](conns), sched, conns)
    for n in range(sched.n_steps):
        step(n, n * s.base_step, sched.phases[n % sched.period].due)


def measured_lags(s: FakeScenario, dst: FakeInstance) -> list[int]:
    """For each step of ``dst``: (end of its step - time of the value it read), in base steps."""
    return [round((t + h - u["u"]) / s.base_step) for t, h, u in dst.steps]


LINK = [Connection("src", "y", "dst", "u")]


@pytest.mark.parametrize(
    "algorithm, order, lag",
    [
        ("gauss-seidel", ["src", "dst"], 0),  # the source first: its new output, no delay
        ("gauss-seidel", ["dst", "src"], 1),  # against the order: one step late
        ("jacobi", ["src", "dst"], 1),  # one step late whatever the order
        ("jacobi", ["dst", "src"], 1),
    ],
)
def test_single_rate_delays(algorithm, order, lag):
    s = FakeScenario({"src": 1, "dst": 1}, LINK, algorithm=algorithm, order=order)
    insts = clock_and_reader(s)
    run(s, insts)
    dst = insts[1]
    assert len(dst.steps) == s.n_steps
    assert measured_lags(s, dst) == [lag] * s.n_steps
    (d,) = connection_delays(s)
    assert (d.min_steps, d.max_steps) == (lag, lag)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("order", [["src", "dst"], ["dst", "src"]])
@pytest.mark.parametrize("m_src, m_dst", [(2, 1), (1, 2), (3, 2)])
def test_multi_rate_steps_and_delays_follow_the_schedule(algorithm, order, m_src, m_dst):
    s = FakeScenario(
        {"src": m_src, "dst": m_dst}, LINK, algorithm=algorithm, order=order, n_steps=12
    )
    insts = clock_and_reader(s)
    run(s, insts)
    src, dst = insts
    # each instance steps at the multiples of its own step, with its own step size
    for inst, m in ((src, m_src), (dst, m_dst)):
        assert [t for t, _, _ in inst.steps] == [n * s.base_step for n in range(0, 12, m)]
        assert {h for _, h, _ in inst.steps} == {m * s.base_step}
    # zero-order hold: the value read is the source's output at its last communication
    # point (the delay calculation, computed with no instance, says which one)
    (d,) = connection_delays(s)
    lags = measured_lags(s, dst)
    assert min(lags) == d.min_steps and max(lags) == d.max_steps
    assert tuple(lags[: len(d.pattern)]) == d.pattern


def test_a_failed_step_stops_the_run_naming_the_instance_and_the_time():
    s = FakeScenario({"src": 1, "dst": 1}, LINK)
    insts = clock_and_reader(s, fail_at=0.75)
    with pytest.raises(Stop) as e:
        run(s, insts)
    assert e.value.instance == insts[1].index
    assert "fmi2DoStep(t=0.75" in e.value.message
    # the steps before the failure were done, and none after
    assert [t for t, _, _ in insts[1].steps] == [0.0, 0.25, 0.5]
    assert [t for t, _, _ in insts[0].steps] == [0.0, 0.25, 0.5, 0.75]


def test_initial_values_propagate_before_the_first_step():
    s = FakeScenario({"src": 1, "dst": 1}, LINK, algorithm="jacobi")
    src = FakeInstance("src", 0, outputs={"y": lambda t, u: 42.0 + t})
    dst = FakeInstance("dst", 1, inputs=["u"], outputs={"v": lambda t, u: u["u"]})
    run(s, [src, dst])
    assert dst.steps[0][2] == {"u": 42.0}


def test_the_last_step_is_cut_at_the_stop_time():
    s = FakeScenario({"src": 3, "dst": 1}, LINK, n_steps=7)
    src, dst = clock_and_reader(s)
    run(s, [src, dst])
    assert [(t, h) for t, h, _ in src.steps] == [(0.0, 0.75), (0.75, 0.75), (1.5, 0.25)]
    assert len(dst.steps) == 7
