"""The connection delays of docs/master.md ("Delays") against an independent computation:
a base step at a time, each instance's communication point kept as it steps, each value
passed when the algorithm passes it (Jacobi: out of each due source before anything steps;
Gauss-Seidel: into each instance just before it steps) (found lacking by mutation testing, docs/mutation.md)."""

from __future__ import annotations

import itertools
import math
from types import SimpleNamespace

import pytest

from cosim.algorithm.delays import ConnectionDelay, connection_delays, schedule_summary
from cosim.scenario.model import Connection

BASE = 0.25


def scenario(multiples, connections, order, algorithm="gauss-seidel", n_steps=12):
    """The scenario fields the delay calculation reads."""
    return SimpleNamespace(
        fmus=dict.fromkeys(multiples),
        effective_order=list(order),
        steps_multiple=lambda n: multiples[n],
        step_of=lambda n: multiples[n] * BASE,
        n_steps=n_steps,
        connections=[Connection(a, "y", b, "u") for a, b in connections],
        algorithm=algorithm,
        base_step=BASE,
    )


def simulated_lags(s):
    """Per connection, the delay in base steps of every step of its target that ends by the
    stop time: (end of the target's step) - (the point the source's value belongs to)."""
    at = dict.fromkeys(s.fmus, 0)  # the communication point each instance has reached
    lags = {id(c): [] for c in s.connections}
    seen = {}  # the point the value a connection holds belongs to
    N = s.n_steps
    for n in range(N):
        due = [i for i in s.effective_order if n % s.steps_multiple(i) == 0]
        if s.algorithm == "jacobi":  # each due source passes its outputs before anything steps
            seen.update({id(c): at[c.source] for c in s.connections if c.source in due})
        for i in due:
            for c in s.connections:
                if c.target == i and s.algorithm != "jacobi":
                    seen[id(c)] = at[c.source]  # read just before i steps
            at[i] = min(n + s.steps_multiple(i), N)
        for c in s.connections:
            md = s.steps_multiple(c.target)
            if c.target in due and n + md <= N:
                lags[id(c)].append(n + md - seen[id(c)])
    return lags


CASES = [
    (ms, md, N, order, alg, self_loop)
    for ms, md in itertools.product((1, 2, 3), (1, 2, 3))
    for N in (1, 2, 4, 5, 6, 7, 12)
    for order in ("AB", "BA")
    for alg in ("gauss-seidel", "jacobi")
    for self_loop in (False, True)
]


@pytest.mark.parametrize("ms, md, N, order, alg, self_loop", CASES)
def test_delays_match_a_step_by_step_simulation(ms, md, N, order, alg, self_loop):
    """min, max and the pattern over one period equal the simulation's, for single- and
    multi-rate pairs in both orders, a stop time that cuts a step, and a self-connection."""
    conns = [("A", "B")] + ([("B", "B")] if self_loop else [])
    s = scenario({"A": ms, "B": md}, conns, order, alg, N)
    got = connection_delays(s)
    lags = simulated_lags(s)
    period = ms * md // math.gcd(ms, md)
    for d, c in zip(got, s.connections):
        want = lags[id(c)] or [md]  # no whole step of the target: one step of delay
        assert d.connection is c and d.algorithm == alg
        assert (d.min_steps, d.max_steps) == (min(want), max(want)), (c, want)
        assert d.pattern == tuple(want[: max(1, period // md)]), (c, want)
        assert (d.source_step, d.target_step, d.base_step) == (
            s.step_of(c.source),
            s.step_of(c.target),
            BASE,
        )


def test_a_long_period_is_sampled_over_a_bounded_horizon():
    """Multiples 100 003 and 1 (a period above 100 000 base steps): the delays are still
    computed (over 200 000 base steps), Gauss-Seidel with the source first: 1 - 100 003
    steps ahead at the source's communication points up to 0 just before its next one."""
    s = scenario({"A": 100_003, "B": 1}, [("A", "B")], "AB", n_steps=300_000)
    (d,) = connection_delays(s)
    assert (d.min_steps, d.max_steps) == (1 - 100_003, 0)
    assert len(d.pattern) == 100_003 and d.pattern[:2] == (1 - 100_003, 2 - 100_003)


def test_delay_text_and_record():
    """The delay as the run prints it and as metrics.json records it."""
    c = Connection("ctrl", "u", "plant", "F")
    d = ConnectionDelay(c, "jacobi", 0.5, 0.25, 1, 3, 0.1, (1, 3))
    assert str(d) == "ctrl.u -> plant.F: delay 0.1 .. 0.3 s"
    assert not d.constant and (d.min_s, d.max_s) == (0.1, 0.3)
    assert d.as_dict() == {
        "from": "ctrl.u",
        "to": "plant.F",
        "min_s": 0.1,
        "max_s": 0.3,
        "min_base_steps": 1,
        "max_base_steps": 3,
        "source_step": 0.5,
        "target_step": 0.25,
        "pattern_base_steps": [1, 3],
    }
    one = ConnectionDelay(c, "gauss-seidel", 0.1, 0.1, 0, 0, 0.1)
    assert one.constant and str(one) == "ctrl.u -> plant.F: delay 0 s"


def test_schedule_summary_lists_instances_in_stepping_order():
    s = scenario({"A": 2, "B": 1}, [], "BA")
    assert schedule_summary(s) == [
        {"instance": "B", "step": 0.25, "base_steps": 1, "order": 0},
        {"instance": "A", "step": 0.5, "base_steps": 2, "order": 1},
    ]
