"""One FMU instance: fmpy's ``FMU2Slave`` for the life cycle, and the raw ctypes entry points
(``fmi2GetReal``, ``fmi2DoStep``, ...) for the hot loop, which calls them with preallocated
arrays (fmpy's wrappers cost about 5 us more per step: docs/performance.md, plant FMU).

The instance follows the FMI 2.0 state machine (:data:`InstanceState`) and knows what it may
still call after a failure (:meth:`Instance.close`).
"""

from __future__ import annotations

import ctypes
from collections import deque
from collections.abc import Callable, Mapping
from ctypes import POINTER, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from dataclasses import dataclass
from typing import Any, Literal

from .status import (
    ERROR,
    FMI2_DISCARD,
    FMI2_ERROR,
    FMI2_FATAL,
    FMI2_OK,
    FMI2_WARNING,
    STATUS_LABELS,
    Stop,
    failure,
    label,
)

__all__ = [
    "Instance",
    "InstanceState",
    "LogMessage",
    "MAX_MESSAGES",
    "CTYPE",
    "GET",
    "SET",
    "KIND",
    "LogRouter",
    "log_router",
]

MAX_MESSAGES = 500
"""Log messages kept per instance (the most recent ones)."""

InstanceState = Literal[
    "new", "instantiated", "initializing", "initialized", "discarded", "error", "fatal", "freed"
]
"""Where an instance is in the FMI 2.0 state machine, as far as the master needs to know:
``discarded``/``error``/``fatal`` after a call returned that status (what :meth:`Instance.close`
may still call depends on it)."""


@dataclass
class LogMessage:
    """A message an FMU logged (or the master noted) for an instance.

    Parameters
    ----------
    instance : str
        The instance's name.
    status : int
        The FMI status it was logged with.
    category : str
        The FMU's log category (``"master"`` for the master's own notes).
    message : str
        The text.
    """

    instance: str
    status: int
    category: str
    message: str

    def __str__(self) -> str:
        label = STATUS_LABELS[self.status] if 0 <= self.status < 6 else str(self.status)
        return f"[{self.instance}] {label} {self.category}: {self.message}"


_VR_ARRAY = POINTER(c_uint)
#: ctypes element, getter, setter and connection kind of each FMI 2.0 variable type
CTYPE: dict[str, type[c_double] | type[c_int]] = {
    "Real": c_double,
    "Integer": c_int,
    "Enumeration": c_int,
    "Boolean": c_int,
}
GET = {
    "Real": "fmi2GetReal",
    "Integer": "fmi2GetInteger",
    "Enumeration": "fmi2GetInteger",
    "Boolean": "fmi2GetBoolean",
}
SET = {
    "Real": "fmi2SetReal",
    "Integer": "fmi2SetInteger",
    "Enumeration": "fmi2SetInteger",
    "Boolean": "fmi2SetBoolean",
}
KIND = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean"}
# FMI 3.0's types, in FMI 2.0's terms (cosim/fmi/instance3.py maps the calls back)
for _t3, _kind in (("Float64", "Real"), ("Int32", "Integer"), ("UInt32", "Integer")):
    CTYPE[_t3], GET[_t3], SET[_t3], KIND[_t3] = CTYPE[_kind], GET[_kind], SET[_kind], _kind


class LogRouter:
    """Routes FMU log messages to their instance.

    fmpy's native proxy (which formats the variadic message) keeps a single global Python
    logger, so one logger serves every instance and dispatches on the componentEnvironment
    pointer given to each instance (falling back on the instance name)."""

    def __init__(self):
        import weakref

        self.by_env: weakref.WeakValueDictionary[int, Instance] = weakref.WeakValueDictionary()
        self.next_env = 1
        self.cfunc = None

    def register(self, inst: Instance) -> int:
        """Register ``inst`` for the callback; returns its component environment key.

        Parameters
        ----------
        inst : Instance
            The instance whose messages the key routes.

        Returns
        -------
        int
        """
        env = self.next_env
        self.next_env += 1
        self.by_env[env] = inst
        return env

    def __call__(self, env, instance_name, status, category, message):
        try:
            inst = self.by_env.get(env) if env else None
            if inst is None and instance_name:
                name = instance_name.decode("utf-8", "replace")
                for candidate in list(self.by_env.values()):
                    if candidate.name == name:
                        inst = candidate
            if inst is not None:
                inst._on_log(env, instance_name, status, category, message)
        except Exception:  # noqa: BLE001 - never let an exception cross the C boundary
            pass

    def logger(self):
        """The C logger callback routing to the registered instances (made once).

        Returns
        -------
        fmpy.fmi2.fmi2CallbackLoggerTYPE
        """
        if self.cfunc is None:
            from fmpy.fmi2 import fmi2CallbackLoggerTYPE

            self.cfunc = fmi2CallbackLoggerTYPE(self)
        return self.cfunc


log_router = LogRouter()
"""the one logger callback of the process (see :class:`LogRouter`)"""


_FAST_SLAVES: dict = {}


def fast_slave(cls):
    """``cls`` (fmpy's FMU2Slave or FMU3Slave) with its function prototypes derived once per
    process: fmpy inspects the signature of each of its ~50 FMI methods on every
    instantiation (about 6 ms an FMU, a sweep's short runs paid it per instance); here the
    first instance does it and the next ones reuse the argument and result types."""
    fast = _FAST_SLAVES.get(cls)
    if fast is None:

        def _loadFunctions(self):
            protos = type(self)._protos
            if protos is None:
                cls._loadFunctions(self)
                type(self)._protos = {
                    n: (f.argnames, f.argtypes, f.restype) for n, f in self._functions.items()
                }
                return
            for name, (argnames, argtypes, restype) in protos.items():
                f = getattr(self.dll, name)
                f.argnames, f.argtypes, f.restype = argnames, argtypes, restype
                self._functions[name] = f

        fast = _FAST_SLAVES[cls] = type(
            cls.__name__, (cls,), {"_protos": None, "_loadFunctions": _loadFunctions}
        )
    return fast


class Instance:
    """One FMU instance: an fmpy ``FMU2Slave`` plus raw ctypes entry points for the hot loop.

    Parameters
    ----------
    name : str
        The instance's name in the scenario.
    md : fmpy.model_description.ModelDescription
        Its FMU's model description.
    unzip_dir : str
        Where the FMU is unzipped.
    index : int
        Its index in the scenario's instances (the loops' and messages' key).
    """

    def __init__(self, name: str, md, unzip_dir: str, index: int):
        self.name = name
        self.md = md
        self.unzip_dir = unzip_dir
        self.index = index
        self.variables = {v.name: v for v in md.modelVariables}
        self.messages: deque[LogMessage] = deque(maxlen=MAX_MESSAGES)
        self.state: InstanceState = "new"
        # fmpy's FMU2Slave (fmpy has no type information), or Instance3's facade over FMU3Slave
        self.fmu: Any = None
        self.component: c_void_p | None = None
        self._callbacks = None
        # ctypes function objects by FMI name, the untyped ones by ("untyped", name)
        self._raw: dict[str | tuple[str, str], Any] = {}

    # -- logging ---------------------------------------------------------------------
    def _on_log(self, env, instance_name, status, category, message):
        try:
            self.messages.append(
                LogMessage(
                    self.name,
                    int(status),
                    category.decode("utf-8", "replace") if category else "",
                    message.decode("utf-8", "replace") if message else "",
                )
            )
        except Exception:  # noqa: BLE001 - never let an exception cross the C boundary
            pass

    def note(self, text: str, status: int = FMI2_OK) -> None:
        """Add a message of the master's own about this instance to its log.

        Parameters
        ----------
        text : str
            The message.
        status : int, optional
            The FMI status it is logged with.
        """
        self.messages.append(LogMessage(self.name, status, "master", text))

    # -- raw functions ---------------------------------------------------------------
    def raw(self, fname: str):
        """The binary's FMI function ``fname`` with its ctypes signature set, cached per name.

        Parameters
        ----------
        fname : str
            An FMI 2.0 function's name (``"fmi2GetReal"``, ...).

        Returns
        -------
        ctypes function
        """
        f = self._raw.get(fname)
        if f is None:
            f = self.fmu.dll[fname]  # a fresh function object: independent of fmpy's
            if fname.startswith("fmi2Get") or fname.startswith("fmi2Set"):
                ctype = c_char_p if "String" in fname else (c_double if "Real" in fname else c_int)
                f.argtypes = [c_void_p, _VR_ARRAY, c_size_t, POINTER(ctype)]
            elif fname == "fmi2DoStep":
                f.argtypes = [c_void_p, c_double, c_double, c_int]
            f.restype = c_int
            self._raw[fname] = f
        return f

    def raw_untyped(self, fname: str):
        """fmi2Get*/fmi2Set* (Real, Integer, Boolean) without argument types: 2.3x cheaper per
        call than :meth:`raw` (ctypes converts nothing), for the hot loop's transfers and
        reads. The caller passes ctypes objects only: ``(component: c_void_p, vrs: c_uint
        array, n: c_size_t, values: array of the kind's C type)``.

        Parameters
        ----------
        fname : str
            ``fmi2Get*`` or ``fmi2Set*`` of Real, Integer or Boolean.

        Returns
        -------
        ctypes function

        Raises
        ------
        ValueError
            Another function.
        """
        key = ("untyped", fname)
        f = self._raw.get(key)
        if f is None:
            if not (fname.startswith(("fmi2Get", "fmi2Set")) and "String" not in fname):
                raise ValueError(f"raw_untyped: {fname} is not an fmi2Get/fmi2Set of numbers")
            f = self.fmu.dll[fname]
            f.restype = c_int
            self._raw[key] = f
        return f

    def state_functions(self):
        """``(get_state(component, byref(c_void_p)), set_state(component, c_void_p))``: the raw
        fmi2GetFMUstate and fmi2SetFMUstate (fresh function objects, for rollback).

        Returns
        -------
        tuple of ctypes function
            (get_state, set_state).
        """
        g, s = self.fmu.dll["fmi2GetFMUstate"], self.fmu.dll["fmi2SetFMUstate"]
        g.argtypes, g.restype = [c_void_p, POINTER(c_void_p)], c_int
        s.argtypes, s.restype = [c_void_p, c_void_p], c_int
        return g, s

    # -- life cycle ------------------------------------------------------------------
    def instantiate(self) -> None:
        """Load the FMU's binary and call ``fmi2Instantiate``, with this instance's logger."""
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
        )

        cs = self.md.coSimulation
        self.fmu = fast_slave(FMU2Slave)(
            guid=self.md.guid,
            unzipDirectory=self.unzip_dir,
            modelIdentifier=cs.modelIdentifier,
            instanceName=self.name,
        )
        cb = fmi2CallbackFunctions()
        cb.logger = log_router.logger()
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        cb.componentEnvironment = log_router.register(self)
        try:
            from fmpy.logging import addLoggerProxy  # formats the variadic message

            addLoggerProxy(ctypes.byref(cb))
        except Exception:  # noqa: BLE001 - messages are then passed unformatted
            pass
        self._callbacks = cb  # keep alive as long as the instance
        self.fmu.instantiate(loggingOn=True, callbacks=cb)
        self.component = c_void_p(self.fmu.component)
        self.state = "instantiated"

    def set_values(self, values: Mapping[str, Any]) -> None:
        """Set values by name (before/during initialization; not in the hot loop).

        Parameters
        ----------
        values : Mapping[str, Any]
            Values by variable name (Real, Integer, Boolean, Enumeration or String).

        Raises
        ------
        Stop
            A set returned more than fmi2Warning.
        """
        for name, value in values.items():
            v = self.variables[name]
            vr = (c_uint * 1)(v.valueReference)
            if v.type == "String":
                text = (c_char_p * 1)(str(value).encode("utf-8"))
                st = self.raw("fmi2SetString")(self.component, vr, 1, text)
            else:
                buf = (CTYPE[v.type] * 1)(value)
                st = self.raw(SET[v.type])(self.component, vr, 1, buf)
            if st > FMI2_WARNING:
                raise failure(
                    st, self.index, f"{SET.get(v.type, 'fmi2SetString')}({name} = {value!r})"
                )

    def call(self, what: str, func: Callable, *args) -> None:
        """Call one of fmpy's FMU2Slave methods, turning an FMI error into :class:`Stop`.

        Parameters
        ----------
        what : str
            The FMI function's name (for the message).
        func : callable
            The FMU2Slave method.
        *args
            Its arguments.

        Raises
        ------
        Stop
            The call failed.
        """
        from fmpy.fmi1 import FMICallException

        try:
            func(*args)
        except FMICallException as e:
            raise failure(e.status, self.index, what) from None
        except Exception as e:  # noqa: BLE001
            raise Stop(ERROR, self.index, f"{what} failed: {e}", FMI2_ERROR) from None

    def setup_experiment(self, tolerance, start_time: float, stop_time: float) -> None:
        """fmi2SetupExperiment (times in s; ``tolerance`` None: the FMU's own).

        Parameters
        ----------
        tolerance : float or None
            Relative tolerance.
        start_time, stop_time : float
            The experiment's times [s].
        """
        self.call("fmi2SetupExperiment", self.fmu.setupExperiment, tolerance, start_time, stop_time)

    def enter_initialization_mode(self) -> None:
        """fmi2EnterInitializationMode; the instance is then ``"initializing"``."""
        self.call("fmi2EnterInitializationMode", self.fmu.enterInitializationMode)
        self.state = "initializing"

    def exit_initialization_mode(self) -> None:
        """fmi2ExitInitializationMode; the instance is then ``"initialized"`` (steps)."""
        self.call("fmi2ExitInitializationMode", self.fmu.exitInitializationMode)
        self.state = "initialized"

    def state_restored(self) -> None:
        """After a successful fmi2SetFMUstate (the raw call, in the hot loop): the instance
        steps again, whatever a rejected step had left it in (``"discarded"``)."""
        self.state = "initialized"

    def mark_unusable(self) -> None:
        """Another instance of the same FMU returned fmi2Fatal: the standard allows no further
        call to any instance of it (not even fmi2FreeInstance)."""
        self.state = "fatal"

    def mark_failed(self, fmi_status: int) -> None:
        """Record the state a failing FMI call with status ``fmi_status`` leaves the instance in.

        Parameters
        ----------
        fmi_status : int
            The FMI status the call returned.
        """
        if fmi_status == FMI2_FATAL:
            self.state = "fatal"
        elif fmi_status == FMI2_ERROR:
            self.state = "error"
        elif fmi_status == FMI2_DISCARD:
            self.state = "discarded"

    def close(self) -> None:
        """Terminate and free as the FMI 2.0 state machine allows.

        - after fmi2Fatal (of this or another instance of the same FMU): no call at all;
        - after fmi2Error: no fmi2Terminate, only fmi2FreeInstance;
        - after fmi2Discard from a step ("stepFailed"): fmi2Terminate then fmi2FreeInstance;
        - never initialized: fmi2FreeInstance only.
        """
        if self.fmu is None or self.state in ("fatal", "freed", "new"):
            return
        if self.state in ("initialized", "discarded"):
            try:
                st = self.raw("fmi2Terminate")(self.component)
                if st > FMI2_WARNING:
                    self.note(f"fmi2Terminate returned {label(st)}", st)
            except Exception as e:  # noqa: BLE001
                self.note(f"fmi2Terminate failed: {e}", FMI2_ERROR)
        try:
            self.fmu.freeInstance()
        except Exception as e:  # noqa: BLE001
            self.note(f"fmi2FreeInstance failed: {e}", FMI2_ERROR)
        self.state = "freed"
