"""The generic pythonfmu adapter: one variable table, one model call per step, no escaping exception.

Why every callback catches everything (pythonfmu 0.7.0, checked in its C++ glue
``src/pythonfmu/PySlaveInstance.cpp`` and ``fmi2.cpp``):

* A Python exception escaping ANY callback becomes ``fmi2Fatal`` and the glue's exception handler
  DECREFs the Python instance, class and log queue without clearing its pointers; the destructor
  run by ``fmi2FreeInstance`` DECREFs them again (use after free: the host can segfault).
* ``do_step`` returning ``False`` gives ``fmi2Discard`` (and ``fmi2Terminated = true`` through
  ``fmi2GetBooleanStatus``); ``True`` gives ``fmi2OK``. There is NO way for Python code to make
  ``fmi2DoStep`` return ``fmi2Error``: every fault of a step is reported as ``fmi2Discard``.
  The adapter therefore tells the two kinds apart by the status of the logged message
  (``fmi2Discard`` category ``logStatusDiscard`` when a smaller step may succeed, ``fmi2Error``
  category ``logStatusError`` otherwise), by the integer output ``fault_code`` (see
  :data:`FAULT_CODE`) and by refusing every further step after an error until the state is
  restored (``fmi2SetFMUstate``) or the instance reset.
* The return values of ``setup_experiment``, ``enter/exit_initialization_mode``, ``terminate``,
  the setters and the state functions are ignored (always ``fmi2OK``); getters must return a
  list of exactly ``len(vrs)`` values (a short list makes the glue read a NULL item).
* Log messages reach the importer only when it instantiated with ``loggingOn``.
* Each ``fmi2Instantiate`` re-executes the FMU script's source in a scratch namespace and
  DECREFs the script module's dict once too often (a borrowed reference); the adapter keeps one
  extra reference per instance (``__fmu_globals_refs__`` in the script module) so that the
  dict can never be freed while in use. It also inserts the resources directory into
  ``sys.path`` once per instance; the adapter removes the duplicates.
* Under the project's native FMI shim (``fmus/native/biglide_fmi2.c``, the default binary of
  FMUs built by ``fmus.build_all`` when a C compiler is available), which marks each instance with
  the attribute ``_fmi2_shim``: ``do_step`` returns an FMI status (3 = ``fmi2Error`` for faults
  that latch the instance, 2 = ``fmi2Discard`` for rejected steps), ``exit_initialization_mode``
  returning False gives ``fmi2Error``, an escaping exception gives ``fmi2Error`` (safe), and
  messages are passed to the host's logger as ``"%s", message`` (no ``%`` escaping). Under
  pythonfmu's binary everything above holds unchanged.
* The default FMU-state functions save only the registered variables: here the state is the
  complete tuple (mode, fault, inputs, parameters, the model's own ``get_state()``), and it is
  serialised as JSON (floats round-trip exactly through ``repr``).
"""

from __future__ import annotations

import json
import re
import sys
import traceback
from abc import abstractmethod
from operator import attrgetter
from typing import Any, Callable, NamedTuple

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status

__all__ = [
    "Var", "inp", "out", "par", "FmuAdapter", "FAULT_CODE", "FAULT_NONE", "FAULT_DISCARD",
    "FAULT_ERROR", "FAULT_INIT", "STATE_FORMAT",
]

_NAN = float("nan")
_INF = float("inf")

#: ``fault_code`` values.
FAULT_NONE = 0  #: no fault (the last step succeeded)
FAULT_DISCARD = 1  #: the last step was rejected, the state is unchanged; a smaller step may succeed
FAULT_ERROR = 2  #: a step failed (bad input, left the workspace, ...): the instance refuses to go on
FAULT_INIT = 3  #: exit_initialization_mode failed (invalid parameters): the instance refuses to step

#: Tag of the saved FMU state (first element of the tuple; checked on restore).
STATE_FORMAT = "biglide-fmu-state/1"

# Instance modes.
_INSTANTIATED, _INITIALIZING, _STEPPING, _TERMINATED = 0, 1, 2, 3
_MODE_NAMES = ("instantiated", "initialization mode", "step mode", "terminated")

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_CAUSALITIES = {"input": Fmi2Causality.input, "output": Fmi2Causality.output,
                "parameter": Fmi2Causality.parameter}
_VARIABILITIES = {v.name: v for v in Fmi2Variability}
_FAILED_VALUE = {"Real": _NAN, "Integer": 0, "Boolean": False}
_ATTRIBUTE_PATH = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
_FAST_CACHE_SIZE = 32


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


def out(name: str, unit: str, description: str, get: str | Callable[[Any], Any], type: str = "Real",
        needs_model: bool = True) -> Var:
    """An output computed by ``get`` (attribute path on the adapter, or callable of the adapter)."""
    return Var(name, "output", unit, description, None, get, type, None, needs_model)


def par(name: str, unit: str, description: str, start: Any, type: str = "Real",
        min: float | None = None, max: float | None = None) -> Var:
    """A fixed parameter (settable until exit_initialization_mode); ``min``/``max`` (Real) are
    declared in the modelDescription, so that a master can refuse a bad value before it runs."""
    return Var(name, "parameter", unit, description, start, None, type, "fixed", True, min, max)


#: The standard fault indicator output (add it to an adapter's VARIABLES to expose it).
FAULT_CODE = out(
    "fault_code", "",
    "0 ok; 1 last step rejected (state unchanged; a smaller communication step may succeed); "
    "2 a step failed (bad input, workspace left, ...): the instance refuses to step until a saved "
    "FMU state is restored or it is reset; 3 initialisation failed (invalid parameters). "
    "fmi2DoStep returns fmi2Error for 2 and 3 (fmi2Discard for 1) with the project's native FMI "
    "binary, fmi2Discard for every failed step with pythonfmu's; this output tells which kind it was",
    get="_fault", type="Integer", needs_model=False)


class _UnitReal(Real):
    """A pythonfmu Real that writes its ``unit`` and an exact (``repr``) start value."""

    def __init__(self, name: str, unit: str, start: Any = None, min: float | None = None,
                 max: float | None = None, **kwargs):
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


def _tuplify(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_tuplify(v) for v in value)
    return value


class FmuAdapter(Fmi2Slave):
    """Base class of the project's FMUs: registration from ``VARIABLES``, guarded callbacks.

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
    """

    VARIABLES: tuple[Var, ...] = ()
    DISCARD_EXCEPTIONS: tuple[type[BaseException], ...] = ()

    #: Incremented by every fmi2Set* call: lets a model cache what it computes from the inputs.
    inputs_version = 0
    #: Set on the instance by the native FMI shim (its id string) right after construction; None
    #: under pythonfmu's binary. Decides whether do_step may return fmi2Error.
    _fmi2_shim = None

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._keep_script_globals_alive()
        self._dedupe_resources_path()
        cls = type(self)
        self._model: Any = None
        self._model_params: tuple | None = None
        self._stale = True
        self._mode = _INSTANTIATED
        self._blocked = True
        self._fault = FAULT_NONE
        self._fault_message = ""
        self._start_time = 0.0
        self._last_model_error = ""
        self._input_names = tuple(v.name for v in cls.VARIABLES if v.causality == "input")
        self._param_names = tuple(v.name for v in cls.VARIABLES if v.causality == "parameter")
        n = len(cls.VARIABLES)
        get_run = {t: [None] * n for t in _TYPES}
        get_init = {t: [None] * n for t in _TYPES}
        setters = {t: [None] * n for t in _TYPES}
        self._names: list[str] = []
        paths = {t: [None] * n for t in _TYPES}
        for v in cls.VARIABLES:
            if v.type not in _TYPES:
                raise TypeError(f"variable {v.name}: unsupported type {v.type!r}")
            kind = _TYPES[v.type]
            causality = _CAUSALITIES[v.causality]
            variability = v.variability or (
                "fixed" if v.causality == "parameter" else "continuous" if v.type == "Real" else "discrete")
            extra = {}
            if v.causality == "parameter":
                extra["initial"] = Fmi2Initial.exact
            if v.causality in ("input", "parameter"):
                if v.start is None:
                    raise ValueError(f"variable {v.name}: an {v.causality} needs a start value")
                setattr(self, v.name, v.start)
                getter = attrgetter(v.name)
                setter = _setter_of(v.name) if v.causality == "input" else _parameter_setter_of(v.name)
                guarded = getter
            elif v.causality == "output":
                if v.get is None:
                    raise ValueError(f"output {v.name}: needs get=")
                getter = attrgetter(v.get) if isinstance(v.get, str) else v.get
                setter = None
                guarded = _model_guarded(getter, _FAILED_VALUE[v.type]) if v.needs_model else getter
            else:
                raise ValueError(f"variable {v.name}: unsupported causality {v.causality!r}")
            if kind is Real:
                sv = _UnitReal(v.name, v.unit, causality=causality, description=v.description,
                               variability=_VARIABILITIES[variability], getter=lambda: None,
                               min=v.min, max=v.max, **extra)
            else:
                sv = kind(v.name, causality=causality, description=v.description,
                          variability=_VARIABILITIES[variability], getter=lambda: None, **extra)
            sv.setter = lambda value: None  # pythonfmu's own paths are not used (overridden)
            self.register_variable(sv, nested=False)
            vr = sv.value_reference
            get_run[v.type][vr] = getter
            get_init[v.type][vr] = guarded
            if v.causality in ("input", "parameter"):
                paths[v.type][vr] = v.name
            elif isinstance(v.get, str):
                paths[v.type][vr] = v.get
            setters[v.type][vr] = setter
            self._names.append(v.name)
        self._get_run = {t: tuple(g) for t, g in get_run.items()}
        self._paths = {t: tuple(p if p and _ATTRIBUTE_PATH.match(p) else None for p in ps)
                       for t, ps in paths.items()}
        self._fast = {}  # (type, vrs tuple) -> compiled getter (step mode only)
        self._get_init = {t: tuple(g) for t, g in get_init.items()}
        self._real_set = tuple(setters["Real"])
        self._integer_set = tuple(setters["Integer"])
        self._boolean_set = tuple(setters["Boolean"])
        self._use_getters(self._get_init)

    # -- hooks for subclasses ---------------------------------------------------------------
    @abstractmethod
    def _create_model(self) -> Any:
        """Build the model from the current parameter attributes (raise on invalid ones)."""

    def _advance(self, current_time: float, step_size: float) -> None:
        """Advance the model by one communication step (one call into the model)."""
        self._model.step(step_size)

    def _model_get_state(self) -> Any:
        return self._model.get_state()

    def _model_set_state(self, state: Any) -> None:
        self._model.set_state(state)

    def _model_time(self) -> float | None:
        return getattr(self._model, "t", None)

    # -- pythonfmu workarounds ----------------------------------------------------------------
    def _keep_script_globals_alive(self) -> None:
        module = sys.modules.get(type(self).__module__)
        if module is not None:
            namespace = module.__dict__
            refs = namespace.get("__fmu_globals_refs__")
            if refs is None:
                refs = namespace["__fmu_globals_refs__"] = []
            refs.append(namespace)

    def _dedupe_resources_path(self) -> None:
        resources = self.resources
        if resources and sys.path.count(resources) > 1:
            first = sys.path.index(resources)
            sys.path[first + 1:] = [p for p in sys.path[first + 1:] if p != resources]

    def _use_getters(self, tables: dict) -> None:
        self._real_get = tables["Real"]
        self._integer_get = tables["Integer"]
        self._boolean_get = tables["Boolean"]
        # the compiled getters read the step-mode table: only used while it is the current one
        self._fast_on = tables is self._get_run
        self._fast_real_key = self._fast_real = None

    # -- fast getters ---------------------------------------------------------------------------
    def _compile_getter(self, type_name: str, vrs: tuple):
        """A function ``f(self) -> list`` equivalent to the getter loop for these value references
        (one list display of attribute reads and getter calls), or None if a reference is not a
        variable of that type. Compiled once per distinct tuple (the native shim passes the same
        tuple while the host passes the same references)."""
        key = (type_name, vrs)
        f = self._fast.get(key)
        if f is not None:
            return f
        table, paths = self._get_run[type_name], self._paths[type_name]
        namespace: dict = {}
        items = []
        for i, vr in enumerate(vrs):
            if type(vr) is not int or not 0 <= vr < len(table) or table[vr] is None:
                return None
            if paths[vr] is not None:
                expr = f"s.{paths[vr]}"
            else:
                namespace[f"_g{i}"] = table[vr]
                expr = f"_g{i}(s)"
            items.append(f"int({expr})" if type_name == "Integer" else
                         f"bool({expr})" if type_name == "Boolean" else expr)
        exec(f"def _get(s):\n    return [{', '.join(items)}]\n", namespace)  # noqa: S102
        f = namespace["_get"]
        if len(self._fast) >= _FAST_CACHE_SIZE:
            self._fast.clear()
        self._fast[key] = f
        return f

    # -- logging ------------------------------------------------------------------------------
    def log(self, msg, status=Fmi2Status.ok, category=None, debug=None):
        """pythonfmu's log, with ``%`` escaped: FMI loggers treat the message as a printf format
        (fmpy's and libcosim's proxies call vsnprintf), and pythonfmu passes no arguments."""
        text = str(msg)
        if self._fmi2_shim is None:  # pythonfmu's binary passes the message as the format
            text = text.replace("%", "%%")
        super().log(text, status, category)

    def _log_error(self, msg: str) -> None:
        try:
            self.log(msg, Fmi2Status.error)
        except Exception:  # pragma: no cover - logging must never raise into the glue
            pass

    def _describe_exception(self, exc: BaseException) -> str:
        text = f"{type(exc).__name__}: {exc}"
        return text

    # -- getters and setters --------------------------------------------------------------------
    def get_real(self, vrs):
        if vrs is self._fast_real_key:  # the same tuple as last time, step mode
            try:
                return self._fast_real(self)
            except Exception:
                pass  # the loop below reports it
        elif self._fast_on and type(vrs) is tuple:
            f = self._compile_getter("Real", vrs)
            if f is not None:
                self._fast_real_key, self._fast_real = vrs, f
                try:
                    return f(self)
                except Exception:
                    pass
        try:
            g = self._real_get
            return [g[vr](self) for vr in vrs]
        except Exception as exc:
            return self._get_failed("fmi2GetReal", "Real", vrs, exc)

    def get_integer(self, vrs):
        try:
            g = self._integer_get
            return [int(g[vr](self)) for vr in vrs]
        except Exception as exc:
            return self._get_failed("fmi2GetInteger", "Integer", vrs, exc)

    def get_boolean(self, vrs):
        try:
            g = self._boolean_get
            return [bool(g[vr](self)) for vr in vrs]
        except Exception as exc:
            return self._get_failed("fmi2GetBoolean", "Boolean", vrs, exc)

    def get_string(self, vrs):
        self._log_error(f"fmi2GetString: this FMU has no String variables (value references {list(vrs)})")
        return [""] * len(vrs)

    def set_real(self, vrs, values):
        try:
            self.inputs_version += 1
            s = self._real_set
            for vr, value in zip(vrs, values):
                s[vr](self, value)
        except Exception as exc:
            self._set_failed("fmi2SetReal", "Real", vrs, values, exc)

    def set_integer(self, vrs, values):
        try:
            self.inputs_version += 1
            s = self._integer_set
            for vr, value in zip(vrs, values):
                s[vr](self, value)
        except Exception as exc:
            self._set_failed("fmi2SetInteger", "Integer", vrs, values, exc)

    def set_boolean(self, vrs, values):
        try:
            self.inputs_version += 1
            s = self._boolean_set
            for vr, value in zip(vrs, values):
                s[vr](self, value)
        except Exception as exc:
            self._set_failed("fmi2SetBoolean", "Boolean", vrs, values, exc)

    def set_string(self, vrs, values):
        self._log_error(f"fmi2SetString: this FMU has no String variables (value references {list(vrs)})")

    def _name_of(self, vr) -> str:
        try:
            return self._names[vr]
        except Exception:
            return f"<unknown value reference {vr!r}>"

    def _get_failed(self, function: str, type_name: str, vrs, exc: BaseException) -> list:
        failed = _FAILED_VALUE[type_name]
        table = self._get_init[type_name] if self._real_get is self._get_init["Real"] else self._get_run[type_name]
        values, problems = [], []
        try:
            for vr in vrs:
                try:
                    getter = table[vr] if isinstance(vr, int) and 0 <= vr < len(table) else None
                    if getter is None:
                        raise TypeError(f"not a {type_name} variable of this FMU")
                    value = getter(self)
                    values.append(int(value) if type_name == "Integer" else
                                  bool(value) if type_name == "Boolean" else value)
                except Exception as e:
                    values.append(failed)
                    problems.append(f"{self._name_of(vr)} (vr {vr!r}): {self._describe_exception(e)}")
            self._log_error(f"{function} failed at t={self._time_for_log()!r} s for "
                            f"{'; '.join(problems) or self._describe_exception(exc)}; "
                            f"returned {failed!r} for them")
        except Exception:
            values = [failed] * len(vrs)
        return values

    def _set_failed(self, function: str, type_name: str, vrs, values, exc: BaseException) -> None:
        table = {"Real": self._real_set, "Integer": self._integer_set, "Boolean": self._boolean_set}[type_name]
        problems = []
        try:
            for vr, value in zip(vrs, values):
                try:
                    setter = table[vr] if isinstance(vr, int) and 0 <= vr < len(table) else None
                    if setter is None:
                        raise TypeError(f"not a settable {type_name} variable of this FMU")
                    setter(self, value)
                except Exception as e:
                    problems.append(f"{self._name_of(vr)} (vr {vr!r}) = {value!r}: {self._describe_exception(e)}")
            self._log_error(f"{function} failed at t={self._time_for_log()!r} s for {'; '.join(problems) or exc}; "
                            f"those values were ignored")
        except Exception:
            pass

    def _set_parameter(self, name: str, value: Any) -> None:
        if self._mode >= _STEPPING:
            if value != getattr(self, name):
                self._log_error(f"parameter {name} is fixed: it cannot change after initialisation "
                                f"(keeps {getattr(self, name)!r}, ignored {value!r})")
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
            except Exception as exc:
                self._model = None
                self._model_params = None
                text = self._describe_exception(exc)
                if text != self._last_model_error:
                    self._last_model_error = text
                    try:
                        self.log(f"outputs cannot be evaluated with the current parameters ({text}); "
                                 f"they read as NaN until the parameters are valid", Fmi2Status.warning)
                    except Exception:
                        pass
        return self._model

    def _parameter_summary(self) -> str:
        try:
            defaults = {v.name: v.start for v in type(self).VARIABLES if v.causality == "parameter"}
            changed = [f"{n}={getattr(self, n)!r}" for n in self._param_names if getattr(self, n) != defaults[n]]
            return ", ".join(changed) if changed else "all parameters at their defaults"
        except Exception:
            return "<unavailable>"

    def _state_summary(self) -> str:
        """Inputs and the Real outputs, for fault messages."""
        parts = []
        try:
            for n in self._input_names:
                parts.append(f"{n}={getattr(self, n)!r}")
            for v in type(self).VARIABLES:
                if v.causality == "output" and v.type == "Real":
                    try:
                        getter = attrgetter(v.get) if isinstance(v.get, str) else v.get
                        parts.append(f"{v.name}={getter(self)!r}")
                    except Exception:
                        parts.append(f"{v.name}=?")
        except Exception:
            pass
        return ", ".join(parts)

    def _time_for_log(self) -> Any:
        try:
            t = self._model_time()
            return self._start_time + t if t is not None else self._start_time
        except Exception:
            return self._start_time

    # -- life cycle -----------------------------------------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        try:
            self._start_time = float(start_time)
        except Exception as exc:
            self._log_error(f"setup_experiment: bad start time {start_time!r}: {self._describe_exception(exc)}")

    def enter_initialization_mode(self):
        try:
            self._mode = _INITIALIZING
        except Exception:  # pragma: no cover
            pass

    def exit_initialization_mode(self):
        try:
            if self._stale or self._model is None:
                self._stale = False
                self._model = self._create_model()
                self._model_params = self._parameter_values()
            self._mode = _STEPPING
            self._fault = FAULT_NONE
            self._blocked = False
            self._use_getters(self._get_run)
            return True
        except Exception as exc:
            try:
                self._model = None
                self._model_params = None
                self._mode = _STEPPING
                self._blocked = True
                self._fault = FAULT_INIT
                self._fault_message = (
                    f"initialisation failed at t={self._start_time!r} s: {self._describe_exception(exc)}. "
                    f"State: not initialised; {self._parameter_summary()}")
                if self._fmi2_shim is None:
                    how = ("(pythonfmu cannot return fmi2Error here: the call itself returns fmi2OK, "
                           "the first fmi2DoStep returns fmi2Discard)")
                else:
                    how = "(fmi2ExitInitializationMode returns fmi2Error)"
                self._log_error(f"exit_initialization_mode: {self._fault_message}. The instance will "
                                f"refuse every step {how}")
            except Exception:
                pass
            return False

    def terminate(self):
        try:
            self._mode = _TERMINATED
            self._blocked = True
        except Exception:  # pragma: no cover
            pass

    def do_step(self, current_time, step_size):
        if self._blocked:
            return self._refuse_step(current_time, step_size)
        if not 0.0 < step_size < _INF:
            return self._step_failed(current_time, step_size, FAULT_ERROR, None,
                                     f"invalid communication step size h={step_size!r} s (must be finite and > 0)")
        try:
            self._advance(current_time, step_size)
        except self.DISCARD_EXCEPTIONS as exc:
            return self._step_failed(current_time, step_size, FAULT_DISCARD, exc)
        except Exception as exc:
            return self._step_failed(current_time, step_size, FAULT_ERROR, exc)
        if self._fault:
            self._fault = FAULT_NONE
        return True

    def _refuse_step(self, current_time, step_size):
        try:
            if self._fault >= FAULT_ERROR:
                why = f"the instance is in error state ({self._fault_message})"
                advice = "restore a saved FMU state (fmi2SetFMUstate) or reset the instance (fmi2Reset)"
            else:
                why = f"the instance is not in step mode (it is {_MODE_NAMES[self._mode]})"
                advice = "call fmi2ExitInitializationMode first" if self._mode < _STEPPING else "it was terminated"
            self._log_error(f"fmi2DoStep refused at t={current_time!r} s (h={step_size!r} s): {why}; {advice}")
        except Exception:
            pass
        # pythonfmu: False = fmi2Discard; native shim: a refused step is an fmi2Error
        return False if self._fmi2_shim is None else int(Fmi2Status.error)

    def _step_failed(self, current_time, step_size, code: int, exc: BaseException | None, cause: str | None = None):
        """Log the fault, latch it if it is an error; return do_step's result: False (pythonfmu:
        fmi2Discard) or, under the native shim, 2 (fmi2Discard) / 3 (fmi2Error, fault_code 2)."""
        try:
            time = getattr(exc, "time", None)
            time = self._start_time + time if isinstance(time, (int, float)) else self._time_for_log()
            if cause is None:
                model_cause = getattr(exc, "cause", None)
                cause = f"{type(exc).__name__}: {model_cause}" if model_cause else self._describe_exception(exc)
            state = getattr(exc, "state", None) or self._state_summary()
            known = exc is None or (hasattr(exc, "cause") and hasattr(exc, "state")) or \
                isinstance(exc, self.DISCARD_EXCEPTIONS)
            if code == FAULT_DISCARD:
                status = Fmi2Status.discard
                verdict = "step rejected"
                advice = ("the model state is unchanged; a smaller communication step may succeed "
                          "(fmi2Discard)")
            else:
                status = Fmi2Status.error
                verdict = "step failed"
                advice = ("the instance refuses further steps: restore a saved FMU state (fmi2SetFMUstate) "
                          "or reset it (fmi2Reset); " +
                          ("pythonfmu reports this as fmi2Discard, fault_code = 2" if self._fmi2_shim is None
                           else "fmi2DoStep returns fmi2Error, fault_code = 2"))
            msg = (f"{verdict} at t={time!r} s (communication step from t={current_time!r} s, "
                   f"h={step_size!r} s): cause: {cause}. State: {state}. {advice}")
            if not known:
                msg += "\n" + "".join(traceback.format_exception(type(exc), exc, exc.__traceback__, limit=-6))
            self._fault = code
            if code >= FAULT_ERROR:
                self._blocked = True
                self._fault_message = f"{verdict} at t={time!r} s: {cause}"
            self.log(msg, status)
        except Exception:
            self._fault = max(self._fault, code)
            if code >= FAULT_ERROR:
                self._blocked = True
        if self._fmi2_shim is None:
            return False
        return int(Fmi2Status.discard if code == FAULT_DISCARD else Fmi2Status.error)

    # -- FMU state ------------------------------------------------------------------------------------
    def _get_fmu_state(self):
        try:
            model_state = self._model_get_state() if self._model is not None else None
            return (STATE_FORMAT, self.modelName, self._mode, self._fault, self._fault_message,
                    self._stale, self._start_time, self._model_params,
                    tuple(getattr(self, n) for n in self._input_names),
                    self._parameter_values(), model_state)
        except Exception as exc:
            self._log_error(f"fmi2GetFMUstate failed at t={self._time_for_log()!r} s: "
                            f"{self._describe_exception(exc)}; the saved state is empty and cannot be restored")
            return None

    def _set_fmu_state(self, state):
        try:
            if not (isinstance(state, tuple) and len(state) == 11 and state[0] == STATE_FORMAT):
                detail = state[1] if isinstance(state, tuple) and len(state) == 2 and state[0] == "invalid" else \
                    f"not a {STATE_FORMAT} state"
                raise ValueError(f"unusable FMU state ({detail})")
            (_, model_name, mode, fault, fault_message, stale, start_time, model_params,
             inputs, params, model_state) = state
            if model_name != self.modelName:
                raise ValueError(f"the state belongs to FMU {model_name!r}, not {self.modelName!r}")
            if len(inputs) != len(self._input_names) or len(params) != len(self._param_names):
                raise ValueError("the state does not match this FMU's variables")
        except Exception as exc:
            self._log_error(f"fmi2SetFMUstate failed at t={self._time_for_log()!r} s: "
                            f"{self._describe_exception(exc)}; the instance is unchanged")
            return
        try:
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
            self._blocked = mode != _STEPPING or fault >= FAULT_ERROR
            self._use_getters(self._get_run if mode >= _STEPPING and self._model is not None else self._get_init)
        except Exception as exc:
            self._model = None
            self._blocked = True
            self._fault = FAULT_ERROR
            self._fault_message = f"fmi2SetFMUstate failed: {self._describe_exception(exc)}"
            self._log_error(f"fmi2SetFMUstate failed while restoring: {self._describe_exception(exc)}; "
                            f"the instance is in error state until a valid state is restored or it is reset")

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        try:
            return json.dumps(state, separators=(",", ":"), allow_nan=True).encode("utf-8")
        except Exception as exc:
            try:
                return json.dumps(["invalid", f"cannot serialise the FMU state: {exc}"]).encode("utf-8")
            except Exception:  # pragma: no cover
                return b'null'

    @staticmethod
    def _fmu_state_from_bytes(data) -> Any:
        try:
            return _tuplify(json.loads(bytes(data).decode("utf-8")))
        except Exception as exc:
            return ("invalid", f"cannot deserialise the FMU state: {type(exc).__name__}: {exc}")
