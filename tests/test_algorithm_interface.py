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
    from cosim.algorithm.python_loop import PythonLoop
    from cosim.algorithm.native import NativeLoop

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
    for option in ({"rollback": True}, {"waveform": True}, {"adaptive": True},
                   {"real_time": 1.0}, {"loops": (object(),)}):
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
            targets = node.targets if isinstance(node, ast.Assign) else \
                [node.target] if isinstance(node, (ast.AugAssign, ast.AnnAssign)) else []
            for t in targets:
                if isinstance(t, ast.Attribute) and t.attr == "state" and not (
                        isinstance(t.value, ast.Name) and t.value.id == "self"):
                    offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert offenders == []
