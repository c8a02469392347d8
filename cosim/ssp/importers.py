"""Running a system in other importers, OSP libcosim, fmpy, Ecos and OMSimulator, for
cross-checks.

:func:`run_libcosim` (an SSP, or a validated Scenario built through libcosim's API),
:func:`run_fmpy` (an SSP, with fmpy's ``simulate_ssp``), :func:`run_ecos` (an SSP, with
ecospy) and :func:`run_omsimulator` (an SSP, with OMSimulator's command line) return the same
shape of result as our master (time, names, values), so that tests, benchmarks and
docs/using-the-fmus.md compare them with ``cosim run``; :func:`run_isolated` runs one
importer (ours included) in a fresh process. They run Jacobi: the same results as ``cosim
run`` need ``algorithm = "jacobi"`` in the scenario (or ``--master jacobi``); OMSimulator
solves every algebraic loop at every step (it has no delay), as ``--coupling iterate`` does.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import time as _time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np

from ..scenario import Scenario
from .read import default_experiment, read_parameter_bindings

__all__ = [
    "ImporterResult",
    "ImporterError",
    "fmpy_parameter_set",
    "run_fmpy",
    "run_libcosim",
    "run_isolated",
    "ecos_unavailable",
    "run_ecos",
    "parameter_set_names",
    "omsimulator_executable",
    "run_omsimulator",
]

NANO = 1_000_000_000
"""libcosim's time unit: nanoseconds"""


@dataclass
class ImporterResult:
    """What another importer computed: ``values[k, j]`` is ``names[j]`` at ``time[k]``
    (communication points from the start time to the stop time, both included)."""

    importer: str
    time: np.ndarray
    names: list[str]
    values: np.ndarray
    wall_time_s: float = 0.0
    messages: list[str] = field(default_factory=list)
    step_time_s: float | None = None
    process_time_s: float | None = None
    """the whole isolated process's wall time [s] (:func:`run_isolated`; None otherwise)"""

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        return self.values[:, self.names.index(name)]


class ImporterError(RuntimeError):
    """Another importer reported a failure; the message carries what it and the FMUs said."""

    def __init__(self, message: str, time: float | None = None, messages: Sequence[str] = ()):
        super().__init__(message)
        self.time = time
        self.messages = list(messages)


def fmpy_parameter_set(ssp: str | Path):
    """The SSP's parameter bindings as one fmpy ``ParameterSet`` with ``component.name``
    names: fmpy's ``simulate_ssp`` does not apply the SSD's bindings itself, it takes them as
    its ``parameter_set`` argument.

    Booleans are given as numbers (fmpy sets ``value != 0.0``, so the text ``"false"`` would
    read as true)."""
    from fmpy.ssp.ssd import Parameter, ParameterSet

    pset = ParameterSet(name="bindings")
    for b in read_parameter_bindings(ssp):
        p = Parameter(name=f"{b.component}.{b.name}")
        p.type = b.type
        p.value = (1.0 if b.value else 0.0) if b.type == "Boolean" else b.value
        pset.parameters.append(p)
    return pset


def run_fmpy(
    ssp: str | Path,
    names: Iterable[str],
    *,
    start_time: float | None = None,
    stop_time: float | None = None,
    step_size: float | None = None,
) -> ImporterResult:
    """Run an SSP with ``fmpy.ssp.simulation.simulate_ssp`` (Jacobi, fixed step).

    The default experiment and the parameter bindings are read from the SSP (fmpy itself does
    neither). fmpy records, at the start time ``t`` of each step, the connector values *after*
    the step (``t + h``) and starts every connector at 0.0 (it does not read the FMUs'
    initial outputs): this function returns the values at ``t + h`` and the initial values are
    not available (row 0 is NaN). ``names`` are ``component.connector`` of declared
    connectors."""
    from fmpy.ssp.simulation import simulate_ssp

    de = default_experiment(ssp)
    t0 = de["start_time"] if start_time is None else start_time
    t1 = de["stop_time"] if stop_time is None else stop_time
    h = de["base_step"] if step_size is None else step_size
    if t1 is None or h is None:
        raise ValueError(f"{ssp}: no stop time or step size (give them)")
    names = list(names)
    wall = _time.perf_counter()
    try:
        rows = simulate_ssp(
            str(ssp),
            start_time=t0,
            stop_time=t1,
            step_size=h,
            parameter_set=fmpy_parameter_set(ssp),
        )
    except Exception as e:  # noqa: BLE001 - fmpy raises FMICallException, KeyError, ...
        raise ImporterError(f"fmpy simulate_ssp failed: {type(e).__name__}: {e}") from None
    wall = _time.perf_counter() - wall
    cols = []
    for n in names:
        key = n
        if key not in rows.dtype.names:
            raise KeyError(
                f"{n}: not a connector of the SSP (fmpy columns: {', '.join(rows.dtype.names[1:])})"
            )
        cols.append(np.asarray(rows[key], dtype=float))
    n_steps = round((t1 - t0) / h)
    # fmpy loops "while time < stop_time" with an accumulated time: one step too many when the
    # sum of the steps falls short of the stop time by rounding
    rows = rows[:n_steps]
    cols = [c[:n_steps] for c in cols]
    n_rows = len(rows)
    values = np.full((n_rows + 1, len(names)), np.nan)
    if cols:
        values[1:] = np.column_stack(cols)
    time = np.empty(n_rows + 1)
    time[0] = t0
    time[1:] = np.asarray(rows["time"], dtype=float) + h
    return ImporterResult("fmpy", time, names, values, wall)


_LIBCOSIM_LEVELS = ("trace", "debug", "info", "warning", "error", "fatal")


def _libcosim_variables(execution, index: int) -> dict[str, tuple[int, int]]:
    """name -> (value reference, CosimVariableType value)"""
    out = {}
    for v in execution.slave_variables(index):
        name = v.name.decode() if isinstance(v.name, bytes) else v.name
        out[name] = (int(v.reference), int(v.type))
    return out


class _OutputCapture:
    """Redirect file descriptors 1 and 2 to a temporary file while libcosim runs (its log,
    FMU messages included, goes to stdout; FMI Library's to stderr) and keep the text."""

    def __init__(self):
        self.text = ""

    def __enter__(self):
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except Exception:  # noqa: BLE001
                pass
        self._file = tempfile.TemporaryFile(mode="w+b")
        self._saved = [os.dup(1), os.dup(2)]
        os.dup2(self._file.fileno(), 1)
        os.dup2(self._file.fileno(), 2)
        return self

    def __exit__(self, *exc):
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except Exception:  # noqa: BLE001
                pass
        for fd, saved in zip((1, 2), self._saved):
            os.dup2(saved, fd)
            os.close(saved)
        self._file.seek(0)
        self.text = self._file.read().decode("utf-8", "replace")
        self._file.close()
        return False


def run_libcosim(
    system,
    names: Iterable[str],
    *,
    stop_time: float | None = None,
    step_size: float | None = None,
    log_level: str = "warning",
    capture_log: bool = True,
    echo_log: bool = False,
) -> ImporterResult:
    """Run a system in OSP libcosim (libcosimpy) with its fixed-step algorithm (Jacobi: every
    FMU steps from the values transferred at the end of the previous step), in one
    ``simulate_until`` call; the variables ``names`` (``instance.variable``, Real or Integer)
    are recorded at every base step by a time-series observer.

    ``system``: the path of an SSP archive (``.ssp``) or SSD (``.ssd``), loaded by libcosim's
    SSP loader; or a validated :class:`~cosim.scenario.Scenario`, built through libcosim's API
    (``add_local_slave``, ``*_initial_value``, ``connect_*_variables``; one step for all: the
    C API has no multi-rate, and the start time is 0).

    A failure (an FMU's step fails, a variable cannot be read) raises :class:`ImporterError`
    whose message holds libcosim's error and the last messages the FMUs logged: libcosim
    writes its log, FMU messages included, to stdout; it is captured while libcosim runs
    (``capture_log``) and kept in ``ImporterResult.messages``.

    ``wall_time_s`` covers loading, initialisation, stepping and teardown (like
    ``RunResult.wall_time_s`` of our master); ``step_time_s`` the ``simulate_until`` call."""
    from libcosimpy._internal import get_last_error_message
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    t0, t1, h = _libcosim_experiment(system, stop_time, step_size)
    names = list(names)
    log_output_level(CosimLogLevel[log_level.upper()])
    capture = _OutputCapture() if capture_log else None
    wall = _time.perf_counter()
    error = None
    t_reached = None
    step_time = 0.0
    try:
        if capture is not None:
            capture.__enter__()
        if isinstance(system, Scenario):
            execution = _libcosim_execution_from_scenario(system)
        else:
            execution = _libcosim_execution_from_ssp(system, None if step_size is None else h)
        observer = CosimObserver.create_time_series()
        execution.add_observer(observer)
        refs = _libcosim_series(execution, observer, names)
        n_steps = round((t1 - t0) / h)
        step_time = _time.perf_counter()
        ok = execution.simulate_until(target_time=_ns(t0) + n_steps * _ns(h))
        step_time = _time.perf_counter() - step_time
        status = execution.status()
        t_reached = status.current_time / NANO
        if not ok or status.error_code != 0:
            error = get_last_error_message()
        time, values = _libcosim_samples(observer, refs, n_steps + 1)
        del observer
        del execution
    finally:
        if capture is not None:
            capture.__exit__(None, None, None)
            if echo_log and capture.text:
                sys.stderr.write(capture.text)
    wall = _time.perf_counter() - wall
    log = capture.text.splitlines() if capture is not None else []
    if error is not None:
        fmu_lines = [line for line in log if "[FMI status=" in line]
        message = f"libcosim: simulation failed at t = {t_reached:g} s: {error.strip()}"
        if fmu_lines:
            message += "; FMU said: " + " | ".join(_strip_log(line) for line in fmu_lines[-3:])
        raise ImporterError(message, time=t_reached, messages=log)
    result = ImporterResult("libcosim", time, names, values, wall, log)
    result.step_time_s = step_time
    return result


def _libcosim_experiment(
    system, stop_time: float | None, step_size: float | None
) -> tuple[float, float, float]:
    """(start, stop, step) [s] of a run in libcosim: the scenario's, or the SSP's default
    experiment, with the caller's stop time and step."""
    if isinstance(system, Scenario):
        t0, t1, h = system.start_time, system.stop_time, system.base_step
        if stop_time is not None:
            t1 = stop_time
        if step_size is not None:
            raise ValueError("step_size: give it in the scenario")
        origin = system.source
    else:
        de = default_experiment(system)
        t0 = de["start_time"] or 0.0
        t1 = de["stop_time"] if stop_time is None else stop_time
        h = de["base_step"] if step_size is None else step_size
        origin = str(system)
    if t1 is None or h is None:
        raise ValueError(f"{origin}: no stop time or step size (give them)")
    return t0, t1, h


def _libcosim_series(execution, observer, names: list[str]) -> list[tuple[int, int, int]]:
    """Start a time series for every ``instance.variable``; returns (slave index, value
    reference, CosimVariableType value) per name."""
    from libcosimpy.CosimEnums import CosimVariableType

    index = {}
    refs = []
    for n in names:
        inst, _, var = n.partition(".")
        if inst not in index:
            i = execution.slave_index_from_instance_name(inst)
            if i is None:
                raise KeyError(f"{n}: libcosim has no instance {inst!r}")
            index[inst] = (i, _libcosim_variables(execution, i))
        i, table = index[inst]
        if var not in table:
            raise KeyError(f"{n}: {inst!r} has no variable {var!r} in libcosim")
        vr, vtype = table[var]
        refs.append((i, vr, vtype))
        observer.start_time_series(i, vr, CosimVariableType(vtype))
    return refs


def _libcosim_execution_from_ssp(ssp, step_size: float | None):
    from libcosimpy._internal import get_last_error_message
    from libcosimpy.CosimExecution import CosimExecution

    try:
        if step_size is None:
            return CosimExecution.from_ssp_file(str(ssp))
        return CosimExecution.from_ssp_file(str(ssp), step_size=_ns(step_size))
    except AssertionError:
        raise ImporterError(f"libcosim cannot load {ssp}: {get_last_error_message()}") from None


def _libcosim_execution_from_scenario(s):
    """The scenario built with libcosim's API: slaves, initial values, connections."""
    from libcosimpy._internal import get_last_error_message
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimSlave import CosimLocalSlave

    if not s._models:
        raise ValueError("the scenario must be validated first (cosim.scenario.validate)")
    if s.start_time != 0.0:
        raise ValueError("libcosim's API path starts at t = 0 (use an SSP for another start)")
    for name in s.fmus:
        if not math.isclose(s.step_of(name), s.base_step, rel_tol=1e-12):
            raise ValueError(
                f"{name}: libcosim's C API has no per-slave step (multi-rate); "
                f"use an SSP (osp:StepSizeHint)"
            )
    execution = CosimExecution.from_step_size(step_size=_ns(s.base_step))
    index = {}
    for name, f in s.fmus.items():
        i = execution.add_local_slave(
            CosimLocalSlave(fmu_path=str(f.path.resolve()), instance_name=name)
        )
        if i < 0:
            raise ImporterError(
                f"libcosim cannot add {name} ({f.path}): {get_last_error_message()}"
            )
        index[name] = i
    for name, f in s.fmus.items():
        variables = {v.name: v for v in s._models[name].modelVariables}
        for var, value in {**f.parameters, **f.inputs}.items():
            v = variables[var]
            i, vr = index[name], v.valueReference
            if v.type == "Real":
                ok = execution.real_initial_value(i, vr, float(value))
            elif v.type in ("Integer", "Enumeration"):
                ok = execution.integer_initial_value(i, vr, int(value))
            elif v.type == "Boolean":
                ok = execution.boolean_initial_value(i, vr, bool(value))
            else:
                ok = execution.string_initial_value(i, vr, str(value))
            if not ok:
                raise ImporterError(
                    f"libcosim: cannot set {name}.{var} = {value!r}: {get_last_error_message()}"
                )
    connect = {
        "Real": execution.connect_real_variables,
        "Integer": execution.connect_integer_variables,
        "Boolean": execution.connect_boolean_variables,
    }
    for c in s.connections:
        src = {v.name: v for v in s._models[c.source].modelVariables}[c.source_var]
        dst = {v.name: v for v in s._models[c.target].modelVariables}[c.target_var]
        kind = "Integer" if src.type == "Enumeration" else src.type
        rc = connect[kind](index[c.source], src.valueReference, index[c.target], dst.valueReference)
        if rc != 0:
            raise ImporterError(f"libcosim: cannot connect {c}: {get_last_error_message()}")
    return execution


def _strip_log(line: str) -> str:
    k = line.find("[FMI status=")
    return line[k:].split("] ", 1)[-1] if k >= 0 else line


def _ns(seconds: float) -> int:
    return int(round(seconds * NANO))


def _libcosim_samples(observer, refs, n: int) -> tuple[np.ndarray, np.ndarray]:
    """All samples of the started time series, one row per base step ``0 .. n-1``.

    A slave with a longer step (``osp:StepSizeHint``) is sampled at its own steps only: its
    values are held in between (as ``cosim run`` records them). The C function is called
    directly: libcosimpy's wrapper trims the arrays by counting step numbers equal to 0,
    which drops a sample."""
    from ctypes import POINTER, c_double, c_int, c_int64, c_size_t, c_uint32

    from libcosimpy._internal import libcosimc, wrap_function
    from libcosimpy.CosimObserver import CosimObserver

    values = np.full((n, len(refs)), np.nan)
    times = np.full(n, -1, dtype=np.int64)
    last = -1
    for j, (i, vr, vtype) in enumerate(refs):
        if vtype not in (0, 1):
            raise TypeError(
                "only Real and Integer variables can be recorded from libcosim time series"
            )
        real = vtype == 0
        ctype = c_double if real else c_int
        fname = (
            "cosim_observer_slave_get_real_samples"
            if real
            else "cosim_observer_slave_get_integer_samples"
        )
        f = wrap_function(
            lib=libcosimc(),
            funcname=fname,
            restype=c_int64,
            argtypes=[
                POINTER(CosimObserver),
                c_int,
                c_uint32,
                c_int64,
                c_size_t,
                ctype * n,
                c_int64 * n,
                c_int64 * n,
            ],
        )
        samples, steps, tps = (ctype * n)(), (c_int64 * n)(), (c_int64 * n)()
        got = f(observer.ptr(), i, vr, 0, n, samples, steps, tps)
        if got < 0:
            raise ImporterError(f"libcosim: cannot read the samples of slave {i} vr {vr}")
        # (through memoryview: numpy's stubs do not take a ctypes array as a buffer)
        step_no = np.frombuffer(memoryview(steps), dtype=np.int64, count=got)
        vals = np.frombuffer(memoryview(samples), dtype=np.float64 if real else np.int32, count=got)
        ok = (step_no >= 0) & (step_no < n)
        step_no, vals = step_no[ok], vals[ok]
        tp = np.frombuffer(memoryview(tps), dtype=np.int64, count=got)[ok]
        times[step_no] = tp
        # hold each sample until the next one
        col = np.full(n, np.nan)
        col[step_no] = vals
        have = np.zeros(n, dtype=bool)
        have[step_no] = True
        idx = np.where(have, np.arange(n), 0)
        np.maximum.accumulate(idx, out=idx)
        filled = col[idx]
        filled[: step_no.min() if len(step_no) else n] = np.nan
        values[:, j] = filled
        if len(step_no):
            last = max(last, int(step_no.max()))
    k = last + 1
    return times[:k] / NANO, values[:k]


# --------------------------------------------------------------------------------------
# Ecos (ecospy)


def ecos_unavailable() -> str | None:
    """Why Ecos cannot run here (None when it can): ecospy is not installed, or its library
    does not load (it needs oneTBB's ``libtbb.so.12``: Debian's package libtbb12)."""
    try:
        import ecospy  # noqa: F401
    except ImportError as e:
        return f"ecospy is not installed ({e}); pip install ecospy"
    except OSError as e:  # the ctypes load of libecosc.so
        return f"ecospy's library does not load ({e}); it needs libtbb.so.12 (apt-get install libtbb12)"
    return None


def parameter_set_names(ssp: str | Path) -> list[str]:
    """The distinct names of the parameter sets bound in an SSP (``.ssv`` files and inline
    ``ssd:ParameterValues``), in file order."""
    from . import qualified
    from .read import read_ssd

    root, root_dir = read_ssd(ssp)
    names: list[str] = []
    for b in root.iter(qualified("ssd:ParameterBinding")):
        source = b.get("source")
        if source:
            # read_ssd extracted the archive after checking it; a source outside it is refused
            # by the reader of the bindings, not read here
            target = (root_dir / source).resolve()
            if not target.is_relative_to(root_dir.resolve()) or not target.is_file():
                continue
            name = ET.parse(target).getroot().get("name")
        else:
            pset = b.find(f"{qualified('ssd:ParameterValues')}/{qualified('ssv:ParameterSet')}")
            name = None if pset is None else pset.get("name")
        if name is not None and name not in names:
            names.append(name)
    return names


def run_ecos(
    ssp: str | Path,
    names: Iterable[str],
    *,
    parameter_set: str | None = None,
    stop_time: float | None = None,
    step_size: float | None = None,
) -> ImporterResult:
    """Run an SSP in Ecos (ecospy's ``EcosSimulation``: fixed step, Jacobi, the FMUs in this
    process) with one named parameter set applied at initialisation.

    ``parameter_set``: the set to apply; by default the one name every set of the SSP has
    (:func:`cosim.ssp.write.parameter_set_name`): Ecos applies one named set per run, so an
    SSP whose sets have several names cannot have all of them applied (ValueError).
    ``names`` (``instance.variable``, Real or Integer) are read after initialisation and
    after every step; the start, stop time and step are the SSP's default experiment unless
    given. Run it in a fresh process (:func:`run_isolated`) next to other importers: the FMUs
    share this process's interpreter."""
    from ecospy import EcosLib, EcosSimulation

    de = default_experiment(ssp)
    t0 = de["start_time"] or 0.0
    t1 = de["stop_time"] if stop_time is None else stop_time
    h = de["base_step"] if step_size is None else step_size
    if t1 is None or h is None:
        raise ValueError(f"{ssp}: no stop time or step size (give them)")
    if parameter_set is None:
        sets = parameter_set_names(ssp)
        if len(sets) > 1:
            raise ValueError(
                f"{ssp}: parameter sets named {sets}: Ecos applies one named set per run; "
                f"give parameter_set (the others are not applied)"
            )
        parameter_set = sets[0] if sets else None
    names = list(names)
    wall = _time.perf_counter()
    try:
        sim = EcosSimulation(ssp_path=str(ssp), step_size=h)
    except Exception as e:  # noqa: BLE001 - ecospy raises a bare Exception with its message
        raise ImporterError(f"Ecos cannot load {ssp}: {e}") from None
    try:
        if not sim.init(t0, parameter_set):
            raise ImporterError(f"Ecos: initialisation failed: {EcosLib.get_last_error()}")
        getters = [_ecos_getter(sim, n) for n in names]
        n_steps = round((t1 - t0) / h)
        time = np.empty(n_steps + 1)
        values = np.empty((n_steps + 1, len(names)))
        time[0] = sim.get_time()
        values[0] = [g() for g in getters]
        for k in range(1, n_steps + 1):
            time[k] = sim.step(1)
            values[k] = [g() for g in getters]
    except ImporterError:
        raise
    except Exception as e:  # noqa: BLE001
        raise ImporterError(f"Ecos: {e}", time=sim.get_time()) from None
    finally:
        sim.terminate()
        sim.free()
    return ImporterResult("ecos", time, names, values, _time.perf_counter() - wall)


def _ecos_getter(sim, name: str):
    """A function reading ``instance.variable`` (Ecos: ``instance::variable``) as a float:
    its Real getter, else its Integer getter."""
    inst, _, var = name.partition(".")
    ident = f"{inst}::{var}"
    try:
        sim.get_real(ident)
        return lambda: sim.get_real(ident)
    except Exception:  # noqa: BLE001 - not a Real
        pass
    try:
        sim.get_integer(ident)
    except Exception as e:  # noqa: BLE001
        raise KeyError(f"{name}: Ecos cannot read {ident} as Real or Integer: {e}") from None
    return lambda: float(sim.get_integer(ident))


# --------------------------------------------------------------------------------------
# OMSimulator (its command line)


def omsimulator_executable() -> str | None:
    """The OMSimulator executable: ``COSIM_OMSIMULATOR`` (cosim/config.py) if set, else
    ``OMSimulator`` on the PATH; None when neither is there."""
    import shutil

    from ..config import value

    given = value("COSIM_OMSIMULATOR")
    if given:
        return given if Path(given).is_file() and os.access(given, os.X_OK) else None
    return shutil.which("OMSimulator")


def run_omsimulator(
    ssp: str | Path,
    names: Iterable[str],
    *,
    stop_time: float | None = None,
    executable: str | None = None,
    options: Sequence[str] = (),
    timeout: float = 600,
) -> ImporterResult:
    """Run an SSP with OMSimulator's command line, ``OMSimulator SSP --stopTime=T
    --resultFile=...csv``, in a temporary directory, and read its CSV.

    OMSimulator reads its master (fixed step, tolerance) from its own annotation on the root
    system, which ``cosim export-ssp`` writes; it detects the algebraic loops from the FMUs'
    declared dependencies and solves them at every step (KINSOL by default; ``options`` such
    as ``--algLoopSolver=fixedpoint`` are passed on). Its stop time is the command line's
    (default 1 s, not the SSD's default experiment): the SSP's stop time unless given. Its CSV
    has two rows per communication point (before and after the inputs' update): the last one
    is kept. ``names`` are ``instance.variable`` (OMSimulator's columns:
    ``model.system.instance.variable``)."""
    import csv
    import subprocess

    from ..fmi.files import process_tmp_dir
    from . import qualified
    from .read import read_ssd

    exe = executable or omsimulator_executable()
    if exe is None:
        raise ImporterError("OMSimulator not found: set COSIM_OMSIMULATOR or put it on the PATH")
    t1 = default_experiment(ssp)["stop_time"] if stop_time is None else stop_time
    root = read_ssd(ssp)[0]
    # its columns are <model>.<root system>.<instance>.<variable>; the model is the SSD's name
    system = root.find(qualified("ssd:System"))
    if system is None:  # read_ssd refuses an SSD without its system: not reached
        raise ImporterError(f"{ssp}: the SSD has no ssd:System")
    prefix = f"{root.get('name')}.{system.get('name')}."
    names = list(names)
    wall = _time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="oms-", dir=process_tmp_dir()) as tmp:
        cmd = [exe, str(Path(ssp).resolve()), f"--stopTime={t1!r}", "--resultFile=result.csv"]
        proc = subprocess.run(
            [*cmd, *options], cwd=tmp, capture_output=True, text=True, timeout=timeout
        )
        log = (proc.stdout + proc.stderr).splitlines()
        result = Path(tmp) / "result.csv"
        if proc.returncode != 0 or not result.is_file():
            tail = " | ".join(line for line in log[-5:] if line.strip())
            raise ImporterError(f"OMSimulator exited with {proc.returncode}: {tail}", messages=log)
        with result.open(newline="") as f:
            rows = list(csv.reader(f))
    header = [h.strip() for h in rows[0]]
    missing = [n for n in names if prefix + n not in header]
    if missing:
        raise KeyError(f"OMSimulator's result has no {missing} (columns: {header[:8]} ...)")
    cols = [header.index(prefix + n) for n in names]
    by_time: dict[float, list[str]] = {}
    for row in rows[1:]:
        by_time[float(row[0])] = row  # the later row of a communication point wins
    time = np.array(sorted(by_time))
    values = np.array([[float(by_time[t][j]) for j in cols] for t in time]).reshape(
        len(time), len(cols)
    )
    return ImporterResult("omsimulator", time, names, values, _time.perf_counter() - wall, log)


# --------------------------------------------------------------------------------------
# one importer in a fresh process

_ISOLATED = r"""
import json, sys, time
import numpy as np
sys.path[:0] = {path!r}
from cosim.ssp import importers as se
importer, ssp, names, out = {importer!r}, {ssp!r}, {names!r}, {out!r}
report = {{"importer": importer}}
t = time.perf_counter()
try:
    if importer == "cosim":
        from cosim import scenario
        from cosim.algorithm import execution
        s = scenario.load(ssp)
        s.record = list(names)  # what the other importers record
        scenario.validate(s)
        r = execution.run(s)
        if not r.ok:
            raise se.ImporterError(f"cosim: {{r.status}} at t = {{r.stop_time}}: {{r.message}}")
        cols = [r.names.index(n) for n in names]
        time_, values, wall, step = r.time, r.values[:, cols], r.wall_time_s, None
    elif importer == "libcosim":
        r = se.run_libcosim(ssp, names)
        time_, values, wall, step = r.time, r.values, r.wall_time_s, r.step_time_s
    elif importer == "fmpy":
        r = se.run_fmpy(ssp, names)
        time_, values, wall, step = r.time, r.values, r.wall_time_s, None
    elif importer == "ecos":
        r = se.run_ecos(ssp, names)
        time_, values, wall, step = r.time, r.values, r.wall_time_s, None
    else:
        raise ValueError(importer)
    np.savez(out, time=time_, values=values)
    report.update(ok=True, wall_time_s=wall, step_time_s=step)
except se.ImporterError as e:
    report.update(ok=False, message=str(e))
report["process_time_s"] = time.perf_counter() - t
print(json.dumps(report))
"""


def run_isolated(
    importer: str, ssp: str | Path, names: Sequence[str], *, timeout: float = 600
) -> ImporterResult:
    """Run ``ssp`` with one importer (``"cosim"``: our master on the SSP, ``"libcosim"``,
    ``"fmpy"``, ``"ecos"``) in a fresh Python process and return its result.

    Why a fresh process: pythonfmu FMUs share the host's interpreter, so the packages an FMU
    bundles (``biglide``) are imported once per process, from the directory of the first
    FMU instantiated; an importer that deletes its extracted FMUs after a run leaves later
    runs in the same process with modules whose files are gone. A fresh process per run also
    makes wall times comparable. Raises :class:`ImporterError` if the run fails."""
    import json
    import subprocess

    from ..fmi.files import process_tmp_dir

    names = list(names)
    with tempfile.TemporaryDirectory(prefix="isolated-", dir=process_tmp_dir()) as tmp:
        out = str(Path(tmp) / "result.npz")
        root = str(Path(__file__).resolve().parents[2])
        code = _ISOLATED.format(path=[root], importer=importer, ssp=str(ssp), names=names, out=out)
        proc = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout
        )
        lines = proc.stdout.strip().splitlines()
        if proc.returncode != 0 or not lines:
            raise ImporterError(
                f"{importer}: the process exited with {proc.returncode}: "
                f"{proc.stderr.strip()[-2000:]}"
            )
        report = json.loads(lines[-1])
        if not report.get("ok"):
            raise ImporterError(report.get("message", f"{importer} failed"))
        data = np.load(out)
        result = ImporterResult(
            importer, data["time"], names, data["values"], report["wall_time_s"]
        )
        result.step_time_s = report.get("step_time_s")
        result.process_time_s = report.get("process_time_s")
    return result
