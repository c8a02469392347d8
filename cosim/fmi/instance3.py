"""One FMI 3.0 co-simulation instance behind the interface of :class:`~cosim.fmi.instance.Instance`.

The master's loop calls raw entry points with FMI 2.0's shapes (``get(component, vrs, n,
buffer)``, ``do_step(component, t, h, no_set_prior)``); this class hands out FMI 3.0 ones in
those shapes, so the algorithms, the connections and the recorder serve both versions:

* ``fmi2GetReal``/``fmi2SetReal`` -> ``fmi3GetFloat64``/``fmi3SetFloat64`` (``nValues`` = n);
* ``fmi2GetInteger``/``fmi2SetInteger`` -> ``fmi3Get/SetInt32`` or ``fmi3Get/SetUInt32`` by each
  variable's declared type (a group that mixes both is split once per value-reference array);
* ``fmi2GetBoolean``/``fmi2SetBoolean`` -> ``fmi3Get/SetBoolean`` through a ``bool`` buffer;
* ``fmi2DoStep`` -> ``fmi3DoStep`` with its out-arguments preallocated (the FMUs never ask
  for event handling, early return or termination: a request is an error here);
* ``fmi2Terminate`` -> ``fmi3Terminate``.

``self.fmu`` is a small facade over fmpy's ``FMU3Slave`` with the FMI 2.0 life-cycle methods the
execution calls (``setupExperiment`` keeps the experiment, which FMI 3.0 passes to
``fmi3EnterInitializationMode``). FMU log messages go straight to the instance (FMI 3.0's
logger is not variadic: no proxy).
"""

from __future__ import annotations

from ctypes import POINTER, addressof, byref, c_bool, c_double, c_int, c_size_t, c_uint, c_void_p
from typing import Any

from .instance import Instance, LogMessage, fast_slave
from .status import ERROR, FMI2_ERROR, FMI2_WARNING, Stop

__all__ = ["Instance3", "FMI3_TYPES"]

#: FMI 3.0 types the master connects and records, and their FMI 2.0 kind
FMI3_TYPES = {"Float64": "Real", "Int32": "Integer", "UInt32": "Integer", "Boolean": "Boolean"}

_VR = POINTER(c_uint)


class _Facade:
    """FMI 2.0's life-cycle calls of fmpy's FMU2Slave, on an FMU3Slave."""

    def __init__(self, fmu3):
        self.fmu3 = fmu3
        self.experiment = (None, 0.0, None)

    def setupExperiment(self, tolerance=None, startTime=0.0, stopTime=None):  # noqa: N802, N803
        self.experiment = (tolerance, startTime, stopTime)

    def enterInitializationMode(self):  # noqa: N802
        tolerance, start, stop = self.experiment
        self.fmu3.enterInitializationMode(tolerance=tolerance, startTime=start, stopTime=stop)

    def exitInitializationMode(self):  # noqa: N802
        self.fmu3.exitInitializationMode()

    def terminate(self):
        self.fmu3.terminate()

    def freeInstance(self):  # noqa: N802
        self.fmu3.freeInstance()

    def getFMUstate(self):  # noqa: N802
        return self.fmu3.getFMUState()

    def setFMUstate(self, state):  # noqa: N802
        self.fmu3.setFMUState(state)

    def freeFMUstate(self, state):  # noqa: N802
        self.fmu3.freeFMUState(state)


class Instance3(Instance):
    """An FMI 3.0 instance (see the module docstring)."""

    fmi_version = 3

    def __init__(self, name: str, md, unzip_dir: str, index: int):
        super().__init__(name, md, unzip_dir, index)
        self._declared = {v.valueReference: v.type for v in md.modelVariables}
        self._split: dict[int, list] = {}

    def _log(self, env, status, category, message):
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

    def instantiate(self) -> None:
        from fmpy.fmi3 import FMU3Slave

        cs = self.md.coSimulation
        fmu3 = fast_slave(FMU3Slave)(
            guid=self.md.guid,
            unzipDirectory=self.unzip_dir,
            modelIdentifier=cs.modelIdentifier,
            instanceName=self.name,
        )
        self.fmu = _Facade(fmu3)
        fmu3.instantiate(loggingOn=True, logMessage=self._log)
        self.component = c_void_p(fmu3.component)
        self.state = "instantiated"

    def state_functions(self):
        """fmi3GetFMUState and fmi3SetFMUState, in the shapes of :meth:`Instance.state_functions`."""
        return (
            self._fn("fmi3GetFMUState", [c_void_p, POINTER(c_void_p)]),
            self._fn("fmi3SetFMUState", [c_void_p, c_void_p]),
        )

    # -- raw functions in FMI 2.0's shapes --------------------------------------------
    def _fn(self, name: str, argtypes: list):
        f = self._raw.get(name)
        if f is None:
            f = self.fmu.fmu3.dll[name]
            f.argtypes = argtypes
            f.restype = c_int
            self._raw[name] = f
        return f

    def raw(self, fname: str):
        key = "shape:" + fname
        f = self._raw.get(key)
        if f is None:
            f = self._shape(fname)
            self._raw[key] = f
        return f

    def raw_untyped(self, fname: str):
        """:meth:`raw` with the count as a c_size_t, as ``Instance.raw_untyped`` (the FMI 2.0
        calling convention of the hot loop; the FMI 3.0 calls keep their argument types)."""
        if fname in ("fmi2GetReal", "fmi2SetReal"):
            return self.raw(fname)  # its c_size_t argument types take the count as it is
        key = "untyped:" + fname
        f = self._raw.get(key)
        if f is None:
            g = self.raw(fname)  # the Integer and Boolean shapes read the count as an int
            f = self._raw[key] = lambda comp, vrs, n, buf, _g=g: _g(comp, vrs, n.value, buf)
        return f

    def _shape(self, fname: str):
        if fname in ("fmi2GetReal", "fmi2SetReal"):
            get = fname == "fmi2GetReal"
            f = self._fn(
                "fmi3GetFloat64" if get else "fmi3SetFloat64",
                [c_void_p, _VR, c_size_t, POINTER(c_double), c_size_t],
            )
            return lambda comp, vrs, n, buf, _f=f: _f(comp, vrs, n, buf, n)
        if fname in ("fmi2GetInteger", "fmi2SetInteger"):
            return self._integers(fname == "fmi2GetInteger")
        if fname in ("fmi2GetBoolean", "fmi2SetBoolean"):
            return self._booleans(fname == "fmi2GetBoolean")
        if fname == "fmi2DoStep":
            f = self._fn(
                "fmi3DoStep",
                [
                    c_void_p,
                    c_double,
                    c_double,
                    c_bool,
                    POINTER(c_bool),
                    POINTER(c_bool),
                    POINTER(c_bool),
                    POINTER(c_double),
                ],
            )
            flags = (c_bool(), c_bool(), c_bool())
            last = c_double()
            refs = (byref(flags[0]), byref(flags[1]), byref(flags[2]), byref(last))

            def do_step(comp, t, h, no_set_prior, _f=f, _r=refs, _flags=flags):
                st = _f(comp, t, h, bool(no_set_prior), *_r)
                if st <= FMI2_WARNING and (_flags[0].value or _flags[1].value or _flags[2].value):
                    what = (
                        "event handling"
                        if _flags[0].value
                        else "termination"
                        if _flags[1].value
                        else "an early return"
                    )
                    raise Stop(
                        ERROR,
                        self.index,
                        f"fmi3DoStep at t={t!r} s asked for {what}, "
                        f"which this master does not handle",
                        FMI2_ERROR,
                    )
                return st

            return do_step
        if fname == "fmi2Terminate":
            return self._fn("fmi3Terminate", [c_void_p])
        if fname == "fmi2SetString":
            f = self._fn("fmi3SetString", [c_void_p, _VR, c_size_t, POINTER(c_void_p), c_size_t])
            return lambda comp, vrs, n, buf, _f=f: _f(comp, vrs, n, buf, n)
        raise KeyError(f"{self.name}: no FMI 3.0 counterpart of {fname} in this master")

    def _integers(self, get: bool):
        i32 = self._fn(
            "fmi3GetInt32" if get else "fmi3SetInt32",
            [c_void_p, _VR, c_size_t, POINTER(c_int), c_size_t],
        )
        u32 = self._fn(
            "fmi3GetUInt32" if get else "fmi3SetUInt32",
            [c_void_p, _VR, c_size_t, POINTER(c_uint), c_size_t],
        )

        def call(comp, vrs, n, buf):
            key = addressof(vrs)
            parts = self._split.get(key)
            if parts is None:  # the value references of this (preallocated) array, by type
                kinds = [self._declared[vrs[i]] for i in range(n)]
                if all(k == "Int32" for k in kinds):
                    parts = [(i32, None)]
                elif all(k == "UInt32" for k in kinds):
                    parts = [(u32, None)]
                else:
                    parts = []
                    for i, k in enumerate(kinds):
                        parts.append((u32 if k == "UInt32" else i32, i))
                self._split[key] = parts
            if parts[0][1] is None:
                f = parts[0][0]
                return f(comp, vrs, n, buf if f is i32 else _as_uint(buf), n)
            worst = 0
            for f, i in parts:  # one value at a time (a mixed group: rare)
                one = (c_uint * 1)(vrs[i])
                cell = (c_int * 1)(buf[i]) if f is i32 else (c_uint * 1)(max(buf[i], 0))
                st = f(comp, one, 1, cell, 1)
                if get and st <= FMI2_WARNING:
                    buf[i] = int(cell[0])
                worst = max(worst, st)
            return worst

        return call

    def _booleans(self, get: bool):
        f = self._fn(
            "fmi3GetBoolean" if get else "fmi3SetBoolean",
            [c_void_p, _VR, c_size_t, POINTER(c_bool), c_size_t],
        )
        temps: dict[int, Any] = {}

        def call(comp, vrs, n, buf):
            tmp = temps.get(n)
            if tmp is None:
                tmp = temps[n] = (c_bool * n)()
            if not get:
                for i in range(n):
                    tmp[i] = bool(buf[i])
            st = f(comp, vrs, n, tmp, n)
            if get and st <= FMI2_WARNING:
                for i in range(n):
                    buf[i] = int(tmp[i])
            return st

        return call


def _as_uint(buf):
    """The same memory as an array of c_uint (Int32 and UInt32 share 4 bytes)."""
    return (c_uint * len(buf)).from_buffer(buf)
