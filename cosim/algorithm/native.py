"""The fixed-step loop in C: the same base steps as
:meth:`cosim.algorithm.algorithm.RunControl.base_steps` with the
:func:`~cosim.algorithm.fixed_step.stepper` and the recorder, without Python between the FMI
calls.

The Python loop spends about as many instructions on itself and on ctypes (13 foreign calls
per step of the paper's system, each converting its arguments) as the three FMUs spend on
their models. Here one call of ``cosim_run`` (``native_loop.c``) does a chunk of base steps
through the FMUs' own function pointers, writing the record rows into the recorder's arrays;
it returns to Python for what needs Python: a failure's message (built by the same
functions as in the Python loop), a stop condition's answer, progress, a full chunk of
streamed rows, and signals (checked between chunks of at most :data:`CHUNK` steps).

Used when the run is plain fixed-step (no iterated loops, rollback, waveform iteration,
adaptive steps or real-time pacing), every FMU is FMI 2.0, and the stop condition is absent
or declares its box (:mod:`cosim.observer.recorder`); otherwise, or with ``COSIM_LOOP=python``,
or where no C compiler built the loop, the Python loop runs. Both give the same rows bit for
bit (tests/test_native_loop.py).

The loop is compiled once per source and compiler into the user's cache
(``$COSIM_LOOP_CACHE``, default ``~/.cache/biglide-cosim/loop``), like the FMUs' binaries.
"""

from __future__ import annotations

import ctypes
from ctypes import POINTER, Structure, c_double, c_int, c_long, c_size_t, c_void_p
from pathlib import Path

import numpy as np

from .. import config
from ..build.buildenv import compiled_library
from ..fmi.instance import Instance
from ..fmi.status import DIVERGED, ERROR, Stop, failure, step_failure
from .algorithm import Algorithm, RunControl, RunPlan

__all__ = [
    "CHUNK",
    "LOOP_ENV",
    "library",
    "loop_choice",
    "plan",
    "refusal",
    "run",
    "NativeLoop",
]

#: Base steps per call at most, and the wall time after which a call returns early [s]: the loop
#: holds the GIL (a ctypes.PyDLL call: the Python FMUs then take it without a thread switch,
#: about 5 % of a step's instructions), so other Python threads and signal handlers wait at
#: most about this long, whatever the FMUs' speed.
CHUNK = 128
BUDGET = 0.005
#: ``COSIM_LOOP=python`` runs the Python loop always.
LOOP_ENV = "COSIM_LOOP"
_CACHE_ENV = "COSIM_LOOP_CACHE"
_SOURCE = Path(__file__).with_name("native_loop.c")

(
    DONE,
    PAUSED,
    NEED_FLUSH,
    ROW_NONFINITE,
    CHECK_ROW,
    READ_FAILED,
    GET_FAILED,
    NONFINITE_INPUT,
    SET_FAILED,
    STEP_FAILED,
) = range(10)


class _Call(Structure):
    _fields_ = [
        ("fn", c_void_p),
        ("component", c_void_p),
        ("vrs", c_void_p),
        ("n", c_size_t),
        ("buffer", c_void_p),
        ("instance", c_int),
        ("real", c_int),
    ]


class _Copy(Structure):
    _fields_ = [("buffer", c_void_p), ("real", c_int), ("n", c_int), ("columns", c_void_p)]


class _Inst(Structure):
    _fields_ = [
        ("do_step", c_void_p),
        ("component", c_void_p),
        ("H", c_double),
        ("M", c_long),
        ("all_begin", c_int),
        ("all_end", c_int),
        ("step_begin", c_int),
        ("step_end", c_int),
        ("set_begin", c_int),
        ("set_end", c_int),
        ("read_begin", c_int),
        ("read_end", c_int),
    ]


class _Phase(Structure):
    _fields_ = [
        ("due_begin", c_int),
        ("due_end", c_int),
        ("reads_begin", c_int),
        ("reads_end", c_int),
        ("record", c_int),
    ]


class _Plan(Structure):
    _fields_ = [
        ("N", c_long),
        ("P", c_long),
        ("t0", c_double),
        ("base", c_double),
        ("insts", c_void_p),
        ("phases", c_void_p),
        ("due_list", c_void_p),
        ("reads_list", c_void_p),
        ("transfers", c_void_p),
        ("sets", c_void_p),
        ("reads", c_void_p),
        ("any_all", c_int),
        ("any_step", c_int),
        ("copies", c_void_p),
        ("n_copies", c_int),
        ("n_cols", c_int),
        ("values", c_void_p),
        ("times", c_void_p),
        ("capacity", c_long),
        ("rows", c_long),
        ("box_cols", c_void_p),
        ("box_lo", c_void_p),
        ("box_hi", c_void_p),
        ("n_box", c_int),
        ("n", c_long),
        ("instance", c_int),
        ("status", c_int),
        ("index", c_int),
        ("h", c_double),
    ]


_LIB: list = []  # [the loaded library or None], once per process


def library():
    """The compiled loop (a ctypes.PyDLL: the GIL stays held during its calls), or None
    without a C compiler (then the Python loop runs; compile errors are not hidden: they
    raise)."""
    if _LIB:
        return _LIB[0]
    so = compiled_library(_SOURCE, "loop", _CACHE_ENV)
    if so is None:
        _LIB.append(None)
        return None
    lib = ctypes.PyDLL(str(so))  # the GIL held during the call (BUDGET)
    lib.cosim_run.argtypes = [POINTER(_Plan), c_long, c_long, c_long, c_int, c_double]
    lib.cosim_run.restype = c_int
    _LIB.append(lib)
    return lib


def _address(f) -> int | None:
    """The address of ctypes function ``f`` (None: a NULL pointer, as a c_void_p field takes it)."""
    return ctypes.cast(f, c_void_p).value


class NativePlan:
    """The C tables of one run; keeps every array they point into alive."""

    def __init__(self, s, conns, sched, recorder, algorithm):
        self.keep: list = []
        self.recorder = recorder
        self.conns = conns
        insts = conns.insts
        transfers, sets, reads = [], [], []
        rows = []
        for i, inst in enumerate(insts):
            a0 = len(transfers)
            transfers += [
                self._call(op.get, op.component, op.vrs, op.n, op.view, op.source, 0)
                for op in algorithm.before_all[i]
            ]
            s0 = len(transfers)
            transfers += [
                self._call(op.get, op.component, op.vrs, op.n, op.view, op.source, 0)
                for op in algorithm.before_step[i]
            ]
            p0 = len(sets)
            sets += [
                self._call(
                    op.set, op.component, op.vrs, op.n, op.buffer, i, int(op.check is not None)
                )
                for op in conns.inputs[i]
            ]
            r0 = len(reads)
            reads += [
                self._call(rd.get, rd.component, rd.vrs, rd.n, rd.buffer, i, 0)
                for rd in recorder.reads[i]
            ]
            rows.append(
                _Inst(
                    _address(inst.raw("fmi2DoStep")),
                    inst.component.value,
                    sched.steps[i],
                    sched.multiples[i],
                    a0,
                    s0,
                    s0,
                    len(transfers),
                    p0,
                    len(sets),
                    r0,
                    len(reads),
                )
            )
        due, rds, phases = [], [], []
        for ph in sched.phases:
            d0, q0 = len(due), len(rds)
            due += ph.due
            rds += ph.reads
            phases.append(_Phase(d0, len(due), q0, len(rds), int(ph.record)))
        copies = []
        for buf, (_view, target) in zip(recorder._buffers, recorder.copies):
            cols = (
                list(range(target.start, target.stop))
                if isinstance(target, slice)
                else [int(c) for c in target]
            )
            carr = self._array(c_int, cols)
            real = issubclass(buf._type_, c_double)
            copies.append(_Copy(ctypes.addressof(buf), int(real), len(cols), carr))
        box = recorder._box or ()
        p = _Plan()
        p.N, p.P, p.t0, p.base = sched.n_steps, sched.period, s.start_time, s.base_step
        p.insts = self._array(_Inst, rows)
        p.phases = self._array(_Phase, phases)
        p.due_list = self._array(c_int, due)
        p.reads_list = self._array(c_int, rds)
        p.transfers = self._array(_Call, transfers)
        p.sets = self._array(_Call, sets)
        p.reads = self._array(_Call, reads)
        p.any_all = int(any(algorithm.before_all))
        p.any_step = int(any(algorithm.before_step))
        p.copies = self._array(_Copy, copies)
        p.n_copies, p.n_cols = len(copies), len(recorder.names)
        p.box_cols = self._array(c_int, [k for k, _, _ in box])
        p.box_lo = self._array(c_double, [lo for _, lo, _ in box])
        p.box_hi = self._array(c_double, [hi for _, _, hi in box])
        p.n_box = len(box)
        self.plan = p
        self.bind_rows()

    def _array(self, ctype, items) -> int:
        arr = (ctype * max(1, len(items)))(*items)
        self.keep.append(arr)
        return ctypes.addressof(arr)

    def _call(self, fn, component, vrs, n, buffer, instance, real) -> _Call:
        self.keep.append(fn)
        return _Call(
            _address(fn),
            component.value,
            ctypes.addressof(vrs),
            n.value,
            ctypes.addressof(buffer),
            instance,
            real,
        )

    def bind_rows(self) -> None:
        """Point the plan at the recorder's row arrays (after its allocate)."""
        rec, p = self.recorder, self.plan
        assert rec.values.flags.c_contiguous and rec.values.dtype == np.float64
        p.values = rec.values.ctypes.data
        p.times = rec.times.ctypes.data
        p.capacity = len(rec.times)
        p.rows = rec.rows


def loop_choice() -> str:
    """``COSIM_LOOP``: ``"c"`` (the default, also when unset or empty) or ``"python"``;
    ValueError otherwise (the CLI checks it before any work)."""
    raw = config.value(LOOP_ENV) or ""
    value = raw.strip().lower() or "c"
    if value not in ("c", "python"):
        raise ValueError(f"{LOOP_ENV}={raw!r}: allowed are 'c' (the default) and 'python'")
    return value


def refusal(run_plan: RunPlan, conns, recorder) -> str | None:
    """Why the Python loop runs this plan rather than the C loop (None: the C loop can), in
    words for metrics.json's ``engine.loop_why`` and ``cosim info``."""
    if loop_choice() == "python":
        return f"{LOOP_ENV}=python"
    if not run_plan.plain:
        return (
            "the run iterates loops, rolls back, iterates waveforms, adapts its step or is "
            "paced: the C loop runs plain fixed-step runs"
        )
    if any(type(inst) is not Instance for inst in conns.insts):
        return "an FMU is FMI 3.0: the C loop calls FMI 2.0 FMUs"
    if recorder.stop_condition is not None and not recorder._box:
        return "the stop condition declares no box: it is called at every record point"
    if library() is None:
        return (
            "no C compiler (cc or gcc on the PATH, or $CC) compiled "
            "cosim/algorithm/native_loop.c: install one"
        )
    return None


def plan(run_plan: RunPlan, conns, sched, recorder) -> NativePlan | None:
    """The C loop's plan for this run, or None when the Python loop must run it
    (:func:`refusal` says why)."""
    if refusal(run_plan, conns, recorder) is not None:  # (it loaded the library)
        return None
    from .fixed_step import ALGORITHMS

    s = run_plan.scenario
    return NativePlan(s, conns, sched, recorder, ALGORITHMS[s.algorithm](conns))


class NativeLoop(Algorithm):
    """The fixed-step algorithm's plain loop in C (:func:`run`): the same calls and results
    as :class:`cosim.algorithm.loops.PythonLoop` without coupling options."""

    name = "c"

    def __init__(self, native_plan: NativePlan):
        self.native_plan = native_plan

    def run(self, control: RunControl) -> int:
        return run(self.native_plan, control)


def run(np_: NativePlan, control: RunControl) -> int:
    """:meth:`cosim.algorithm.algorithm.RunControl.base_steps` through the C loop; returns
    the base steps done, raises :class:`Stop` as the Python loop does (``steps``, ``time``,
    ``rows`` filled in)."""
    lib, p, rec = library(), np_.plan, np_.recorder
    s, sched = control.scenario, control.sched
    N, t0, base = sched.n_steps, s.start_time, s.base_step
    next_progress = control.next_progress
    n, resume = 0, 0
    pp = ctypes.byref(p)
    try:
        while n < N:
            if control.signalled():  # SIGINT/SIGTERM: stop here, this point's row kept
                if resume == 0:  # (else the C loop recorded this point already)
                    _record_point(rec, sched, n, t0 + n * base)
                raise control.interrupted(t0 + n * base)
            try:
                code = lib.cosim_run(pp, n, min(N, n + CHUNK), next_progress, resume, BUDGET)
            except Exception as e:  # noqa: BLE001 - a Python error an FMU callback left set
                raise Stop(
                    ERROR,
                    None,
                    f"a Python error was left set by an FMU callback during "
                    f"base steps {n} to {p.n}: {type(e).__name__}: {e}",
                ) from None
            n, resume = p.n, 0
            rec.rows = p.rows
            if code == DONE:
                if rec.rows and getattr(rec, "flush_due", bool)():  # a slow streamed run
                    rec.flush()
                    np_.bind_rows()
                continue
            if code == PAUSED:
                control.report(t0 + n * base)
                next_progress += control.every
                resume = 2  # sampled, recorded and reported: step it
            elif code == NEED_FLUSH:
                rec.flush()
                np_.bind_rows()
            else:
                resume = _handle(np_, code, t0 + n * base)
        t = t0 + N * base
        control.check_signal(t)
        rec.sample(sched.order)  # the final communication point: every instance at the stop time
        rec.record(t)
    except Stop as stop:
        raise control.stopped(stop, n, t0 + n * base) from None
    except KeyboardInterrupt:
        rec.rows = p.rows
        raise control.keyboard(p.n, t0 + p.n * base) from None
    control.finished()
    return N


def _record_point(rec, sched, n: int, t: float) -> None:
    """Record the row of base step ``n`` (its phase's reads and record) when the loop stops
    there before the C loop has: the rows then end where the instances are."""
    due, reads, is_rec = sched.phases[n % sched.period]
    if is_rec:
        if reads:
            rec.sample(reads)
        rec.record(t)


def _handle(np_: NativePlan, code: int, t: float) -> int:
    """A return that needs Python: raise its Stop, or (a row the stop condition lets pass)
    count the row and return 1 (resume after the record: progress may still be due)."""
    p, rec = np_.plan, np_.recorder
    if code == ROW_NONFINITE:
        raise rec.nonfinite_stop(p.rows)
    if code == CHECK_ROW:
        rec.check_row(p.rows)  # raises when the stop condition answers
        p.rows += 1
        rec.rows = p.rows
        return 1
    if code == READ_FAILED:
        raise failure(p.status, p.instance, "reading recorded variables")
    if code == GET_FAILED:
        raise failure(p.status, p.instance, "getting outputs")
    if code == SET_FAILED:
        raise failure(p.status, p.instance, "setting inputs")
    if code == NONFINITE_INPUT:
        src, what = np_.conns.nonfinite_input(p.instance, p.index)
        raise Stop(DIVERGED, src, f"non-finite value: {what}")
    if code == STEP_FAILED:
        raise step_failure(p.status, p.instance, t, p.h)
    raise RuntimeError(f"cosim: the C loop returned an unknown code {code}")
