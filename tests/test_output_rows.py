"""Batch reads of all the outputs of one type (``FmuAdapter.OUTPUT_ROWS``) and the native
runtime's fill of both its output caches in one call (``_native_output_rows``).

A row is one call into the model in place of one getter per output: it must give exactly what
the getters give (every step, the controllers' safe output too), a row that names other
outputs than the table's is refused when the instance is made, and a row that fails leaves the
answer to the per-call path, which reports the failure with a proper status and message.
"""

from __future__ import annotations

import math
import sys

import pytest
from pythonfmu.enums import Fmi2Status

import fmus
from tests.conftest_fmus import FmuRun

if str(fmus.SUPPORT_PACKAGE.parent) not in sys.path:
    sys.path.append(str(fmus.SUPPORT_PACKAGE.parent))
from biglide_fmu_support import FAULT_CODE, FmuAdapter, inp, out  # noqa: E402
from biglide_fmu_support.controller import START  # noqa: E402

FMU_CLASSES = ("BiglidePlant", "BiglideTrajectory", "BiglidePdcController", "BiglideCtcController")


def _stepping(cls):
    obj = cls(instance_name="rows")
    obj.setup_experiment(0.0)
    obj.enter_initialization_mode()
    assert obj.exit_initialization_mode() is True
    assert not obj.log_queue
    return obj


def _same(a, b) -> bool:
    return len(a) == len(b) and all(
        type(x) is type(y) and (x == y or (math.isnan(x) and math.isnan(y))) for x, y in zip(a, b)
    )


def _drive(obj, k: int) -> None:
    """Inputs that move: forces for the plant; for the controllers a measured q1 that leaves
    the rails for a few steps (the safe output) and comes back."""
    names = obj._input_names
    if "Gamma1" in names and "q1" not in names:
        obj.set_real(
            [obj._names.index("Gamma1"), obj._names.index("Gamma2")],
            [3.0 * math.cos(0.3 * k), -2.0 + math.sin(0.2 * k)],
        )
    elif "q1" in names:
        q1 = START.q1_ref + (0.5 if 10 <= k < 13 else 1e-4 * math.sin(k))
        obj.set_real([obj._names.index("q1"), obj._names.index("dq1")], [q1, 0.01 * math.cos(k)])


@pytest.mark.parametrize("name", FMU_CLASSES)
@pytest.mark.rule("fmus-output-rows")
def test_rows_equal_the_getters_at_every_step(name):
    obj = _stepping(fmus.load_class(name))
    kinds = type(obj).OUTPUT_ROWS
    assert "Real" in kinds
    held = []
    for k in range(20):
        _drive(obj, k)
        for kind in kinds:
            vrs = obj._native_outputs(kind)
            get = obj.get_real if kind == "Real" else obj.get_integer
            one_by_one = [get([vr])[0] for vr in vrs]  # a list: each output's own getter
            assert _same(obj._native_output_values(kind, vrs), one_by_one), (kind, k)
            assert (
                obj._last_read[kind][1] is obj._table.rows[kind]
            )  # the row answered, not the getters
        real, integer = obj._native_output_rows(
            obj._native_outputs("Real"), obj._native_outputs("Integer")
        )
        assert real == obj._native_output_values("Real", obj._native_outputs("Real"))
        assert integer == obj._native_output_values("Integer", obj._native_outputs("Integer"))
        status = obj.do_step(k * 1e-3, 1e-3)
        held.append(getattr(obj._model, "held", False))
        assert status == (int(Fmi2Status.warning) if held[-1] else True)  # a held step: fmi2Warning
    assert not [m.msg for m in obj.log_queue if m.status > Fmi2Status.warning]
    if "q1" in obj._input_names:
        assert held[10:13] == [True] * 3 and not any(held[:10] + held[13:])


class _Ramp:
    def __init__(self):
        self.y, self.t = 0.0, 0.0

    def step(self, h, u):
        self.y += u * h
        self.t += h

    def get_state(self):
        return (self.y, self.t)

    def set_state(self, state):
        self.y, self.t = state


def _ramp_row(fmu):
    m = fmu._model
    if m.y > 1.0:
        raise ZeroDivisionError("the row failed")
    return [m.y, 2.0 * m.y]


class RowToy(FmuAdapter):
    VARIABLES = (
        inp("u", "1/s", "rate", 1.0),
        out("y", "1", "ramp", "_model.y"),
        out("z", "1", "twice the ramp", lambda f: 2.0 * f._model.y / (f._model.y <= 1.0)),
        FAULT_CODE,
    )
    OUTPUT_ROWS = {"Real": (("y", "z"), _ramp_row)}

    def _create_model(self):
        return _Ramp()

    def _advance(self, current_time, step_size):
        self._model.step(step_size, self.u)


def test_a_row_naming_other_outputs_is_refused():
    class Swapped(RowToy):
        OUTPUT_ROWS = {"Real": (("z", "y"), _ramp_row)}

    class Short(RowToy):
        OUTPUT_ROWS = {"Integer": ((), lambda f: [])}

    for cls in (Swapped, Short):
        with pytest.raises(
            TypeError, match=r"OUTPUT_ROWS\[.*expected the .* outputs in value-reference order"
        ):
            cls(instance_name="bad")
    assert RowToy(instance_name="good")._table.rows["Real"] is _ramp_row


def test_a_failing_row_leaves_the_answer_to_the_getters_which_report_it():
    obj = _stepping(RowToy)
    vrs = obj._native_outputs("Real")
    assert obj._native_output_values("Real", vrs) == [0.0, 0.0]
    obj.set_real([obj._names.index("u")], [300.0])
    assert obj.do_step(0.0, 0.01) is True  # y = 3: the row raises, z's getter too
    assert obj._native_output_values("Real", vrs) is None  # the runtime asks get_real then
    real, integer = obj._native_output_rows(vrs, obj._native_outputs("Integer"))
    assert real is None and integer == [0]
    assert not obj.log_queue  # a fill never logs
    values = obj.get_real(vrs)
    assert values[0] == 3.0 and math.isnan(values[1])
    [message] = [m for m in obj.log_queue if m.status == Fmi2Status.error]
    assert "fmi2GetReal failed at t=0.01 s for z (vr 2): ZeroDivisionError" in message.msg


@pytest.mark.rule("fmus-output-rows")
def test_one_call_fills_both_caches_and_matches_the_per_call_path(project_fmus):
    """Through the native runtime: an Integer read after a Real one comes from the same fill;
    requests with a parameter in them take the adapter's getters: the same numbers."""
    with FmuRun(project_fmus["BiglidePdcController"], instance_name="pdc") as run:
        assert run.initialize() == 0
        ints = [
            v.name for v in run.md.modelVariables if v.causality == "output" and v.type == "Integer"
        ]
        reals = [
            v.name for v in run.md.modelVariables if v.causality == "output" and v.type == "Real"
        ]
        q1 = run.get("q1")[0]
        for k in range(12):
            run.set(q1=q1 + (0.5 if k in (4, 5) else 1e-4 * k))
            assert run.step(1e-3) in (0, 1)
            cached_real = run.fmu.getReal([run.vr[n] for n in reals])
            cached_int = run.fmu.getInteger([run.vr[n] for n in ints])
            per_call_real = run.fmu.getReal([run.vr[n] for n in reals] + [run.vr["q1"]])[:-1]
            per_call_int = run.fmu.getInteger([run.vr[n] for n in ints] + [run.vr["mode"]])[:-1]
            assert cached_real == per_call_real and cached_int == per_call_int
        assert run.get("premise_violations")[0] >= 0
        assert not run.messages("error")


@pytest.mark.rule("fmus-failing-output-alone")
def test_a_failing_law_fails_only_the_outputs_that_need_it(project_fmus):
    """Non-finite inputs: neither row can be read; each Integer request takes the per-call path:
    the step counter reads fine with nothing logged, premise_violation is an error."""
    with FmuRun(project_fmus["BiglidePdcController"], instance_name="pdc") as run:
        assert run.initialize() == 0
        assert run.step(1e-3) == 0
        count = run.get("premise_violations", "fault_code")
        run.get("Gamma1")  # both caches in use
        run.set(q1=math.nan)
        n_log = len(run.log)
        assert run.fmu.getInteger([run.vr["premise_violations"], run.vr["fault_code"]]) == count
        assert run.log[n_log:] == []
        assert run.call("getInteger", [run.vr["premise_violation"]]) == 3
        assert run.call("getReal", [run.vr["Gamma2"]]) == 3
        errors = run.messages("error")
        assert any("fmi2GetInteger failed" in m and "q1" in m for m in errors)
        assert any("fmi2GetReal failed" in m and "q1" in m for m in errors)
