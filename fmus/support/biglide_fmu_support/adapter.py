"""The generic FMU adapter: one variable table per class, one model call per step, no escaping exception.

The FMUs are pythonfmu slaves (:class:`pythonfmu.Fmi2Slave`: pythonfmu builds them and writes
their modelDescription) run by the project's native binary (``fmus/native/``: the loader, the
FMI 2.0 and 3.0 fronts and the Python runtime ``biglide_pyrt.c``), which calls the callbacks
below. What the adapter relies on from that runtime:

* ``do_step`` returns an FMI status: ``True`` / None = fmi2OK, 1 = fmi2Warning (a controller's
  step on the safe command), 2 = fmi2Discard (a rejected step, ``fault_code`` 1), 3 = fmi2Error
  (a fault that latches the instance, ``fault_code`` 2 or 3); ``exit_initialization_mode``
  returning False gives fmi2Error;
* the log queue is flushed to the importer's logger as ``("%s", message)`` (no ``%`` escaping),
  and a call returns the worst status it logged;
* an exception escaping a callback would give fmi2Error with its traceback: safe, but the
  importer learns less than the adapter can tell it. So the exception policy is stated once, in
  :func:`_never_raises`: every callback (:data:`CALLBACKS`) is wrapped by it, so no exception
  escapes; a failure logs one message with status Error ("<FMI function> failed at t=... s:
  <type>: <message>", or the callback's own, more detailed diagnosis) and returns a defined value
  (getters: one failed value per value reference, NaN for Real; setters: nothing; do_step: the
  status of a failed step; the state functions: an unusable state that fmi2SetFMUstate refuses
  with a logged error). A subclass's override of a callback is wrapped the same way when the
  class is created;
* under the FMI 3.0 front (``fmus/native/biglide_fmi3.c``) the runtime sets ``_fmi_version = 3``
  on the instance, and the messages name the FMI 3.0 functions and statuses
  (:data:`_FMI3_NAMES`, :meth:`FmuAdapter._fmi`);
* the runtime reads all the outputs of a type in one call per change of state
  (:meth:`FmuAdapter._native_output_values`): the same reader as the getters' in step mode,
  :func:`_make_reader` (one fast output path).

The variable table (value references, getters, setters, pythonfmu's variables) is built once
per class, at its first instance (:func:`_build_table`). The FMU-state functions save the
complete tuple (mode, fault, inputs, parameters, the model's own ``get_state()``), serialised as
JSON (floats round-trip exactly through ``repr``).
"""

from __future__ import annotations

import functools
import inspect
import json
import os
import re
import traceback
from abc import abstractmethod
from collections.abc import Callable
from enum import IntEnum
from operator import attrgetter
from typing import Any, NamedTuple

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status

__all__ = [
    "Var",
    "inp",
    "out",
    "par",
    "FmuAdapter",
    "FaultCode",
    "FAULT_CODE",
    "FAULT_NONE",
    "FAULT_DISCARD",
    "FAULT_ERROR",
    "FAULT_INIT",
    "STATE_FORMAT",
    "CALLBACKS",
]

_NAN = float("nan")
_INF = float("inf")


class FaultCode(IntEnum):
    """The values of the ``fault_code`` output (an FMI Integer: the getters return plain ints)."""

    NONE = 0  #: no fault (the last step succeeded)
    DISCARD = 1  #: the last step was rejected, the state is unchanged; a smaller step may succeed
    ERROR = 2  #: a step failed (bad input, left the workspace, ...): the instance refuses to go on
    INIT = 3  #: exit_initialization_mode failed (invalid parameters): the instance refuses to step


# The former names of the fault codes (kept importable).
FAULT_NONE, FAULT_DISCARD, FAULT_ERROR, FAULT_INIT = (
    FaultCode.NONE,
    FaultCode.DISCARD,
    FaultCode.ERROR,
    FaultCode.INIT,
)

#: Tag of the saved FMU state (first element of the tuple; checked on restore).
STATE_FORMAT = "biglide-fmu-state/1"


class _Mode(IntEnum):
    """The instance's life-cycle mode (saved in the FMU state as its int)."""

    INSTANTIATED = 0
    INITIALIZING = 1
    STEPPING = 2
    TERMINATED = 3

    @property
    def label(self) -> str:
        return ("instantiated", "initialization mode", "step mode", "terminated")[self]


_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_CAUSALITIES = {
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
    "parameter": Fmi2Causality.parameter,
}
_VARIABILITIES = {v.name: v for v in Fmi2Variability}
_FAILED_VALUE = {"Real": _NAN, "Integer": 0, "Boolean": False}
_ATTRIBUTE_PATH = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
_FAST_CACHE_SIZE = 32

#: The FMI functions and statuses the messages name: the FMI 2.0 name (the one the code uses, and
#: every message says under FMI 2.0) -> its FMI 3.0 counterpart, for an instance the project's
#: FMI 3.0 binary runs (``_fmi_version`` 3, see :meth:`FmuAdapter._fmi`). That binary maps its
#: functions onto the same callbacks (fmus/native/biglide_fmi3.c): Float64 onto the Reals, Int32
#: and UInt32 onto the Integers (``(name, "UInt32")``: for the variables declared UInt32), and
#: fmi3EnterInitializationMode onto setup_experiment and enter_initialization_mode.
_FMI3_NAMES = {
    "fmi2GetReal": "fmi3GetFloat64",
    "fmi2SetReal": "fmi3SetFloat64",
    "fmi2GetInteger": "fmi3GetInt32",
    "fmi2SetInteger": "fmi3SetInt32",
    ("fmi2GetInteger", "UInt32"): "fmi3GetUInt32",
    ("fmi2SetInteger", "UInt32"): "fmi3SetUInt32",
    "fmi2GetBoolean": "fmi3GetBoolean",
    "fmi2SetBoolean": "fmi3SetBoolean",
    "fmi2GetString": "fmi3GetString",
    "fmi2SetString": "fmi3SetString",
    "fmi2SetupExperiment": "fmi3EnterInitializationMode",
    "fmi2EnterInitializationMode": "fmi3EnterInitializationMode",
    "fmi2ExitInitializationMode": "fmi3ExitInitializationMode",
    "fmi2Terminate": "fmi3Terminate",
    "fmi2Reset": "fmi3Reset",
    "fmi2DoStep": "fmi3DoStep",
    "fmi2GetFMUstate": "fmi3GetFMUState",
    "fmi2SetFMUstate": "fmi3SetFMUState",
    "fmi2SerializeFMUstate": "fmi3SerializeFMUState",
    "fmi2DeSerializeFMUstate": "fmi3DeserializeFMUState",
    "fmi2OK": "fmi3OK",
    "fmi2Warning": "fmi3Warning",
    "fmi2Discard": "fmi3Discard",
    "fmi2Error": "fmi3Error",
    "fmi2Fatal": "fmi3Fatal",
}
#: The table of variables the build writes into an FMU's resources (the binaries read it too):
#: one line per variable, "<value reference> <declared type> ...".
_VARIABLES_FILE = "biglide_variables.txt"


class Var(NamedTuple):
    """One FMU variable of an adapter's table.

    ``get`` (outputs only): an attribute path on the adapter (``"_model.q1"``) or a callable
    ``f(adapter)``. Inputs and parameters are plain attributes of the adapter named after the
    variable, initialised to ``start``. ``needs_model``: the output is computed from the model (so
    before initialisation it is evaluated on a model built from the current parameters).
    """

    name: str
    causality: str  # "input" | "output" | "parameter"
    unit: str  # "" for none; SI symbols, e.g. "N", "m/s", "N.s/m", "kg.m2", "1"
    description: str
    start: Any = None
    get: str | Callable[[Any], Any] | None = None
    type: str = "Real"  # "Real" | "Integer" | "Boolean"
    variability: str | None = None  # default: parameter fixed, Real continuous, else discrete
    needs_model: bool = True
    min: float | None = None  # Real: the modelDescription's (inclusive) min/max; importers check
    max: float | None = None


def inp(name: str, unit: str, description: str, start: Any = 0.0, type: str = "Real") -> Var:
    """An input (continuous if Real, discrete otherwise) with its start value."""
    return Var(name, "input", unit, description, start, None, type)


def out(
    name: str,
    unit: str,
    description: str,
    get: str | Callable[[Any], Any],
    type: str = "Real",
    needs_model: bool = True,
) -> Var:
    """An output computed by ``get`` (attribute path on the adapter, or callable of the adapter)."""
    return Var(name, "output", unit, description, None, get, type, None, needs_model)


def par(
    name: str,
    unit: str,
    description: str,
    start: Any,
    type: str = "Real",
    min: float | None = None,
    max: float | None = None,
) -> Var:
    """A fixed parameter (settable until exit_initialization_mode); ``min``/``max`` (Real) are
    declared in the modelDescription, so that a master can refuse a bad value before it runs."""
    return Var(name, "parameter", unit, description, start, None, type, "fixed", True, min, max)


#: The standard fault indicator output (add it to an adapter's VARIABLES to expose it).
FAULT_CODE = out(
    "fault_code",
    "",
    "0 ok; 1 last step rejected (state unchanged; a smaller communication step may succeed); "
    "2 a step failed (bad input, workspace left, ...): the instance refuses to step until a saved "
    "FMU state is restored or it is reset; 3 initialisation failed (invalid parameters). "
    "fmi2DoStep returns fmi2Error for 2 and 3 (fmi2Discard for 1); this output tells which kind it was",
    get="_fault",
    type="Integer",
    needs_model=False,
)


class _UnitReal(Real):
    """A pythonfmu Real that writes its ``unit`` and an exact (``repr``) start value."""

    def __init__(
        self,
        name: str,
        unit: str,
        start: Any = None,
        min: float | None = None,
        max: float | None = None,
        **kwargs,
    ):
        super().__init__(name, start=start, **kwargs)
        self._unit = unit
        self._min, self._max = min, max

    def to_xml(self):
        element = super().to_xml()
        child = element.find("Real")
        if self._unit:
            child.set("unit", self._unit)
        if self._min is not None:
            child.set("min", repr(float(self._min)))
        if self._max is not None:
            child.set("max", repr(float(self._max)))
        if self.start is not None:
            child.set("start", repr(float(self.start)))
        return element


def _setter_of(name: str) -> Callable[[Any, Any], None]:
    def set_input(adapter, value, _name=name):
        setattr(adapter, _name, value)

    return set_input


def _parameter_setter_of(name: str) -> Callable[[Any, Any], None]:
    def set_parameter(adapter, value, _name=name):
        adapter._set_parameter(_name, value)

    return set_parameter


def _model_guarded(getter: Callable[[Any], Any], failed: Any) -> Callable[[Any], Any]:
    """Before initialisation: evaluate on a model built from the current parameters (or ``failed``)."""

    def get(adapter, _getter=getter, _failed=failed):
        return _getter(adapter) if adapter._ensure_model() is not None else _failed

    return get


# -- the variable table, built once per class --------------------------------------------------
class _Table(NamedTuple):
    """What an adapter class derives from its ``VARIABLES`` (:func:`_build_table`); value
    references are the positions in ``VARIABLES`` (pythonfmu numbers registered variables so).
    Per type (``"Real"``, ``"Integer"``, ``"Boolean"``), tuples indexed by value reference, None
    where the variable is of another type."""

    names: tuple  # of every variable, by value reference
    input_names: tuple
    param_names: tuple
    starts: tuple  # (name, start value) of the inputs and parameters: the instance's attributes
    scalars: tuple  # (value reference, pythonfmu's variable): shared, each instance's ``vars``
    get_run: dict  # type -> getters in step mode
    get_init: dict  # type -> getters before it (outputs evaluated on a model built on demand)
    paths: dict  # type -> the attribute path a getter reads, or None (a callable)
    setters: dict  # type -> setter(adapter, value), None for an output
    input_attrs: tuple  # by value reference: the attribute a Real input sets, else None
    outputs_of: dict  # "Real"/"Integer" -> the outputs' value references, in order
    rows: dict  # type -> OUTPUT_ROWS' row function (checked against outputs_of)


def _build_table(cls: type) -> _Table:
    """The :class:`_Table` of adapter class ``cls`` (TypeError/ValueError for a bad table)."""
    variables = cls.VARIABLES
    n = len(variables)
    get_run = {t: [None] * n for t in _TYPES}
    get_init = {t: [None] * n for t in _TYPES}
    setters = {t: [None] * n for t in _TYPES}
    paths = {t: [None] * n for t in _TYPES}
    input_attrs = [None] * n
    outputs_of: dict[str, list[int]] = {"Real": [], "Integer": []}
    starts, scalars = [], []
    for vr, v in enumerate(variables):
        if v.type not in _TYPES:
            raise TypeError(f"variable {v.name}: unsupported type {v.type!r}")
        kind = _TYPES[v.type]
        causality = _CAUSALITIES.get(v.causality)
        variability = v.variability or (
            "fixed"
            if v.causality == "parameter"
            else "continuous"
            if v.type == "Real"
            else "discrete"
        )
        extra = {}
        if v.causality == "parameter":
            extra["initial"] = Fmi2Initial.exact
        if v.causality in ("input", "parameter"):
            if v.start is None:
                raise ValueError(f"variable {v.name}: an {v.causality} needs a start value")
            starts.append((v.name, v.start))
            getter = guarded = attrgetter(v.name)
            path = v.name
            if v.causality == "input":
                setter = _setter_of(v.name)
                if (
                    v.type == "Real"
                    and _ATTRIBUTE_PATH.match(v.name)
                    and "." not in v.name
                    and not hasattr(getattr(cls, v.name, None), "__set__")
                ):
                    input_attrs[vr] = (
                        v.name
                    )  # a plain instance attribute: set_real's writer may set it
            else:
                setter = _parameter_setter_of(v.name)
        elif v.causality == "output":
            if v.get is None:
                raise ValueError(f"output {v.name}: needs get=")
            getter = attrgetter(v.get) if isinstance(v.get, str) else v.get
            path = v.get if isinstance(v.get, str) else None
            setter = None
            guarded = _model_guarded(getter, _FAILED_VALUE[v.type]) if v.needs_model else getter
            if v.type in outputs_of:
                outputs_of[v.type].append(vr)
        else:
            raise ValueError(f"variable {v.name}: unsupported causality {v.causality!r}")
        if kind is Real:
            sv = _UnitReal(
                v.name,
                v.unit,
                causality=causality,
                description=v.description,
                variability=_VARIABILITIES[variability],
                getter=lambda: None,
                min=v.min,
                max=v.max,
                **extra,
            )
        else:
            sv = kind(
                v.name,
                causality=causality,
                description=v.description,
                variability=_VARIABILITIES[variability],
                getter=lambda: None,
                **extra,
            )
        sv.setter = lambda value: None  # pythonfmu's own paths are not used (overridden)
        sv.value_reference = vr  # what pythonfmu's register_variable gives the vr-th variable
        scalars.append((vr, sv))
        get_run[v.type][vr] = getter
        get_init[v.type][vr] = guarded
        paths[v.type][vr] = path if path and _ATTRIBUTE_PATH.match(path) else None
        setters[v.type][vr] = setter
    names = tuple(v.name for v in variables)
    outputs = {k: tuple(vrs) for k, vrs in outputs_of.items()}
    rows = {}
    for kind, (row_names, row) in cls.OUTPUT_ROWS.items():
        expected = tuple(names[vr] for vr in outputs.get(kind, ()))
        if tuple(row_names) != expected or not callable(row):
            raise TypeError(
                f"{cls.__name__}.OUTPUT_ROWS[{kind!r}] names {tuple(row_names)}, "
                f"expected the {kind} outputs in value-reference order {expected}"
            )
        rows[kind] = row
    return _Table(
        names=names,
        input_names=tuple(v.name for v in variables if v.causality == "input"),
        param_names=tuple(v.name for v in variables if v.causality == "parameter"),
        starts=tuple(starts),
        scalars=tuple(scalars),
        get_run={t: tuple(g) for t, g in get_run.items()},
        get_init={t: tuple(g) for t, g in get_init.items()},
        paths={t: tuple(p) for t, p in paths.items()},
        setters={t: tuple(g) for t, g in setters.items()},
        input_attrs=tuple(input_attrs),
        outputs_of=outputs,
        rows=rows,
    )


#: How a reader converts the values of each type (what the getters' loops do).
_CONVERT = {"Real": None, "Integer": int, "Boolean": bool}


def _make_reader(table: _Table, kind: str, vrs: tuple):
    """``f(adapter) -> list``: the values of the variables ``vrs`` of ``kind`` in step mode,
    equal to the getters' loop ``[getter(adapter) for ...]`` (converted by ``int`` / ``bool``
    for Integer / Boolean), or None if a reference is not a variable of that type.

    All of the type's outputs in order: the class's ``OUTPUT_ROWS`` row if it has one (one call
    into the model). Otherwise, references that all read attribute paths: one
    ``operator.attrgetter`` of those paths (the lookups in C); else the getters, one call each.
    """
    getters = table.get_run[kind]
    for vr in vrs:
        if type(vr) is not int or not 0 <= vr < len(getters) or getters[vr] is None:
            return None
    if kind in table.rows and vrs == table.outputs_of.get(kind):
        return table.rows[kind]
    convert = _CONVERT[kind]
    paths = [table.paths[kind][vr] for vr in vrs]
    if vrs and all(paths):
        if len(paths) == 1:  # attrgetter of one path returns the value itself, not a tuple
            one = attrgetter(paths[0])
            if convert is None:
                return lambda adapter: [one(adapter)]
            return lambda adapter: [convert(one(adapter))]
        many = attrgetter(*paths)
        if convert is None:
            return lambda adapter: list(many(adapter))
        return lambda adapter: [convert(x) for x in many(adapter)]
    chosen = tuple(getters[vr] for vr in vrs)
    if convert is None:
        return lambda adapter: [g(adapter) for g in chosen]
    return lambda adapter: [convert(g(adapter)) for g in chosen]


def _make_writer(table: _Table, vrs: tuple):
    """``f(adapter, values)``: what the setters of the Real inputs ``vrs`` do one after the
    other (a later duplicate reference wins), or False if a reference is not a Real input set
    as a plain instance attribute (set_real then calls the setters). Stores into the instance's
    ``__dict__``: the inputs are plain attributes (no class descriptor, checked when the table is
    built), so this is what ``setattr`` does for each."""
    attrs = table.input_attrs
    names = []
    for vr in vrs:
        name = attrs[vr] if type(vr) is int and 0 <= vr < len(attrs) else None
        if name is None:
            return False
        names.append(name)
    if not names:
        return False
    names = tuple(names)
    n = len(names)

    # a loop of dict stores (compiled with the adapter: C calls) rather than dict.update(zip()):
    # set_real runs at every step, and this is about three times cheaper
    def write(adapter, values):
        d = adapter.__dict__
        for i in range(n):
            d[names[i]] = values[i]

    return write


def _tuplify(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_tuplify(v) for v in value)
    return value


# -- the exception policy -------------------------------------------------------------------------
#: The methods the native runtime calls. Each is wrapped by
#: :func:`_never_raises` in :class:`FmuAdapter`, and so is a subclass's override of one.
CALLBACKS = (
    "setup_experiment",
    "enter_initialization_mode",
    "exit_initialization_mode",
    "terminate",
    "do_step",
    "get_real",
    "get_integer",
    "get_boolean",
    "get_string",
    "set_real",
    "set_integer",
    "set_boolean",
    "set_string",
    "_get_fmu_state",
    "_set_fmu_state",
    "_fmu_state_to_bytes",
    "_fmu_state_from_bytes",
)


class _Policy(NamedTuple):
    what: str
    fallback: Any
    recover: Callable[..., Any] | None
    then: str
    static: bool


def _never_raises(
    what: str,
    fallback: Any = None,
    *,
    recover: Callable[..., Any] | None = None,
    then: str = "",
    static: bool = False,
) -> Callable[[Callable], Callable]:
    """The adapter's exception policy, stated once: a method wrapped by this never raises.

    No Python exception reaches the native runtime: there one would become ``fmi2Error`` with the
    traceback logged (safe, but the importer learns less than the adapter can tell it). When the
    wrapped method raises an ``Exception``:

    1. ``recover(self, exc, *args)``, if given, handles it: the callback's own diagnosis, which
       logs its message (status Error) and returns the callback's result;
    2. otherwise, or if ``recover`` raises in turn, ``"<what> failed at t=<t> s: <ExcType>:
       <message>[; <then>]"`` is logged with status Error and ``fallback`` is returned
       (``fallback(self, *args)`` if it is callable; use immutable values, they are shared).

    So every failure leaves one logged message and a defined result. ``what`` names the callback
    in messages (its FMI function). ``static=True`` wraps a staticmethod's function (there is no
    instance to log to): ``recover(exc, *args)``, and the result must carry the failure (the
    state functions return an unusable state, which fmi2SetFMUstate refuses with a logged error).
    A ``BaseException`` that is no ``Exception`` (KeyboardInterrupt, SystemExit) is not caught.

    Cost: one Python call per callback, 20-30 ns (CPython 3.11: under 0.1 us per plant step of
    set_real + do_step + get_real, so the per-step callbacks are wrapped too). Methods of one or
    two plain arguments besides ``self`` (get_real, set_real, do_step, ...) get a wrapper of
    exactly that arity, called positionally as the glue does: a ``*args`` wrapper costs several
    times more.
    """
    policy = _Policy(what, fallback, recover, then, static)
    return lambda method: _guard(method, policy)


def _guard(method: Callable, policy: _Policy) -> Callable:
    params = list(inspect.signature(method).parameters.values())
    plain = all(p.kind is p.POSITIONAL_OR_KEYWORD and p.default is p.empty for p in params)
    if plain and len(params) == 2:

        def guarded(obj, a):
            try:
                return method(obj, a)
            except Exception as exc:
                return _failure(policy, (obj, a), {}, exc)
    elif plain and len(params) == 3:

        def guarded(obj, a, b):
            try:
                return method(obj, a, b)
            except Exception as exc:
                return _failure(policy, (obj, a, b), {}, exc)
    else:

        def guarded(*args, **kwargs):
            try:
                return method(*args, **kwargs)
            except Exception as exc:
                return _failure(policy, args, kwargs, exc)

    functools.update_wrapper(guarded, method)
    guarded.__never_raises__ = policy
    return guarded


def _failure(policy: _Policy, args: tuple, kwargs: dict, exc: Exception) -> Any:
    """What a wrapped method does after ``exc`` (see :func:`_never_raises`)."""
    head, rest = ((), args) if policy.static else (args[:1], args[1:])
    note = ""
    if policy.recover is not None:
        try:
            return policy.recover(*head, exc, *rest, **kwargs)
        except Exception as second:
            note = f" (its diagnosis failed too: {type(second).__name__})"
    try:
        result = (
            policy.fallback(*head, *rest, **kwargs)
            if callable(policy.fallback)
            else policy.fallback
        )
    except Exception:
        result = None
    if head:
        self = head[0]
        then = f"; {policy.then}" if policy.then else ""
        what = self._fmi(policy.what, *rest[:1])
        try:
            text = f"{what} failed at t={self._time_for_log()!r} s: {self._describe_exception(exc)}"
        except Exception:  # str(exc) itself raised
            text = f"{what} failed: {type(exc).__name__}"
        self._log_error(text + note + then)
    return result


def _policy_of(cls: type, name: str) -> _Policy | None:
    """The policy of the nearest base class's ``name`` (None if it has none)."""
    for base in cls.__mro__[1:]:
        if name in base.__dict__:
            attr = base.__dict__[name]
            return getattr(getattr(attr, "__func__", attr), "__never_raises__", None)
    return None


def _failed_values(type_name: str) -> Callable[[Any, Any], list]:
    """A getter's fallback: the type's failed value for each value reference."""
    value = _FAILED_VALUE[type_name]
    return lambda self, vrs: [value] * len(vrs)


def _getter_diagnosis(what: str, type_name: str) -> Callable[..., list]:
    return lambda self, exc, vrs: self._get_failed(what, type_name, vrs, exc)


def _setter_diagnosis(what: str, type_name: str) -> Callable[..., None]:
    return lambda self, exc, vrs, values: self._set_failed(what, type_name, vrs, values, exc)


@_never_raises(
    "fmi2SerializeFMUstate",
    b"null",
    static=True,
    recover=lambda exc, state: json.dumps(
        ["invalid", f"cannot serialise the FMU state: {exc}"]
    ).encode("utf-8"),
)
def _state_to_bytes(state) -> bytes:
    return json.dumps(state, separators=(",", ":"), allow_nan=True).encode("utf-8")


@_never_raises(
    "fmi2DeSerializeFMUstate",
    ("invalid", "cannot deserialise the FMU state"),
    static=True,
    recover=lambda exc, data: (
        "invalid",
        f"cannot deserialise the FMU state: {type(exc).__name__}: {exc}",
    ),
)
def _state_from_bytes(data) -> Any:
    return _tuplify(json.loads(bytes(data).decode("utf-8")))


class FmuAdapter(Fmi2Slave):
    """Base class of the project's FMUs: registration from ``VARIABLES``, callbacks that never raise.

    Subclasses define ``VARIABLES`` (a tuple of :class:`Var`), :meth:`_create_model` (build the
    model from the current parameter attributes; may raise, e.g. ValueError on invalid
    parameters) and :meth:`_advance` (one call into the model per communication step). Exception
    classes listed in ``DISCARD_EXCEPTIONS`` are faults where a smaller step may succeed (the
    model must have left its state untouched); every other exception from ``_advance`` is an
    error that latches the instance. An exception with ``time``, ``cause`` and ``state``
    attributes (like ``biglide.plant.PlantError``) is reported with them.

    The model must offer ``get_state() -> tuple`` and ``set_state(tuple)`` (complete state, JSON
    types only) for the FMU-state functions; override :meth:`_model_get_state` /
    :meth:`_model_set_state` otherwise.

    Every method in :data:`CALLBACKS` follows :func:`_never_raises`; a subclass that overrides one
    gets its override wrapped with the same policy when the class is created.
    """

    VARIABLES: tuple[Var, ...] = ()
    DISCARD_EXCEPTIONS: tuple[type[BaseException], ...] = ()
    #: Optional batch reads of ALL the outputs of one type, ``{"Real": (names, row), ...}``:
    #: ``row(adapter)`` returns their values as a list in value-reference order (the order of
    #: ``VARIABLES``), equal to what their getters return; ``names`` lists those outputs, in
    #: that order (checked when the class's table is built, at its first instance: a mismatch is
    #: a TypeError). In step mode the reader of all the outputs of that type (every read of
    #: them: the getters and the native runtime's, :func:`_make_reader`), so that a compiled
    #: model can give them in one C call; any failure falls back to the getters' loop, which
    #: reports it.
    OUTPUT_ROWS: dict = {}

    #: Incremented by every fmi2Set* call: lets a model cache what it computes from the inputs.
    inputs_version = 0
    #: The FMI version of the binary that runs the instance: set by the native runtime (3 under
    #: the FMI 3.0 binary); 2 otherwise. Decides which names the messages use (:meth:`_fmi`).
    _fmi_version = 2
    _uint32_vrs = None  # the value references declared UInt32 (FMI 3.0), read once

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        for name in CALLBACKS:
            attr = cls.__dict__.get(name)
            func = getattr(attr, "__func__", attr)
            if not callable(func) or hasattr(func, "__never_raises__"):
                continue
            policy = _policy_of(cls, name)
            static = isinstance(attr, staticmethod)
            if policy is None or policy.static != static:
                policy = _Policy(name, None, None, "", static)
            guarded = _guard(func, policy)
            setattr(cls, name, staticmethod(guarded) if static else guarded)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        table = type(self)._variable_table()
        self._table = table
        self._model: Any = None
        self._model_params: tuple | None = None
        self._stale = True
        self._mode = _Mode.INSTANTIATED
        self._blocked = True
        self._fault = FaultCode.NONE
        self._fault_message = ""
        self._start_time = 0.0
        self._last_model_error = ""
        # per instance: the variables' values and pythonfmu's registry (the builder writes the
        # modelDescription from it); everything derived from VARIABLES is the class's table
        for name, start in table.starts:
            setattr(self, name, start)
        # pythonfmu's register_variable, once per class: it numbers a variable (once only) and
        # would bind pythonfmu's getter and setter paths, which the callbacks below replace
        self.vars.update(table.scalars)
        self._readers: dict = {}  # (kind, vrs) -> reader (step mode only), see _reader
        self._last_read = {
            kind: (None, None) for kind in _TYPES
        }  # kind -> (vrs, reader) of the last read
        self._writers: dict = {}  # vrs -> writer of set_real, see _make_writer
        self._last_set = (None, None)  # (vrs, writer) of the last set_real
        self._use_getters(table.get_init)

    @classmethod
    def _variable_table(cls) -> _Table:
        """The class's :class:`_Table`, built from ``VARIABLES`` at its first instance and kept on
        the class (each class its own: looked up in ``cls.__dict__``, not inherited)."""
        table = cls.__dict__.get("_TABLE")
        if table is None:
            table = _build_table(cls)
            cls._TABLE = table
        return table

    @property
    def _input_names(self) -> tuple:
        return self._table.input_names

    @property
    def _param_names(self) -> tuple:
        return self._table.param_names

    @property
    def _names(self) -> tuple:
        return self._table.names

    @property
    def _get_run(self) -> dict:
        return self._table.get_run

    @property
    def _get_init(self) -> dict:
        return self._table.get_init

    @property
    def _outputs_of(self) -> dict:
        return self._table.outputs_of

    @property
    def _real_set(self) -> tuple:
        return self._table.setters["Real"]

    @property
    def _integer_set(self) -> tuple:
        return self._table.setters["Integer"]

    @property
    def _boolean_set(self) -> tuple:
        return self._table.setters["Boolean"]

    # -- hooks for subclasses ---------------------------------------------------------------
    @abstractmethod
    def _create_model(self) -> Any:
        """Build the model from the current parameter attributes (raise on invalid ones)."""

    def _advance(self, current_time: float, step_size: float) -> Any:
        """Advance the model by one communication step (one call into the model). Returns None;
        or, for a step that succeeded with a warning, ``int(Fmi2Status.warning)``, which do_step
        returns."""
        self._model.step(step_size)

    def _model_get_state(self) -> Any:
        return self._model.get_state()

    def _model_set_state(self, state: Any) -> None:
        self._model.set_state(state)

    def _model_time(self) -> float | None:
        return getattr(self._model, "t", None)

    def _use_getters(self, tables: dict) -> None:
        self._real_get = tables["Real"]
        self._integer_get = tables["Integer"]
        self._boolean_get = tables["Boolean"]
        # the readers read the step-mode table: only used while it is the current one
        self._fast_on = tables is self._table.get_run

    # -- the one fast output path ---------------------------------------------------------------
    def _reader(self, kind: str, vrs):
        """The reader of ``vrs`` (a tuple of value references of ``kind``) in step mode: a
        function ``f(self) -> list`` equal to the getters' loop (:func:`_make_reader`), or None if
        ``vrs`` is no tuple or a reference is not a variable of that type (the getters' loop then
        answers, and reports it). Made once per distinct tuple; the last one is found by
        identity, as the native runtime and most hosts pass the same tuple every step."""
        last = self._last_read[kind]
        if last[0] is vrs:
            return last[1]
        if type(vrs) is not tuple:
            return None
        key = (kind, vrs)
        f = self._readers.get(key)
        if f is None:
            if len(self._readers) >= _FAST_CACHE_SIZE:  # bounded: starts over when full
                self._readers.clear()
            f = self._readers[key] = _make_reader(self._table, kind, vrs)
        self._last_read[kind] = (vrs, f)
        return f

    # -- the native runtime's output cache (fmus/native/biglide_pyrt.c, OutCache) -------------
    def _native_outputs(self, kind: str = "Real") -> tuple:
        """The outputs of ``kind`` ("Real" or "Integer") that the native runtime reads in one
        call per change of state."""
        return self._outputs_of.get(kind, ())

    def _native_output_values(self, kind: str, vrs):
        """The values of ``vrs`` (outputs of ``kind``) now, or None when the runtime must ask
        :meth:`get_real` / :meth:`get_integer` instead (outside step mode, or a getter failed:
        those report it). Never raises nor logs."""
        if not self._fast_on:
            return None
        try:
            last = self._last_read[kind]
            f = last[1] if last[0] is vrs else self._reader(kind, vrs)
            return None if f is None else f(self)
        except Exception:
            return None

    def _native_output_rows(self, real_vrs, integer_vrs):
        """Both reads of the native runtime in one call (it asks so when both of its caches are
        stale): ``(_native_output_values("Real", real_vrs), _native_output_values("Integer",
        integer_vrs))``, each a list or None. Never raises nor logs (as that method)."""
        return self._native_output_values("Real", real_vrs), self._native_output_values(
            "Integer", integer_vrs
        )

    # -- logging ------------------------------------------------------------------------------
    def log(self, msg, status=Fmi2Status.ok, category=None, debug=None):
        """pythonfmu's log queue (the native runtime flushes it to the importer's logger as
        ``("%s", message)``: no ``%`` escaping)."""
        super().log(str(msg), status, category)

    def _log_error(self, msg: str) -> None:
        try:
            self.log(msg, Fmi2Status.error)
        except Exception:  # pragma: no cover - the policy's last resort: nothing left to tell
            pass

    def _describe_exception(self, exc: BaseException) -> str:
        text = f"{type(exc).__name__}: {exc}"
        return text

    def _fmi(self, name: str, vrs=()) -> str:
        """The FMI function or status ``name`` (its FMI 2.0 name) as the importer of this
        instance calls it: ``name`` itself under FMI 2.0, its :data:`_FMI3_NAMES` entry under
        FMI 3.0. ``vrs``: the value references of an Integer getter or setter call (its FMI 3.0
        function is the one of their declared type). Never raises."""
        if self._fmi_version != 3:
            return name
        try:
            if (name, "UInt32") in _FMI3_NAMES and self._declared_uint32(vrs):
                return _FMI3_NAMES[name, "UInt32"]
        except Exception:  # no readable table of variables: the Int32 name
            pass
        return _FMI3_NAMES.get(name, name)

    def _declared_uint32(self, vrs) -> bool:
        """Whether the FMI 3.0 FMU declares the first of ``vrs`` UInt32 (the binary passes one
        declared type per call), from the resources' table of variables (read once)."""
        table = self._uint32_vrs
        if table is None:
            with open(os.path.join(self.resources, _VARIABLES_FILE), encoding="utf-8") as f:
                rows = [line.split() for line in f]
            table = self._uint32_vrs = frozenset(
                int(r[0]) for r in rows if len(r) > 1 and r[1] == "UInt32"
            )
        return next(iter(vrs), None) in table

    # -- getters and setters --------------------------------------------------------------------
    @_never_raises(
        "fmi2GetReal",
        _failed_values("Real"),
        recover=_getter_diagnosis("fmi2GetReal", "Real"),
        then=f"returned {_FAILED_VALUE['Real']!r} for them",
    )
    def get_real(self, vrs):
        if self._fast_on:
            last = self._last_read["Real"]
            f = last[1] if last[0] is vrs else self._reader("Real", vrs)
            if f is not None:
                return f(self)
        g = self._real_get
        return [g[vr](self) for vr in vrs]

    @_never_raises(
        "fmi2GetInteger",
        _failed_values("Integer"),
        recover=_getter_diagnosis("fmi2GetInteger", "Integer"),
        then=f"returned {_FAILED_VALUE['Integer']!r} for them",
    )
    def get_integer(self, vrs):
        if self._fast_on:
            f = self._reader("Integer", vrs)
            if f is not None:
                return f(self)
        g = self._integer_get
        return [int(g[vr](self)) for vr in vrs]

    @_never_raises(
        "fmi2GetBoolean",
        _failed_values("Boolean"),
        recover=_getter_diagnosis("fmi2GetBoolean", "Boolean"),
        then=f"returned {_FAILED_VALUE['Boolean']!r} for them",
    )
    def get_boolean(self, vrs):
        if self._fast_on:
            f = self._reader("Boolean", vrs)
            if f is not None:
                return f(self)
        g = self._boolean_get
        return [bool(g[vr](self)) for vr in vrs]

    @_never_raises("fmi2GetString", lambda self, vrs: [""] * len(vrs))
    def get_string(self, vrs):
        self._log_error(
            f"{self._fmi('fmi2GetString')}: this FMU has no String variables "
            f"(value references {list(vrs)})"
        )
        return [""] * len(vrs)

    @_never_raises(
        "fmi2SetReal",
        recover=_setter_diagnosis("fmi2SetReal", "Real"),
        then="those values were ignored",
    )
    def set_real(self, vrs, values):
        self.inputs_version += 1
        if type(vrs) is tuple and len(vrs) == len(values):
            last = self._last_set
            if last[0] is vrs:  # the native runtime passes the same tuple while the host does
                f = last[1]
            else:
                f = self._writers.get(vrs)
                if f is None:
                    if len(self._writers) >= _FAST_CACHE_SIZE:  # bounded: starts over when full
                        self._writers.clear()
                    f = self._writers[vrs] = _make_writer(self._table, vrs)
                self._last_set = (vrs, f)
            if f is not False:
                f(self, values)
                return
        s = self._real_set
        for vr, value in zip(vrs, values):
            s[vr](self, value)

    @_never_raises(
        "fmi2SetInteger",
        recover=_setter_diagnosis("fmi2SetInteger", "Integer"),
        then="those values were ignored",
    )
    def set_integer(self, vrs, values):
        self.inputs_version += 1
        s = self._integer_set
        for vr, value in zip(vrs, values):
            s[vr](self, value)

    @_never_raises(
        "fmi2SetBoolean",
        recover=_setter_diagnosis("fmi2SetBoolean", "Boolean"),
        then="those values were ignored",
    )
    def set_boolean(self, vrs, values):
        self.inputs_version += 1
        s = self._boolean_set
        for vr, value in zip(vrs, values):
            s[vr](self, value)

    @_never_raises("fmi2SetString")
    def set_string(self, vrs, values):
        self._log_error(
            f"{self._fmi('fmi2SetString')}: this FMU has no String variables "
            f"(value references {list(vrs)})"
        )

    def _name_of(self, vr) -> str:
        try:
            return self._names[vr]
        except (IndexError, TypeError):
            return f"<unknown value reference {vr!r}>"

    def _get_failed(self, function: str, type_name: str, vrs, exc: BaseException) -> list:
        """A getter's diagnosis (its policy's ``recover``): which value references failed and why."""
        failed = _FAILED_VALUE[type_name]
        table = (
            self._get_init[type_name]
            if self._real_get is self._get_init["Real"]
            else self._get_run[type_name]
        )
        values, problems = [], []
        for vr in vrs:
            try:
                getter = table[vr] if isinstance(vr, int) and 0 <= vr < len(table) else None
                if getter is None:
                    raise TypeError(f"not a {type_name} variable of this FMU")
                value = getter(self)
                values.append(
                    int(value)
                    if type_name == "Integer"
                    else bool(value)
                    if type_name == "Boolean"
                    else value
                )
            except Exception as e:  # the diagnosis itself: one entry per failing reference
                values.append(failed)
                problems.append(f"{self._name_of(vr)} (vr {vr!r}): {self._describe_exception(e)}")
        self._log_error(
            f"{self._fmi(function, vrs)} failed at t={self._time_for_log()!r} s for "
            f"{'; '.join(problems) or self._describe_exception(exc)}; "
            f"returned {failed!r} for them"
        )
        return values

    def _set_failed(self, function: str, type_name: str, vrs, values, exc: BaseException) -> None:
        """A setter's diagnosis (its policy's ``recover``): sets what it can, names the rest."""
        table = {
            "Real": self._real_set,
            "Integer": self._integer_set,
            "Boolean": self._boolean_set,
        }[type_name]
        problems = []
        for vr, value in zip(vrs, values):
            try:
                setter = table[vr] if isinstance(vr, int) and 0 <= vr < len(table) else None
                if setter is None:
                    raise TypeError(f"not a settable {type_name} variable of this FMU")
                setter(self, value)
            except Exception as e:  # the diagnosis itself: one entry per failing reference
                problems.append(
                    f"{self._name_of(vr)} (vr {vr!r}) = {value!r}: {self._describe_exception(e)}"
                )
        self._log_error(
            f"{self._fmi(function, vrs)} failed at t={self._time_for_log()!r} s for "
            f"{'; '.join(problems) or exc}; "
            f"those values were ignored"
        )

    def _set_parameter(self, name: str, value: Any) -> None:
        if self._mode >= _Mode.STEPPING:
            if value != getattr(self, name):
                self._log_error(
                    f"parameter {name} is fixed: it cannot change after initialisation "
                    f"(keeps {getattr(self, name)!r}, ignored {value!r})"
                )
            return
        setattr(self, name, value)
        self._stale = True

    # -- model construction -----------------------------------------------------------------------
    def _parameter_values(self) -> tuple:
        return tuple(getattr(self, n) for n in self._param_names)

    def _ensure_model(self) -> Any:
        """Before initialisation: the model for the current parameters (None if they are invalid)."""
        if self._stale:
            self._stale = False
            try:
                self._model = self._create_model()
                self._model_params = self._parameter_values()
                self._last_model_error = ""
            except Exception as exc:  # invalid parameters: the outputs read as NaN (not a failure)
                self._model = None
                self._model_params = None
                text = self._describe_exception(exc)
                if text != self._last_model_error:
                    self._last_model_error = text
                    self.log(
                        f"outputs cannot be evaluated with the current parameters ({text}); "
                        f"they read as NaN until the parameters are valid",
                        Fmi2Status.warning,
                    )
        return self._model

    def _parameter_summary(self) -> str:
        defaults = {v.name: v.start for v in type(self).VARIABLES if v.causality == "parameter"}
        changed = [
            f"{n}={getattr(self, n)!r}"
            for n in self._param_names
            if getattr(self, n) != defaults[n]
        ]
        return ", ".join(changed) if changed else "all parameters at their defaults"

    def _state_summary(self) -> str:
        """Inputs and the Real outputs, for fault messages."""
        parts = [f"{n}={getattr(self, n)!r}" for n in self._input_names]
        for v in type(self).VARIABLES:
            if v.causality == "output" and v.type == "Real":
                try:
                    getter = attrgetter(v.get) if isinstance(v.get, str) else v.get
                    parts.append(f"{v.name}={getter(self)!r}")
                except Exception:  # an output the faulty state cannot give
                    parts.append(f"{v.name}=?")
        return ", ".join(parts)

    def _time_for_log(self) -> Any:
        """The current time for messages (the policy's messages too: must not raise)."""
        try:
            t = self._model_time()
            return self._start_time + t if t is not None else self._start_time
        except Exception:
            return self._start_time

    # -- life cycle -----------------------------------------------------------------------------
    @_never_raises(
        "fmi2SetupExperiment",
        recover=lambda self, exc, start_time, *_, **__: self._log_error(
            f"setup_experiment: bad start time {start_time!r}: {self._describe_exception(exc)}"
        ),
    )
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._start_time = float(start_time)

    @_never_raises("fmi2EnterInitializationMode")
    def enter_initialization_mode(self):
        self._mode = _Mode.INITIALIZING

    @_never_raises(
        "fmi2ExitInitializationMode", False, recover=lambda self, exc: self._init_failed(exc)
    )
    def exit_initialization_mode(self):
        if self._stale or self._model is None:
            self._stale = False
            self._model = self._create_model()
            self._model_params = self._parameter_values()
        self._mode = _Mode.STEPPING
        self._fault = FaultCode.NONE
        self._blocked = False
        self._use_getters(self._get_run)
        return True

    def _init_failed(self, exc: BaseException) -> bool:
        """exit_initialization_mode's diagnosis: latch FaultCode.INIT, log why; False."""
        self._model = None
        self._model_params = None
        self._mode = _Mode.STEPPING
        self._blocked = True
        self._fault = FaultCode.INIT
        self._fault_message = (
            f"initialisation failed at t={self._start_time!r} s: {self._describe_exception(exc)}. "
            f"State: not initialised; {self._parameter_summary()}"
        )
        how = f"({self._fmi('fmi2ExitInitializationMode')} returns {self._fmi('fmi2Error')})"
        self._log_error(
            f"exit_initialization_mode: {self._fault_message}. The instance will "
            f"refuse every step {how}"
        )
        return False

    @_never_raises("fmi2Terminate")
    def terminate(self):
        self._mode = _Mode.TERMINATED
        self._blocked = True

    @_never_raises(
        "fmi2DoStep",
        lambda self, t, h: self._step_error_result(),
        recover=lambda self, exc, t, h: self._step_raised(t, h, exc),
    )
    def do_step(self, current_time, step_size):
        if self._blocked:
            return self._refuse_step(current_time, step_size)
        if not 0.0 < step_size < _INF:
            return self._step_failed(
                current_time,
                step_size,
                FaultCode.ERROR,
                None,
                f"invalid communication step size h={step_size!r} s (must be finite and > 0)",
            )
        # an exception: _step_raised (the policy's recover); a status: a step that succeeded with a
        # note for the importer (fmi2Warning), see _advance
        status = self._advance(current_time, step_size)
        if self._fault:
            self._fault = FaultCode.NONE
        return True if status is None else status

    def _step_raised(self, current_time, step_size, exc: BaseException):
        """do_step's diagnosis: a ``DISCARD_EXCEPTIONS`` is a rejected step, anything else an error."""
        code = FaultCode.DISCARD if isinstance(exc, self.DISCARD_EXCEPTIONS) else FaultCode.ERROR
        return self._step_failed(current_time, step_size, code, exc)

    def _refuse_step(self, current_time, step_size):
        n = self._fmi
        if self._fault >= FaultCode.ERROR:
            why = f"the instance is in error state ({self._fault_message})"
            advice = f"restore a saved FMU state ({n('fmi2SetFMUstate')}) or reset the instance ({n('fmi2Reset')})"
        else:
            why = f"the instance is not in step mode (it is {self._mode.label})"
            advice = (
                f"call {n('fmi2ExitInitializationMode')} first"
                if self._mode < _Mode.STEPPING
                else "it was terminated"
            )
        self._log_error(
            f"{n('fmi2DoStep')} refused at t={current_time!r} s (h={step_size!r} s): {why}; {advice}"
        )
        return int(Fmi2Status.error)  # a refused step is an fmi2Error

    def _step_failed(
        self,
        current_time,
        step_size,
        code: FaultCode,
        exc: BaseException | None,
        cause: str | None = None,
    ):
        """Latch the fault (an error blocks the instance), log it; return do_step's result: the
        status 2 (fmi2Discard, fault_code 1) or 3 (fmi2Error, fault_code 2 or 3)."""
        self._fault = max(self._fault, code)
        if code >= FaultCode.ERROR:
            self._blocked = True
        self._report_step_fault(current_time, step_size, code, exc, cause)
        return self._step_result(code)

    def _step_result(self, code: FaultCode):
        return int(Fmi2Status.discard if code == FaultCode.DISCARD else Fmi2Status.error)

    def _step_error_result(self):
        """do_step's fallback (its diagnosis failed): latch an error."""
        self._fault = max(self._fault, FaultCode.ERROR)
        self._blocked = True
        return self._step_result(FaultCode.ERROR)

    @_never_raises("fmi2DoStep")  # a message that cannot be written is replaced by the policy's
    def _report_step_fault(
        self, current_time, step_size, code: FaultCode, exc: BaseException | None, cause: str | None
    ) -> None:
        time = getattr(exc, "time", None)
        time = self._start_time + time if isinstance(time, (int, float)) else self._time_for_log()
        if cause is None:
            model_cause = getattr(exc, "cause", None)
            cause = (
                f"{type(exc).__name__}: {model_cause}"
                if model_cause
                else self._describe_exception(exc)
            )
        state = getattr(exc, "state", None) or self._state_summary()
        known = (
            exc is None
            or (hasattr(exc, "cause") and hasattr(exc, "state"))
            or isinstance(exc, self.DISCARD_EXCEPTIONS)
        )
        n = self._fmi
        if code == FaultCode.DISCARD:
            status = Fmi2Status.discard
            verdict = "step rejected"
            advice = (
                "the model state is unchanged; a smaller communication step may succeed "
                f"({n('fmi2Discard')})"
            )
        else:
            status = Fmi2Status.error
            verdict = "step failed"
            advice = (
                f"the instance refuses further steps: restore a saved FMU state ({n('fmi2SetFMUstate')}) "
                f"or reset it ({n('fmi2Reset')}); {n('fmi2DoStep')} returns {n('fmi2Error')}, fault_code = 2"
            )
        msg = (
            f"{verdict} at t={time!r} s (communication step from t={current_time!r} s, "
            f"h={step_size!r} s): cause: {cause}. State: {state}. {advice}"
        )
        if not known:
            msg += "\n" + "".join(
                traceback.format_exception(type(exc), exc, exc.__traceback__, limit=-6)
            )
        if code >= FaultCode.ERROR:
            self._fault_message = f"{verdict} at t={time!r} s: {cause}"
        self.log(msg, status)

    # -- FMU state ------------------------------------------------------------------------------------
    @_never_raises("fmi2GetFMUstate", then="the saved state is empty and cannot be restored")
    def _get_fmu_state(self):
        model_state = self._model_get_state() if self._model is not None else None
        return (
            STATE_FORMAT,
            self.modelName,
            int(self._mode),
            int(self._fault),
            self._fault_message,
            self._stale,
            self._start_time,
            self._model_params,
            tuple(getattr(self, n) for n in self._input_names),
            self._parameter_values(),
            model_state,
        )

    @_never_raises("fmi2SetFMUstate", then="the instance is unchanged")
    def _set_fmu_state(self, state):
        if not (isinstance(state, tuple) and len(state) == 11 and state[0] == STATE_FORMAT):
            detail = (
                state[1]
                if isinstance(state, tuple) and len(state) == 2 and state[0] == "invalid"
                else f"not a {STATE_FORMAT} state"
            )
            raise ValueError(f"unusable FMU state ({detail})")
        (
            _,
            model_name,
            mode,
            fault,
            fault_message,
            stale,
            start_time,
            model_params,
            inputs,
            params,
            model_state,
        ) = state
        if model_name != self.modelName:
            raise ValueError(f"the state belongs to FMU {model_name!r}, not {self.modelName!r}")
        if len(inputs) != len(self._input_names) or len(params) != len(self._param_names):
            raise ValueError("the state does not match this FMU's variables")
        self._restore_fmu_state(
            _Mode(mode),
            FaultCode(fault),
            fault_message,
            stale,
            start_time,
            model_params,
            inputs,
            params,
            model_state,
        )

    @_never_raises("fmi2SetFMUstate", recover=lambda self, exc, *_: self._restore_failed(exc))
    def _restore_fmu_state(
        self,
        mode,
        fault,
        fault_message,
        stale,
        start_time,
        model_params,
        inputs,
        params,
        model_state,
    ) -> None:
        for n, value in zip(self._input_names, inputs):
            setattr(self, n, value)
        for n, value in zip(self._param_names, params):
            setattr(self, n, value)
        if model_state is None:
            self._model = None
            self._model_params = None
        else:
            if self._model is None or self._model_params != model_params:
                self._model = self._create_model()
                self._model_params = model_params
            self._model_set_state(model_state)
        self._mode, self._fault, self._fault_message = mode, fault, fault_message
        self._stale, self._start_time = stale, start_time
        self._blocked = mode != _Mode.STEPPING or fault >= FaultCode.ERROR
        self._use_getters(
            self._get_run if mode >= _Mode.STEPPING and self._model is not None else self._get_init
        )

    def _restore_failed(self, exc: BaseException) -> None:
        """A restore that failed halfway: the instance is latched in error state."""
        self._model = None
        self._blocked = True
        self._fault = FaultCode.ERROR
        what = self._fmi("fmi2SetFMUstate")
        self._fault_message = f"{what} failed: {self._describe_exception(exc)}"
        self._log_error(
            f"{what} failed while restoring: {self._describe_exception(exc)}; "
            f"the instance is in error state until a valid state is restored or it is reset"
        )

    # staticmethod(...) of the wrapped functions rather than decorators: compiled by Cython,
    # a @staticmethod above another decorator is lost (the instance would be passed too)
    _fmu_state_to_bytes = staticmethod(_state_to_bytes)
    _fmu_state_from_bytes = staticmethod(_state_from_bytes)
