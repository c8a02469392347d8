"""The adaptive macro step (cosim.algorithm.adaptive) over a fake instance that integrates
``x' = f(t, x)`` by Euler's method and saves and restores its state, against docs/master.md:
step doubling estimates the local error ``|y_H - y_H/2|`` (for ``x' = 2 t`` exactly
``H^2 / 2``), measured against ``atol + rtol * max(|y(t)|, |y_H/2|)``; a step is accepted at a
ratio <= 1 and the next one is ``H * min(2, max(0.2, 0.9 err^-1/2))``, at most the maximum
step, not grown after a rejection; rows stay on the record grid; a rejection at the minimum
step stops the run naming the output; the refusals name every reason (found lacking by
mutation testing, docs/mutation.md)."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import pytest

from cosim.algorithm import signals
from cosim.algorithm.adaptive import (
    FACTOR_MAX,
    FACTOR_MIN,
    SAFETY,
    AdaptiveLoop,
    AdaptiveStats,
    _Controller,
    _factor,
    _next_step,
    adaptive_loop,
    check_adaptive,
    estimated_outputs,
)
from cosim.algorithm.algorithm import RunControl
from cosim.algorithm.connections import Connections
from cosim.algorithm.fixed_step import ALGORITHMS
from cosim.algorithm.loops import LoopStats
from cosim.algorithm.schedule import schedule
from cosim.algorithm.signals import INTERRUPTED
from cosim.fmi.status import DIVERGED, ERROR, FMI2_DISCARD, FMI2_ERROR, Stop
from cosim.scenario import Connection, ScenarioError
from tests.fake_instance import FakeScenario
from tests.test_rollback_mutants import StatefulInstance

OK = 0


class Euler(StatefulInstance):
    """``x' = rate(t, x, u)`` by one Euler step per fmi2DoStep, state saved and restored;
    ``x`` and ``y`` (= ``x``) are outputs, ``u`` an input. ``get_status``: what fmi2GetReal
    returns."""

    def __init__(self, name, index, rate, x0=0.0, **kw):
        super().__init__(name, index, inputs=["u"], outputs={"x": None, "y": None}, **kw)
        self._functions = {}
        self.rate = rate
        self.values.update(x=x0, y=x0)
        self.real_status = OK

    def _update(self, t):
        pass

    def do_step(self, t, h):
        if self.fail_at is not None and t == self.fail_at:
            return FMI2_ERROR
        self.steps.append((t, h, self._inputs()))
        x = self.values["x"] + h * self.rate(t, self.values["x"], self._inputs())
        self.values.update(x=x, y=x)
        return OK

    def raw(self, fname):
        if fname != "fmi2GetReal":
            return super().raw(fname)

        def get(comp, vrs, n, out):
            assert comp is self.component
            for k, x in enumerate(self.get_real(vrs[k] for k in range(n))):
                out[k] = x
            return self.real_status

        return get


class Recorder:
    def __init__(self, order=(0,)):
        self.rows, self.times, self.samples, self.order = 0, [], 0, list(order)

    def sample(self, order):
        assert list(order) == self.order, "sampled in another order"
        self.samples += 1

    def record(self, t):
        self.rows += 1
        self.times.append(t)


def scenario(
    n_steps=4,
    record=1,
    rtol=0.0,
    atol=1e-3,
    min_step=1e-6,
    max_step=0.0,
    retry=False,
    names=("e",),
    t0=0.0,
):
    s = FakeScenario(
        {n: 1 for n in names}, [], n_steps=n_steps, record_multiple=record, base_step=0.25
    )
    s.start_time, s.stop_time = t0, t0 + n_steps * 0.25
    s.coupling = SimpleNamespace(
        rtol=rtol,
        atol=atol,
        min_step=min_step,
        max_step=max_step,
        on_discard="retry" if retry else "stop",
        error_outputs=[f"{n}.x" for n in names],
    )
    return s


def setup(insts, **kw):
    s = scenario(names=[i.name for i in insts], **kw)
    sched = schedule(s, {i.name: i.index for i in insts})
    conns = Connections(s, insts)
    return s, sched, conns


def run(insts, progress=None, **kw):
    s, sched, conns = setup(insts, **kw)
    rec = Recorder(sched.order)
    stats = AdaptiveStats()
    control = RunControl(s, sched, rec, progress=progress)
    n = adaptive_loop(s, conns, sched, rec, control, stats)
    assert n == stats.accepted
    return stats, rec


def accepted(inst):
    """The accepted steps (t, H): the kept half steps in pairs."""
    st = inst.steps
    assert len(st) % 2 == 0
    pairs = [(st[k], st[k + 1]) for k in range(0, len(st), 2)]
    for (t1, h1, _), (t2, h2, _) in pairs:
        assert t2 == t1 + h1 and h2 == pytest.approx(h1, rel=1e-12)
    return [(t1, h1 + h2) for (t1, h1, _), (_, h2, _) in pairs]


def ramp(x0=0.0):
    return Euler("e", 0, rate=lambda t, x, u: 2.0 * t, x0=x0)


# ---------------------------------------------------------------------------------------------
# the pieces


def test_the_step_factor():
    assert (SAFETY, FACTOR_MIN, FACTOR_MAX) == (0.9, 0.2, 2.0)
    assert _factor(0.0) == 2.0
    assert _factor(1.0) == 0.9
    assert _factor(0.81) == pytest.approx(1.0)
    assert _factor(0.09) == 2.0  # 0.9 / 0.3 = 3: bounded to 2
    assert _factor(4.0) == pytest.approx(0.45)
    assert _factor(100.0) == 0.2  # 0.09: bounded to 0.2
    assert _factor(0.2025) == pytest.approx(2.0)  # 0.9 / 0.45 = 2 exactly at the bound


def test_the_next_step_lands_on_the_record_point_without_a_sliver():
    assert _next_step(0.1, 0.0, 1.0) == (0.1, False)
    assert _next_step(0.5, 0.0, 1.0) == (0.5, False)  # exactly half: kept
    assert _next_step(0.6, 0.0, 1.0) == (0.5, False)  # the remainder split evenly
    assert _next_step(1.0, 0.0, 1.0) == (1.0, True)
    assert _next_step(2.0, 0.5, 1.0) == (0.5, True)
    # a step short of the rest by rounding only lands
    assert _next_step(1.0 - 1e-13, 0.0, 1.0) == (1.0, True)
    assert _next_step(1.0 - 1e-11, 0.0, 1.0) == (0.5, False)
    assert _next_step(1.0 * (1 - 1e-12), 0.0, 1.0) == (1.0, True)  # the bound itself lands


def test_adaptive_statistics():
    st = AdaptiveStats(rtol=1e-3, atol=1e-6, outputs=2)
    assert st.as_dict() == {
        "accepted_steps": 0,
        "rejected_steps": 0,
        "min_step": 0.0,
        "max_step": 0.0,
        "mean_step": 0.0,
        "rtol": 1e-3,
        "atol": 1e-6,
        "estimated_outputs": 2,
    }
    for h in (0.5, 0.125, 0.25):
        st.accept(h)
    st.rejected = 4
    d = st.as_dict()
    assert (d["accepted_steps"], d["rejected_steps"]) == (3, 4)
    assert (d["min_step"], d["max_step"], d["mean_step"]) == (0.125, 0.5, 0.875 / 3)


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")  # 0 * inf
def test_the_error_estimate_is_the_difference_of_one_step_and_two_half_steps():
    e = Euler("e", 0, rate=lambda t, x, u: x, x0=-2.0)  # |x| grows: the scale is |y_H/2|
    s, sched, conns = setup([e], rtol=0.01, atol=0.001)
    ctl = _Controller(s, conns, ALGORITHMS["gauss-seidel"](conns), AdaptiveStats())
    ctl.y0 = ctl.outputs.values()
    ctl.save()
    err, worst = ctl._trial(0.0, 0.5)
    # y_H = -2 (1.5) = -3, y_H/2 = -2 (1.25)^2 = -3.125
    assert list(ctl.diff) == [0.125]
    assert list(ctl.scale) == [0.001 + 0.01 * 3.125]
    assert (err, worst) == (0.125 / (0.001 + 0.03125), 0)
    assert e.values["x"] == -3.125  # left at the two half steps' end
    # a shrinking output: the scale is from |y(t)|, the larger
    e = Euler("e", 0, rate=lambda t, x, u: -x, x0=2.0)
    s, sched, conns = setup([e], rtol=0.01, atol=0.0)
    ctl = _Controller(s, conns, ALGORITHMS["gauss-seidel"](conns), AdaptiveStats())
    ctl.y0 = ctl.outputs.values()
    ctl.save()
    err, worst = ctl._trial(0.0, 0.5)
    # y_H = 2 (0.5) = 1, y_H/2 = 2 (0.75)^2 = 1.125
    assert list(ctl.diff) == [0.125] and list(ctl.scale) == [0.02]
    assert err == 0.125 / 0.02
    # a non-finite difference is an infinite error
    e = Euler("e", 0, rate=lambda t, x, u: math.inf if t > 0 else 0.0)
    s, sched, conns = setup([e])
    ctl = _Controller(s, conns, ALGORITHMS["gauss-seidel"](conns), AdaptiveStats())
    ctl.y0 = ctl.outputs.values()
    ctl.save()
    assert ctl._trial(0.0, 0.5) == (math.inf, 0)


def test_the_worst_output_is_the_one_with_the_largest_ratio():
    a = Euler("a", 0, rate=lambda t, x, u: 2.0 * t)  # error H^2 / 2
    b = Euler("b", 1, rate=lambda t, x, u: 8.0 * t)  # error 2 H^2
    s, sched, conns = setup([a, b], atol=1.0)
    stats = AdaptiveStats()
    ctl = _Controller(s, conns, ALGORITHMS["jacobi"](conns), stats)
    assert ctl.outputs.names == ["a.x", "b.x"] and ctl.outputs.instance == [0, 1]
    assert (stats.rtol, stats.atol, stats.outputs) == (0.0, 1.0, 2)
    ctl.y0 = ctl.outputs.values()
    ctl.save()
    assert ctl._trial(0.0, 0.5) == (0.5, 1)
    assert list(ctl.diff) == [0.125, 0.5]


# ---------------------------------------------------------------------------------------------
# the controller in a run


def test_a_step_within_the_tolerance_is_taken_whole_and_the_rows_are_on_the_grid():
    # H = 0.25: the error 0.03125 equals atol: accepted, every step the base step
    e = ramp()
    stats, rec = run([e], atol=0.03125)
    assert accepted(e) == [(0.25 * n, 0.25) for n in range(4)]
    assert stats.as_dict()["accepted_steps"] == 4 and stats.rejected == 0
    assert rec.times == [0.0, 0.25, 0.5, 0.75, 1.0] and rec.rows == 5
    # x' = 2t by Euler in half steps of 0.125: x(1) = sum 2 t_k 0.125
    assert e.values["x"] == sum(2 * 0.125 * k * 0.125 for k in range(8))


def test_a_rejected_step_shrinks_by_the_factor_and_does_not_grow_when_taken():
    # atol = 0.0078125: H = 0.25 has err 4 -> 0.25 * 0.45 = 0.1125, err 0.81: accepted, the
    # next proposal not grown after the rejection (factor 1.0, capped at 1)
    e = ramp()
    stats, rec = run([e], atol=0.0078125, n_steps=1)
    steps = accepted(e)
    assert steps[0] == (0.0, pytest.approx(0.1125))
    # then the remainder 0.1375 is split evenly, not a step of 0.1125 and a sliver
    assert [h for _, h in steps[1:]] == pytest.approx([0.06875, 0.06875])
    assert stats.rejected == 1 and stats.accepted == 3
    assert stats.min_step == pytest.approx(0.06875) and stats.max_step == pytest.approx(0.1125)
    assert rec.times == [0.0, 0.25]
    for _, h in steps:
        assert h * h / 2 <= 0.0078125


def reference(atol, t_end, interval, h_max, min_step=0.0):
    """The controller by its definition, for x' = 2t (error H^2 / 2, rtol 0): the accepted
    steps and the rejection count, record points every ``interval``."""
    t, h, out, rejected = 0.0, h_max, [], 0
    n_rec = round(t_end / interval)
    for n in range(1, n_rec + 1):
        t_rec = n * interval
        while t < t_rec:
            rest = t_rec - t
            lands = h >= rest * (1 - 1e-12)
            h_try = rest if lands else (0.5 * rest if h > 0.5 * rest else h)
            hh, was_rejected = h_try, False
            while True:
                err = hh * hh / 2 / atol
                if err <= 1.0:
                    f = _factor(err)
                    proposed = max(min_step, hh * (min(1.0, f) if was_rejected else f))
                    break
                rejected += 1
                was_rejected = True
                hh = max(min_step, hh * _factor(err))
            out.append((t, hh))
            t = t_rec if lands and hh == h_try else t + hh
            h = min(h_max, proposed if hh < h_try or not lands else max(proposed, h))
    return out, rejected


@pytest.mark.parametrize(
    "atol, record, max_step, min_step",
    [
        (0.03125, 1, 0.0, 1e-6),
        (0.01, 1, 0.0, 1e-6),
        (0.0078125, 1, 0.0, 1e-6),
        (0.002, 1, 0.0, 1e-6),
        (0.0005, 1, 0.0, 1e-6),
        (0.01, 4, 0.5, 1e-6),
        (0.002, 4, 1.0, 1e-6),
        (0.03125, 4, 0.0, 0.24),  # proposals below the minimum step raised to it
        (0.02, 2, 0.5, 0.15),
        (0.02, 1, 0.0, 1e-6),  # the first try's ratio 1.5625: rejected
    ],
)
def test_the_steps_chosen_for_a_known_local_error(atol, record, max_step, min_step):
    e = ramp()
    stats, rec = run([e], atol=atol, n_steps=4, record=record, max_step=max_step, min_step=min_step)
    want, rejected = reference(atol, 1.0, 0.25 * record, max_step or 0.25, min_step)
    got = accepted(e)
    assert [t for t, _ in got] == pytest.approx([t for t, _ in want], rel=1e-12)
    assert [h for _, h in got] == pytest.approx([h for _, h in want], rel=1e-12)
    assert stats.rejected == rejected and stats.accepted == len(want)
    assert rec.times == [0.25 * record * k for k in range(4 // record + 1)]
    assert rec.samples == rec.rows
    assert sum(h for _, h in got) == pytest.approx(1.0, rel=1e-12)


def test_the_last_record_interval_may_be_short_and_ends_at_the_stop_time():
    e = ramp()
    stats, rec = run([e], atol=1.0, n_steps=5, record=2)
    assert rec.times == [0.0, 0.5, 1.0, 1.25]
    assert accepted(e) == [(0.25 * n, 0.25) for n in range(5)]


def test_the_step_grows_up_to_the_maximum_step_and_not_beyond():
    # error 0 (x' = 0): every step proposes twice itself, capped by max_step
    e = Euler("e", 0, rate=lambda t, x, u: 0.0)
    stats, rec = run([e], n_steps=4, record=4, max_step=0.5)
    assert accepted(e) == [(0.0, 0.5), (0.5, 0.5)]
    assert rec.times == [0.0, 1.0]
    e = Euler("e", 0, rate=lambda t, x, u: 0.0)
    stats, rec = run([e], n_steps=4, record=4)  # default: the base step
    assert accepted(e) == [(0.25 * n, 0.25) for n in range(4)]
    assert stats.as_dict()["mean_step"] == 0.25
    # a step after a small one grows by at most FACTOR_MAX: 0.5 s allowed, error free after
    # t = 0.25 only (x' = 2t up to it, atol 0.03125 / 4: H = 0.125)
    e = Euler("e", 0, rate=lambda t, x, u: 2.0 * t if t < 0.25 else 0.0)
    stats, rec = run([e], n_steps=4, record=4, max_step=1.0, atol=0.0078125)
    steps = accepted(e)
    hs = [h for _, h in steps]
    for h0, h1 in zip(hs, hs[1:]):
        assert h1 <= 2.0 * h0 * (1 + 1e-12)
    assert sum(hs) == pytest.approx(1.0, rel=1e-12) and rec.times == [0.0, 1.0]


def test_a_step_that_misses_the_tolerance_at_the_minimum_step_stops_the_run():
    e = ramp()
    prog = []
    with pytest.raises(Stop) as exc:
        run(
            [e],
            atol=1e-6,
            min_step=0.1,
            n_steps=4,
            progress=lambda t, t0, t1: prog.append(t),
        )
    stop = exc.value
    assert (stop.status, stop.instance) == (DIVERGED, 0)
    # 0.25 rejected (err 31250) -> max(0.1, 0.05) = 0.1, rejected at the minimum step
    assert stop.message == (
        "adaptive step: tolerance not met at t = 0.0 with the minimum step 0.1 s "
        "(coupling.min_step): e.x = 0 has the error estimate |y_H - y_H/2| = 0.005, "
        "5000 times atol + rtol*|y| = 1e-06 (rtol 0, atol 1e-06)"
    )
    assert (stop.steps, stop.time, stop.rows) == (0, 0.0, 1)
    assert prog == []
    # a step above the minimum that fails is shrunk, not stopped: min_step 0.05
    e = ramp()
    with pytest.raises(Stop, match="with the minimum step 0.05 s"):
        run([e], atol=1e-6, min_step=0.05)


def test_the_rows_and_the_progress_of_a_run_stopped_later():
    # the ramp up to 0.5 s, then a rate too steep for the minimum step
    e = Euler("e", 0, rate=lambda t, x, u: 2.0 * t if t < 0.5 else 1e6 * t)
    prog = []
    with pytest.raises(Stop) as exc:
        run(
            [e],
            atol=0.03125,
            min_step=0.25,
            n_steps=4,
            progress=lambda t, t0, t1: prog.append((t, t0, t1)),
        )
    assert (exc.value.steps, exc.value.time, exc.value.rows) == (2, 0.5, 3)
    assert prog == [(0.25, 0.0, 1.0), (0.5, 0.0, 1.0)]
    assert "at t = 0.5 with the minimum step 0.25 s" in exc.value.message


def test_a_discarded_trial_step_stops_the_run_or_with_retry_halves_the_step():
    e = Euler("e", 0, rate=lambda t, x, u: 2.0 * t, discard=lambda t, h: h > 0.1)
    with pytest.raises(Stop) as exc:
        run([e], atol=1.0)
    assert exc.value.fmi_status == FMI2_DISCARD
    assert exc.value.message == "fmi2DoStep(t=0.0, h=0.25) returned Discard"
    # retry: a discard is a rejection that halves the step. H = 0.25 and 0.125 (their full
    # steps) discarded, 0.0625 taken, not grown after the rejection; 0.0625 again, taken:
    # 0.125 proposed, lands on the record point, discarded; 0.0625 taken
    e = Euler("e", 0, rate=lambda t, x, u: 2.0 * t, discard=lambda t, h: h > 0.1)
    stats, rec = run([e], atol=1.0, retry=True, n_steps=1)
    assert accepted(e) == [(0.0625 * k, 0.0625) for k in range(4)]
    assert (stats.rejected, stats.accepted) == (3, 4)
    assert rec.times == [0.0, 0.25]
    assert [c for c in e.calls if c[0] == "discard"] == [
        ("discard", 0.0, 0.25),
        ("discard", 0.0, 0.125),
        ("discard", 0.125, 0.125),
    ]
    # a discard at the minimum step stops the run as diverged, naming the minimum
    e = Euler("e", 0, rate=lambda t, x, u: 2.0 * t, discard=lambda t, h: True)
    with pytest.raises(Stop) as exc:
        run([e], atol=1.0, retry=True, min_step=0.1)
    stop = exc.value
    assert (stop.status, stop.instance, stop.fmi_status) == (DIVERGED, 0, FMI2_DISCARD)
    assert stop.message == (
        "step rejected at t = 0.0 down to the minimum step 0.1 s (coupling.min_step): "
        "fmi2DoStep(t=0.0, h=0.1) returned Discard"
    )
    assert e.steps == [] and e.calls[-1] == ("restore",)


def test_a_failure_other_than_a_discard_passes_through_with_retry():
    e = Euler("e", 0, rate=lambda t, x, u: 2.0 * t, fail_at=0.25)
    with pytest.raises(Stop) as exc:
        run([e], atol=1.0, retry=True)
    assert (exc.value.status, exc.value.fmi_status) == (ERROR, FMI2_ERROR)
    assert exc.value.time == 0.25 and exc.value.steps == 1
    e = Euler("e", 0, rate=lambda t, x, u: 2.0 * t)
    e.real_status = FMI2_ERROR
    with pytest.raises(Stop) as exc:
        run([e])
    assert exc.value.message == "reading the estimated outputs (adaptive step) returned Error"
    assert exc.value.instance == 0


def test_a_signal_or_a_keyboard_interrupt_stops_at_the_communication_point(monkeypatch):
    monkeypatch.setattr(signals.STATE, "signum", 0)
    e = Euler("e", 0, rate=lambda t, x, u: 2.0 * t)
    seen = []

    def progress(t, t0, t1):
        seen.append(t)
        if t == 0.5:
            monkeypatch.setattr(signals.STATE, "signum", 2)

    with pytest.raises(Stop) as exc:
        run([e], atol=1.0, progress=progress)
    assert exc.value.status == INTERRUPTED
    assert exc.value.message == "interrupted by SIGINT at t = 0.5"
    assert (exc.value.steps, exc.value.time, exc.value.rows) == (2, 0.5, 3)
    monkeypatch.setattr(signals.STATE, "signum", 0)

    def rate(t, x, u):
        if t >= 0.75:
            raise KeyboardInterrupt
        return 0.0

    e = Euler("e", 0, rate=rate)
    with pytest.raises(Stop) as exc:
        run([e], atol=1.0)
    assert exc.value.status == INTERRUPTED
    assert exc.value.message == "interrupted at t = 0.75"
    assert (exc.value.steps, exc.value.time, exc.value.rows) == (3, 0.75, 4)


def test_the_inputs_pass_between_instances_in_every_trial_step():
    # src: x' = 1 (x = t), dst: x' = u (its input, src.y): Gauss-Seidel sub-steps
    src = Euler("src", 0, rate=lambda t, x, u: 1.0)
    dst = Euler("dst", 1, rate=lambda t, x, u: u["u"])
    s, sched, conns = setup([src, dst], atol=1.0)
    s.connections.append(Connection("src", "y", "dst", "u"))
    conns = Connections(s, [src, dst])
    rec = Recorder(sched.order)
    adaptive_loop(s, conns, sched, rec, RunControl(s, sched, rec), AdaptiveStats())
    # every kept half step of dst saw src's value at the end of the same half step
    assert [u["u"] for _, _, u in dst.steps] == [0.125 * (k + 1) for k in range(8)]


def test_the_algorithm_class_runs_the_loop_with_its_statistics():
    e = ramp()
    s, sched, conns = setup([e], atol=0.03125)
    rec = Recorder(sched.order)
    alg = AdaptiveLoop()
    stats = LoopStats(adaptive=AdaptiveStats())
    alg.setup(SimpleNamespace(scenario=s), stats)
    alg.initialize(conns, sched, rec)
    assert alg.run(RunControl(s, sched, rec)) == 4
    assert stats.metrics()["adaptive_step"]["accepted_steps"] == 4
    assert AdaptiveLoop.name == "adaptive"


# ---------------------------------------------------------------------------------------------
# the outputs estimated and the refusals


def var(name, causality, type_="Real"):
    return SimpleNamespace(name=name, causality=causality, type=type_)


def model(variables, deps=None, can=True):
    by = {v.name: v for v in variables}
    deps = deps or {}
    return SimpleNamespace(
        modelVariables=variables,
        outputs=[
            SimpleNamespace(
                variable=v,
                dependencies=None if v.name not in deps else [by[d] for d in deps[v.name]],
            )
            for v in variables
            if v.causality == "output"
        ],
        coSimulation=SimpleNamespace(canGetAndSetFMUstate=True) if can else SimpleNamespace(),
    )


def checked(**kw):
    """plant: x (state, no feedthrough), f (fed through from u), n (Integer), q (Float64,
    not connected); ctl: c (fed through, FMI 2.0 without dependencies), u input."""
    plant = model(
        [
            var("u", "input"),
            var("x", "output"),
            var("f", "output"),
            var("n", "output", "Integer"),
            var("q", "output", "Float64"),
            var("p", "parameter"),
        ],
        deps={"x": [], "f": ["u"], "n": [], "q": []},
    )
    ctl = model([var("y", "input"), var("c", "output")])
    coupling = SimpleNamespace(adaptive=True, iterate=False, waveform=False, error_outputs=[], **kw)
    return SimpleNamespace(
        fmus={n: SimpleNamespace(path=Path(f"{n}.fmu")) for n in ("plant", "ctl")},
        _models={"plant": plant, "ctl": ctl},
        connections=[
            Connection("plant", "x", "ctl", "y"),
            Connection("plant", "n", "ctl", "y"),
            Connection("ctl", "c", "plant", "u"),
        ],
        record=["plant.f", "plant.q"],
        coupling=coupling,
        steps_multiple=lambda n: 1,
    )


def test_the_estimated_outputs_are_the_connected_or_recorded_real_ones_not_fed_through():
    s = checked()
    # x: connected, no feedthrough; q: recorded Float64; f fed through; c fed through (FMI
    # 2.0 without dependencies: every input); n Integer
    assert estimated_outputs(s) == ["plant.x", "plant.q"]
    s.record = []
    assert estimated_outputs(s) == ["plant.x"]
    s.coupling.error_outputs = ["plant.f", "plant.x", "plant.f"]
    assert estimated_outputs(s) == ["plant.f", "plant.x"]
    check_adaptive(s)


def test_the_refusal_names_every_reason():
    s = checked()
    s._models["ctl"] = model([var("y", "input"), var("c", "output")], can=False)
    s._models["plant"].coSimulation = SimpleNamespace(canGetAndSetFMUstate=False)
    s.steps_multiple = {"plant": 2, "ctl": 3}.__getitem__
    s.coupling.iterate = True
    s.coupling.error_outputs = ["plant.n", "nope.x"]
    with pytest.raises(ScenarioError) as e:
        check_adaptive(s)
    what = 'coupling.step_control = "adaptive"'
    allowed = "plant.x, plant.f, plant.q, ctl.c"
    assert str(e.value) == (
        f"{what} repeats each step from the saved FMU states; these cannot get and set their "
        f"state (canGetAndSetFMUstate): plant (plant.fmu), ctl (ctl.fmu); {what} needs every "
        f"instance to step at the base step (single-rate); these do not: plant, ctl; {what} "
        "cannot be combined "
        f'with algebraic_loops = "iterate" or waveform = true (allowed: algebraic_loops = '
        f"\"delay\", waveform = false); coupling.error_outputs[0]: 'plant.n' is not a Real "
        f"output of the scenario's instances (allowed: {allowed}); coupling.error_outputs[1]: "
        f"'nope.x' is not a Real output of the scenario's instances (allowed: {allowed})"
    )
    s = checked()
    s.coupling.waveform = True
    with pytest.raises(ScenarioError, match="cannot be combined"):
        check_adaptive(s)
    # no output to estimate
    s = checked()
    s.connections, s.record = [], []
    with pytest.raises(ScenarioError) as e:
        check_adaptive(s)
    assert str(e.value) == (
        f"{what} estimates the error of the Real outputs that are connected or recorded and "
        "do not depend directly on an input; this scenario has none (name them in "
        "coupling.error_outputs)"
    )
    # FMUs that cannot save their state: that is said, not that there is nothing to estimate
    s._models["plant"].coSimulation = SimpleNamespace(canGetAndSetFMUstate=False)
    with pytest.raises(ScenarioError) as e:
        check_adaptive(s)
    assert str(e.value) == (
        f"{what} repeats each step from the saved FMU states; these cannot get and set their "
        "state (canGetAndSetFMUstate): plant (plant.fmu)"
    )
    # not asked for: nothing is checked
    s.coupling.adaptive = False
    check_adaptive(s)


def test_the_allowed_outputs_are_listed_up_to_twelve():
    s = checked()
    s._models["ctl"] = model([var(f"o{k}", "output") for k in range(13)])
    s.coupling.error_outputs = ["x.y"]
    with pytest.raises(ScenarioError) as e:
        check_adaptive(s)
    listed = ", ".join(["plant.x", "plant.f", "plant.q"] + [f"ctl.o{k}" for k in range(9)])
    assert str(e.value).endswith(f"(allowed: {listed}, ...)")
    s._models["ctl"] = model([var(f"o{k}", "output") for k in range(10)])  # 13 in all
    with pytest.raises(ScenarioError) as e:
        check_adaptive(s)
    assert str(e.value).endswith(f"(allowed: {listed}, ...)")
    s._models["ctl"] = model([var(f"o{k}", "output") for k in range(9)])  # 12
    with pytest.raises(ScenarioError) as e:
        check_adaptive(s)
    assert str(e.value).endswith(f"(allowed: {listed})")


def test_a_run_from_a_start_time_other_than_zero_records_on_its_own_grid():
    # the record points are start_time + n base_step, and each step that lands on one starts
    # the next interval there
    e = ramp()
    stats, rec = run([e], atol=1.0, n_steps=8, t0=0.1)
    assert [t for t, _ in accepted(e)] == [0.1 + n * 0.25 for n in range(8)]
    assert rec.times == [0.1 + n * 0.25 for n in range(9)]
    assert stats.accepted == 8


def test_the_estimated_outputs_are_read_by_name_and_a_warning_is_no_failure():
    from cosim.algorithm.adaptive import _Outputs

    e = Euler("e", 0, rate=lambda t, x, u: 0.0, x0=3.0)
    e.variables["body.x"] = e.variables.pop("y")
    e.variables["body.x"].name = "body.x"
    e._by_vr[e.variables["body.x"].valueReference] = "body.x"
    e.values["body.x"] = 5.0
    out = _Outputs(["e.body.x", "e.x"], [e])
    assert out.names == ["e.body.x", "e.x"] and out.values().tolist() == [5.0, 3.0]
    e.real_status = 1  # fmi2Warning
    assert out.values().tolist() == [5.0, 3.0]
