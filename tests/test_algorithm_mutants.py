"""The master's run helpers that mutation testing found without a fast test
(docs/mutation.md): the pacing to the wall clock, the deferred signals and the classification
of an FMU failure by the stop condition. Each is checked against values worked out by hand."""

from __future__ import annotations

import signal

import pytest

from cosim.algorithm import outcomes, pacing, signals
from cosim.fmi.status import DIVERGED, ERROR, OK


@pytest.fixture(autouse=True)
def _no_signal_received(monkeypatch):
    """Every test starts with no signal recorded and leaves the shared state as it was (the
    deferred handlers' tests record signals in it)."""
    monkeypatch.setattr(signals.STATE, "signum", 0)
    monkeypatch.setattr(signals.STATE, "count", 0)


# -- pacing ------------------------------------------------------------------------------------


class FakeClock:
    """perf_counter and sleep over a clock that only moves when told (or slept on)."""

    def __init__(self) -> None:
        self.now = 100.0
        self.sleeps: list[float] = []

    def perf_counter(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.sleeps.append(s)
        self.now += s


@pytest.fixture
def clock(monkeypatch):
    c = FakeClock()
    monkeypatch.setattr(pacing.time, "perf_counter", c.perf_counter)
    monkeypatch.setattr(pacing.time, "sleep", c.sleep)
    return c


def test_paced_sleeps_to_the_scaled_wall_clock_and_records_the_lag(clock):
    """Factor 2, base step 0.1 s: base step n must end no earlier than (n + 1) 0.05 s after
    the first one started. A step of 0.01 s sleeps 0.04 s; a step of 0.2 s ends 0.15 s late;
    the next, instant, still 0.10 s late (the maximum stays 0.15 s)."""
    calls = []
    durations = iter([0.01, 0.2, 0.0])

    def step(n, t, due):
        calls.append((n, t, due))
        clock.now += next(durations)

    p = pacing.Pacing(factor=2.0)
    run = pacing.paced(step, p, 0.0, 0.1)
    run(0, 0.0, (0, 1))
    assert clock.sleeps == [pytest.approx(0.04)]
    assert (p.slept_s, p.final_lag_s, p.max_lag_s) == (pytest.approx(0.04), 0.0, 0.0)
    assert p.kept_up and p.message() == ""
    run(1, 0.1, (1,))
    assert p.final_lag_s == pytest.approx(0.15) and p.max_lag_s == pytest.approx(0.15)
    run(2, 0.2, ())
    assert p.final_lag_s == pytest.approx(0.10) and p.max_lag_s == pytest.approx(0.15)
    assert clock.sleeps == [pytest.approx(0.04)]  # no sleep once behind
    assert calls == [(0, 0.0, (0, 1)), (1, 0.1, (1,)), (2, 0.2, ())]
    assert p._t0_wall == 100.0  # the clock started at the first step, once
    assert not p.kept_up
    assert p.message() == ("real time x2: could not keep up (lag max 0.15 s, final 0.1 s)")
    assert p.as_dict() == {
        "factor": 2.0,
        "max_lag_s": p.max_lag_s,
        "final_lag_s": p.final_lag_s,
        "kept_up": False,
        "slept_s": p.slept_s,
    }


def test_paced_catching_up_clears_the_final_lag(clock):
    """A late step followed by one that ends early: the final lag is 0 again, the maximum
    stays."""
    durations = iter([0.3, 0.0])
    p = pacing.Pacing(factor=1.0)
    run = pacing.paced(
        lambda n, t, due: setattr(clock, "now", clock.now + next(durations)), p, 0.0, 0.25
    )
    run(0, 0.0, ())
    assert p.final_lag_s == pytest.approx(0.05)
    run(1, 0.25, ())
    assert clock.sleeps == [pytest.approx(0.2)]
    assert (p.final_lag_s, p.max_lag_s) == (0.0, pytest.approx(0.05))


def test_kept_up_up_to_the_tolerance():
    """A lag of exactly LAG_TOLERANCE_S is still keeping up; above it is not."""
    assert pacing.Pacing(max_lag_s=pacing.LAG_TOLERANCE_S).kept_up
    assert not pacing.Pacing(max_lag_s=pacing.LAG_TOLERANCE_S * 1.5).kept_up
    assert pacing.LAG_TOLERANCE_S == 0.01
    default = pacing.Pacing()
    assert (default.factor, default.max_lag_s, default.final_lag_s, default.slept_s) == (
        1.0,
        0.0,
        0.0,
        0.0,
    )


# -- signals -----------------------------------------------------------------------------------


def test_deferred_records_the_first_signal_and_a_second_raises():
    """Inside ``deferred`` the handler of SIGINT and SIGTERM records the first signal; the
    second raises KeyboardInterrupt; the previous handlers come back on exit."""
    before = {s: signal.getsignal(s) for s in signals.SIGNALS}
    with signals.deferred() as state:
        assert state is signals.STATE
        assert (state.signum, state.count, state.depth) == (0, 0, 1)
        handler = signal.getsignal(signal.SIGTERM)
        assert handler is signal.getsignal(signal.SIGINT) and handler is not before[signal.SIGINT]
        try:
            handler(signal.SIGTERM, None)
        except KeyboardInterrupt:  # a failure of this test, not an interruption of the run
            pytest.fail("the first signal raised KeyboardInterrupt")
        assert (state.signum, state.count) == (signal.SIGTERM, 1)
        with pytest.raises(KeyboardInterrupt):
            handler(signal.SIGINT, None)
        assert (state.signum, state.count) == (signal.SIGTERM, 2)  # the first one is kept
    assert {s: signal.getsignal(s) for s in signals.SIGNALS} == before
    assert signals.STATE.depth == 0


def test_deferred_nested_shares_the_outer_state():
    """A nested ``deferred`` keeps the outer handlers and state (a signal stops both), and a
    new outer one starts clean."""
    with signals.deferred() as outer:
        handler = signal.getsignal(signal.SIGINT)
        try:
            handler(signal.SIGINT, None)
        except KeyboardInterrupt:  # a failure of this test, not an interruption of the run
            pytest.fail("the first signal raised KeyboardInterrupt")
        with signals.deferred() as inner:
            assert inner is outer and inner.depth == 2
            assert inner.signum == signal.SIGINT  # not cleared
            assert signal.getsignal(signal.SIGINT) is handler
        assert outer.depth == 1
    with signals.deferred() as again:
        assert (again.signum, again.count) == (0, 0)


def test_signal_names_and_exit_statuses():
    """128 + the signal number, 130 when none is known; names as the signal module has them."""
    assert signals.exit_status(signal.SIGINT) == 130
    assert signals.exit_status(signal.SIGTERM) == 143
    assert signals.exit_status(0) == 130
    assert signals.signal_name(signal.SIGTERM) == "SIGTERM"
    assert signals.signal_name(9999) == "signal 9999"
    assert signals.INTERRUPTED == "interrupted"


# -- outcomes ----------------------------------------------------------------------------------


class Classifier:
    def __init__(self, answer=None, error=None):
        self.answer, self.error, self.messages = answer, error, []

    def failure_status(self, message):
        self.messages.append(message)
        if self.error is not None:
            raise self.error
        return self.answer


def test_failure_status_divergence_only_for_an_error_the_condition_names():
    """An fmi2Error the stop condition calls divergence becomes ``diverged``; any other answer,
    a faulty classifier, another status or no classifier leave the status as it was."""
    c = Classifier(DIVERGED)
    assert outcomes.failure_status(c, ERROR, "left the rails") == DIVERGED
    assert c.messages == ["left the rails"]
    assert outcomes.failure_status(Classifier("error"), ERROR, "m") == ERROR
    assert outcomes.failure_status(Classifier(None), ERROR, "m") == ERROR
    assert outcomes.failure_status(Classifier(error=RuntimeError("x")), ERROR, "m") == ERROR
    c = Classifier(DIVERGED)
    assert outcomes.failure_status(c, OK, "m") == OK
    assert c.messages == []  # not asked for a status that is not an error
    assert outcomes.failure_status(object(), ERROR, "m") == ERROR
    assert outcomes.failure_status(None, ERROR, "m") == ERROR


# -- the run control's time loop ---------------------------------------------------------------


class Recorder:
    """The recorder's part the time loop uses: which instances were sampled, the row times."""

    def __init__(self):
        self.rows, self.times, self.sampled = 0, [], []

    def sample(self, which):
        self.sampled.append(tuple(which))

    def record(self, t):
        self.rows += 1
        self.times.append(t)


def control(n_steps=4, progress=None, progress_every=None, pacing=None, phases=None):
    """A RunControl over two instances, base step 0.5 s from t = 1 s; by default instance 1
    is read and every base step is a record point."""
    from types import SimpleNamespace

    from cosim.algorithm.algorithm import RunControl

    s = SimpleNamespace(start_time=1.0, stop_time=1.0 + 0.5 * n_steps, base_step=0.5)
    phases = phases or [((1, 0), (1,), True)]
    sched = SimpleNamespace(n_steps=n_steps, period=len(phases), phases=phases, order=(1, 0))
    return RunControl(s, sched, Recorder(), progress, progress_every, pacing)


@pytest.mark.parametrize("n_steps, every", [(1001, 5), (1000, 5), (100, 1), (600, 3)])
def test_progress_is_reported_every_200th_of_the_run_by_default(n_steps, every):
    """Without ``progress_every`` a report comes every max(1, N // 200) base steps, from the
    first, and once at the stop time."""
    reports = []
    c = control(n_steps, progress=lambda t, t0, t1: reports.append(t))
    assert c.every == every
    c.base_steps(lambda n, t, due: None)
    expected = [1.0 + 0.5 * n for n in range(0, n_steps, every)] + [1.0 + 0.5 * n_steps]
    assert reports == expected


def test_progress_every_counts_on_from_each_report():
    """progress_every = 2 over 8 base steps: reports at steps 0, 2, 4, 6 and at the end."""
    reports = []
    c = control(8, progress=lambda t, t0, t1: reports.append((t, t0, t1)), progress_every=2)
    c.base_steps(lambda n, t, due: None)
    assert reports == [(t, 1.0, 5.0) for t in (1.0, 2.0, 3.0, 4.0, 5.0)]


def test_progress_due_for_the_loops_that_drive_themselves():
    """progress_due(n) (the adaptive and C loops ask it) is true at 0, every, 2 every, ...
    and never true without a progress callback."""
    c = control(10, progress=lambda *a: None, progress_every=3)
    assert [n for n in range(11) if c.progress_due(n)] == [0, 3, 6, 9]
    c = control(10)
    assert [n for n in range(11) if c.progress_due(n)] == []


def test_the_time_loop_samples_what_the_schedule_says():
    """Each base step samples the phase's read instances; the stop time samples every
    instance, in the stepping order, before its row."""
    phases = [((1, 0), (1,), True), ((1,), (), False)]
    c = control(4, phases=phases)
    seen = []
    assert c.base_steps(lambda n, t, due: seen.append((n, t, due))) == 4
    assert c.recorder.sampled == [(1,), (1,), (1, 0)]
    assert c.recorder.times == [1.0, 2.0, 3.0]
    assert seen == [(0, 1.0, (1, 0)), (1, 1.5, (1,)), (2, 2.0, (1, 0)), (3, 2.5, (1,))]


def test_a_keyboard_interrupt_in_a_step_says_where(monkeypatch):
    """A KeyboardInterrupt (no handler installed) inside base step 2 leaves as an interrupted
    Stop at t = 2 s with the two base steps done and the rows so far."""
    from cosim.fmi.status import Stop

    monkeypatch.setattr(signals.STATE, "signum", 0)

    def step(n, t, due):
        if n == 2:
            raise KeyboardInterrupt

    c = control(4)
    with pytest.raises(Stop) as e:
        c.base_steps(step)
    stop = e.value
    assert (stop.status, stop.instance, stop.message) == (
        signals.INTERRUPTED,
        None,
        "interrupted at t = 2.0",
    )
    assert (stop.steps, stop.rows, stop.time) == (2, 3, 2.0)


def test_signalled_and_check_signal(monkeypatch):
    """No signal: nothing happens; SIGINT: an interrupted Stop naming it and the time."""
    from cosim.algorithm.algorithm import RunControl
    from cosim.fmi.status import Stop

    monkeypatch.setattr(signals.STATE, "signum", 0)
    c = control(4)
    assert RunControl.signalled() is False
    c.check_signal(1.5)
    monkeypatch.setattr(signals.STATE, "signum", signal.SIGINT)
    assert RunControl.signalled() is True
    with pytest.raises(Stop, match=r"^interrupted by SIGINT at t = 1\.5$") as e:
        c.check_signal(1.5)
    assert e.value.status == signals.INTERRUPTED


def test_a_paced_time_loop_waits_for_the_wall_clock(clock):
    """With pacing, base step n ends no earlier than (n + 1) base / factor after the first
    began: 4 instant steps of 0.5 s at factor 5 sleep 0.1 s each."""
    p = pacing.Pacing(factor=5.0)
    seen = []
    c = control(4, pacing=p)
    assert c.base_steps(lambda n, t, due: seen.append((n, t, due))) == 4
    assert clock.sleeps == [pytest.approx(0.1)] * 4
    assert p.slept_s == pytest.approx(0.4) and p.kept_up
    assert seen == [(n, 1.0 + 0.5 * n, (1, 0)) for n in range(4)]


def test_the_base_algorithm_keeps_its_plan_and_runs_do_step():
    """setup keeps the plan and the statistics, initialize the data paths, and run drives
    do_step through the control's time loop."""
    from cosim.algorithm.algorithm import Algorithm

    class Counting(Algorithm):
        def do_step(self, n, t, due):
            self.seen.append(n)

    a = Counting()
    a.seen = []
    plan, stats = object(), object()
    a.setup(plan, stats)
    assert (a.plan, a.stats) == (plan, stats)
    conns, sched, rec = object(), object(), object()
    a.initialize(conns, sched, rec)
    assert (a.conns, a.sched, a.recorder) == (conns, sched, rec)
    assert a.run(control(3)) == 3
    assert a.seen == [0, 1, 2]
    with pytest.raises(NotImplementedError):
        Algorithm().do_step(0, 0.0, ())


def test_the_fixed_step_algorithms_tables_and_names():
    """Gauss-Seidel reads just before each instance steps, Jacobi before any steps; each is
    registered under its scenario name."""
    from types import SimpleNamespace

    from cosim.algorithm import fixed_step

    conns = SimpleNamespace(into=[["a"], ["b"]], out_of=[["c"], ["d"]])
    gs, j = fixed_step.gauss_seidel(conns), fixed_step.jacobi(conns)
    assert gs == ("gauss-seidel", [[], []], [["a"], ["b"]])
    assert j == ("jacobi", [["c"], ["d"]], [[], []])
    for name, make in fixed_step.ALGORITHMS.items():
        assert make(conns).name == name


# -- the Python loop ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "algorithm, order, lag",
    [
        ("gauss-seidel", ["src", "dst"], 0),
        ("gauss-seidel", ["dst", "src"], 1),
        ("jacobi", ["src", "dst"], 1),
    ],
)
def test_the_python_loop_steps_with_the_scenarios_algorithm(algorithm, order, lag):
    """PythonLoop over fake instances: initialize binds the data paths and builds do_step
    from the scenario's algorithm; a clock source read by a target shows that algorithm's
    delay (docs/master.md, "Delays")."""
    from cosim.algorithm.algorithm import RunPlan
    from cosim.algorithm.connections import Connections
    from cosim.algorithm.python_loop import PythonLoop
    from cosim.algorithm.schedule import schedule
    from cosim.scenario import Connection
    from tests.fake_instance import FakeInstance, FakeScenario

    s = FakeScenario(
        {"src": 1, "dst": 1}, [Connection("src", "y", "dst", "u")], algorithm=algorithm, order=order
    )
    src = FakeInstance("src", 0, outputs={"y": lambda t, u: t})
    dst = FakeInstance("dst", 1, inputs=["u"], outputs={"v": lambda t, u: u["u"]})
    sched = schedule(s, {"src": 0, "dst": 1})
    conns = Connections(s, [src, dst])
    conns.propagate_initial([{"src": 0, "dst": 1}[n] for n in s.effective_order])
    loop, rec = PythonLoop(), Recorder()
    loop.setup(RunPlan(s))
    loop.initialize(conns, sched, rec)
    assert (loop.conns, loop.sched, loop.recorder) == (conns, sched, rec)
    for n in range(sched.n_steps):
        loop.do_step(n, n * s.base_step, sched.phases[n % sched.period].due)
    assert len(dst.steps) == sched.n_steps
    assert [round((t + h - u["u"]) / s.base_step) for t, h, u in dst.steps] == [lag] * sched.n_steps


def test_make_stepper_picks_the_plans_coupling(monkeypatch):
    """The plan picks the stepping function: waveform iteration over the loop solver over the
    plain fixed step, and step rejection wrapping whichever was picked; each builder gets the
    scenario's algorithm, the schedule, the data paths and its own statistics."""
    from types import SimpleNamespace

    from cosim.algorithm import python_loop, rollback, waveform
    from cosim.algorithm.algorithm import RunPlan

    calls = []

    def builder(name):
        def build(*args):
            calls.append((name, args))
            return name

        return build

    class Solver:
        def __init__(self, *args):
            calls.append(("solver", args))

    monkeypatch.setattr(python_loop, "stepper", builder("plain"))
    monkeypatch.setattr(python_loop, "loop_stepper", builder("loops"))
    monkeypatch.setattr(python_loop, "LoopSolver", Solver)
    monkeypatch.setattr(waveform, "waveform_stepper", builder("waveform"))
    monkeypatch.setattr(rollback, "with_rollback", builder("rollback"))
    s = SimpleNamespace(algorithm="jacobi", coupling="coupling")
    conns = SimpleNamespace(into=[[]], out_of=[[]])
    sched, stats = object(), SimpleNamespace(waveform="wstats", rollback="rstats")
    jacobi = ("jacobi", [[]], [[]])

    assert python_loop.make_stepper(RunPlan(s), conns, sched, stats) == "plain"
    assert calls == [("plain", (jacobi, sched, conns))]

    calls.clear()
    plan = RunPlan(s, loops=("loop1", "loop2"))
    assert python_loop.make_stepper(plan, conns, sched, stats) == "loops"
    assert calls[:2] == [
        ("solver", ("loop1", conns, "coupling", stats)),
        ("solver", ("loop2", conns, "coupling", stats)),
    ]
    assert calls[2][0] == "loops" and calls[2][1][:3] == (jacobi, sched, conns)
    assert [type(x) for x in calls[2][1][3]] == [Solver, Solver]

    calls.clear()
    plan = RunPlan(s, loops=("loop1",), waveform=True)
    assert python_loop.make_stepper(plan, conns, sched, stats) == "waveform"
    assert calls == [("waveform", (s, conns, sched, jacobi, "wstats"))]

    calls.clear()
    plan = RunPlan(s, rollback=True)
    assert python_loop.make_stepper(plan, conns, sched, stats) == "rollback"
    assert calls == [
        ("plain", (jacobi, sched, conns)),
        ("rollback", ("plain", s, conns, jacobi, "rstats")),
    ]


def test_the_python_loop_hands_its_statistics_to_the_stepper(monkeypatch):
    """initialize builds do_step from the plan, the data paths, the schedule and the
    statistics given at setup."""
    from cosim.algorithm import python_loop
    from cosim.algorithm.algorithm import RunPlan

    seen = []
    monkeypatch.setattr(python_loop, "make_stepper", lambda *a: seen.append(a) or "step")
    loop, plan, stats = python_loop.PythonLoop(), RunPlan(object()), object()
    loop.setup(plan, stats)
    loop.initialize("conns", "sched", "rec")
    assert loop.do_step == "step" and seen == [(plan, "conns", "sched", stats)]
    assert (loop.conns, loop.sched, loop.recorder) == ("conns", "sched", "rec")


def _fixed_step_run(src_y, n_steps_multiple=(1, 1), stop=None, statuses=None):
    """A clock-like source and a reader stepped by the Gauss-Seidel stepper; every
    fmi2DoStep call recorded as (instance, component, t, h, noSetFMUStatePriorToCurrentPoint)."""
    from cosim.algorithm.connections import Connections
    from cosim.algorithm.fixed_step import ALGORITHMS, stepper
    from cosim.algorithm.schedule import schedule
    from cosim.scenario import Connection
    from tests.fake_instance import FakeInstance, FakeScenario

    ms, md = n_steps_multiple
    s = FakeScenario({"src": ms, "dst": md}, [Connection("src", "y", "dst", "u")])
    if stop is not None:
        s.n_steps = stop
    src = FakeInstance("src", 0, outputs={"y": src_y})
    dst = FakeInstance("dst", 1, inputs=["u"], outputs={"v": lambda t, u: u["u"]})
    calls = []
    for inst in (src, dst):
        raw = inst.raw

        def recording(name, inst=inst, raw=raw):
            f = raw(name)
            if name != "fmi2DoStep":
                return f

            def dostep(comp, t, h, flag):
                calls.append((inst.name, comp, t, h, flag))
                st = f(comp, t, h, flag)
                # a status of the test's choosing for (instance, step number)
                return (statuses or {}).get((inst.name, len(calls) - 1), st)

            return dostep

        inst.raw = recording
    sched = schedule(s, {"src": 0, "dst": 1})
    conns = Connections(s, [src, dst])
    conns.propagate_initial([0, 1])
    step = stepper(ALGORITHMS["gauss-seidel"](conns), sched, conns)
    for n in range(sched.n_steps):
        step(n, n * s.base_step, sched.phases[n % sched.period].due)
    return s, (src, dst), calls


def test_the_stepper_calls_do_step_on_each_component_with_the_cut_last_step():
    """fmi2DoStep gets the instance's own component, the communication point, the step (the
    last one cut at the stop time) and noSetFMUStatePriorToCurrentPoint = fmi2True."""
    s, (src, dst), calls = _fixed_step_run(lambda t, u: t, (2, 1), stop=5)
    base = s.base_step
    assert [c[0] for c in calls if c[0] == "src"] == ["src"] * 3
    for name, comp, _t, _h, flag in calls:
        inst = src if name == "src" else dst
        assert comp is inst.component and flag == 1
    src_steps = [(t, h) for name, _, t, h, _ in calls if name == "src"]
    assert src_steps == [(0.0, 2 * base), (2 * base, 2 * base), (4 * base, pytest.approx(base))]


def test_the_stepper_stops_on_a_non_finite_input_naming_the_source():
    """A source output that turns NaN stops the run as diverged, at the instance that gave
    it, before the reader steps with it."""
    from cosim.fmi.status import Stop

    with pytest.raises(Stop) as e:
        _fixed_step_run(lambda t, u: float("nan") if t > 0.25 else t)
    assert e.value.status == DIVERGED and e.value.instance == 0
    assert e.value.message.startswith("non-finite value: ")
    assert "src.y" in e.value.message


def test_the_stepper_goes_on_after_a_warning_and_stops_on_an_error():
    """fmi2Warning from fmi2DoStep is not a failure; fmi2Error stops the run at the instance
    that returned it, saying which call (t and h) failed."""
    from cosim.fmi.status import ERROR, FMI2_ERROR, FMI2_WARNING, Stop

    s, _, calls = _fixed_step_run(lambda t, u: t, statuses={("src", 0): FMI2_WARNING})
    assert len(calls) == 2 * s.n_steps
    with pytest.raises(Stop) as e:
        _fixed_step_run(lambda t, u: t, statuses={("dst", 3): FMI2_ERROR})
    assert (e.value.status, e.value.instance, e.value.fmi_status) == (ERROR, 1, FMI2_ERROR)
    # call 3 is the reader's second step: from t = one base step
    h = s.base_step
    assert e.value.message == f"fmi2DoStep(t={h!r}, h={h!r}) returned Error"
