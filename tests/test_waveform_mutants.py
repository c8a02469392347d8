"""Waveform iteration (cosim.algorithm.waveform) over fake instances that save and restore
their state, against its definition in docs/master.md: Jacobi's first guess, every instance
stepped with its inputs held at the guess, repeated from the saved states until two guesses
agree within the tolerance relative to max(1, |value|); along a chain the result is
Gauss-Seidel's; a step that does not converge stops the run naming the time, the residual and
the iterations (found lacking by mutation testing, docs/mutation.md)."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import pytest

from cosim.algorithm.connections import Connections
from cosim.algorithm.fixed_step import ALGORITHMS
from cosim.algorithm.schedule import schedule
from cosim.algorithm.waveform import WaveformStats, check_waveform, waveform_stepper
from cosim.fmi.status import DIVERGED, ERROR, FMI2_ERROR, Stop
from cosim.scenario import Connection, ScenarioError
from tests.fake_instance import FakeScenario
from tests.test_rollback_mutants import StatefulInstance


def system(insts, links, tolerance=1e-9, max_iterations=50, n_steps=4):
    s = FakeScenario({i.name: 1 for i in insts}, links, algorithm="jacobi", n_steps=n_steps)
    s.coupling = SimpleNamespace(tolerance=tolerance, max_iterations=max_iterations)
    sched = schedule(s, {i.name: i.index for i in insts})
    conns = Connections(s, insts)
    conns.propagate_initial([i.index for i in insts])
    stats = WaveformStats()
    step = waveform_stepper(s, conns, sched, ALGORITHMS["jacobi"](conns), stats)
    return s, sched, stats, step


def run(s, sched, step, upto=None):
    for n in range(sched.n_steps if upto is None else upto):
        step(n, n * s.base_step, sched.phases[n % sched.period].due)


def chain(offset=0.0, **kw):
    src = StatefulInstance("src", 0, outputs={"y": lambda t, u: offset + t})
    dst = StatefulInstance("dst", 1, inputs=["u"], outputs={"v": lambda t, u: u["u"]})
    return src, dst, system([src, dst], [Connection("src", "y", "dst", "u")], **kw)


def test_a_chain_gets_gauss_seidels_values_in_two_iterations():
    src, dst, (s, sched, stats, step) = chain()
    run(s, sched, step)
    # the kept steps: each saw the source's value at the end of its step
    assert [(t, h, u["u"]) for t, h, u in dst.steps] == [
        (0.0, 0.25, 0.25),
        (0.25, 0.25, 0.5),
        (0.5, 0.25, 0.75),
        (0.75, 0.25, 1.0),
    ]
    assert [(t, h) for t, h, _ in src.steps] == [(0.25 * n, 0.25) for n in range(4)]
    # per step: Jacobi's guess, rolled back, then the converged one
    assert stats.as_dict() == {"mean": 2.0, "max": 2, "steps": 4}
    assert dst.restored == src.restored == 4
    assert dst.calls[:3] == [("save",), ("restore",), ("save",)]


def test_the_tolerance_is_relative_to_the_values_above_one():
    # outputs near 1000: Jacobi's guess is off by 0.25 / 1000 = 2.5e-4 relative
    src, dst, (s, sched, stats, step) = chain(offset=1000.0, tolerance=3e-4)
    run(s, sched, step, upto=2)
    assert stats.as_dict() == {"mean": 1.0, "max": 1, "steps": 2}  # accepted at once
    assert [u["u"] for _, _, u in dst.steps] == [1000.0, 1000.25]  # Jacobi's values
    src, dst, (s, sched, stats, step) = chain(offset=1000.0, tolerance=2e-4)
    run(s, sched, step, upto=2)
    assert stats.as_dict() == {"mean": 2.0, "max": 2, "steps": 2}
    # below one the difference itself counts: 0.25 > 0.2
    src, dst, (s, sched, stats, step) = chain(offset=0.0, tolerance=0.2)
    run(s, sched, step, upto=1)
    assert stats.max == 2
    src, dst, (s, sched, stats, step) = chain(offset=0.0, tolerance=0.25)
    run(s, sched, step, upto=1)
    assert stats.max == 1  # the tolerance itself is agreement


def feedback(**kw):
    """a.y = u / 2 + 1 and b.y = u around a loop: the fixed point is 2."""
    a = StatefulInstance("a", 0, inputs=["u"], outputs={"y": lambda t, u: 0.5 * u["u"] + 1.0})
    b = StatefulInstance("b", 1, inputs=["u"], outputs={"y": lambda t, u: u["u"]})
    links = [Connection("a", "y", "b", "u"), Connection("b", "y", "a", "u")]
    return a, b, system([a, b], links, **kw)


def iterate(tol, cap):
    """The definition, by hand: the guess (a.u, b.u) starts at the outputs at the start of the
    step, (b.y, a.y) = (0, 1); one iteration maps it to (u_b, u_a / 2 + 1). Returns
    (iterations to converge or None, the last residual, the kept guess)."""
    u = [0.0, 1.0]
    res = 0.0
    for k in range(1, cap + 1):
        new = [u[1], 0.5 * u[0] + 1.0]
        res = max(abs(x - y) / max(1.0, abs(y)) for x, y in zip(new, u))
        if res <= tol:
            return k, res, u
        u = new
    return None, res, u


def test_a_feedback_loop_iterates_to_its_fixed_point():
    a, b, (s, sched, stats, step) = feedback(tolerance=1e-6, max_iterations=100)
    run(s, sched, step, upto=1)
    k, _, u = iterate(1e-6, 100)
    (_, _, ua), (_, _, ub) = a.steps[0], b.steps[0]
    assert (ua["u"], ub["u"]) == (u[0], u[1])
    assert ua["u"] == pytest.approx(2.0, abs=1e-5) and ub["u"] == pytest.approx(2.0, abs=1e-5)
    assert len(a.steps) == len(b.steps) == 1  # the others were rolled back
    assert stats.as_dict() == {"mean": float(k), "max": k, "steps": 1}
    assert a.restored == b.restored == k - 1


def test_a_step_that_does_not_converge_stops_the_run_naming_it():
    a, b, (s, sched, stats, step) = feedback(tolerance=1e-6, max_iterations=5)
    with pytest.raises(Stop) as e:
        step(0, 0.0, sched.phases[0].due)
    stop = e.value
    assert (stop.status, stop.instance) == (ERROR, None)
    k, res, _ = iterate(1e-6, 5)
    assert k is None
    assert stop.message == (
        f"waveform iteration did not converge at t = 0.0: residual {res:.3g} after 5 "
        "iterations (coupling.max_iterations; tolerance 1e-06; a smaller macro step "
        "contracts more)"
    )
    assert stats.as_dict() == {"mean": 0.0, "max": 0, "steps": 0}
    # converged in exactly the last iteration allowed, and one iteration short of it
    k, res, _ = iterate(0.1, 100)
    a, b, (s, sched, stats, step) = feedback(tolerance=0.1, max_iterations=k)
    run(s, sched, step, upto=1)
    assert stats.max == k
    a, b, (s, sched, stats, step) = feedback(tolerance=0.1, max_iterations=k - 1)
    with pytest.raises(Stop, match=f"after {k - 1} iterations"):
        run(s, sched, step, upto=1)


def test_a_failed_step_and_a_non_finite_input_stop_the_run():
    src, dst, (s, sched, stats, step) = chain()
    dst.fail_at = 0.25
    with pytest.raises(Stop) as e:
        run(s, sched, step)
    assert (e.value.status, e.value.instance, e.value.fmi_status) == (ERROR, 1, FMI2_ERROR)
    assert e.value.message == "fmi2DoStep(t=0.25, h=0.25) returned Error"
    src = StatefulInstance("src", 0, outputs={"y": lambda t, u: math.inf if t > 0.3 else t})
    dst = StatefulInstance("dst", 1, inputs=["u"], outputs={"v": lambda t, u: u["u"]})
    s, sched, stats, step = system([src, dst], [Connection("src", "y", "dst", "u")])
    with pytest.raises(Stop) as e:
        run(s, sched, step)
    assert (e.value.status, e.value.instance) == (DIVERGED, 0)
    assert e.value.message == "non-finite value: src.y = inf (into dst.u)"
    assert [t for t, _, _ in dst.steps] == [0.0]


def test_waveform_stats_average_the_iterations():
    st = WaveformStats()
    assert st.as_dict() == {"mean": 0.0, "max": 0, "steps": 0}
    for k in (3, 1, 2):
        st.add(k)
    assert st.as_dict() == {"mean": 2.0, "max": 3, "steps": 3}


def waveform_scenario(
    waveform=True, algorithm="jacobi", can_save=(True, True), multiples=(1, 1), **coupling
):
    """What :func:`check_waveform` reads of a scenario: instances a and b, whether each FMU can
    save its state, their steps in base steps, the coupling."""
    names = ("a", "b")
    c = {"iterate": False, "on_discard": "stop", **coupling}
    return SimpleNamespace(
        algorithm=algorithm,
        coupling=SimpleNamespace(waveform=waveform, **c),
        fmus={n: SimpleNamespace(path=Path(f"{n}.fmu")) for n in names},
        _models={
            n: SimpleNamespace(coSimulation=SimpleNamespace(canGetAndSetFMUstate=v))
            for n, v in zip(names, can_save)
        },
        steps_multiple=dict(zip(names, multiples)).__getitem__,
    )


def test_waveform_is_refused_where_it_cannot_run_naming_every_reason():
    check_waveform(waveform_scenario())  # Jacobi, states saved, one rate, no iteration
    # not asked for: nothing is checked
    check_waveform(waveform_scenario(waveform=False, algorithm="gauss-seidel", iterate=True))
    with pytest.raises(ScenarioError) as e:
        check_waveform(
            waveform_scenario(
                algorithm="gauss-seidel", can_save=(False, True), multiples=(1, 3), iterate=True
            )
        )
    assert str(e.value) == (
        "coupling.waveform iterates Jacobi macro steps; simulation.algorithm is "
        "'gauss-seidel' (set it to \"jacobi\"); coupling.waveform repeats each step from the "
        "saved FMU states; these cannot get and set their state (canGetAndSetFMUstate): "
        "a (a.fmu); coupling.waveform needs every instance to step at the base step; these do "
        'not: b; coupling.waveform cannot be combined with algebraic_loops = "iterate" or '
        'on_discard = "retry"'
    )
    with pytest.raises(ScenarioError) as e:
        check_waveform(waveform_scenario(on_discard="retry"))
    assert str(e.value).startswith("coupling.waveform cannot be combined with")
    # an FMU whose description says nothing of its state cannot save it
    s = waveform_scenario()
    s._models["b"].coSimulation = SimpleNamespace()
    with pytest.raises(ScenarioError, match=r"canGetAndSetFMUstate\): b \(b.fmu\)$"):
        check_waveform(s)
