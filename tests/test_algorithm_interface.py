"""The algorithm interface (cosim/algorithm/algorithm.py): every loop of a run implements it,
the run plan (not the statistics) says which one runs, the execution owns signals, progress,
stops and pacing in one place, and only the instance changes its own FMI state."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ALGORITHM = ROOT / "cosim" / "algorithm"


def _tree(path: Path) -> ast.AST:
    return ast.parse(path.read_text(encoding="utf-8"), str(path))


def test_every_loop_implements_the_interface():
    """The four loops of a run (Python base steps with its coupling options, the C loop, the
    adaptive step) are implementations of one Algorithm with setup, initialize, run."""
    from cosim.algorithm.adaptive import AdaptiveLoop
    from cosim.algorithm.algorithm import Algorithm
    from cosim.algorithm.native import NativeLoop
    from cosim.algorithm.python_loop import PythonLoop

    for cls in (PythonLoop, NativeLoop, AdaptiveLoop):
        assert issubclass(cls, Algorithm), cls
        for method in ("setup", "initialize", "run", "do_step"):
            assert callable(getattr(cls, method)), (cls, method)


def test_the_plan_is_not_the_statistics():
    """What runs is said by the plan's own fields; the statistics hold no pacing."""
    from cosim.algorithm.algorithm import RunPlan
    from cosim.algorithm.loops import LoopStats

    fields = set(RunPlan.__dataclass_fields__)
    assert {"scenario", "loops", "rollback", "waveform", "adaptive", "real_time"} <= fields
    assert "pacing" not in LoopStats.__dataclass_fields__
    assert RunPlan(scenario=None).plain
    for option in (
        {"rollback": True},
        {"waveform": True},
        {"adaptive": True},
        {"real_time": 1.0},
        {"loops": (object(),)},
    ):
        assert not RunPlan(scenario=None, **option).plain, option


@pytest.mark.parametrize("name", ["STATE", "signal_name", "INTERRUPTED"])
def test_signals_are_handled_in_one_place(name):
    """Of the run's modules only algorithm.py (RunControl) reads the signal state and words
    the stop: the loops ask it."""
    users = []
    for path in sorted(ALGORITHM.glob("*.py")):
        if path.name in ("algorithm.py", "signals.py"):
            continue
        for node in ast.walk(_tree(path)):
            if isinstance(node, ast.ImportFrom) and node.module == "signals":
                if any(name in (a.name, a.asname or "") for a in node.names):
                    users.append(path.name)
    assert users == []


def test_only_the_instance_sets_its_state():
    """No module of the master assigns ``<instance>.state``: the Instance's methods do (the
    FMI state machine stays in cosim/fmi/instance*.py)."""
    offenders = []
    for path in sorted((ROOT / "cosim").rglob("*.py")):
        if path.parent.name == "fmi" and path.name.startswith("instance"):
            continue
        for node in ast.walk(_tree(path)):
            targets = (
                node.targets
                if isinstance(node, ast.Assign)
                else [node.target]
                if isinstance(node, (ast.AugAssign, ast.AnnAssign))
                else []
            )
            for t in targets:
                if (
                    isinstance(t, ast.Attribute)
                    and t.attr == "state"
                    and not (isinstance(t.value, ast.Name) and t.value.id == "self")
                ):
                    offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert offenders == []


class _Recorder:
    """The recorder's part the time loop uses: counts the rows, keeps their times."""

    def __init__(self):
        self.rows, self.times = 0, []

    def sample(self, which):
        pass

    def record(self, t):
        self.rows += 1
        self.times.append(t)


def _control(n_steps=4, progress=None, progress_every=None):
    """A RunControl over a one-instance schedule recording every base step of 0.5 s."""
    from types import SimpleNamespace

    from cosim.algorithm.algorithm import RunControl

    s = SimpleNamespace(start_time=1.0, stop_time=1.0 + 0.5 * n_steps, base_step=0.5)
    sched = SimpleNamespace(n_steps=n_steps, period=1, phases=[((0,), (0,), True)], order=(0,))
    return RunControl(s, sched, _Recorder(), progress, progress_every)


def test_the_time_loop_steps_records_and_reports_progress():
    """RunControl.base_steps: a row per record point and one at the stop time, the due
    instances stepped at each base step from its communication point, progress at the
    steps due and at the end."""
    seen, reports = [], []
    control = _control(progress=lambda t, t0, t1: reports.append((t, t0, t1)), progress_every=2)
    assert control.base_steps(lambda n, t, due: seen.append((n, t, due))) == 4
    assert seen == [(0, 1.0, (0,)), (1, 1.5, (0,)), (2, 2.0, (0,)), (3, 2.5, (0,))]
    assert control.recorder.times == [1.0, 1.5, 2.0, 2.5, 3.0]
    assert reports == [(1.0, 1.0, 3.0), (2.0, 1.0, 3.0), (3.0, 1.0, 3.0)]


def test_a_signal_stops_the_time_loop_where_it_is(monkeypatch):
    """A SIGTERM during base step 1 stops the loop at the next communication point with its
    row kept, and says which signal and where (the same for every algorithm)."""
    import signal

    from cosim.algorithm.signals import INTERRUPTED, STATE
    from cosim.fmi.status import Stop

    monkeypatch.setattr(STATE, "signum", 0)

    def step(n, t, due):
        if n == 1:
            STATE.signum = signal.SIGTERM

    control = _control()
    with pytest.raises(Stop) as e:
        control.base_steps(step)
    stop = e.value
    assert (stop.status, stop.steps, stop.time, stop.rows) == (INTERRUPTED, 2, 2.0, 3)
    assert stop.message == "interrupted by SIGTERM at t = 2.0"


def test_a_failure_in_a_step_says_where_the_loop_stopped():
    """A Stop raised by an algorithm's step leaves with the base steps done, the time of the
    communication point and the rows recorded (the bad row kept when the stop asks it)."""
    from cosim.fmi.status import ERROR, Stop

    def step(n, t, due):
        if n == 2:
            raise Stop(ERROR, 0, "fmi2DoStep failed", keep_row=True)

    control = _control()
    with pytest.raises(Stop) as e:
        control.base_steps(step)
    assert (e.value.steps, e.value.time, e.value.rows) == (2, 2.0, 3 + 1)
