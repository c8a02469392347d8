"""The adapter's one path: variable tables built once per class, readers and writers made without
``exec``, one output path for the getters and the native runtime's reads, and one binary (the
native one: no branch on which binary runs the adapter), in-process.

The readers must give exactly what the getters' loop gives (type and value, NaN included) for
any tuple of value references of a type; the writers exactly what the setters do one after the
other.
"""

from __future__ import annotations

import ast
import math
import sys
from pathlib import Path

import pytest
from pythonfmu.enums import Fmi2Status

import fmus

if str(fmus.SUPPORT_PACKAGE.parent) not in sys.path:
    sys.path.append(str(fmus.SUPPORT_PACKAGE.parent))

import biglide_fmu_support.adapter as adapter  # noqa: E402
from biglide_fmu_support import FAULT_CODE, FmuAdapter, inp, out, par  # noqa: E402
from biglide_fmu_support.controller import START  # noqa: E402

FMU_CLASSES = ("BiglidePlant", "BiglideTrajectory", "BiglidePdcController", "BiglideCtcController")
SUPPORT = Path(adapter.__file__).parent


def _stepping(cls, name="tables"):
    obj = cls(instance_name=name)
    obj.setup_experiment(0.0)
    obj.enter_initialization_mode()
    assert obj.exit_initialization_mode() is True
    return obj


def _same(a, b) -> bool:
    return len(a) == len(b) and all(
        type(x) is type(y) and (x == y or (x != x and y != y)) for x, y in zip(a, b)
    )


def _loop(obj, kind, vrs):
    """The getters' loop itself (what a get_* call did one reference at a time)."""
    convert = {"Real": lambda v: v, "Integer": int, "Boolean": bool}[kind]
    return [convert(obj._get_run[kind][vr](obj)) for vr in vrs]


# -- tables once per class ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", FMU_CLASSES)
@pytest.mark.rule("fmus-table-once")
def test_the_table_is_built_once_per_class(name, monkeypatch):
    cls = fmus.load_class(name)
    first = cls(instance_name="a")
    calls = []
    build = adapter._build_table
    monkeypatch.setattr(adapter, "_build_table", lambda c: calls.append(c) or build(c))
    second = cls(instance_name="b")
    assert calls == [] and second._table is first._table
    # each instance has its own values and its own registry of pythonfmu variables
    assert second.vars is not first.vars and list(second.vars) == list(range(len(cls.VARIABLES)))
    assert [v.value_reference for v in second.vars.values()] == list(range(len(cls.VARIABLES)))
    name0 = second._param_names[0]
    setattr(second, name0, 123.0)
    assert getattr(first, name0) != 123.0


@pytest.mark.rule("fmus-table-once")
def test_a_subclass_has_its_own_table():
    class Base(_Toy):
        pass

    class Sub(Base):
        VARIABLES = _Toy.VARIABLES + (out("w", "m", "another", lambda s: 2.0),)

    base, sub = Base(instance_name="b"), Sub(instance_name="s")
    assert base._table is not sub._table
    assert "w" in sub._names and "w" not in base._names


# -- no exec, no branch on the binary -----------------------------------------------------------------
def _calls_and_names(path: Path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    calls = {
        n.func.id
        for n in ast.walk(tree)
        if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)
    }
    names = {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)} | {
        n.id for n in ast.walk(tree) if isinstance(n, ast.Name)
    }
    return calls, names


@pytest.mark.parametrize(
    "path",
    sorted(SUPPORT.glob("*.py")) + sorted(Path(fmus.__file__).parent.glob("*/biglide_*_fmu.py")),
    ids=lambda p: p.name,
)
@pytest.mark.rule("fmus-no-exec")
def test_no_exec_and_no_branch_on_the_binary(path):
    calls, names = _calls_and_names(path)
    assert not calls & {"exec", "eval", "compile"}, path
    assert "_fmi2_shim" not in names, f"{path.name} branches on which binary runs it"


def test_in_process_statuses_are_the_native_binarys():
    """Without any binary setting an attribute, do_step answers with FMI statuses: 3 for an
    error, 2 for a rejected step, 1 for a controller's step on the safe command."""
    obj = _stepping(_Toy)
    obj.u = math.nan
    assert obj.do_step(0.0, 0.5) == int(Fmi2Status.error)
    assert "fmi2DoStep returns fmi2Error, fault_code = 2" in obj.log_queue[-1].msg
    assert obj.do_step(0.5, 0.5) == int(Fmi2Status.error)  # refused: latched
    obj = _stepping(_Toy)
    obj.u = -1.0
    assert obj.do_step(0.0, 0.5) == int(Fmi2Status.discard)
    ctrl = _stepping(fmus.load_class("BiglideCtcController"))
    ctrl.set_real((ctrl._names.index("q1"),), [0.0])  # outside the rails: the safe command
    ctrl.log_queue.clear()
    assert ctrl.do_step(0.0, 1e-4) == int(Fmi2Status.warning)
    assert "fmi2DoStep returns fmi2Warning" in ctrl.log_queue[0].msg
    bad = _Toy(instance_name="bad")
    bad.k = -1.0
    bad.setup_experiment(0.0)
    bad.enter_initialization_mode()
    assert bad.exit_initialization_mode() is False
    assert "(fmi2ExitInitializationMode returns fmi2Error)" in bad.log_queue[-1].msg


@pytest.mark.rule("fmus-messages-verbatim")
def test_a_percent_sign_is_logged_as_is():
    """The native runtime passes messages as ("%s", message): nothing to escape."""
    obj = _stepping(_Toy)
    obj.log("100% done")
    assert obj.log_queue[-1].msg == "100% done"


# -- the readers ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", FMU_CLASSES)
def test_readers_equal_the_getters_loop(name):
    cls = fmus.load_class(name)
    obj = _stepping(cls)
    for k in range(3):
        for kind in ("Real", "Integer", "Boolean"):
            table = obj._get_run[kind]
            every = tuple(vr for vr, g in enumerate(table) if g is not None)
            outputs = obj._outputs_of.get(kind, ())
            for vrs in (every, outputs, every[::-1], every[:1], every[1::2], every[:2] * 2, ()):
                vrs = tuple(vrs)
                got = getattr(
                    obj,
                    {"Real": "get_real", "Integer": "get_integer", "Boolean": "get_boolean"}[kind],
                )(vrs)
                assert _same(got, _loop(obj, kind, vrs)), (kind, vrs)
                if kind != "Boolean" and all(vr in outputs for vr in vrs) and vrs:
                    assert _same(obj._native_output_values(kind, vrs), got)
        assert not [m for m in obj.log_queue if m.status >= Fmi2Status.error]
        _drive(obj, k)
        assert obj.do_step(k * 1e-4, 1e-4) in (True, int(Fmi2Status.warning))


def test_a_reader_of_another_type_or_an_unknown_reference_is_none():
    obj = _stepping(_Toy)
    y, n = obj._names.index("y"), obj._names.index("n")
    assert obj._reader("Real", (y, n)) is None  # n is an Integer
    assert obj._reader("Real", (y, 999)) is None
    assert obj._reader("Real", [y]) is None  # a list: the getters' loop answers
    assert obj.get_real([y, 999])[0] == 0.5 and "vr 999" in obj.log_queue[-1].msg


def test_outside_step_mode_the_getters_answer():
    """Before initialisation the outputs are evaluated on a model built on demand (guarded
    getters), not by the step-mode readers; the runtime is told to ask the getters."""
    obj = _Toy(instance_name="early")
    y = obj._names.index("y")
    assert obj._native_output_values("Real", (y,)) is None
    assert obj.get_real((y,)) == [0.5]
    obj.k = -1.0
    obj._stale = True
    assert math.isnan(obj.get_real((y,))[0])


# -- the writers ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ("BiglidePlant", "BiglidePdcController", "BiglideCtcController"))
def test_the_writer_equals_the_setters(name):
    cls = fmus.load_class(name)
    fast, slow = _stepping(cls, "fast"), _stepping(cls, "slow")
    inputs = tuple(
        vr
        for vr, s in enumerate(fast._real_set)
        if s is not None and cls.VARIABLES[vr].causality == "input"
    )
    for vrs in (inputs, inputs[::-1], inputs[:1] * 3):
        values = [0.001 * (i + 1) + 0.05 for i in range(len(vrs))]
        fast.set_real(vrs, values)
        assert vrs
        for vr, v in zip(vrs, values):
            slow._real_set[vr](slow, v)
        assert [getattr(fast, n) for n in fast._input_names] == [
            getattr(slow, n) for n in slow._input_names
        ]
        assert fast._last_set[0] is vrs and fast._last_set[1] is not False


def test_an_input_behind_a_descriptor_is_set_through_its_setter():
    class Watched(_Toy):
        seen = []

        @property
        def u(self):
            return self.__dict__.get("_u", 0.0)

        @u.setter
        def u(self, value):
            type(self).seen.append(value)
            self.__dict__["_u"] = value

    obj = _stepping(Watched)
    vr = obj._names.index("u")
    obj.set_real((vr,), [0.25])
    assert Watched.seen[-1] == 0.25 and obj.u == 0.25 and obj._last_set[1] is False


# -- a toy adapter ---------------------------------------------------------------------------------------
class _Rejected(Exception):
    pass


class _ToyModel:
    def __init__(self, k):
        if k < 0:
            raise ValueError(f"k={k!r} must be >= 0")
        self.k, self.t, self.y = k, 0.0, 0.5

    def step(self, h, u):
        if u != u:
            raise ValueError("u is NaN")
        if u < 0:
            raise _Rejected("u < 0: try smaller")
        self.t += h
        self.y += h * u

    def get_state(self):
        return (self.t, self.y)

    def set_state(self, state):
        self.t, self.y = state


class _Toy(FmuAdapter):
    VARIABLES = (
        inp("u", "N", "input", 0.0),
        out("y", "m", "output", "_model.y"),
        out("n", "", "count", lambda s: 7, type="Integer"),
        out("ok", "", "flag", lambda s: 1, type="Boolean", needs_model=False),
        par("k", "N/m", "stiffness", 1.0),
        FAULT_CODE,
    )
    DISCARD_EXCEPTIONS = (_Rejected,)

    def _create_model(self):
        return _ToyModel(self.k)

    def _advance(self, current_time, step_size):
        self._model.step(step_size, self.u)


def _drive(obj, k: int) -> None:
    names = obj._input_names
    if "Gamma1" in names and "q1" not in names:
        obj.set_real(
            (obj._names.index("Gamma1"), obj._names.index("Gamma2")), [3.0 * math.cos(k), -2.0]
        )
    elif "q1" in names:
        q1 = START.q1_ref + (0.5 if k == 1 else 1e-4 * math.sin(k))
        obj.set_real((obj._names.index("q1"), obj._names.index("dq1")), [q1, 0.01 * math.cos(k)])
