"""The execution (cosim/algorithm/execution.py) over fake instances: the checks a run makes
before it loads an FMU and their refusal messages, the plan and statistics they give, the
FMI life cycle the run drives (instantiate, parameters, experiment, initialization, steps,
close) and what its result reports, after a clean run and after a failure. No FMU is built
or loaded: the instances are tests/fake_instance.py's, given a life cycle here, and the
scenario is a fake holding the fields a run reads; the schedule, connection tables, recorder
and Python loop are the real ones."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from cosim.algorithm import execution, native
from cosim.algorithm.adaptive import AdaptiveLoop, AdaptiveStats
from cosim.algorithm.algorithm import RunPlan
from cosim.algorithm.loops import LoopStats
from cosim.algorithm.pacing import Pacing
from cosim.algorithm.python_loop import PythonLoop
from cosim.algorithm.rollback import RollbackStats
from cosim.algorithm.waveform import WaveformStats
from cosim.fmi.instance import LogMessage
from cosim.fmi.status import DIVERGED, ERROR, FMI2_ERROR, FMI2_FATAL, FMI2_WARNING, OK, Stop
from cosim.scenario import Connection, ScenarioError
from tests.fake_instance import FakeInstance, FakeScenario

# -- fakes -------------------------------------------------------------------------------------


def coupling(**kw) -> SimpleNamespace:
    """The coupling options a plain fixed-step run has, changed by ``kw``."""
    c = dict(
        adaptive=False, on_discard="stop", waveform=False, iterate=False, algebraic_loops="delay"
    )
    c.update(kw)
    return SimpleNamespace(**c)


class RunScenario(FakeScenario):
    """A FakeScenario with the fields :func:`execution.run` reads: the record list, the
    times, the coupling options, each instance's parameters and inputs."""

    def __init__(self, *args, record=(), start_time=0.0, tolerance=None, **kw):
        super().__init__(*args, **kw)
        self.record = list(record)
        self.start_time = start_time
        self.stop_time = start_time + self.n_steps * self.base_step
        self.tolerance = tolerance
        self.stop_condition = ""
        self.base_dir = Path(".")
        self.coupling = coupling()
        for name, f in self.fmus.items():
            f.parameters, f.inputs = {}, {}
            f.path = Path(f"{name}.fmu")
        self.fmus["src"].parameters = {"k": 2.0}


class LifeInstance(FakeInstance):
    """A FakeInstance that also answers the FMI life cycle and logs every call in ``calls``
    (shared by the instances of a run, so that their order shows); ``messages`` are its log
    messages; ``md.guid`` its FMU's."""

    def __init__(self, *args, calls, guid="g", instantiate_error=None, **kw):
        super().__init__(*args, **kw)
        self.calls = calls
        self.md = SimpleNamespace(guid=guid)
        self.messages: list[LogMessage] = []
        self.instantiate_error = instantiate_error
        self.state = "instantiated"

    def _log(self, *what) -> None:
        self.calls.append((self.name, *what))

    def instantiate(self) -> None:
        self._log("instantiate")
        if self.instantiate_error is not None:
            raise self.instantiate_error

    def set_values(self, values) -> None:
        self._log("set_values", dict(values))
        super().set_values(values)

    def setup_experiment(self, tolerance, start, stop) -> None:
        self._log("setup_experiment", tolerance, start, stop)

    def enter_initialization_mode(self) -> None:
        self._log("enter")

    def exit_initialization_mode(self) -> None:
        self._log("exit")

    def close(self) -> None:
        self._log("close")

    def mark_failed(self, fmi_status) -> None:
        self._log("mark_failed", fmi_status)

    def mark_unusable(self) -> None:
        self._log("mark_unusable")


def clock_system(n_steps=4, fail_at=None, guids=("g1", "g2"), **kw):
    """``src`` outputs y = k t (k an unconnected input, 2 by the scenario's parameters), ``dst``
    reads y as u and outputs v = u + 1 (Gauss-Seidel, the source first: v(t) = 2 t + 1 at
    every record point); both recorded."""
    s = RunScenario(
        {"src": 1, "dst": 1},
        [Connection("src", "y", "dst", "u")],
        n_steps=n_steps,
        record=["src.y", "dst.v"],
        **kw,
    )
    calls: list = []
    src = LifeInstance(
        "src", 0, inputs=["k"], outputs={"y": lambda t, u: u["k"] * t}, calls=calls, guid=guids[0]
    )
    dst = LifeInstance(
        "dst",
        1,
        inputs=["u"],
        outputs={"v": lambda t, u: u["u"] + 1},
        calls=calls,
        guid=guids[1],
        fail_at=fail_at,
    )
    return s, [src, dst], calls


@pytest.fixture
def runs(monkeypatch):
    """``go(s, insts, **run_kw)``: :func:`execution.run` over these instances (validation
    returns a model per instance; the instances are given, not unzipped); the Python loop
    runs (the fakes are not FMI 2.0 Instances)."""
    monkeypatch.delenv("COSIM_LOOP", raising=False)

    def go(s, insts, **kw):
        models = {n: f"md-{n}" for n in s.fmus}

        def instances(sc, given, workdir):
            # the validated scenario's models and the folder asked for
            assert sc is s and given == models and workdir == kw.get("workdir")
            return list(insts)

        monkeypatch.setattr(execution, "validate", lambda sc: models)
        monkeypatch.setattr(execution, "_instances", instances)
        return execution.run(s, **kw)

    return go


# -- RunResult ---------------------------------------------------------------------------------


def result(**kw) -> execution.RunResult:
    d = dict(
        status=OK,
        message="",
        failed_instance=None,
        start_time=0.0,
        stop_time=1.0,
        steps=4,
        wall_time_s=0.5,
        names=["a.x", "b.y"],
        time=np.array([0.0, 0.5, 1.0]),
        values=np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]),
    )
    d.update(kw)
    return execution.RunResult(**d)


def test_result_ok_and_columns_by_name():
    r = result()
    assert r.ok is True
    assert result(status=DIVERGED).ok is False
    assert r["time"] is r.time
    assert r["b.y"].tolist() == [2.0, 4.0, 6.0]
    assert r["a.x"].tolist() == [1.0, 3.0, 5.0]
    with pytest.raises(KeyError) as e:
        r["c.z"]
    assert e.value.args == ("c.z",)
    assert e.value.__suppress_context__


def test_result_chunks_in_memory():
    """Chunks of at most ``rows`` rows, in order, all columns by default or those asked."""
    t = np.arange(5.0)
    r = result(time=t, values=np.column_stack([t * 10, t * 100]))
    chunks = list(r.chunks(rows=2))
    assert [c[0].tolist() for c in chunks] == [[0.0, 1.0], [2.0, 3.0], [4.0]]
    assert [sorted(c[1]) for c in chunks] == [["a.x", "b.y"]] * 3
    assert chunks[1][1]["b.y"].tolist() == [200.0, 300.0]
    only = list(r.chunks(["a.x"], rows=4))
    assert [c[0].tolist() for c in only] == [[0.0, 1.0, 2.0, 3.0], [4.0]]
    assert [list(c[1]) for c in only] == [["a.x"], ["a.x"]]
    assert only[1][1]["a.x"].tolist() == [40.0]
    # the default chunk is 4096 rows
    long = result(time=np.arange(4097.0), values=np.zeros((4097, 2)))
    assert [len(c[0]) for c in long.chunks()] == [4096, 1]


def test_result_chunks_of_a_streamed_run_come_from_its_file():
    """A streamed run (no rows in memory) reads its file's chunks, with the same arguments;
    a run with rows in memory ignores the file."""
    seen = []

    class Rows:
        def chunks(self, columns, rows):
            seen.append((columns, rows))
            yield "from the file"

    streamed = result(time=np.zeros(0), values=np.zeros((0, 2)), rows_file=Rows())
    assert list(streamed.chunks(["a.x"], 7)) == ["from the file"]
    assert seen == [(["a.x"], 7)]
    assert list(streamed.chunks()) == ["from the file"] and seen[1] == (None, 4096)
    in_memory = result(rows_file=Rows())
    assert len(list(in_memory.chunks())) == 1 and len(seen) == 2


def test_result_metrics():
    """The run's part of metrics.json; the coupling, loop statistics and pacing only when
    there are any."""
    r = result(algorithm="jacobi", message="m", failed_instance="b", status=ERROR)
    assert r.metrics() == {
        "status": ERROR,
        "stop_time": 1.0,
        "wall_time_s": 0.5,
        "steps": 4,
        "start_time": 0.0,
        "algorithm": "jacobi",
        "message": "m",
        "failed_instance": "b",
    }
    p = Pacing(2.0)
    stats = LoopStats(iterated=True)
    stats.add(3)
    s = SimpleNamespace(coupling=SimpleNamespace(algebraic_loops="iterate"))
    m = result(scenario=s, loop_stats=stats, pacing=p).metrics()
    assert m["coupling"] == "iterate"
    assert m["loop_iterations"] == {"points": 1, "mean": 3.0, "max": 3, "newton_points": 0}
    assert m["real_time"] == p.as_dict()
    assert m["status"] == OK


def test_result_log_lines():
    """Every instance's messages in order, or one instance's; an unknown instance has none."""
    a = [LogMessage(0.0, 0, "info", "hello"), LogMessage(1.0, 2, "error", "bad")]
    b = [LogMessage(0.5, 1, "warning", "careful")]
    r = result(messages={"a": a, "b": b})
    assert r.log_lines() == [str(m) for m in a + b]
    assert r.log_lines("b") == [str(b[0])]
    assert r.log_lines("c") == []
    assert result().log_lines() == []


# -- the checks before a run -------------------------------------------------------------------


def box_hook(box):
    def hook(t, row):
        return False

    hook.box = box
    return hook


def test_stop_condition_given_or_loaded(monkeypatch):
    """The hook given wins; else the scenario's stop_condition is loaded from its folder;
    neither: None."""
    s = SimpleNamespace(stop_condition="", record=["a.x"], base_dir=Path("/base"))
    assert execution.load_stop_condition(s) is None
    h = box_hook({"a.x": (0, 1)})
    assert execution.load_stop_condition(s, h) is h
    loaded = []
    monkeypatch.setattr(execution, "load_hook", lambda spec, base: loaded.append((spec, base)) or h)
    s.stop_condition = "stops.py:box"
    assert execution.load_stop_condition(s) is h
    assert loaded == [("stops.py:box", Path("/base"))]
    other = box_hook(None)
    assert execution.load_stop_condition(s, other) is other and len(loaded) == 1


def test_stop_condition_box_must_be_recorded(monkeypatch):
    """A box (a mapping, or a callable returning one) over variables not recorded is refused,
    naming them and the stop condition."""
    s = SimpleNamespace(stop_condition="", record=["a.x", "b.y"], base_dir=Path("."))
    ok = box_hook({"a.x": (0, 1), "b.y": (0, 1)})
    assert execution.load_stop_condition(s, ok) is ok
    callable_box = box_hook(lambda: {"b.y": (0, 1)})
    assert execution.load_stop_condition(s, callable_box) is callable_box
    with pytest.raises(ScenarioError) as e:
        execution.load_stop_condition(s, box_hook({"a.x": (0, 1), "c.z": (0, 1), "d.w": (0, 1)}))
    assert str(e.value) == (
        "simulation.stop_condition = the stop condition tests c.z, d.w, which [record] "
        "variables does not hold; allowed: record them, or no stop condition"
    )
    with pytest.raises(ScenarioError, match=r"tests c\.z, which"):
        execution.load_stop_condition(s, box_hook(lambda: ["c.z"]))
    s.stop_condition = "stops.py:box"
    monkeypatch.setattr(execution, "load_hook", lambda spec, base: box_hook(["c.z"]))
    with pytest.raises(ScenarioError) as e:
        execution.load_stop_condition(s)
    assert str(e.value).startswith("simulation.stop_condition = 'stops.py:box' tests c.z, ")


def test_hook_columns():
    """A hook's ``requires`` (names, alternatives, or a callable giving them) must each be
    recorded, else refused naming the field, the hook and the columns."""
    s = SimpleNamespace(record=["a.x", "b.y"])

    def hook(requires):
        return SimpleNamespace(requires=requires)

    execution.check_hook_columns(s, "h.py:f", object())
    execution.check_hook_columns(s, "h.py:f", hook(["a.x", ("c.z", "b.y")]))
    execution.check_hook_columns(s, "h.py:f", hook(lambda: ["b.y"]))
    with pytest.raises(ScenarioError) as e:
        execution.check_hook_columns(s, "h.py:f", hook(["a.x", ("c.z", "d.w")]))
    assert str(e.value) == (
        "postprocess.hooks: 'h.py:f' reads c.z or d.w, which [record] does not hold; "
        "allowed: record it, or leave the hook out"
    )
    with pytest.raises(ScenarioError) as e:
        execution.check_hook_columns(s, "g", hook(lambda: ["q"]), field_name="sweep.hook")
    assert str(e.value).startswith("sweep.hook: 'g' reads q, which")


@pytest.fixture
def checks(monkeypatch):
    """The coupling checks replaced by ones that log their calls; find_loops gives
    ``found`` (a list the test fills)."""
    log, found = [], []
    seen = []  # the scenario each check got

    for name in ("check_adaptive", "check_rollback", "check_waveform"):
        monkeypatch.setattr(
            execution, name, lambda s, name=name: seen.append(s) or log.append(name)
        )
    monkeypatch.setattr(
        execution, "find_loops", lambda s: seen.append(s) or log.append("find_loops") or found
    )
    monkeypatch.setattr(
        execution,
        "check_iterable",
        lambda s, loops: seen.append(s) or log.append(("check_iterable", loops)),
    )
    yield log, found
    assert all(x is seen[0] for x in seen)  # every check of a plan: its scenario
    assert all(hasattr(x, "coupling") for x in seen)


def test_run_plan_of_a_plain_run(checks):
    log, _ = checks
    s = SimpleNamespace(coupling=coupling())
    plan = execution.run_plan(s)
    assert log == ["check_adaptive", "check_rollback", "check_waveform"]
    assert plan == RunPlan(scenario=s)
    assert plan.plain and execution.new_stats(plan) is None
    assert execution.run_plan(s, 2.0).real_time == 2.0


def test_run_plan_iterates_the_loops_found(checks):
    """Loops are looked for only with algebraic_loops = "iterate", checked only when found."""
    log, found = checks
    s = SimpleNamespace(coupling=coupling(iterate=True))
    assert execution.run_plan(s).loops == ()
    assert log == ["check_adaptive", "check_rollback", "check_waveform", "find_loops"]
    log.clear()
    found += ["L1", "L2"]
    plan = execution.run_plan(s)
    assert log[-1] == ("check_iterable", ["L1", "L2"])
    assert plan.loops == ("L1", "L2") and not plan.rollback and not plan.waveform
    stats = execution.new_stats(plan)
    assert stats == LoopStats(iterated=True)
    assert stats.rollback is None and stats.waveform is None and stats.adaptive is None


def test_run_plan_rollback_and_waveform(checks):
    log, _ = checks
    s = SimpleNamespace(coupling=coupling(on_discard="retry", waveform=True))
    plan = execution.run_plan(s)
    assert (plan.rollback, plan.waveform, plan.adaptive, plan.loops) == (True, True, False, ())
    stats = execution.new_stats(plan)
    assert stats.iterated is False and stats.adaptive is None
    assert isinstance(stats.rollback, RollbackStats)
    assert isinstance(stats.waveform, WaveformStats)
    only = execution.new_stats(RunPlan(scenario=s, waveform=True))
    assert only.rollback is None and isinstance(only.waveform, WaveformStats)
    only = execution.new_stats(RunPlan(scenario=s, rollback=True))
    assert only.waveform is None and isinstance(only.rollback, RollbackStats)
    s.coupling.on_discard = "stop"
    assert execution.run_plan(s).rollback is False


def test_run_plan_adaptive_takes_over(checks):
    """The adaptive step handles discards, loops and waveforms itself: no rollback check, and
    the plan asks for none of them."""
    log, found = checks
    found.append("L1")
    s = SimpleNamespace(coupling=coupling(adaptive=True, on_discard="retry", iterate=True))
    plan = execution.run_plan(s)
    assert "check_rollback" not in log and log[0] == "check_adaptive"
    assert (plan.adaptive, plan.loops, plan.rollback, plan.waveform) == (True, (), False, False)
    s.coupling.waveform = True
    assert execution.run_plan(s).waveform is False
    stats = execution.new_stats(plan)
    assert isinstance(stats.adaptive, AdaptiveStats)
    assert stats.rollback is None and stats.waveform is None and not stats.iterated


@pytest.mark.parametrize("factor", [0, -1.0, math.nan, math.inf])
def test_check_run_refuses_a_bad_real_time_factor(monkeypatch, checks, factor):
    monkeypatch.setattr(execution, "validate", lambda s: {})
    s = SimpleNamespace(coupling=coupling(), stop_condition="", record=[])
    with pytest.raises(ScenarioError) as e:
        execution.check_run(s, factor)
    assert str(e.value) == f"real time factor {factor!r}: must be positive and finite"


def test_check_run(monkeypatch, checks):
    """The models validated, the plan (a real-time factor made a float), the stop condition;
    the adaptive step cannot be paced."""
    validated = []
    monkeypatch.setattr(execution, "validate", lambda sc: validated.append(sc) or {"a": "md"})
    s = SimpleNamespace(coupling=coupling(), stop_condition="", record=["a.x"])
    h = box_hook({"a.x": (0, 1)})
    models, plan, hook = execution.check_run(s, 3, h)
    assert models == {"a": "md"} and hook is h and validated == [s]
    assert plan.real_time == 3.0 and type(plan.real_time) is float
    models, plan, hook = execution.check_run(s)
    assert plan.real_time is None and hook is None
    s.coupling.adaptive = True
    assert execution.check_run(s)[1].adaptive
    with pytest.raises(ScenarioError) as e:
        execution.check_run(s, 1.0)
    assert str(e.value) == (
        'real-time pacing paces base steps; coupling.step_control = "adaptive" cannot be '
        'paced (allowed with --real-time: step_control = "fixed")'
    )


# -- a run over fake instances -----------------------------------------------------------------


def test_a_run_drives_the_life_cycle_and_records(runs):
    """Instantiate all, then parameters, inputs and the experiment per instance, then
    initialization mode for all; initial outputs passed on; steps; close in reverse order.
    The rows: y = 2 t, v = 2 t + 1 at t = 0, 0.25, ..., 1."""
    s, insts, calls = clock_system(tolerance=1e-6)
    s.fmus["dst"].inputs = {"u": 7.0}
    r = runs(s, insts)
    assert (r.status, r.message, r.failed_instance, r.initialized) == (OK, "", None, True)
    assert r.ok and r.steps == 4 and r.stop_time == 1.0 and r.start_time == 0.0
    assert r.names == ["src.y", "dst.v"] and r.algorithm == "gauss-seidel" and r.scenario is s
    assert r.time.tolist() == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert r["src.y"].tolist() == [2 * t for t in r.time]
    assert r["dst.v"].tolist() == [2 * t + 1 for t in r.time]
    assert r.loop_stats is None and r.pacing is None and r.write_error is None
    assert r.rows_written is None
    assert r.engine == {
        "loop": "python",
        "loop_why": "an FMU is FMI 3.0: the C loop calls FMI 2.0 FMUs",
    }
    assert r.messages == {"src": [], "dst": []}
    assert r.wall_time_s >= 0
    lifecycle = [c for c in calls if c[1] != "set_values" or c[2]]
    assert lifecycle == [
        ("src", "instantiate"),
        ("dst", "instantiate"),
        ("src", "set_values", {"k": 2.0}),
        ("src", "setup_experiment", 1e-6, 0.0, 1.0),
        ("dst", "set_values", {"u": 7.0}),
        ("dst", "setup_experiment", 1e-6, 0.0, 1.0),
        ("src", "enter"),
        ("dst", "enter"),
        ("src", "exit"),
        ("dst", "exit"),
        ("dst", "close"),
        ("src", "close"),
    ]
    assert [(t, h) for t, h, _ in insts[1].steps] == [(0.25 * n, 0.25) for n in range(4)]


def test_a_run_reports_progress_and_the_stop_time(runs):
    s, insts, _ = clock_system(n_steps=6, start_time=1.0)
    reports = []
    r = runs(s, insts, progress=lambda *a: reports.append(a), progress_every=4)
    assert reports == [(1.0, 1.0, 2.5), (2.0, 1.0, 2.5), (2.5, 1.0, 2.5)]
    assert r.stop_time == 2.5 and r.start_time == 1.0 and r.steps == 6


def test_initialize_only_stops_before_a_step(runs):
    s, insts, calls = clock_system(start_time=0.5)
    r = runs(s, insts, initialize_only=True)
    assert r.ok and r.initialized and r.steps == 0 and r.stop_time == 0.5
    assert insts[0].steps == [] and insts[1].steps == [] and len(r.time) == 0
    assert ("dst", "exit") in calls and calls[-2:] == [("dst", "close"), ("src", "close")]
    assert r.engine == {}


def test_a_failed_step_reports_the_instance_its_messages_and_the_rows(runs):
    """fmi2DoStep of dst fails at t = 0.5: an error at dst, the time reached 0.5, the rows up
    to it, its last three warnings or worse appended to the message; the instance marked
    failed (not unusable: the status is not fmi2Fatal); every instance closed."""
    s, insts, calls = clock_system(fail_at=0.5)
    dst = insts[1]
    dst.messages = [
        LogMessage(0.0, FMI2_WARNING, "log", "w1"),
        LogMessage(0.0, 0, "log", "fine"),
        LogMessage(0.1, FMI2_ERROR, "log", "e2"),
        LogMessage(0.2, FMI2_WARNING, "log", "w3"),
        LogMessage(0.3, FMI2_ERROR, "log", "e4"),
    ]
    r = runs(s, insts)
    assert (r.status, r.failed_instance, r.steps, r.stop_time) == (ERROR, "dst", 2, 0.5)
    assert r.message == "fmi2DoStep(t=0.5, h=0.25) returned Error; FMU said: e2 | w3 | e4"
    assert r.time.tolist() == [0.0, 0.25, 0.5] and r.initialized
    assert r["dst.v"].tolist() == [1.0, 1.5, 2.0]
    assert ("dst", "mark_failed", FMI2_ERROR) in calls
    assert not any(c[1] == "mark_unusable" for c in calls)
    assert calls[-2:] == [("dst", "close"), ("src", "close")]
    assert len(r.messages["dst"]) == 5


def test_a_failure_without_messages_keeps_its_own(runs):
    s, insts, _ = clock_system(fail_at=0.25)
    insts[1].messages = [LogMessage(0.0, 0, "log", "fine")]
    r = runs(s, insts)
    assert r.message == "fmi2DoStep(t=0.25, h=0.25) returned Error"


def test_the_stop_condition_classifies_an_instances_failure(runs):
    """A stop condition that says an FMU's error message means divergence makes the run
    "diverged" (cosim.algorithm.outcomes)."""
    s, insts, _ = clock_system(fail_at=0.25)
    s.record = ["src.y"]
    hook = box_hook({"src.y": (-1e9, 1e9)})
    hook.failure_status = lambda message: DIVERGED if "returned Error" in message else None
    r = runs(s, insts, stop_condition=hook)
    assert r.status == DIVERGED and r.failed_instance == "dst"


def test_a_fatal_status_makes_every_instance_of_that_fmu_unusable(runs, monkeypatch):
    s, insts, calls = clock_system(guids=("same", "same"))
    third = LifeInstance("x", 2, calls=calls, guid="other")
    real = execution._mark_failed

    def stopping(*a, **kw):
        raise Stop(ERROR, 0, "boom", FMI2_FATAL, steps=1, time=0.25, rows=2)

    step_calls = []
    monkeypatch.setattr(execution, "_initialize_and_step", stopping)
    monkeypatch.setattr(execution, "_mark_failed", lambda *a: step_calls.append(a) or real(*a))
    r = runs(s, [*insts, third])
    assert (r.status, r.failed_instance, r.steps, r.stop_time) == (ERROR, "src", 1, 0.25)
    assert r.message == "boom"
    assert ("src", "mark_failed", FMI2_FATAL) in calls
    assert [c[0] for c in calls if c[1] == "mark_unusable"] == ["src", "dst"]
    assert step_calls[0][1:] == (0, FMI2_FATAL)


def test_a_stop_without_an_instance_or_time(runs, monkeypatch):
    """A stop of the master's own (no instance) marks none failed; one before the first
    step (no time) leaves the run uninitialized at its start time."""
    s, insts, calls = clock_system(start_time=2.0)

    def stopping(*a, **kw):
        raise Stop(DIVERGED, None, "master stop", steps=0, time=None, rows=0)

    monkeypatch.setattr(execution, "_initialize_and_step", stopping)
    r = runs(s, insts)
    assert (r.status, r.failed_instance, r.initialized) == (DIVERGED, None, False)
    assert r.stop_time == 2.0 and r.message == "master stop"
    assert not any(c[1] == "mark_failed" for c in calls)


def test_an_instantiation_that_raises_is_an_error_of_that_instance(runs):
    s, insts, calls = clock_system()
    insts[1].instantiate_error = OSError("no binary")
    r = runs(s, insts)
    assert (r.status, r.failed_instance, r.initialized, r.steps) == (ERROR, "dst", False, 0)
    assert r.message == "fmi2Instantiate failed: no binary"
    assert ("dst", "mark_failed", FMI2_ERROR) in calls
    assert ("src", "enter") not in calls
    insts = clock_system()[1]
    insts[0].instantiate_error = Stop(DIVERGED, 0, "its own stop")
    r = runs(s, insts)
    assert (r.status, r.message, r.failed_instance) == (DIVERGED, "its own stop", "src")


class Clock:
    """The wall clock of a paced run: ``tick`` seconds pass at every reading (and sleeping
    moves it by the time slept)."""

    def __init__(self, tick):
        self.now, self.tick = 50.0, tick

    def perf_counter(self):
        self.now += self.tick
        return self.now

    def sleep(self, dt):
        self.now += dt


def paced_clock(monkeypatch, tick):
    from cosim.algorithm import pacing

    c = Clock(tick)
    monkeypatch.setattr(pacing.time, "perf_counter", c.perf_counter)
    monkeypatch.setattr(pacing.time, "sleep", c.sleep)
    return c


def test_a_paced_run_that_cannot_keep_up_says_so(runs, monkeypatch):
    """Real time x2 (a base step of 0.25 s in 0.125 s) with a clock that moves 1 s per
    reading: the run lags, and the pacing's words are added to its message, after a
    failure's."""
    paced_clock(monkeypatch, 1.0)
    s, insts, _ = clock_system()
    r = runs(s, insts, real_time=2)
    assert r.pacing is not None and r.pacing.factor == 2.0
    assert not r.pacing.kept_up and r.ok
    assert r.message == r.pacing.message()
    assert r.message.startswith("real time x2: could not keep up (lag max ")
    assert r.metrics()["real_time"] == r.pacing.as_dict()
    s, insts, _ = clock_system(fail_at=0.25)
    r = runs(s, insts, real_time=2)
    assert r.message.startswith("fmi2DoStep(t=0.25, h=0.25) returned Error; real time x2: ")


def test_a_paced_run_that_keeps_up_adds_nothing(runs, monkeypatch):
    """A clock that moves only when slept on: every step waits for the wall clock, the run
    keeps up and says nothing of it."""
    c = paced_clock(monkeypatch, 0.0)
    s, insts, _ = clock_system()
    r = runs(s, insts, real_time=2)
    assert r.pacing.kept_up and r.message == "" and r.ok
    assert r.pacing.slept_s == pytest.approx(0.5) and c.now == pytest.approx(50.5)
    # the run's wall time is read on the same clock: from before the first load to the end
    assert r.wall_time_s == pytest.approx(0.5)


def test_a_streamed_run_hands_its_rows_to_the_sinks(runs):
    rows = []

    class Sink:
        def write(self, times, values):
            rows.extend(zip(times.tolist(), values.tolist()))

        def close(self):
            pass

    s, insts, _ = clock_system()
    r = runs(s, insts, sinks=[Sink()])
    assert r.ok and r.rows_written == 5 and len(r.time) == 0
    assert rows[-1] == (1.0, [2.0, 3.0])


def test_a_streamed_run_that_cannot_write_keeps_the_error(runs):
    """A sink that fails stops the run as an error at that record point; the result holds
    the WriteError."""
    from cosim.observer.results import WriteError

    error = WriteError("out/results.csv", OSError(28, "No space left on device"))

    class Full:
        chunk_rows = 2

        def write(self, times, values):
            raise error

        def close(self):
            pass

    s, insts, _ = clock_system()
    r = runs(s, insts, sinks=[Full()])
    assert r.status == ERROR and r.write_error is error
    assert r.message == "stopped: cannot write out/results.csv: No space left on device"
    assert r.failed_instance is None and r.rows_written == 0


def test_the_stop_condition_is_asked_at_every_record_point(runs):
    """A stop condition without a box, in memory or streamed: asked about every row, the run
    stops diverged at the first it answers, that row kept."""

    def stop(t, row):
        return "v too high" if row["dst.v"] > 1.9 else None

    for sinks in (None, [SimpleNamespace(write=lambda t, v: None, close=lambda: None)]):
        s, insts, _ = clock_system()
        r = runs(s, insts, stop_condition=stop, sinks=sinks)
        assert (r.status, r.message, r.failed_instance) == (DIVERGED, "v too high at t = 0.5", None)
        assert (r.steps, r.stop_time, r.initialized) == (2, 0.5, True)


def test_a_failure_before_the_instances_exist(runs, monkeypatch):
    """An FMU that cannot be extracted: its ScenarioError leaves run() as it is."""
    s, insts, _ = clock_system()

    def bad(*a):
        raise ScenarioError("fmus.src.path: cannot extract src.fmu: not a zip")

    monkeypatch.setattr(execution, "validate", lambda sc: {})
    monkeypatch.setattr(execution, "_instances", bad)
    with pytest.raises(ScenarioError, match="^fmus.src.path: cannot extract"):
        execution.run(s)


def test_the_run_hands_the_algorithm_its_plan_statistics_and_data_paths(runs, monkeypatch, checks):
    """A plan that keeps statistics (rollback): the Python loop is set up with the very
    statistics the result reports, and initialized with the run's data paths, schedule and
    recorder (the stepping here the plain fixed step: the fakes keep no FMU state)."""
    from cosim.algorithm import python_loop
    from cosim.algorithm.fixed_step import ALGORITHMS, stepper

    got = {}

    def make_stepper(plan, conns, sched, stats):
        got.update(plan=plan, stats=stats)
        return stepper(ALGORITHMS[plan.scenario.algorithm](conns), sched, conns)

    original = PythonLoop.initialize

    def initialize(self, conns, sched, recorder):
        got.update(conns=conns, sched=sched, recorder=recorder)
        original(self, conns, sched, recorder)

    monkeypatch.setattr(python_loop, "make_stepper", make_stepper)
    monkeypatch.setattr(PythonLoop, "initialize", initialize)
    s, insts, _ = clock_system()
    s.coupling.on_discard = "retry"
    r = runs(s, insts, workdir="w")
    assert r.ok and r["dst.v"].tolist() == [2 * t + 1 for t in r.time]
    assert got["plan"].rollback and got["plan"].scenario is s
    assert got["stats"] is r.loop_stats and isinstance(r.loop_stats.rollback, RollbackStats)
    assert "step_rejection" in r.metrics()
    assert got["conns"].insts == insts and got["sched"].n_steps == 4
    assert got["recorder"].names == ["src.y", "dst.v"] and got["recorder"].rows == 5
    assert r.engine["loop_why"].startswith("the run iterates loops, rolls back")


def test_the_c_loop_when_it_takes_the_plan(runs, monkeypatch):
    """The C loop's plan is asked with the run's data paths, schedule and recorder; the C
    loop then runs (here a stand-in that drives the time loop) and the result says so."""
    asked, ran = [], []
    monkeypatch.setattr(native, "plan", lambda *a: asked.append(a) or "the C plan")

    def c_run(np_, control):
        ran.append(np_)
        return control.base_steps(lambda n, t, due: None)

    monkeypatch.setattr(native, "run", c_run)
    s, insts, _ = clock_system()
    r = runs(s, insts)
    assert r.ok and r.engine == {"loop": "c"} and ran == ["the C plan"] and r.steps == 4
    ((plan, conns, sched, recorder),) = asked
    assert plan.plain and plan.scenario is s and conns.insts == insts
    assert sched.n_steps == 4 and sched.n_rows == 5 and recorder.names == s.record


def test_why_not_the_c_loop_is_asked_of_the_runs_tables(runs, monkeypatch):
    asked = []
    monkeypatch.setattr(native, "refusal", lambda *a: asked.append(a) or "a reason")
    s, insts, _ = clock_system()
    r = runs(s, insts)
    assert r.engine == {"loop": "python", "loop_why": "a reason"}
    for plan, conns, recorder in asked:
        assert plan.scenario is s and conns.insts == insts and recorder.names == s.record


def test_instances_unzip_each_fmu_once(monkeypatch):
    """One instance per scenario instance with its index; an FMU file shared by two is
    unzipped once; a file that cannot be unzipped is refused naming the instance."""
    unzipped, made = [], []
    monkeypatch.setattr(
        execution, "unzip_fmu", lambda path, workdir: unzipped.append((path, workdir)) or "dir"
    )

    def instance_class(md):
        return lambda *a: made.append((md, *a)) or a

    monkeypatch.setattr(execution, "instance_class", instance_class)
    fmus = {n: SimpleNamespace(path=Path(p)) for n, p in (("a", "x.fmu"), ("b", "x.fmu"))}
    fmus["c"] = SimpleNamespace(path=Path("y.fmu"))
    s = SimpleNamespace(fmus=fmus)
    models = {"a": "ma", "b": "mb", "c": "mc"}
    insts = execution._instances(s, models, "/w")
    assert unzipped == [(Path("x.fmu").resolve(), "/w"), (Path("y.fmu").resolve(), "/w")]
    assert made == [
        ("ma", "a", "ma", "dir", 0),
        ("mb", "b", "mb", "dir", 1),
        ("mc", "c", "mc", "dir", 2),
    ]
    assert len(insts) == 3

    def bad(path, workdir):
        raise ValueError("not a zip")

    monkeypatch.setattr(execution, "unzip_fmu", bad)
    with pytest.raises(ScenarioError) as e:
        execution._instances(s, models, None)
    assert str(e.value) == f"fmus.a.path: cannot extract {Path('x.fmu').resolve()}: not a zip"
    assert e.value.__suppress_context__


def test_choose_the_algorithm(monkeypatch):
    """The adaptive step when the plan adapts; else the C loop when it takes the plan (with
    that plan), else the Python loop."""
    given = []
    monkeypatch.setattr(native, "plan", lambda *a: given.append(a) or None)
    assert isinstance(execution.choose(RunPlan(None, adaptive=True), 1, 2, 3), AdaptiveLoop)
    assert given == []
    plan = RunPlan(None)
    assert type(execution.choose(plan, 1, 2, 3)) is PythonLoop
    assert given == [(plan, 1, 2, 3)]
    monkeypatch.setattr(native, "plan", lambda *a: "the C plan")
    loop = execution.choose(plan, 1, 2, 3)
    assert isinstance(loop, native.NativeLoop) and loop.native_plan == "the C plan"


def test_describe_loop(monkeypatch):
    monkeypatch.setattr(native, "refusal", lambda plan, conns, rec: f"why {conns} {rec}")
    engine: dict = {}
    execution._describe_loop(engine, native.NativeLoop(None), RunPlan(None), "c", "r")
    assert engine == {"loop": "c"}
    engine = {}
    execution._describe_loop(engine, PythonLoop(), RunPlan(None), "c", "r")
    assert engine == {"loop": "python", "loop_why": "why c r"}
    engine = {}
    execution._describe_loop(engine, AdaptiveLoop(), RunPlan(None, adaptive=True), "c", "r")
    assert engine == {"loop": "python", "loop_why": "the adaptive step runs in Python"}
