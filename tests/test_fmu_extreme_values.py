"""Values at the edge of the representable, through the FMUs: refused with a message that names
the variable, its value and what is allowed, never a NaN or inf output with fmi2OK; and the
messages reach a host that instantiated with loggingOn off (the native binary).

Each case here was a defect: a value that passed the finiteness and range checks but broke the
arithmetic behind them (inf <= inf, an overflow to inf, a square that underflows, a mass matrix
that is not positive definite).
"""

from __future__ import annotations

import math

import pytest

from tests.conftest_fmus import FmuRun
from tests.conftest_native import binary_of

# the paper's start point in joint space (the controllers' input start values), and 1 ms steps
H = 1e-3


@pytest.mark.parametrize("omega", [math.inf, -math.inf])
def test_pdc_refuses_an_infinite_omega(project_fmus, omega):  # noqa: F811
    # inf used to match the first embedded design (|inf - 20| <= 1e-9 inf) and run omega = 20
    with FmuRun(project_fmus["BiglidePdcController"], "controller") as f:
        f.initialize(omega=omega)
        assert f.get("fault_code") == [3]
        assert f.step(H) > 1
        assert any(f"omega={omega!r}" in m and "20, 30, 40" in m for m in f.messages()), (
            f.messages()
        )


@pytest.mark.parametrize(
    "name, inputs, params",
    [
        ("BiglidePdcController", {"dq1": 1e155}, {}),
        ("BiglideCtcController", {"dq1": 1e155}, {}),
        ("BiglidePdcController", {"dq1_ref": 1e300}, {}),
        ("BiglideCtcController", {}, {"a": 1e300}),
        ("BiglidePdcController", {}, {"m": 1e300}),
    ],
)
def test_a_controller_refuses_a_command_that_is_not_finite(project_fmus, name, inputs, params):  # noqa: F811
    """Finite inputs or parameters whose arithmetic overflows: the step and the reads fail with
    a message naming the inputs, instead of a NaN command with fmi2OK."""
    with FmuRun(project_fmus[name], "controller") as f:
        f.initialize(**params)
        f.set(**inputs)
        status = f.step(H)
        errors = f.messages("error")
        assert status > 1, (status, f.get("Gamma1", "Gamma2"))
        assert any("not finite" in m and "allowed" in m for m in errors), errors
        for k, v in inputs.items():
            assert any(f"{k}={v!r}" in m for m in errors), errors


def test_the_law_in_process_raises_the_same(project_fmus):  # noqa: F811
    from biglide.control import ControllerError, CtcController, PdcController
    from biglide.pdc_design import embedded_gains
    from fmus.support.biglide_fmu_support.controller import START

    ref = (START.q1_ref, START.q2_ref, 0.0, 0.0, START.q1_ref, START.q2_ref, 0.0, 0.0, 0.0, 0.0)
    for law, extra in (
        (CtcController(50.0), ()),
        (PdcController(embedded_gains(50.0)), (0.0, 0.0)),
    ):
        law.compute(*ref, *extra)  # finite
        bad = list(ref)
        bad[2] = 1e155
        with pytest.raises(ControllerError, match=r"not finite .*dq1=1e\+155"):
            law.compute(*bad, *extra)


@pytest.mark.parametrize(
    "name, params, expect",
    [
        ("BiglidePlant", {"J1": 0.0}, ["J1=0.0", "not positive definite", "allowed"]),
        ("BiglidePlant", {"k_t": 1e-300}, ["k_t=1e-300", "allowed: k_t >="]),
        ("BiglidePlant", {"k_t": 1.0}, ["k_t=1.0", "allowed: k_t >="]),
        ("BiglideTrajectory", {"period": 1e-300}, ["period=1e-300", "allowed: period >= 1e-150"]),
        ("BiglideTrajectory", {"t_approach": 1e-300}, ["t_approach=1e-300", "allowed"]),
    ],
)
def test_parameters_that_break_the_model_are_refused_by_name(project_fmus, name, params, expect):  # noqa: F811
    """They used to fail as 'math domain error', 'float division', or start the actuators
    5e299 m off with an infinite stored energy and fault_code 0."""
    with FmuRun(project_fmus[name], "edge") as f:
        f.initialize(**params)
        assert f.get("fault_code") == [3]
        msgs = f.messages()
        assert any(all(e in m for e in expect) for m in msgs), msgs
        assert not any("math domain error" in m or "ZeroDivisionError" in m for m in msgs), msgs


def test_a_plant_with_a_soft_but_sufficient_transmission_still_runs(project_fmus):  # noqa: F811
    with FmuRun(project_fmus["BiglidePlant"], "edge") as f:
        assert f.initialize(k_t=20.0) == 0
        assert f.get("fault_code") == [0]
        f.set(Gamma1=0.5, Gamma2=-0.5)
        assert f.step(H) == 0
        assert all(math.isfinite(v) for v in f.get("E_stored", "qa1", "qa2"))


def test_errors_reach_a_host_that_turned_logging_off(native_fmus):  # noqa: F811
    """As the Reference FMUs do: an fmi2Error comes with its reason whatever loggingOn says at
    instantiation; fmi2SetDebugLogging(fmi2False) without categories turns that off too."""
    plant = native_fmus["BiglidePlant"]
    assert binary_of(plant) == "native"
    with FmuRun(plant, logging_on=False) as f:
        assert f.initialize() == 0
        assert f.log == []  # nothing but errors and warnings: no debug chatter
        f.set(Gamma1=math.nan)
        assert f.step(H) == 3
        assert any("non-finite input force" in m for m in f.messages("error")), f.log
    with FmuRun(plant, logging_on=False) as f:
        assert f.initialize(Gamma_max=-1.0) == 3
        assert any("Gamma_max" in m for m in f.messages("error")), f.log
    with FmuRun(plant, logging_on=True) as f:
        f.fmu.setDebugLogging(False, [])
        before = len(f.log)  # fmi2Instantiate's own line, logged while loggingOn was on
        assert f.initialize() == 0
        f.set(Gamma1=math.nan)
        assert f.step(H) == 3
        assert f.log[before:] == []


@pytest.mark.parametrize(
    "name, params, expect",
    [
        ("BiglidePlant", {"k_t": 1e300}, ["k_t=1e+300", "needs sub-steps under 1e-09 s", "k_t <="]),
        ("BiglidePlant", {"b_t": 1e300}, ["b_t=1e+300", "b_t alone exceeds it"]),
        ("BiglideCtcController", {"omega": 1e300}, ["omega=1e+300", "gains overflow", "allowed"]),
    ],
)
def test_parameters_no_step_could_work_with_are_refused_at_initialisation(
    project_fmus, name, params, expect
):  # noqa: F811
    """k_t = 1e300 used to pass initialisation and then reject every step as 'take a smaller
    step' (sub-steps of 2e-146 s): a master would halve its step for ever."""
    with FmuRun(project_fmus[name], "edge") as f:
        f.initialize(**params)
        assert f.get("fault_code") == [3]
        assert any(all(e in m for e in expect) for m in f.messages()), f.messages()


@pytest.mark.parametrize("tolerance", [math.nan, -1e-6, math.inf])
def test_a_nonsense_tolerance_is_refused(native_fmus, tolerance):  # noqa: F811
    from fmpy.fmi1 import FMICallException

    with FmuRun(native_fmus["BiglidePlant"], logging_on=False) as f:
        with pytest.raises(FMICallException):
            f.fmu.setupExperiment(tolerance=tolerance, startTime=0.0)
        assert any(
            "fmi2SetupExperiment: tolerance" in m and "expected a finite tolerance" in m
            for m in f.messages("error")
        ), f.log
