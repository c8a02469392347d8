"""The adapter's exception policy (``biglide_fmu_support.adapter._never_raises``), in-process.

Every callback in ``CALLBACKS`` is wrapped, in the base class and in every FMU class (a
subclass's override too); for each one an exception is forced inside it and the test checks that
nothing escapes, that one message with status Error names the FMI function (or the callback's
own diagnosis) and the exception, and that the result is the documented fallback.
"""

from __future__ import annotations

import inspect
import json
import math
import sys

import pytest
from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

import fmus

if str(fmus.SUPPORT_PACKAGE.parent) not in sys.path:
    sys.path.append(str(fmus.SUPPORT_PACKAGE.parent))

from biglide_fmu_support import (  # noqa: E402  # noqa: E402
    FAULT_CODE,
    FAULT_DISCARD,
    FAULT_ERROR,
    FAULT_INIT,
    FAULT_NONE,
    FaultCode,
    FmuAdapter,
    inp,
    out,
    par,
)
from biglide_fmu_support.adapter import CALLBACKS  # noqa: E402

#: do_step's statuses for a failed step (the native runtime returns them as fmi2Error and
#: fmi2Discard): the adapter runs under that binary only.
ERROR, DISCARD = int(Fmi2Status.error), int(Fmi2Status.discard)

FMU_CLASSES = ("BiglidePlant", "BiglideTrajectory", "BiglidePdcController", "BiglideCtcController")


class Boom(Exception):
    pass


class Rejected(Exception):
    pass


class ToyModel:
    def __init__(self, k):
        self.k, self.y, self.t, self.count, self.ok = k, 0.0, 0.0, 0, True

    def step(self, h):
        self.y += self.k * h
        self.t += h

    def get_state(self):
        return (self.y, self.t, self.count, self.ok)

    def set_state(self, state):
        self.y, self.t, self.count, self.ok = state


class BrokenModel(ToyModel):
    """Every attribute read and every method raises Boom."""

    def __getattribute__(self, name):
        raise Boom(f"cannot read {name}")


class Toy(FmuAdapter):
    """An adapter with every variable type; ``_break`` names attributes whose assignment raises."""

    VARIABLES = (
        inp("u", "N", "an input", 0.0),
        inp("n", "", "an integer input", 0, type="Integer"),
        inp("flag", "", "a boolean input", False, type="Boolean"),
        out("y", "m", "position", "_model.y"),
        out("count", "", "a count", lambda s: s._model.count, type="Integer"),
        out("ok", "", "a flag", "_model.ok", type="Boolean"),
        par("k", "1", "gain", 1.0),
        FAULT_CODE,
    )
    DISCARD_EXCEPTIONS = (Rejected,)

    def _create_model(self):
        if self.k < 0:
            raise Boom("k must be >= 0")
        return ToyModel(self.k)

    def __setattr__(self, name, value):
        if name in self.__dict__.get("_break", ()):
            raise Boom(f"cannot set {name}")
        super().__setattr__(name, value)


def vr_of(obj):
    return {v.name: v.value_reference for v in obj.vars.values()}


def stepping(cls=Toy, **attrs):
    obj = cls(instance_name="policy")
    obj.setup_experiment(0.0)
    obj.enter_initialization_mode()
    for name, value in attrs.items():
        setattr(obj, name, value)
    assert obj.exit_initialization_mode() is True
    assert obj.do_step(0.0, 0.5) is True
    obj.log_queue.clear()
    return obj


def one_error(obj) -> str:
    """The single logged message of the call: status Error."""
    assert [m.status for m in obj.log_queue] == [Fmi2Status.error], [
        (m.status, m.msg) for m in obj.log_queue
    ]
    return obj.log_queue[0].msg


def raising(exc):
    def f(*args, **kwargs):
        raise exc

    return f


class BadVrs:
    """Value references whose iteration raises (len works)."""

    def __len__(self):
        return 2

    def __iter__(self):
        raise Boom("cannot iterate the value references")


# -- the policy covers every callback ----------------------------------------------------------
def test_callbacks_are_the_glues_callbacks():
    """CALLBACKS = every method of pythonfmu's Fmi2Slave (the slave API the native runtime calls)."""
    not_callbacks = {
        "__init__",
        "to_xml",
        "register_variable",
        "log",
        "_get_log_queue",
        "_Fmi2Slave__apply_start_value",
    }
    glue = {
        n for n, a in vars(Fmi2Slave).items() if callable(getattr(a, "__func__", a))
    } - not_callbacks
    assert glue == set(CALLBACKS)
    assert not hasattr(
        FmuAdapter, "reset"
    )  # the native runtime calls reset() if it exists: add it to CALLBACKS


def _policy(cls, name):
    attr = inspect.getattr_static(cls, name)
    return getattr(getattr(attr, "__func__", attr), "__never_raises__", None)


@pytest.mark.parametrize("model_name", (None, "Toy", *FMU_CLASSES))
def test_every_callback_is_wrapped(model_name):
    cls = (
        FmuAdapter
        if model_name is None
        else Toy
        if model_name == "Toy"
        else fmus.load_class(model_name)
    )
    unwrapped = [n for n in CALLBACKS if _policy(cls, n) is None]
    assert not unwrapped, f"{cls.__name__}: not wrapped by _never_raises: {unwrapped}"
    static = [n for n in CALLBACKS if isinstance(inspect.getattr_static(cls, n), staticmethod)]
    assert sorted(static) == ["_fmu_state_from_bytes", "_fmu_state_to_bytes"]
    assert all(_policy(cls, n).static for n in static)


def test_a_subclass_override_is_wrapped():
    class Override(Toy):
        def do_step(self, current_time, step_size):
            raise Boom("in the override")

        def get_real(self, vrs):
            raise Boom("in the override")

    obj = stepping()
    obj.__class__ = Override
    assert _policy(Override, "do_step") is _policy(Toy, "do_step")
    assert obj.do_step(0.5, 0.5) == ERROR
    msg = one_error(obj)
    assert msg.startswith("step failed at t=") and "Boom: in the override" in msg
    assert obj._fault == FAULT_ERROR and obj._blocked
    obj.log_queue.clear()
    assert obj.get_real([vr_of(obj)["u"]]) == [0.0]  # the diagnosis reads u itself
    assert (
        one_error(obj)
        == "fmi2GetReal failed at t=0.5 s for Boom: in the override; returned nan for them"
    )


# -- each callback, forced to fail ---------------------------------------------------------------
def test_setup_experiment():
    obj = Toy(instance_name="policy")
    assert obj.setup_experiment("abc") is None
    assert one_error(obj).startswith("setup_experiment: bad start time 'abc': ValueError: ")
    assert obj._start_time == 0.0


def test_enter_initialization_mode():
    obj = Toy(instance_name="policy")
    obj._break = ("_mode",)
    assert obj.enter_initialization_mode() is None
    assert one_error(obj) == "fmi2EnterInitializationMode failed at t=0.0 s: Boom: cannot set _mode"


def test_exit_initialization_mode():
    obj = Toy(instance_name="policy")
    obj.setup_experiment(0.0)
    obj.enter_initialization_mode()
    obj.k = -1.0
    obj.log_queue.clear()
    assert obj.exit_initialization_mode() is False
    msg = one_error(obj)
    assert msg.startswith(
        "exit_initialization_mode: initialisation failed at t=0.0 s: Boom: k must be >= 0"
    )
    assert "k=-1.0" in msg
    assert obj._fault == FAULT_INIT and obj._blocked
    assert obj.get_integer([vr_of(obj)["fault_code"]]) == [3]
    # the diagnosis fails too: the policy's own message, still False
    obj = Toy(instance_name="policy")
    obj._break = ("_mode",)
    assert obj.exit_initialization_mode() is False
    msg = one_error(obj)
    assert msg.startswith("fmi2ExitInitializationMode failed at t=0.0 s: Boom: cannot set _mode")
    assert "its diagnosis failed too: Boom" in msg


def test_terminate():
    obj = stepping()
    obj._break = ("_mode",)
    assert obj.terminate() is None
    assert one_error(obj) == "fmi2Terminate failed at t=0.5 s: Boom: cannot set _mode"


def test_do_step():
    error, discard = ERROR, DISCARD
    obj = stepping()
    obj._advance = raising(Rejected("try smaller"))
    assert obj.do_step(0.5, 0.5) == discard
    msg = obj.log_queue[0].msg
    assert obj.log_queue[0].status == Fmi2Status.discard and msg.startswith(
        "step rejected at t=0.5 s"
    )
    assert "Rejected: try smaller" in msg and obj._fault == FAULT_DISCARD and not obj._blocked
    obj.log_queue.clear()
    obj._advance = raising(Boom("in the model"))
    assert obj.do_step(0.5, 0.5) == error
    msg = one_error(obj)
    assert (
        msg.startswith("step failed at t=0.5 s")
        and "Boom: in the model" in msg
        and "Traceback" in msg
    )
    assert obj._fault == FAULT_ERROR and obj._blocked
    assert obj.get_integer([vr_of(obj)["fault_code"]]) == [2]
    obj.log_queue.clear()
    assert obj.do_step(0.5, 0.5) == error  # latched
    assert one_error(obj).startswith("fmi2DoStep refused at t=0.5 s")


def test_do_step_when_its_diagnosis_fails():
    obj = stepping()
    obj._advance = raising(Boom("in the model"))
    obj._step_raised = raising(Boom("in the diagnosis"))
    assert obj.do_step(0.5, 0.5) == ERROR
    msg = one_error(obj)
    assert (
        msg == "fmi2DoStep failed at t=0.5 s: Boom: in the model (its diagnosis failed too: Boom)"
    )
    assert obj._fault == FAULT_ERROR and obj._blocked
    # a fault message that cannot be written: the policy's message, the fault is still latched
    obj = stepping()
    obj._advance = raising(Boom("in the model"))
    obj._state_summary = raising(Boom("no state"))
    assert obj.do_step(0.5, 0.5) == ERROR
    assert one_error(obj) == "fmi2DoStep failed at t=0.5 s: Boom: no state"
    assert obj._fault == FAULT_ERROR and obj._blocked


@pytest.mark.parametrize(
    "name,var,failed",
    [("get_real", "y", math.nan), ("get_integer", "count", 0), ("get_boolean", "ok", False)],
)
def test_getters(name, var, failed):
    what = {
        "get_real": "fmi2GetReal",
        "get_integer": "fmi2GetInteger",
        "get_boolean": "fmi2GetBoolean",
    }[name]
    obj = stepping()
    vr = vr_of(obj)
    get = getattr(obj, name)
    good = get((vr[var],))
    obj._model = BrokenModel(1.0)
    values = get((vr[var],))
    assert len(values) == 1 and (
        math.isnan(values[0]) if name == "get_real" else values == [failed]
    )
    msg = one_error(obj)
    assert msg.startswith(f"{what} failed at t=0.0 s for {var} (vr {vr[var]}): Boom: cannot read ")
    assert msg.endswith(f"; returned {failed!r} for them")
    # the diagnosis fails too: the type's failed value for every reference
    obj = stepping()
    obj.log_queue.clear()
    obj._get_failed = raising(Boom("in the diagnosis"))
    obj._real_get = obj._integer_get = obj._boolean_get = None
    obj._fast_on = False
    values = getattr(obj, name)([vr[var], vr[var]])
    assert len(values) == 2 and all(v != v if name == "get_real" else v == failed for v in values)
    msg = one_error(obj)
    assert msg.startswith(f"{what} failed at t=0.5 s: TypeError: ")
    assert msg.endswith(f"(its diagnosis failed too: Boom); returned {failed!r} for them")
    assert good == ([0.5] if name == "get_real" else [0] if name == "get_integer" else [True])


def test_get_real_fast_path_and_unknown_references():
    obj = stepping()
    vr = vr_of(obj)
    vrs = (vr["y"], vr["u"])
    assert obj.get_real(vrs) == [0.5, 0.0] and obj.get_real(vrs) == [
        0.5,
        0.0,
    ]  # made, then found by identity
    assert obj._last_read["Real"][0] is vrs
    obj._model = BrokenModel(1.0)
    values = obj.get_real(vrs)  # the cached fast getter raises: the diagnosis reports it
    assert math.isnan(values[0]) and values[1] == 0.0
    assert one_error(obj).startswith("fmi2GetReal failed at t=0.0 s for y (vr ")
    obj.log_queue.clear()
    values = obj.get_real([vr["u"], 12345])
    assert values[0] == 0.0 and math.isnan(values[1])
    assert (
        "<unknown value reference 12345> (vr 12345): TypeError: not a Real variable"
        in one_error(obj)
    )


def test_get_string():
    obj = stepping()
    assert obj.get_string([1, 2]) == ["", ""]
    assert one_error(obj).startswith("fmi2GetString: this FMU has no String variables")
    obj.log_queue.clear()
    assert obj.get_string(BadVrs()) == ["", ""]
    assert (
        one_error(obj)
        == "fmi2GetString failed at t=0.5 s: Boom: cannot iterate the value references"
    )


@pytest.mark.parametrize(
    "name,var,value",
    [("set_real", "u", 1.0), ("set_integer", "n", 7), ("set_boolean", "flag", True)],
)
def test_setters(name, var, value):
    what = {
        "set_real": "fmi2SetReal",
        "set_integer": "fmi2SetInteger",
        "set_boolean": "fmi2SetBoolean",
    }[name]
    obj = stepping()
    vr = vr_of(obj)
    before = getattr(obj, var)
    obj._break = (var,)
    assert getattr(obj, name)([vr[var]], [value]) is None
    assert one_error(obj) == (
        f"{what} failed at t=0.5 s for {var} (vr {vr[var]}) = {value!r}: "
        f"Boom: cannot set {var}; those values were ignored"
    )
    assert getattr(obj, var) == before
    # the diagnosis fails too
    obj.log_queue.clear()
    obj._set_failed = raising(Boom("in the diagnosis"))
    assert getattr(obj, name)([vr[var]], [value]) is None
    assert one_error(obj) == (
        f"{what} failed at t=0.5 s: Boom: cannot set {var} "
        f"(its diagnosis failed too: Boom); those values were ignored"
    )


def test_set_string():
    obj = stepping()
    assert obj.set_string(BadVrs(), ["a", "b"]) is None
    assert (
        one_error(obj)
        == "fmi2SetString failed at t=0.5 s: Boom: cannot iterate the value references"
    )


def test_get_fmu_state():
    obj = stepping()
    state = obj._get_fmu_state()
    assert [type(x) for x in state[2:4]] == [int, int]  # mode, fault_code: plain ints in the state
    obj._model = BrokenModel(1.0)
    assert obj._get_fmu_state() is None
    assert one_error(obj) == (
        "fmi2GetFMUstate failed at t=0.0 s: Boom: cannot read get_state; "
        "the saved state is empty and cannot be restored"
    )


def test_set_fmu_state():
    obj = stepping()
    state = obj._get_fmu_state()
    assert obj._set_fmu_state(("garbage",)) is None
    assert one_error(obj) == (
        f"fmi2SetFMUstate failed at t=0.5 s: ValueError: unusable FMU state "
        f"(not a {state[0]} state); the instance is unchanged"
    )
    assert obj._fault == FAULT_NONE and not obj._blocked
    obj.log_queue.clear()
    obj._model_set_state = raising(Boom("cannot restore"))
    assert obj._set_fmu_state(state) is None
    assert one_error(obj).startswith(
        "fmi2SetFMUstate failed while restoring: Boom: cannot restore; "
        "the instance is in error state"
    )
    assert obj._fault == FAULT_ERROR and obj._blocked
    del obj._model_set_state
    obj.log_queue.clear()
    obj._set_fmu_state(state)
    assert not obj.log_queue and obj._fault == FAULT_NONE and not obj._blocked
    assert obj.do_step(0.5, 0.5) is True


def test_fmu_state_bytes():
    obj = stepping()
    blob = obj._fmu_state_to_bytes(object())  # no instance to log to: the state carries the failure
    assert (
        json.loads(blob)[0] == "invalid"
        and "cannot serialise the FMU state: " in json.loads(blob)[1]
    )
    assert not obj.log_queue
    obj._set_fmu_state(obj._fmu_state_from_bytes(blob))
    assert "unusable FMU state (cannot serialise the FMU state: " in one_error(obj)
    bad = obj._fmu_state_from_bytes(b"\xff")
    assert bad[0] == "invalid" and bad[1].startswith(
        "cannot deserialise the FMU state: UnicodeDecodeError: "
    )
    assert (
        Toy._fmu_state_from_bytes(Toy._fmu_state_to_bytes(obj._get_fmu_state()))
        == obj._get_fmu_state()
    )


#: callback -> the test above that forces it to fail
FORCED = {
    "setup_experiment": test_setup_experiment,
    "enter_initialization_mode": test_enter_initialization_mode,
    "exit_initialization_mode": test_exit_initialization_mode,
    "terminate": test_terminate,
    "do_step": test_do_step,
    "get_real": test_getters,
    "get_integer": test_getters,
    "get_boolean": test_getters,
    "get_string": test_get_string,
    "set_real": test_setters,
    "set_integer": test_setters,
    "set_boolean": test_setters,
    "set_string": test_set_string,
    "_get_fmu_state": test_get_fmu_state,
    "_set_fmu_state": test_set_fmu_state,
    "_fmu_state_to_bytes": test_fmu_state_bytes,
    "_fmu_state_from_bytes": test_fmu_state_bytes,
}


def test_every_callback_is_forced_to_fail():
    assert set(FORCED) == set(CALLBACKS)


# -- the fault codes -------------------------------------------------------------------------------
def test_fault_codes():
    assert [int(c) for c in FaultCode] == [0, 1, 2, 3]
    assert (FAULT_NONE, FAULT_DISCARD, FAULT_ERROR, FAULT_INIT) == (0, 1, 2, 3)
    assert FAULT_ERROR is FaultCode.ERROR
    obj = stepping()
    obj._advance = raising(Boom("x"))
    obj.do_step(0.5, 0.5)
    (code,) = obj.get_integer([vr_of(obj)["fault_code"]])
    assert code == 2 and type(code) is int


# -- the real plant, in-process --------------------------------------------------------------------
def test_plant_in_process():
    cls = fmus.load_class("BiglidePlant")
    obj = cls(instance_name="policy")
    vr = vr_of(obj)
    obj.setup_experiment(0.0)
    obj.enter_initialization_mode()
    assert obj.exit_initialization_mode() is True
    obj.log_queue.clear()
    obj._model.step = raising(RuntimeError("plant exploded"))
    assert obj.do_step(0.0, 1e-3) == ERROR
    msg = one_error(obj)
    assert (
        msg.startswith("step failed at t=0.0 s")
        and "RuntimeError: plant exploded" in msg
        and "Traceback" in msg
    )
    assert obj.get_integer([vr["fault_code"]]) == [2]
    obj.log_queue.clear()
    values = obj.get_real([vr["q1"], 99999])
    assert values[0] == values[0] and math.isnan(values[1])
    assert "<unknown value reference 99999>" in one_error(obj)
