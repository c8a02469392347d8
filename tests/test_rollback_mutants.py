"""Step rejection (cosim.algorithm.rollback) over fake instances that can save and restore
their state, against docs/master.md: on an fmi2Discard every instance goes back to the
communication point, the step is halved and the interval covered in sub-steps, each halved
again on a new discard, down to ``coupling.min_step``; below it the run stops as diverged
naming the time; any other failure passes through untouched (found lacking by mutation
testing, docs/mutation.md)."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from cosim.algorithm.connections import Connections
from cosim.algorithm.fixed_step import ALGORITHMS, stepper
from cosim.algorithm.rollback import RollbackStats, with_rollback
from cosim.algorithm.schedule import schedule
from cosim.fmi.status import DIVERGED, ERROR, FMI2_DISCARD, FMI2_ERROR, Stop
from cosim.scenario import Connection
from tests.fake_instance import FakeInstance, FakeScenario

OK = 0


class StatefulInstance(FakeInstance):
    """A fake instance that saves its values in numbered states (fmi2GetFMUstate /
    fmi2SetFMUstate), answers a step with ``discard(t, h)`` -> fmi2Discard, and logs every
    state call in ``calls``."""

    def __init__(self, *args, discard=None, **kwargs):
        super().__init__(*args, **kwargs)
        self.discard = discard or (lambda t, h: False)
        self.saved: dict[int, tuple[dict, int]] = {}
        self.calls: list = []
        self.get_status = self.set_status = OK
        self.restored = 0

    def raw(self, fname):
        if fname != "fmi2DoStep":
            raise KeyError(fname)

        def dostep(comp, t, h, no_set_prior):
            if self.discard(t, h):
                self.calls.append(("discard", t, h))
                return FMI2_DISCARD
            return self.do_step(t, h)

        return dostep

    def state_functions(self):
        def get(comp, ref):
            assert comp is self.component
            handle = ref._obj  # byref(c_void_p): the master's handle, reused per instance
            if handle.value is None:
                handle.value = 1000 + len(self.saved)
            self.saved[handle.value] = (dict(self.values), len(self.steps))
            self.calls.append(("save",))
            return self.get_status

        def set_(comp, handle):
            assert comp is self.component
            values, n = self.saved[handle.value]
            self.values = dict(values)
            del self.steps[n:]  # the steps after the saved point are undone
            self.calls.append(("restore",))
            return self.set_status

        return get, set_

    def state_restored(self):
        self.restored += 1


LINK = [Connection("src", "y", "dst", "u")]


def system(discard=None, min_step=0.01, n_steps=4, algorithm="gauss-seidel", src_discard=None):
    s = FakeScenario({"src": 1, "dst": 1}, LINK, algorithm=algorithm, n_steps=n_steps)
    s.coupling = SimpleNamespace(min_step=min_step)
    src = StatefulInstance("src", 0, outputs={"y": lambda t, u: t}, discard=src_discard)
    dst = StatefulInstance(
        "dst", 1, inputs=["u"], outputs={"v": lambda t, u: u["u"]}, discard=discard
    )
    insts = [src, dst]
    sched = schedule(s, {"src": 0, "dst": 1})
    conns = Connections(s, insts)
    conns.propagate_initial([0, 1])
    alg = ALGORITHMS[s.algorithm](conns)
    stats = RollbackStats()
    step = with_rollback(stepper(alg, sched, conns), s, conns, alg, stats)
    return s, sched, src, dst, stats, step


def run(s, sched, step, upto=None):
    for n in range(sched.n_steps if upto is None else upto):
        step(n, n * s.base_step, sched.phases[n % sched.period].due)


def test_without_a_discard_the_steps_are_the_nominal_ones_saved_before_each():
    s, sched, src, dst, stats, step = system()
    run(s, sched, step)
    assert [(t, h) for t, h, _ in dst.steps] == [
        (0.0, 0.25),
        (0.25, 0.25),
        (0.5, 0.25),
        (0.75, 0.25),
    ]
    assert [u["u"] for _, _, u in dst.steps] == [0.25, 0.5, 0.75, 1.0]  # Gauss-Seidel
    assert src.calls == [("save",)] * 4 and dst.calls == [("save",)] * 4
    assert stats.as_dict() == {"rejected_steps": 0, "substeps": 0, "min_step": 0.0}
    assert RollbackStats().as_dict() == {"rejected_steps": 0, "substeps": 0, "min_step": 0.0}


def test_a_discard_halves_the_step_until_it_is_taken():
    # dst takes no step longer than 0.1 s: 0.25 -> 0.125 -> 0.0625, four sub-steps
    s, sched, src, dst, stats, step = system(discard=lambda t, h: h > 0.1)
    run(s, sched, step, upto=2)
    assert [(t, h) for t, h, _ in dst.steps] == [(0.0625 * k, 0.0625) for k in range(8)]
    assert [(t, h) for t, h, _ in src.steps] == [(0.0625 * k, 0.0625) for k in range(8)]
    # each sub-step sees the source's value at its end (Gauss-Seidel, the source first)
    assert [u["u"] for _, _, u in dst.steps] == [0.0625 * (k + 1) for k in range(8)]
    assert stats.as_dict() == {"rejected_steps": 2, "substeps": 8, "min_step": 0.0625}
    # per base step: the nominal try and two tries at 0.125 are rolled back
    assert dst.restored == src.restored == 6
    first = dst.calls[: dst.calls.index(("save",), 1) + 1]
    assert first == [("save",), ("discard", 0.0, 0.25), ("restore",), ("save",)]
    assert dst.values["v"] == 0.5 and src.values["y"] == 0.5
    # the next base step is tried at the nominal step again
    assert ("discard", 0.25, 0.25) in dst.calls


def test_only_the_discarded_span_is_covered_in_smaller_steps():
    # only steps that start at 0.25 s and last more than 0.1 s are discarded
    s, sched, src, dst, stats, step = system(discard=lambda t, h: t == 0.25 and h > 0.1)
    run(s, sched, step, upto=2)
    assert [(t, h) for t, h, _ in dst.steps] == [
        (0.0, 0.25),
        (0.25, 0.0625),
        (0.3125, 0.0625),
        (0.375, 0.125),
    ]
    assert stats.as_dict() == {"rejected_steps": 1, "substeps": 3, "min_step": 0.0625}


def test_the_smallest_step_taken_is_kept_over_the_run():
    # 0.25 s cut to 0.125 at t = 0, to 0.0625 at t = 0.25, then 0.125 again at t = 0.5
    def discard(t, h):
        return (t < 0.25 and h > 0.2) or (0.25 <= t < 0.5 and h > 0.1) or (t >= 0.5 and h > 0.2)

    s, sched, src, dst, stats, step = system(discard=discard)
    run(s, sched, step, upto=3)
    assert stats.min_step == 0.0625 and stats.rejected == 3 and stats.substeps == 2 + 4 + 2


def test_below_the_minimum_step_the_run_stops_as_diverged_naming_the_time():
    s, sched, src, dst, stats, step = system(discard=lambda t, h: t >= 0.25, min_step=0.1)
    run(s, sched, step, upto=1)
    with pytest.raises(Stop) as e:
        step(1, 0.25, sched.phases[0].due)
    stop = e.value
    assert (stop.status, stop.instance, stop.fmi_status) == (DIVERGED, 1, FMI2_DISCARD)
    assert stop.message == (
        "step rejected at t = 0.25 down to the minimum step 0.1 s (coupling.min_step): "
        "fmi2DoStep(t=0.25, h=0.125) returned Discard"
    )
    # rolled back to the communication point before stopping
    assert [t for t, _, _ in dst.steps] == [0.0] and [t for t, _, _ in src.steps] == [0.0]
    assert dst.calls[-1] == ("restore",)
    # a minimum step above half the base step: the nominal step's discard stops the run
    s, sched, src, dst, stats, step = system(discard=lambda t, h: True, min_step=0.2)
    with pytest.raises(Stop) as e:
        run(s, sched, step)
    assert e.value.message == "fmi2DoStep(t=0.0, h=0.25) returned Discard"
    assert e.value.fmi_status == FMI2_DISCARD and stats.rejected == 1
    assert dst.calls == [("save",), ("discard", 0.0, 0.25), ("restore",)]
    # exactly half the base step is allowed
    s, sched, src, dst, stats, step = system(discard=lambda t, h: h > 0.125, min_step=0.125)
    run(s, sched, step, upto=1)
    assert stats.as_dict() == {"rejected_steps": 1, "substeps": 2, "min_step": 0.125}
    s, sched, src, dst, stats, step = system(discard=lambda t, h: h > 0.0625, min_step=0.0625)
    run(s, sched, step, upto=1)
    assert stats.min_step == 0.0625


def test_a_failure_other_than_a_discarded_step_is_not_rolled_back():
    s, sched, src, dst, stats, step = system()
    dst.fail_at = 0.25
    with pytest.raises(Stop) as e:
        run(s, sched, step)
    assert (e.value.status, e.value.fmi_status) == (ERROR, FMI2_ERROR)
    assert dst.restored == 0 and ("restore",) not in dst.calls and stats.rejected == 0
    # a discard not from fmi2DoStep (a source refusing its outputs): passed on
    s, sched, src, dst, stats, step = system()

    def nominal_discard(*args):
        raise Stop(DIVERGED, 0, "getting outputs returned Discard", FMI2_DISCARD)

    conns = Connections(s, [src, dst])
    alg = ALGORITHMS[s.algorithm](conns)
    rolled = with_rollback(nominal_discard, s, conns, alg, stats)
    with pytest.raises(Stop) as e:
        rolled(0, 0.0, (0, 1))
    assert e.value.message == "getting outputs returned Discard"
    assert stats.rejected == 0 and ("restore",) not in dst.calls


def test_a_sub_step_that_fails_otherwise_stops_the_run():
    # the sub-step at 0.125 s fails with an error: passed on as it is, no more halving
    def discard(t, h):
        return h > 0.2

    s, sched, src, dst, stats, step = system(discard=discard)
    dst.fail_at = 0.125
    with pytest.raises(Stop) as e:
        run(s, sched, step)
    assert e.value.message == "fmi2DoStep(t=0.125, h=0.125) returned Error"
    assert e.value.instance == 1


def test_the_sub_steps_follow_jacobi_when_the_scenario_does():
    s, sched, src, dst, stats, step = system(discard=lambda t, h: h > 0.2, algorithm="jacobi")
    run(s, sched, step, upto=1)
    # Jacobi: each sub-step sees the source's value at its start
    assert [(t, h, u["u"]) for t, h, u in dst.steps] == [(0.0, 0.125, 0.0), (0.125, 0.125, 0.125)]


@pytest.mark.parametrize("which", ["get", "set"])
def test_a_state_call_that_fails_stops_the_run_naming_it(which):
    s, sched, src, dst, stats, step = system(discard=lambda t, h: h > 0.2)
    setattr(dst, f"{which}_status", FMI2_ERROR)
    with pytest.raises(Stop) as e:
        run(s, sched, step)
    call = "fmi2GetFMUstate" if which == "get" else "fmi2SetFMUstate"
    assert (e.value.status, e.value.instance) == (ERROR, 1)
    assert e.value.message == f"{call} (step rejection) returned Error"
    if which == "set":
        assert src.restored == 1 and dst.restored == 0  # src (first in the order) was restored
