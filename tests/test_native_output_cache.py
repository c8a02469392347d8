"""The native runtime's output cache (fmus/native/biglide_pyrt.c, ``OutCache``).

The first fmi2GetReal of outputs after any other call reads every Real output from Python at
once; later fmi2GetReal calls of outputs copy from that buffer until the next non-get call.
These tests check that no call that can change an output leaves a stale value behind, and that
a failing output still fails only for the one who asks for it.
"""

from __future__ import annotations

import math

import pytest

from tests.conftest_fmus import FmuRun


def _outputs(run: FmuRun) -> list[str]:
    return [v.name for v in run.md.modelVariables if v.causality == "output" and v.type == "Real"]


def _batch(run: FmuRun, names) -> dict:
    return dict(zip(names, run.fmu.getReal([run.vr[n] for n in names])))


@pytest.mark.rule("fmus-outputs-never-stale")
def test_a_feedthrough_output_follows_its_input_without_a_step(project_fmus):
    with FmuRun(project_fmus["BiglidePlant"]) as run:
        assert run.initialize() == 0
        assert run.step(1e-3) == 0
        before = _batch(run, _outputs(run))  # fills the cache
        run.set(Gamma1=7.0)
        assert run.get("Gamma1_applied") == [7.0]
        run.set(Gamma1=1e3)  # saturated at Gamma_max
        assert run.get("Gamma1_applied") == [run.get("Gamma_max")[0]]
        assert run.get("q1") == [before["q1"]]  # the state did not move


def test_cached_values_equal_the_per_call_path(project_fmus):
    """A request with an input in it takes the adapter's get_real; one of outputs only, the
    cache: both give the same numbers at every step of a forced motion."""
    with FmuRun(project_fmus["BiglidePlant"]) as run:
        assert run.initialize() == 0
        names = _outputs(run)
        for k in range(40):
            run.set(Gamma1=0.5 + 5.0 * math.cos(0.3 * k), Gamma2=-0.5 + 4.0 * math.cos(0.2 * k))
            assert run.step(1e-3) == 0
            cached = _batch(run, names)
            mixed = dict(
                zip(
                    names + ["Gamma1"],
                    run.fmu.getReal([run.vr[n] for n in names] + [run.vr["Gamma1"]]),
                )
            )
            assert all(cached[n] == mixed[n] for n in names)
            assert run.get("q2") == [cached["q2"]]


@pytest.mark.rule("fmus-outputs-never-stale")
def test_restoring_a_state_refreshes_the_outputs(project_fmus):
    with FmuRun(project_fmus["BiglidePlant"]) as run:
        assert run.initialize() == 0
        names = _outputs(run)
        run.set(Gamma1=3.0, Gamma2=-2.0)
        assert run.step(1e-3) == 0
        saved = run.fmu.getFMUstate()
        at_save = _batch(run, names)
        for _ in range(20):
            assert run.step(1e-3) == 0
        later = _batch(run, names)
        assert later["q1"] != at_save["q1"]
        run.fmu.setFMUstate(saved)
        assert _batch(run, names) == at_save
        run.fmu.freeFMUstate(saved)


@pytest.mark.rule("fmus-outputs-never-stale")
def test_a_controller_output_follows_its_inputs(project_fmus):
    with FmuRun(project_fmus["BiglidePdcController"], instance_name="pdc") as run:
        assert run.initialize() == 0
        q1 = run.get("q1")[0]
        g0 = run.get("Gamma1", "Gamma2", "lambda1_hat")
        run.set(q1=q1 + 1e-3)
        g1 = run.get("Gamma1", "Gamma2", "lambda1_hat")
        assert g1 != g0
        run.set(q1=q1)
        assert run.get("Gamma1", "Gamma2", "lambda1_hat") == g0


@pytest.mark.rule("fmus-failing-output-alone")
def test_a_failing_output_fails_only_for_its_reader(project_fmus):
    """Non-finite inputs: the law raises. The cache cannot be filled, so each request takes the
    per-call path: xi1 (a state, no law) reads fine with nothing logged, Gamma1 is an error."""
    with FmuRun(project_fmus["BiglidePdcController"], instance_name="pdc") as run:
        assert run.initialize() == 0
        xi1 = run.get("xi1")[0]
        run.set(q1=math.nan)
        n_log = len(run.log)
        assert run.call("getReal", [run.vr["xi1"]]) == 0
        assert run.fmu.getReal([run.vr["xi1"]]) == [xi1]
        assert run.log[n_log:] == []
        assert run.call("getReal", [run.vr["Gamma1"]]) == 3
        assert any("q1" in m for m in run.messages("error"))


@pytest.mark.parametrize("name", ["BiglideTrajectory", "BiglideCtcController"])
def test_outputs_read_together_or_alone_agree(project_fmus, name):
    with FmuRun(project_fmus[name], instance_name="x") as run:
        assert run.initialize() == 0
        names = _outputs(run)
        for _ in range(5):
            assert run.step(1e-3) == 0
            together = _batch(run, names)
            alone = {n: run.get(n)[0] for n in names}
            assert together == alone


def test_after_a_reset_every_call_reaches_the_new_object(project_fmus):
    """fmi2Reset makes a new Python object: the runtime's kept methods (do_step, set_real, the
    batch reads) must be the new object's, so a reset instance steps like a fresh one."""

    def one_step(run):
        assert run.initialize() == 0
        run.set(Gamma1=2.0, Gamma2=-1.0)
        assert run.step(1e-3) == 0
        return _batch(run, _outputs(run)), run.get("mode1", "fault_code")

    with FmuRun(project_fmus["BiglidePlant"], instance_name="fresh") as run:
        fresh = one_step(run)
    with FmuRun(project_fmus["BiglidePlant"], instance_name="reset") as run:
        assert run.initialize() == 0
        for k in range(30):
            run.set(Gamma1=5.0, Gamma2=-3.0 + 0.2 * k)
            assert run.step(1e-3) == 0
        moved = _batch(run, _outputs(run))
        assert moved["q1"] != fresh[0]["q1"]
        assert run.call("reset") == 0
        run.t = 0.0
        assert one_step(run) == fresh
