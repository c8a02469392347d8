"""Faults of BiglidePlant.fmu: each case runs in its own subprocess (tests/fault_cases/), so that a
crash of the host fails the test instead of killing the suite.

The plant FMU runs under its one binary, the native one (``any_plant_fmu``): a fault that
latches the instance (fault_code 2, 3), a refused step and a failed initialisation return
fmi2Error (3); a rejected step (fault_code 1) stays fmi2Discard.
The kind of fault is also in the logged message's status ("error" vs "discard") and in
the ``fault_code`` output (2 error, latched; 1 rejected, a smaller step may succeed; 3 invalid
initialisation). See docs/fmus.md.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from tests.conftest_fmus import run_isolated
from tests.conftest_native import binary_of, error_status

SCRIPT = Path(__file__).parent / "fault_cases" / "run_fault_case.py"
DISCARD = 2


def run_case(fmu: Path, case: str) -> dict:
    proc = run_isolated(
        [sys.executable, str(SCRIPT), str(fmu), case], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, (
        f"case {case} crashed (rc={proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    )
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    # fmi2Terminate is not permitted in the error state (the native binary's state machine)
    assert report["freed"] and report["terminate"] in ((0, 3) if report["native"] else (0,))
    assert not [m for s, _, m in report["log"] if s == "fatal"]
    return report


def messages(report, status):
    return [m for s, _, m in report["log"] if s == status]


def assert_names_time_cause_state(msg: str, cause: str):
    assert "t=" in msg and cause in msg and "State: " in msg and "q=(" in msg, msg


@pytest.mark.parametrize(
    "case,cause",
    [
        ("nan_input", "non-finite input force"),
        ("inf_input", "non-finite input force"),
        ("leave_workspace", "left the rails' stroke"),
        ("singularity", "reached a singularity"),
    ],
)
@pytest.mark.rule("fmus-fault-latched", "fmus-free-after-fault")
def test_error_faults_latch(any_plant_fmu, case, cause):
    fmu = any_plant_fmu
    r = run_case(fmu, case)
    assert r["init"] == 0 and r["step"] == error_status(fmu) and r["fault_code"] == 2
    errors = messages(r, "error")
    assert_names_time_cause_state(errors[0], cause)
    assert r["next_step"] == error_status(fmu)
    if r["native"]:  # the state machine refuses the set and the step of an instance in error
        assert r.get("set_after", 3) == 3
        assert any(m.startswith("fmi2DoStep: not permitted in the state error") for m in errors[1:])
    else:
        assert "error state" in errors[1]
    if "unchanged" in r:
        assert r["unchanged"]


@pytest.mark.rule("fmus-fault-discard")
def test_integrator_failure_is_a_discard(any_plant_fmu):
    r = run_case(any_plant_fmu, "integrator_failure")
    assert r["step"] == DISCARD and r["fault_code"] == 1 and r["unchanged"]
    (msg,) = messages(r, "discard")
    assert_names_time_cause_state(msg, "integration failed")
    assert "smaller communication step may succeed" in msg
    assert not messages(r, "error")
    assert r["next_step"] == 0 and r["fault_code_after_retry"] == 0  # not latched


@pytest.mark.rule("master-bounded-substeps")
def test_absurd_step_is_refused_at_once(any_plant_fmu):
    """Bounded work: h = 1e6 s would need 1e9 sub-steps; refused before any (a Discard: a
    smaller step may succeed), in well under a second."""
    r = run_case(any_plant_fmu, "absurd_step")
    assert r["step"] == DISCARD and r["fault_code"] == 1 and r["wall_s"] < 1.0
    (msg,) = messages(r, "discard")
    assert "h=1000000.0 s" in msg and "allowed at most 100000" in msg, msg
    assert r["next_step"] == 0  # not latched


@pytest.mark.parametrize(
    "case,cause",
    [
        ("invalid_parameter", "k_t=-1.0"),
        ("invalid_initial_position", "x0=0.0"),
        ("inconsistent_masses", "m_a + m_L1"),
    ],
)
@pytest.mark.rule("fmus-invalid-parameters", "fmus-fault-init")
def test_invalid_parameters(any_plant_fmu, case, cause):
    fmu = any_plant_fmu
    r = run_case(fmu, case)
    # fmi2ExitInitializationMode returns fmi2Error, then every step is refused with fmi2Error
    native = binary_of(fmu) == "native"
    assert (
        r["init"] == (3 if native else 0)
        and r["step"] == error_status(fmu)
        and r["fault_code"] == 3
    )
    errors = messages(r, "error")
    assert errors[0].startswith("exit_initialization_mode: initialisation failed at t=0.0 s")
    assert cause in errors[0] and "State: " in errors[0]
    if "outputs" in r:
        assert all(v is None or v != v for v in r["outputs"])  # NaN (JSON: NaN)


@pytest.mark.rule("fmus-state-clears-error")
def test_restoring_a_state_clears_an_error(any_plant_fmu):
    r = run_case(any_plant_fmu, "restore_after_error")
    assert (
        r["step"] == error_status(any_plant_fmu)
        and r["fault_code_restored"] == 0
        and r["gamma1_restored"] == 0.0
    )
    assert r["next_step"] == 0 and r["fault_code"] == 0


@pytest.mark.rule("fmus-loader-refusals")
def test_bad_serialized_state_is_refused(any_plant_fmu):
    r = run_case(any_plant_fmu, "bad_serialized_state")
    if r["native"]:
        assert r["deserialize"] == 3 and r["step"] == 3 and r["fault_code"] == 0
        assert "not a serialised state of this FMU" in messages(r, "error")[0]
        return
    assert r["step"] == 0 and r["fault_code"] == 0
    assert "fmi2SetFMUstate failed" in messages(r, "error")[0]


@pytest.mark.rule("fmus-loader-refusals")
def test_step_before_initialisation_and_bad_step_size(any_plant_fmu):
    fmu = any_plant_fmu
    r = run_case(fmu, "step_before_init")
    first = messages(r, "error")[0]
    assert r["step"] == error_status(fmu) and r["next_step"] == 0
    assert (
        "fmi2DoStep: not permitted in the state instantiated" in first
        if r["native"]
        else "not in step mode" in first
    )
    assert r.get("reset", 0) == 0
    r = run_case(fmu, "bad_step_size")
    first = messages(r, "error")[0]
    if r["native"]:  # refused by the binary: the model never saw it
        assert r["step"] == 3 and r["fault_code"] == 0 and "a step > 0" in first
    else:
        assert (
            r["step"] == error_status(fmu)
            and r["fault_code"] == 2
            and "invalid communication step size" in first
        )


def test_reset_after_error(any_plant_fmu):
    r = run_case(any_plant_fmu, "reset_after_error")
    assert (
        r["step"] == error_status(any_plant_fmu)
        and r["reset"] == 0
        and r["delta_m_after_reset"] == 0.0
    )
    assert r["init_again"] == 0 and r["next_step"] == 0 and r["fault_code"] == 0
