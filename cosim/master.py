"""The co-simulation master: load FMI 2.0 co-simulation FMUs, initialize them, step them
(Gauss-Seidel or Jacobi, multi-rate with zero-order hold) and record variables.

The one entry function is :func:`run`::

    from cosim import scenario, master
    result = master.run(scenario.load("system.toml"))
    result.status, result["plant.x"]

:func:`connection_delays` reports, for each connection, the delay the configuration implies
(see ``docs/master.md``). The master knows nothing of what the FMUs model.
"""

from __future__ import annotations

import atexit
import ctypes
import math
import shutil
import sys
import tempfile
import time as _time
from collections import deque
from ctypes import POINTER, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from .scenario import Connection, Scenario, ScenarioError, load_hook, validate

OK, DIVERGED, ERROR = "ok", "diverged", "error"

FMI2_OK, FMI2_WARNING, FMI2_DISCARD, FMI2_ERROR, FMI2_FATAL, FMI2_PENDING = range(6)
STATUS_LABELS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")

MAX_MESSAGES = 500
"""Log messages kept per instance (the most recent ones)."""

ProgressCallback = Callable[[float, float, float], None]
"""``progress(time, start_time, stop_time)``"""
StopCondition = Callable[[float, Mapping[str, float]], Any]
"""``stop(time, values) -> falsy | True | "reason"``, called at every record point with the
recorded values; a truthy answer stops the run with status ``"diverged"``."""


# --------------------------------------------------------------------------------------
# results


@dataclass
class LogMessage:
    instance: str
    status: int
    category: str
    message: str

    def __str__(self) -> str:
        label = STATUS_LABELS[self.status] if 0 <= self.status < 6 else str(self.status)
        return f"[{self.instance}] {label} {self.category}: {self.message}"


@dataclass
class RunResult:
    """What :func:`run` returns. ``time`` and ``values`` hold what was recorded, also after a
    failure (up to the last record point before it)."""

    status: str
    """``"ok"``, ``"diverged"`` (fmi2Discard, NaN/inf, stop condition) or ``"error"``"""
    message: str
    failed_instance: str | None
    start_time: float
    stop_time: float
    """the time reached: the stop time, or the communication point where the run stopped"""
    steps: int
    """base steps completed"""
    wall_time_s: float
    names: list[str]
    time: np.ndarray
    values: np.ndarray
    """shape (len(time), len(names))"""
    messages: dict[str, list[LogMessage]] = field(default_factory=dict)
    algorithm: str = ""
    scenario: Scenario | None = field(default=None, repr=False)

    @property
    def ok(self) -> bool:
        return self.status == OK

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        try:
            return self.values[:, self.names.index(name)]
        except ValueError:
            raise KeyError(name) from None

    def metrics(self) -> dict:
        return {
            "status": self.status,
            "stop_time": self.stop_time,
            "wall_time_s": self.wall_time_s,
            "steps": self.steps,
            "start_time": self.start_time,
            "algorithm": self.algorithm,
            "message": self.message,
            "failed_instance": self.failed_instance,
        }

    def log_lines(self, instance: str | None = None) -> list[str]:
        names = [instance] if instance else list(self.messages)
        return [str(m) for n in names for m in self.messages.get(n, [])]


class _Stop(Exception):
    """Raised inside the stepping loop to stop the run (never escapes :func:`run`)."""

    def __init__(self, status: str, instance: int | None, message: str, fmi_status: int = 0):
        super().__init__(message)
        self.status = status
        self.instance = instance
        self.message = message
        self.fmi_status = fmi_status


# --------------------------------------------------------------------------------------
# FMU instances


_VR_ARRAY = POINTER(c_uint)
_CTYPE = {"Real": c_double, "Integer": c_int, "Enumeration": c_int, "Boolean": c_int}
_GET = {"Real": "fmi2GetReal", "Integer": "fmi2GetInteger", "Enumeration": "fmi2GetInteger",
        "Boolean": "fmi2GetBoolean"}
_SET = {"Real": "fmi2SetReal", "Integer": "fmi2SetInteger", "Enumeration": "fmi2SetInteger",
        "Boolean": "fmi2SetBoolean"}
_KIND = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean"}


class _LogRouter:
    """Routes FMU log messages to their instance.

    fmpy's native proxy (which formats the variadic message) keeps a single global Python
    logger, so one logger serves every instance and dispatches on the componentEnvironment
    pointer given to each instance (falling back on the instance name)."""

    def __init__(self):
        import weakref

        self.by_env: "weakref.WeakValueDictionary[int, Instance]" = weakref.WeakValueDictionary()
        self.next_env = 1
        self.cfunc = None

    def register(self, inst: "Instance") -> int:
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
        if self.cfunc is None:
            from fmpy.fmi2 import fmi2CallbackLoggerTYPE

            self.cfunc = fmi2CallbackLoggerTYPE(self)
        return self.cfunc


_LOG_ROUTER = _LogRouter()


class Instance:
    """One FMU instance: an fmpy ``FMU2Slave`` plus raw ctypes entry points for the hot loop."""

    def __init__(self, name: str, md, unzip_dir: str, index: int):
        self.name = name
        self.md = md
        self.unzip_dir = unzip_dir
        self.index = index
        self.variables = {v.name: v for v in md.modelVariables}
        self.messages: deque[LogMessage] = deque(maxlen=MAX_MESSAGES)
        self.state = "new"  # new, instantiated, initializing, initialized, terminated,
        #                     discarded, error, fatal, freed
        self.fmu = None
        self.component = None
        self._callbacks = None
        self._raw: dict[str, Any] = {}

    # -- logging ---------------------------------------------------------------------
    def _on_log(self, env, instance_name, status, category, message):
        try:
            self.messages.append(LogMessage(
                self.name, int(status),
                category.decode("utf-8", "replace") if category else "",
                message.decode("utf-8", "replace") if message else ""))
        except Exception:  # noqa: BLE001 - never let an exception cross the C boundary
            pass

    def note(self, text: str, status: int = FMI2_OK) -> None:
        self.messages.append(LogMessage(self.name, status, "master", text))

    # -- raw functions ---------------------------------------------------------------
    def raw(self, fname: str):
        f = self._raw.get(fname)
        if f is None:
            f = self.fmu.dll[fname]  # a fresh function object: independent of fmpy's
            if fname.startswith("fmi2Get") or fname.startswith("fmi2Set"):
                ctype = c_char_p if "String" in fname else (
                    c_double if "Real" in fname else c_int)
                f.argtypes = [c_void_p, _VR_ARRAY, c_size_t, POINTER(ctype)]
            elif fname == "fmi2DoStep":
                f.argtypes = [c_void_p, c_double, c_double, c_int]
            f.restype = c_int
            self._raw[fname] = f
        return f

    # -- life cycle ------------------------------------------------------------------
    def instantiate(self) -> None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE,
                               fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions)

        cs = self.md.coSimulation
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip_dir,
                             modelIdentifier=cs.modelIdentifier, instanceName=self.name)
        cb = fmi2CallbackFunctions()
        cb.logger = _LOG_ROUTER.logger()
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        cb.componentEnvironment = _LOG_ROUTER.register(self)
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
        """Set values by name (before/during initialization; not in the hot loop)."""
        for name, value in values.items():
            v = self.variables[name]
            vr = (c_uint * 1)(v.valueReference)
            if v.type == "String":
                buf = (c_char_p * 1)(str(value).encode("utf-8"))
                st = self.raw("fmi2SetString")(self.component, vr, 1, buf)
            else:
                buf = (_CTYPE[v.type] * 1)(value)
                st = self.raw(_SET[v.type])(self.component, vr, 1, buf)
            if st > FMI2_WARNING:
                raise _Stop(_status_kind(st), self.index,
                            f"{_SET.get(v.type, 'fmi2SetString')}({name} = {value!r}) returned "
                            f"{_label(st)}", st)

    def call(self, what: str, func: Callable, *args) -> None:
        """Call one of fmpy's FMU2Slave methods, turning an FMI error into :class:`_Stop`."""
        from fmpy.fmi1 import FMICallException

        try:
            func(*args)
        except FMICallException as e:
            raise _Stop(_status_kind(e.status), self.index, f"{what} returned "
                        f"{_label(e.status)}", e.status) from None
        except Exception as e:  # noqa: BLE001
            raise _Stop(ERROR, self.index, f"{what} failed: {e}", FMI2_ERROR) from None

    def mark_failed(self, fmi_status: int) -> None:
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
                    self.note(f"fmi2Terminate returned {_label(st)}", st)
            except Exception as e:  # noqa: BLE001
                self.note(f"fmi2Terminate failed: {e}", FMI2_ERROR)
        try:
            self.fmu.freeInstance()
        except Exception as e:  # noqa: BLE001
            self.note(f"fmi2FreeInstance failed: {e}", FMI2_ERROR)
        self.state = "freed"


def _status_kind(fmi_status: int) -> str:
    return DIVERGED if fmi_status == FMI2_DISCARD else ERROR


def _label(fmi_status: int) -> str:
    if 0 <= fmi_status < len(STATUS_LABELS):
        return STATUS_LABELS[fmi_status]
    return f"illegal status {fmi_status}"


# --------------------------------------------------------------------------------------
# the plan: everything the stepping loop needs, computed once


def _lcm(values) -> int:
    out = 1
    for v in values:
        out = out * v // math.gcd(out, v)
    return out


class _Plan:
    def __init__(self, s: Scenario, insts: list[Instance]):
        self.s = s
        self.insts = insts
        idx = {inst.name: inst.index for inst in insts}
        self.idx = idx
        n_inst = len(insts)
        self.N = s.n_steps
        self.M = [s.steps_multiple(inst.name) for inst in insts]
        self.H = [m * s.base_step for m in self.M]
        self.R = s.record_multiple
        self.order = [idx[n] for n in s.effective_order]

        # -- connections: one contiguous input buffer per (target, type); each (source,
        #    target, type) pair reads into a view of it
        self.in_sets: list[list[tuple]] = [[] for _ in range(n_inst)]
        self.in_refresh: list[list[tuple]] = [[] for _ in range(n_inst)]
        self.out_refresh: list[list[tuple]] = [[] for _ in range(n_inst)]
        self.in_conns: list[list[list[Connection]]] = [[] for _ in range(n_inst)]
        self.sources_of: list[set[int]] = [set() for _ in range(n_inst)]
        by_target: dict[tuple[int, str], list[Connection]] = {}
        for conn in s.connections:
            t = idx[conn.target]
            kind = _KIND[insts[t].variables[conn.target_var].type]
            by_target.setdefault((t, kind), []).append(conn)
            self.sources_of[t].add(idx[conn.source])
        for (t, kind), conns in by_target.items():
            # group by source, keep a deterministic order (first appearance)
            src_order: list[int] = []
            for conn in conns:
                si = idx[conn.source]
                if si not in src_order:
                    src_order.append(si)
            ordered = [c for si in src_order for c in conns if idx[c.source] == si]
            ctype = _CTYPE[kind]
            n = len(ordered)
            buf = (ctype * n)()
            target = insts[t]
            dst_vrs = (c_uint * n)(*[target.variables[c.target_var].valueReference
                                     for c in ordered])
            self.in_sets[t].append((target.raw(_SET[kind]), target.component, dst_vrs, n, buf,
                                    kind == "Real", len(self.in_sets[t])))
            self.in_conns[t].append(ordered)
            offset = 0
            for si in src_order:
                group = [c for c in ordered if idx[c.source] == si]
                k = len(group)
                src = insts[si]
                view = (ctype * k).from_buffer(buf, offset * ctypes.sizeof(ctype))
                vrs = (c_uint * k)(*[src.variables[c.source_var].valueReference
                                     for c in group])
                op = (src.raw(_GET[kind]), src.component, vrs, k, view, si)
                self.in_refresh[t].append(op)
                self.out_refresh[si].append(op)
                offset += k

        # -- recording
        self.names = list(s.record)
        self.rec_reads: list[list[tuple]] = [[] for _ in range(n_inst)]
        self.rec_copy: list[tuple] = []
        self.col_instance: list[int] = []
        by_inst: dict[tuple[int, str], list[tuple[int, str]]] = {}
        for col, full in enumerate(self.names):
            iname, _, var = full.partition(".")
            i = idx[iname]
            kind = _KIND[insts[i].variables[var].type]
            by_inst.setdefault((i, kind), []).append((col, var))
            self.col_instance.append(i)
        self._rec_bufs = []
        for (i, kind), cols in by_inst.items():
            inst = insts[i]
            ctype = _CTYPE[kind]
            k = len(cols)
            buf = (ctype * k)()
            vrs = (c_uint * k)(*[inst.variables[var].valueReference for _, var in cols])
            self.rec_reads[i].append((inst.raw(_GET[kind]), inst.component, vrs, k, buf))
            view = np.ctypeslib.as_array(buf)
            col_idx = np.array([col for col, _ in cols], dtype=np.intp)
            # contiguous columns -> a slice (cheaper than fancy indexing)
            if np.all(np.diff(col_idx) == 1):
                target = slice(int(col_idx[0]), int(col_idx[-1]) + 1)
            else:
                target = col_idx
            self.rec_copy.append((view, target))
            self._rec_bufs.append(buf)

        # -- phases: which instances are due, which read their record values
        N, R = self.N, self.R
        period = _lcm(self.M + [R])
        self.P = min(period, N) if N > 0 else 1
        cache: dict[tuple, tuple] = {}
        phases = []
        for n in range(self.P):
            due = tuple(i for i in self.order if n % self.M[i] == 0)
            reads = tuple(i for i in due
                          if self.rec_reads[i] and any((n + j) % R == 0
                                                       for j in range(self.M[i])))
            key = (due, reads, n % R == 0)
            phases.append(cache.setdefault(key, key))
        self.phases = phases
        self.n_rows = N // R + 1 + (1 if N % R else 0)

    # -- initialization: outputs -> inputs in dependency order ------------------------
    def init_order(self) -> list[int]:
        """Targets in dependency order (Kahn); a cycle is broken by the configured order."""
        remaining = [i for i in self.order]
        done: set[int] = set()
        out = []
        while remaining:
            ready = [i for i in remaining if self.sources_of[i] - {i} <= done]
            pick = ready[0] if ready else remaining[0]
            out.append(pick)
            done.add(pick)
            remaining.remove(pick)
        return out

    def propagate_initial(self) -> None:
        order = self.init_order()
        acyclic = True
        done: set[int] = set()
        for i in order:
            if not self.sources_of[i] - {i} <= done:
                acyclic = False
            done.add(i)
        sweeps = 1 if acyclic else len(order) + 2
        for _ in range(sweeps):
            changed = False
            for i in order:
                before = [list(op[4]) for op in self.in_sets[i]]
                self._refresh_and_set(i)
                after = [list(op[4]) for op in self.in_sets[i]]
                if before != after:
                    changed = True
            if not changed:
                break

    def _refresh_and_set(self, i: int) -> None:
        for g, c, vr, k, view, si in self.in_refresh[i]:
            st = g(c, vr, k, view)
            if st > FMI2_WARNING:
                raise _Stop(_status_kind(st), si, f"getting outputs returned {_label(st)}", st)
        for sf, c, vr, k, buf, real, j in self.in_sets[i]:
            st = sf(c, vr, k, buf)
            if st > FMI2_WARNING:
                raise _Stop(_status_kind(st), i, f"setting inputs returned "
                            f"{_label(st)}", st)

    def nonfinite_input(self, i: int, j: int) -> tuple[int, str]:
        """Which connection into instance i (buffer j) carries a NaN/inf: (source, text)."""
        buf = self.in_sets[i][j][4]
        for pos, conn in enumerate(self.in_conns[i][j]):
            if not math.isfinite(buf[pos]):
                return self.idx[conn.source], f"{conn.source_name} = {buf[pos]!r} (into " \
                                              f"{conn.target_name})"
        return i, "non-finite input"


class _RowView(Mapping):
    """Read-only mapping name -> value of the current record row (for stop conditions)."""

    def __init__(self, names: list[str]):
        self._index = {n: k for k, n in enumerate(names)}
        self.row = None

    def __getitem__(self, name: str) -> float:
        return float(self.row[self._index[name]])

    def __iter__(self):
        return iter(self._index)

    def __len__(self) -> int:
        return len(self._index)


# --------------------------------------------------------------------------------------
# unzipped FMUs

_UNZIPPED: dict[tuple, str] = {}
_UNZIP_ROOTS: list[Path] = []


def unzip_fmu(path: Path, workdir: str | Path | None = None) -> str:
    """The directory an FMU is unzipped into, shared by every run of this process.

    An FMU is extracted once per process (keyed by its path, size and modification time) and
    the directory lives until the process ends (:func:`remove_unzipped`, called by
    :func:`exit_process` and at normal interpreter exit). It must not be removed after a run:
    a pythonfmu FMU's Python modules stay imported in the process-wide interpreter after
    ``fmi2FreeInstance`` and keep reading files (data, lazy imports) from the directory they
    were first imported from; a second run that unzipped to a new directory and deleted the
    old one would see those files vanish (the PDC controller's embedded gains did)."""
    from fmpy import extract

    path = Path(path).resolve()
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    d = _UNZIPPED.get(key)
    if d is not None and Path(d).is_dir():
        return d
    if not _UNZIP_ROOTS:
        _UNZIP_ROOTS.append(Path(tempfile.mkdtemp(prefix="cosim-fmus-", dir=workdir)))
        atexit.register(remove_unzipped)
    target = _UNZIP_ROOTS[0] / f"{len(_UNZIPPED)}_{path.stem}"
    d = extract(str(path), unzipdir=str(target))
    _UNZIPPED[key] = d
    return d


def remove_unzipped() -> None:
    """Remove the process's unzipped FMUs (at exit: the FMU libraries must not be used after)."""
    for root in _UNZIP_ROOTS:
        shutil.rmtree(root, ignore_errors=True)
    _UNZIP_ROOTS.clear()
    _UNZIPPED.clear()


# --------------------------------------------------------------------------------------
# the entry function


def run(scenario: Scenario, *, progress: ProgressCallback | None = None,
        stop_condition: StopCondition | None = None, progress_every: int | None = None,
        workdir: str | Path | None = None) -> RunResult:
    """Run a scenario to its stop time, or until an FMU fails or a stop condition fires.

    Raises :class:`~cosim.scenario.ScenarioError` for bad input (before any FMU is loaded);
    every failure after that is reported in the returned :class:`RunResult`.
    """
    s = scenario
    models = validate(s)
    hook = stop_condition
    if hook is None and s.stop_condition:
        hook = load_hook(s.stop_condition, s.base_dir)

    t_wall = _time.perf_counter()
    insts: list[Instance] = []
    status, message, failed, steps = OK, "", None, 0
    t_reached = s.start_time
    names = list(s.record)
    times = np.zeros(0)
    values = np.zeros((0, len(names)))
    try:
        unzipped: dict[Path, str] = {}
        for k, name in enumerate(s.fmus):
            path = s.fmus[name].path.resolve()
            if path not in unzipped:
                try:
                    unzipped[path] = unzip_fmu(path, workdir)
                except Exception as e:  # noqa: BLE001
                    raise ScenarioError(f"fmus.{name}.path: cannot extract {path}: {e}") \
                        from None
            insts.append(Instance(name, models[name], unzipped[path], k))
        try:
            plan = None
            _initialize(s, insts)
            plan = _Plan(s, insts)
            plan.propagate_initial()
            for inst in insts:
                inst.call("fmi2ExitInitializationMode", inst.fmu.exitInitializationMode)
                inst.state = "initialized"
            times = np.full(plan.n_rows, np.nan)
            values = np.full((plan.n_rows, len(names)), np.nan)
            steps, rows = _loop(s, plan, times, values, hook, progress, progress_every)
            t_reached = s.stop_time
        except _Stop as stop:
            status, message = stop.status, stop.message
            if stop.instance is not None:
                failed = insts[stop.instance].name
                insts[stop.instance].mark_failed(stop.fmi_status)
                if stop.fmi_status == FMI2_FATAL:
                    # fmi2Fatal: no further call to any instance of the same FMU
                    bad = insts[stop.instance].md.guid
                    for inst in insts:
                        if inst.md.guid == bad:
                            inst.state = "fatal"
            steps = getattr(stop, "steps", 0)
            rows = getattr(stop, "rows", 0)
            t_reached = getattr(stop, "time", s.start_time)
        times, values = times[:rows], values[:rows]
    finally:
        for inst in reversed(insts):
            inst.close()
    if failed:
        tail = [m for m in insts[[i.name for i in insts].index(failed)].messages
                if m.status >= FMI2_WARNING][-3:]
        if tail:
            message += "; FMU said: " + " | ".join(m.message for m in tail)
    return RunResult(
        status=status, message=message, failed_instance=failed, start_time=s.start_time,
        stop_time=float(_clean_time(t_reached)), steps=steps,
        wall_time_s=_time.perf_counter() - t_wall, names=names, time=times, values=values,
        messages={i.name: list(i.messages) for i in insts}, algorithm=s.algorithm,
        scenario=s)


def _clean_time(t: float) -> float:
    """t0 + n*h rounded to 15 significant digits: 0.30000000000000004 -> 0.3."""
    return float(f"{t:.15g}")


def _initialize(s: Scenario, insts: list[Instance]) -> None:
    for inst in insts:
        try:
            inst.instantiate()
        except _Stop:
            raise
        except Exception as e:  # noqa: BLE001
            raise _Stop(ERROR, inst.index, f"fmi2Instantiate failed: {e}", FMI2_ERROR) from None
    for inst in insts:
        f = s.fmus[inst.name]
        inst.set_values(f.parameters)
        inst.set_values(f.inputs)
        stop = s.stop_time
        inst.call("fmi2SetupExperiment", inst.fmu.setupExperiment, s.tolerance, s.start_time,
                  stop)
    for inst in insts:
        inst.call("fmi2EnterInitializationMode", inst.fmu.enterInitializationMode)
        inst.state = "initializing"


def _loop(s: Scenario, plan: _Plan, times: np.ndarray, values: np.ndarray,
          hook: StopCondition | None, progress: ProgressCallback | None,
          progress_every: int | None) -> tuple[int, int]:
    """The stepping loop. Returns (steps, rows); raises _Stop with .steps/.rows/.time."""
    N, P, base, t0 = plan.N, plan.P, s.base_step, s.start_time
    phases, M, H = plan.phases, plan.M, plan.H
    comps = [inst.component for inst in plan.insts]
    dostep = [inst.raw("fmi2DoStep") for inst in plan.insts]
    in_sets, rec_reads = plan.in_sets, plan.rec_reads
    refresh = plan.out_refresh if s.algorithm == "jacobi" else plan.in_refresh
    jacobi = s.algorithm == "jacobi"
    row_view = _RowView(plan.names) if hook is not None else None
    if progress is not None:
        every = progress_every or max(1, N // 200)
        next_progress = 0
    else:
        every, next_progress = 0, N + 1
    r = 0
    n = 0
    t = t0
    try:
        for n in range(N + 1):
            t = t0 + n * base
            if n == N:
                # final communication point: every instance is at the stop time
                for i in plan.order:
                    for g, c, vr, k, buf in rec_reads[i]:
                        st = g(c, vr, k, buf)
                        if st > FMI2_WARNING:
                            raise _Stop(_status_kind(st), i, f"reading recorded variables "
                                        f"returned {_label(st)}", st)
                _record(plan, times, values, r, t, row_view, hook)
                r += 1
                break
            due, reads, is_rec = phases[n % P]
            for i in reads:
                for g, c, vr, k, buf in rec_reads[i]:
                    st = g(c, vr, k, buf)
                    if st > FMI2_WARNING:
                        raise _Stop(_status_kind(st), i, f"reading recorded variables returned"
                                    f" {_label(st)}", st)
            if is_rec:
                _record(plan, times, values, r, t, row_view, hook)
                r += 1
            if n == next_progress:
                progress(_clean_time(t), t0, s.stop_time)
                next_progress += every
            if jacobi:
                for i in due:
                    for g, c, vr, k, view, si in refresh[i]:
                        st = g(c, vr, k, view)
                        if st > FMI2_WARNING:
                            raise _Stop(_status_kind(st), i, f"getting outputs returned "
                                        f"{_label(st)}", st)
            for i in due:
                if not jacobi:
                    for g, c, vr, k, view, si in refresh[i]:
                        st = g(c, vr, k, view)
                        if st > FMI2_WARNING:
                            raise _Stop(_status_kind(st), si, f"getting outputs returned "
                                        f"{_label(st)}", st)
                for sf, c, vr, k, buf, real, j in in_sets[i]:
                    if real:
                        x = sum(buf)
                        if x - x:  # NaN or inf
                            src, what = plan.nonfinite_input(i, j)
                            raise _Stop(DIVERGED, src, f"non-finite value: {what}")
                    st = sf(c, vr, k, buf)
                    if st > FMI2_WARNING:
                        raise _Stop(_status_kind(st), i, f"setting inputs returned "
                                    f"{_label(st)}", st)
                h = H[i] if n + M[i] <= N else (N - n) * base
                st = dostep[i](comps[i], t, h, 1)
                if st > FMI2_WARNING:
                    if st == FMI2_PENDING:
                        raise _Stop(ERROR, i, "fmi2DoStep returned Pending (asynchronous "
                                    "stepping is not supported)", FMI2_ERROR)
                    raise _Stop(_status_kind(st), i, f"fmi2DoStep(t={_clean_time(t)!r}, "
                                f"h={h!r}) returned {_label(st)}", st)
    except _Stop as stop:
        stop.steps, stop.time = n, _clean_time(t)
        stop.rows = r + (1 if getattr(stop, "keep_row", False) else 0)
        raise
    except KeyboardInterrupt:
        stop = _Stop(ERROR, None, f"interrupted at t = {_clean_time(t)!r}")
        stop.steps, stop.rows, stop.time = n, r, _clean_time(t)
        raise stop from None
    if progress is not None:
        progress(_clean_time(s.stop_time), t0, s.stop_time)
    return N, r


def _record(plan: _Plan, times, values, r: int, t: float, row_view, hook) -> None:
    row = values[r]
    for view, target in plan.rec_copy:
        row[target] = view
    times[r] = _clean_time(t)
    x = row.sum()
    if x - x:
        bad = [k for k in range(len(row)) if not math.isfinite(row[k])]
        k = bad[0]
        err = _Stop(DIVERGED, plan.col_instance[k], f"non-finite value: {plan.names[k]} = "
                    f"{row[k]!r} at t = {times[r]!r}")
        err.keep_row = True
        raise err
    if hook is not None:
        row_view.row = row
        answer = hook(times[r], row_view)
        if answer:
            reason = answer if isinstance(answer, str) else "stop condition met"
            err = _Stop(DIVERGED, None, f"{reason} at t = {times[r]!r}")
            err.keep_row = True
            raise err


# --------------------------------------------------------------------------------------
# process exit


def fmu_libraries_loaded() -> bool:
    """Whether an FMU's shared library (``.../binaries/<platform>/*.so``) is mapped in this
    process (by this master or by anything else)."""
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as f:
            return any("/binaries/linux" in line for line in f)
    except OSError:
        return _LOG_ROUTER.next_env > 1


def exit_process(code: int) -> None:
    """Exit at once, without running shared-library destructors, if FMU libraries are loaded.

    pythonfmu 0.7.0's library destructor (``finalizePythonInterpreter``) releases a
    ``shared_ptr`` that the library's static destructors have already freed: at process exit
    this is a use-after-free (seen with valgrind) that, depending on the heap layout, aborts
    the process ("corrupted double-linked list") after all the work is done. Call this last,
    once every file is written; it flushes stdout and stderr first."""
    import os

    if not fmu_libraries_loaded():
        raise SystemExit(code)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # noqa: BLE001
            pass
    remove_unzipped()
    os._exit(code)


# --------------------------------------------------------------------------------------
# delays


@dataclass
class ConnectionDelay:
    """The delay a connection gets from the algorithm and the steps.

    For a step of the target over ``[t, t + h_target]``, the input carries the source's output
    at time ``t_src``; the delay is ``(t + h_target) - t_src``: 0 means the value belongs to
    the end of the target's step (Gauss-Seidel, source first), ``h_target`` one step late.
    With multi-rate it can vary from step to step; ``pattern`` lists it over one period."""

    connection: Connection
    algorithm: str
    source_step: float
    target_step: float
    min_steps: int
    """in base steps"""
    max_steps: int
    base_step: float
    pattern: tuple[int, ...] = ()

    @property
    def min_s(self) -> float:
        return _clean_time(self.min_steps * self.base_step)

    @property
    def max_s(self) -> float:
        return _clean_time(self.max_steps * self.base_step)

    @property
    def constant(self) -> bool:
        return self.min_steps == self.max_steps

    def __str__(self) -> str:
        d = f"{self.min_s:g} s" if self.constant else f"{self.min_s:g} .. {self.max_s:g} s"
        return f"{self.connection}: delay {d}"

    def as_dict(self) -> dict:
        return {"from": self.connection.source_name, "to": self.connection.target_name,
                "min_s": self.min_s, "max_s": self.max_s, "min_base_steps": self.min_steps,
                "max_base_steps": self.max_steps, "source_step": self.source_step,
                "target_step": self.target_step, "pattern_base_steps": list(self.pattern)}


def connection_delays(scenario: Scenario) -> list[ConnectionDelay]:
    """For each connection, the delay implied by the algorithm, the order and the steps.

    Computed from the same schedule the stepping loop follows (no FMU is loaded)."""
    s = scenario
    order = s.effective_order
    pos = {n: k for k, n in enumerate(order)}
    m = {n: s.steps_multiple(n) for n in s.fmus}
    N = s.n_steps
    period = _lcm(m.values())
    out = []
    for conn in s.connections:
        ms, md = m[conn.source], m[conn.target]
        horizon = min(N, 2 * period) if period <= 100_000 else min(N, 200_000)
        lags = []
        for n in range(0, horizon, md):
            if n + md > N:
                break  # a truncated last step
            k = (n // ms) * ms  # the source's last communication point <= n
            if s.algorithm == "jacobi":
                t_src = k
            elif k < n or pos[conn.source] < pos[conn.target]:
                t_src = min(k + ms, N)  # the source has already stepped from k
            else:
                t_src = k
            lags.append(n + md - t_src)
        if not lags:
            lags = [md]
        per = max(1, period // md)
        out.append(ConnectionDelay(conn, s.algorithm, s.step_of(conn.source),
                                   s.step_of(conn.target), min(lags), max(lags), s.base_step,
                                   tuple(lags[:per])))
    return out


def schedule_summary(scenario: Scenario) -> list[dict]:
    """One entry per instance: its step, its multiple of the base step, its place in order."""
    s = scenario
    return [{"instance": n, "step": s.step_of(n), "base_steps": s.steps_multiple(n),
             "order": k} for k, n in enumerate(s.effective_order)]
