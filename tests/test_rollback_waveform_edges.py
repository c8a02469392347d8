"""Step rejection and waveform iteration at their edges: warnings are no failures; every
fmi2DoStep tells the FMU the master may set an earlier state again
(noSetFMUStatePriorToCurrentPoint = fmi2False) and passes its own component; a sub-step
checks its inputs for NaN/inf like a base step; a system without connections converges at
once; the refusal of step rejection names every reason (found lacking by mutation testing,
docs/mutation.md)."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import pytest

from cosim.algorithm.rollback import check_rollback
from cosim.fmi.status import DIVERGED, FMI2_WARNING, Stop
from cosim.scenario import ScenarioError
from tests import test_rollback_mutants as rb, test_waveform_mutants as wf


class Strict(rb.StatefulInstance):
    """Checks that each fmi2DoStep is passed its own component and logs its
    noSetFMUStatePriorToCurrentPoint in ``flags`` as ``(t, h, flag)``; ``status``: what a
    step that is taken returns."""

    status = 0

    def raw(self, fname):
        inner = super().raw(fname)
        self.flags: list = []

        def dostep(comp, t, h, no_set_prior):
            assert comp is self.component, "fmi2DoStep passed another component"
            self.flags.append((t, h, no_set_prior))
            st = inner(comp, t, h, no_set_prior)
            return self.status if st == 0 else st

        return dostep


@pytest.fixture
def strict(monkeypatch):
    monkeypatch.setattr(rb, "StatefulInstance", Strict)
    monkeypatch.setattr(wf, "StatefulInstance", Strict)


def fmi2false(flags):
    return all(type(f) is int and f == 0 for _, _, f in flags)


def test_rollback_substeps_pass_the_component_and_fmi2false(strict):
    s, sched, src, dst, stats, step = rb.system(discard=lambda t, h: h > 0.2)
    rb.run(s, sched, step)
    assert stats.substeps == 8 and len(dst.steps) == 8
    for inst in (src, dst):
        sub = [f for f in inst.flags if f[1] == 0.125]
        assert len(sub) == 8 and fmi2false(sub), sub


def test_waveform_steps_pass_the_component_and_fmi2false(strict):
    src, dst, (s, sched, stats, step) = wf.chain()
    wf.run(s, sched, step)
    assert stats.steps == 4
    assert len(dst.flags) == 8 and fmi2false(src.flags) and fmi2false(dst.flags)


def test_warnings_from_the_state_calls_and_the_sub_steps_are_no_failure(strict):
    s, sched, src, dst, stats, step = rb.system(discard=lambda t, h: h > 0.2)
    for inst in (src, dst):
        inst.get_status = inst.set_status = inst.status = FMI2_WARNING
    rb.run(s, sched, step)
    assert stats.as_dict() == {"rejected_steps": 4, "substeps": 8, "min_step": 0.125}
    src, dst, (s, sched, stats, step) = wf.chain()
    for inst in (src, dst):
        inst.get_status = inst.set_status = inst.status = FMI2_WARNING
    wf.run(s, sched, step)
    assert stats.as_dict() == {"mean": 2.0, "max": 2, "steps": 4}


def test_a_sub_step_stops_on_a_non_finite_input_naming_the_source():
    # Jacobi: the nominal step reads the source's value at 0 s; dst discards it; the second
    # sub-step (from 0.125 s) reads the source's inf
    s, sched, src, dst, stats, step = rb.system(discard=lambda t, h: h > 0.2, algorithm="jacobi")
    src._functions["y"] = lambda t, u: math.inf if t >= 0.125 else t
    with pytest.raises(Stop) as e:
        rb.run(s, sched, step)
    assert (e.value.status, e.value.instance) == (DIVERGED, 0)
    assert e.value.message == "non-finite value: src.y = inf (into dst.u)"
    assert [(t, h) for t, h, _ in dst.steps] == [(0.0, 0.125)]


def test_waveform_without_connections_converges_at_once():
    a = rb.StatefulInstance("a", 0, outputs={"y": lambda t, u: t})
    b = rb.StatefulInstance("b", 1, outputs={"y": lambda t, u: 2 * t})
    s, sched, stats, step = wf.system([a, b], [], tolerance=0.0)
    wf.run(s, sched, step)
    assert stats.as_dict() == {"mean": 1.0, "max": 1, "steps": 4}
    assert a.restored == 0 and len(a.steps) == len(b.steps) == 4


def test_step_rejection_is_refused_naming_every_reason():
    names = ("a", "b")
    s = SimpleNamespace(
        coupling=SimpleNamespace(on_discard="retry", iterate=True),
        fmus={n: SimpleNamespace(path=Path(f"{n}.fmu")) for n in names},
        _models={
            "a": SimpleNamespace(coSimulation=SimpleNamespace()),  # says nothing: cannot
            "b": SimpleNamespace(coSimulation=SimpleNamespace(canGetAndSetFMUstate=False)),
        },
        steps_multiple={"a": 2, "b": 3}.__getitem__,
    )
    with pytest.raises(ScenarioError) as e:
        check_rollback(s)
    assert str(e.value) == (
        'coupling.on_discard = "retry" rolls every FMU back with fmi2SetFMUstate; these '
        "cannot get and set their state (canGetAndSetFMUstate): a (a.fmu), b (b.fmu); "
        'coupling.on_discard = "retry" needs every instance to step at the base step; these '
        'do not: a, b; coupling.on_discard = "retry" cannot be combined with '
        'algebraic_loops = "iterate" yet'
    )
    s.coupling.on_discard = "stop"
    check_rollback(s)  # not asked for: nothing is checked
