"""The C loop's Python side (cosim/algorithm/native.py) without the compiled loop: when it
may run and why not (the words metrics.json and ``cosim info`` show), the tables it hands to
C (built here over fake instances whose FMI entry points are ctypes callbacks, and read back
field by field), and how :func:`native.run` answers each code the C loop returns: chunks,
progress, flushes, signals, a stop condition's rows and every failure's message. The C loop
itself is replaced by a scripted one that moves the plan's counters as ``native_loop.c``
does; its stepping needs real FMUs (tests/test_native_loop.py)."""

from __future__ import annotations

import ctypes
import signal
from ctypes import CFUNCTYPE, POINTER, c_double, c_int, c_size_t, c_uint, c_void_p
from types import SimpleNamespace

import numpy as np
import pytest

from cosim.algorithm import native, signals
from cosim.algorithm.algorithm import RunControl, RunPlan
from cosim.algorithm.connections import Connections
from cosim.algorithm.fixed_step import ALGORITHMS
from cosim.algorithm.schedule import schedule
from cosim.fmi.instance import Instance
from cosim.fmi.status import DIVERGED, ERROR, FMI2_DISCARD, FMI2_ERROR, Stop
from cosim.observer.recorder import Recorder
from cosim.scenario import Connection
from tests.fake_instance import FakeInstance, FakeScenario


@pytest.fixture(autouse=True)
def _no_signal(monkeypatch):
    monkeypatch.setattr(signals.STATE, "signum", 0)
    monkeypatch.delenv(native.LOOP_ENV, raising=False)


# -- when the C loop runs ----------------------------------------------------------------------


@pytest.mark.parametrize(
    "raw, value",
    [
        (None, "c"),
        ("", "c"),
        ("  ", "c"),
        ("c", "c"),
        (" C ", "c"),
        ("python", "python"),
        ("PYTHON ", "python"),
    ],
)
def test_loop_choice(monkeypatch, raw, value):
    if raw is not None:
        monkeypatch.setenv("COSIM_LOOP", raw)
    assert native.loop_choice() == value


def test_loop_choice_refuses_another_value(monkeypatch):
    monkeypatch.setenv("COSIM_LOOP", "Fortran")
    with pytest.raises(ValueError) as e:
        native.loop_choice()
    assert str(e.value) == "COSIM_LOOP='Fortran': allowed are 'c' (the default) and 'python'"


def fmi2_instance() -> Instance:
    """An object of the FMI 2.0 Instance class itself (not a subclass), not instantiated."""
    return Instance.__new__(Instance)


class FMI3(Instance):
    pass


def refusal(monkeypatch, plan=None, insts=None, stop=None, box=None, lib="lib"):
    monkeypatch.setattr(native, "library", lambda: lib)
    conns = SimpleNamespace(insts=insts if insts is not None else [fmi2_instance()])
    recorder = SimpleNamespace(stop_condition=stop, _box=box)
    return native.refusal(plan or RunPlan(None), conns, recorder)


def test_refusal_reasons_in_order(monkeypatch):
    """Each reason the Python loop runs a plan, in the order they are asked: the choice, the
    coupling options, the FMI version, the stop condition, the compiler; None: the C loop."""
    assert refusal(monkeypatch) is None
    assert refusal(monkeypatch, stop=lambda *a: None, box=((0, 0.0, 1.0),)) is None
    assert refusal(monkeypatch, lib=None) == (
        "no C compiler (cc or gcc on the PATH, or $CC) compiled "
        "cosim/algorithm/native_loop.c: install one"
    )
    assert refusal(monkeypatch, stop=lambda *a: None, box=(), lib=None) == (
        "the stop condition declares no box: it is called at every record point"
    )
    assert refusal(monkeypatch, stop=lambda *a: None, box=None) == (
        "the stop condition declares no box: it is called at every record point"
    )
    for insts in ([fmi2_instance(), FMI3.__new__(FMI3)], [FakeInstance("a", 0)]):
        assert refusal(monkeypatch, insts=insts, stop=lambda *a: None) == (
            "an FMU is FMI 3.0: the C loop calls FMI 2.0 FMUs"
        )
    paced = RunPlan(None, real_time=1.0)
    assert refusal(monkeypatch, plan=paced, insts=[FakeInstance("a", 0)]) == (
        "the run iterates loops, rolls back, iterates waveforms, adapts its step or is "
        "paced: the C loop runs plain fixed-step runs"
    )
    monkeypatch.setenv("COSIM_LOOP", "Python")
    assert refusal(monkeypatch, plan=paced) == "COSIM_LOOP=python"


def test_no_plan_when_refused(monkeypatch):
    monkeypatch.setattr(native, "refusal", lambda *a: "why")
    monkeypatch.setattr(native, "NativePlan", lambda *a: pytest.fail("built a plan"))
    assert native.plan(RunPlan(None), "conns", "sched", "rec") is None


def test_the_plan_gets_the_scenarios_algorithm(monkeypatch):
    """Accepted: the tables of the scenario's fixed-step algorithm over these data paths."""
    built, asked = [], []
    monkeypatch.setattr(native, "refusal", lambda *a: asked.append(a) and None)
    monkeypatch.setattr(native, "NativePlan", lambda *a: built.append(a) or "plan")
    s = SimpleNamespace(algorithm="jacobi")
    conns = SimpleNamespace(into=[["t"]], out_of=[["o"]])
    plan = RunPlan(s)
    assert native.plan(plan, conns, "sched", "rec") == "plan"
    assert asked == [(plan, conns, "rec")]
    ((s_, conns_, sched_, rec_, alg),) = built
    assert (s_, conns_, sched_, rec_) == (s, conns, "sched", "rec")
    assert alg == ("jacobi", [["o"]], [[]])


def test_the_library_is_loaded_once(monkeypatch):
    """No compiler: None, remembered; a compiled loop: loaded with the GIL held, its entry
    point typed, remembered (the compiler is asked once per process)."""
    asked = []
    monkeypatch.setattr(native, "_LIB", [])
    monkeypatch.setattr(native, "compiled_library", lambda *a: asked.append(a) or None)
    assert native.library() is None and native.library() is None
    assert asked == [(native._SOURCE, "loop", "COSIM_LOOP_CACHE")]
    assert native._SOURCE.name == "native_loop.c" and native._SOURCE.exists()

    class PyDLL:
        def __init__(self, path):
            self.path = path
            self.cosim_run = SimpleNamespace()

    monkeypatch.setattr(native, "_LIB", [])
    monkeypatch.setattr(native, "compiled_library", lambda *a: asked.append(a) or "/x/loop.so")
    monkeypatch.setattr(native.ctypes, "PyDLL", PyDLL)
    lib = native.library()
    assert isinstance(lib, PyDLL) and lib.path == "/x/loop.so"
    assert lib.cosim_run.argtypes == [
        POINTER(native._Plan),
        ctypes.c_long,
        ctypes.c_long,
        ctypes.c_long,
        c_int,
        c_double,
    ]
    assert lib.cosim_run.restype is c_int
    assert native.library() is lib and len(asked) == 2


# -- the tables handed to C --------------------------------------------------------------------

GET = CFUNCTYPE(c_int, c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double))
DOSTEP = CFUNCTYPE(c_int, c_void_p, c_double, c_double, c_int)


class CInstance(FakeInstance):
    """A FakeInstance whose entry points are ctypes callbacks (with addresses, as the C loop
    needs) and whose component is a pointer; each entry point made once."""

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.component = c_void_p(0x1000 + self.index)
        self._entry: dict = {}

    def raw(self, fname):
        assert fname == "fmi2DoStep"
        if fname not in self._entry:
            self._entry[fname] = DOSTEP(lambda comp, t, h, flag: self.do_step(t, h))
        return self._entry[fname]

    def raw_untyped(self, fname):
        if fname not in self._entry:
            if fname == "fmi2GetReal":

                def f(comp, vrs, n, out):
                    for k, x in enumerate(self.get_real([vrs[j] for j in range(n)])):
                        out[k] = x
                    return 0

            else:

                def f(comp, vrs, n, buf):
                    self.set_real([vrs[j] for j in range(n)], [buf[j] for j in range(n)])
                    return 0

            self._entry[fname] = GET(f)
        return self._entry[fname]


def address(f) -> int:
    return ctypes.cast(f, c_void_p).value


def table(ctype, addr, n):
    return list((ctype * n).from_address(addr))


def three_instances(algorithm="gauss-seidel", stop=None):
    """a (step 2) outputs x, y; b (step 1) reads a.x, a.y and outputs w; c (step 1) reads
    b.w and outputs z. Recorded: c.z, a.y, b.w, a.x (a's columns not contiguous)."""
    s = FakeScenario(
        {"a": 2, "b": 1, "c": 1},
        [
            Connection("a", "x", "b", "u"),
            Connection("a", "y", "b", "v"),
            Connection("b", "w", "c", "p"),
        ],
        algorithm=algorithm,
        n_steps=6,
        record_multiple=2,
    )
    s.start_time = 0.5
    a = CInstance("a", 0, outputs={"x": lambda t, u: t, "y": lambda t, u: 2 * t})
    b = CInstance("b", 1, inputs=["u", "v"], outputs={"w": lambda t, u: u["u"] + u["v"]})
    c = CInstance("c", 2, inputs=["p"], outputs={"z": lambda t, u: -u["p"]})
    insts = [a, b, c]
    rec = Recorder(["c.z", "a.y", "b.w", "a.x"], stop)
    rec.attach(insts)
    conns = Connections(s, insts)
    sched = schedule(s, conns.idx, rec.recorded)
    rec.allocate(sched.n_rows)
    return s, insts, conns, sched, rec


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_the_c_tables_of_a_run(algorithm):
    s, insts, conns, sched, rec = three_instances(algorithm)
    alg = ALGORITHMS[algorithm](conns)
    np_ = native.NativePlan(s, conns, sched, rec, alg)
    p = np_.plan
    assert (p.N, p.P, p.t0, p.base) == (6, sched.period, 0.5, 0.25)
    assert (p.any_all, p.any_step) == ((1, 0) if algorithm == "jacobi" else (0, 1))
    # per instance: its fmi2DoStep, component, step and multiple, and its ranges in the lists
    rows = table(native._Inst, p.insts, 3)
    transfers = table(native._Call, p.transfers, 2)
    sets = table(native._Call, p.sets, 2)
    reads = table(native._Call, p.reads, 3)
    for i, (inst, row) in enumerate(zip(insts, rows)):
        assert row.do_step == address(inst.raw("fmi2DoStep"))
        assert row.component == inst.component.value
        assert (row.H, row.M) == (sched.steps[i], sched.multiples[i])
        before = alg.before_all[i] if algorithm == "jacobi" else alg.before_step[i]
        mine = transfers[
            (row.all_begin if algorithm == "jacobi" else row.step_begin) : (
                row.all_end if algorithm == "jacobi" else row.step_end
            )
        ]
        assert len(mine) == len(before)
        for op, call in zip(before, mine):
            assert call.fn == address(op.get) and call.component == op.component.value
            assert call.vrs == ctypes.addressof(op.vrs) and call.n == op.n.value
            assert call.buffer == ctypes.addressof(op.view)
            assert (call.instance, call.real) == (op.source, 0)
        assert row.all_end == row.step_begin
        my_sets = sets[row.set_begin : row.set_end]
        assert len(my_sets) == len(conns.inputs[i])
        for op, call in zip(conns.inputs[i], my_sets):
            assert call.fn == address(op.set) and call.buffer == ctypes.addressof(op.buffer)
            assert (call.instance, call.real, call.n) == (i, 1, op.n.value)
            assert call.vrs == ctypes.addressof(op.vrs) and call.component == 0x1000 + i
        my_reads = reads[row.read_begin : row.read_end]
        assert len(my_reads) == len(rec.reads[i]) == 1
        rd = rec.reads[i][0]
        assert my_reads[0].fn == address(rd.get) and my_reads[0].buffer == ctypes.addressof(
            rd.buffer
        )
        assert (my_reads[0].instance, my_reads[0].real, my_reads[0].n) == (i, 0, rd.n.value)
        assert my_reads[0].vrs == ctypes.addressof(rd.vrs)
        assert my_reads[0].component == 0x1000 + i
    assert [(r.read_begin, r.read_end) for r in rows] == [(0, 1), (1, 2), (2, 3)]
    assert [(r.set_begin, r.set_end) for r in rows] == [(0, 0), (0, 1), (1, 2)]
    # b reads a's two outputs in one transfer, c reads b's one: one transfer each
    spans = [(r.all_begin, r.all_end, r.step_begin, r.step_end) for r in rows]
    if algorithm == "jacobi":
        assert spans == [(0, 1, 1, 1), (1, 2, 2, 2), (2, 2, 2, 2)]
        # a's outputs (into b), then b's (into c), each read before any instance steps
        assert [t.instance for t in transfers] == [0, 1]
    else:
        assert spans == [(0, 0, 0, 0), (0, 0, 0, 1), (1, 1, 1, 2)]
        # into b: a's outputs, just before b steps; into c: b's
        assert [t.instance for t in transfers] == [0, 1]
    # the phases: each base step's due instances and reads, with the record flag
    phases = table(native._Phase, p.phases, sched.period)
    due = table(c_int, p.due_list, sum(len(ph.due) for ph in sched.phases))
    rds = table(c_int, p.reads_list, max(1, sum(len(ph.reads) for ph in sched.phases)))
    for ph, cph in zip(sched.phases, phases):
        assert due[cph.due_begin : cph.due_end] == list(ph.due)
        assert rds[cph.reads_begin : cph.reads_end] == list(ph.reads)
        assert cph.record == int(ph.record)
    assert [c.record for c in phases] == [1, 0] * (sched.period // 2)
    # the record copies: each read buffer into its row columns
    copies = table(native._Copy, p.copies, p.n_copies)
    assert (p.n_copies, p.n_cols) == (3, 4)
    cols = {}
    for cp, buf in zip(copies, rec._buffers):
        assert cp.buffer == ctypes.addressof(buf) and cp.real == 1
        cols[cp.buffer] = table(c_int, cp.columns, cp.n)
    assert sorted(cols.values()) == [[0], [1, 3], [2]]
    # no stop condition: an empty box
    assert p.n_box == 0
    # the rows: the recorder's arrays
    assert p.values == rec.values.ctypes.data and p.times == rec.times.ctypes.data
    assert (p.capacity, p.rows) == (sched.n_rows, 0)
    assert np_.recorder is rec and np_.conns is conns


def test_the_record_columns_of_one_instance(monkeypatch):
    """A's recorded columns 1 and 3 (not contiguous) are copied to exactly those columns;
    b's one column 2 to it."""
    s, insts, conns, sched, rec = three_instances()
    np_ = native.NativePlan(s, conns, sched, rec, ALGORITHMS["gauss-seidel"](conns))
    p = np_.plan  # (np_ keeps the arrays p points into)
    copies = table(native._Copy, p.copies, p.n_copies)
    by_buffer = {ctypes.addressof(b): k for k, b in enumerate(rec._buffers)}
    got = {}
    for cp in copies:
        inst = rec.col_instance[table(c_int, cp.columns, cp.n)[0]]
        got[inst] = (table(c_int, cp.columns, cp.n), by_buffer[cp.buffer])
    assert got[0][0] == [1, 3] and got[1][0] == [2] and got[2][0] == [0]


def test_the_box_of_a_stop_condition():
    def stop(t, row):
        return False

    stop.box = {"a.x": (-1.0, 2.0), "c.z": (0.5, 3.5)}
    s, insts, conns, sched, rec = three_instances(stop=stop)
    np_ = native.NativePlan(s, conns, sched, rec, ALGORITHMS["gauss-seidel"](conns))
    p = np_.plan  # (np_ keeps the arrays p points into)
    assert p.n_box == 2
    got = sorted(
        zip(table(c_int, p.box_cols, 2), table(c_double, p.box_lo, 2), table(c_double, p.box_hi, 2))
    )
    assert got == [(0, 0.5, 3.5), (3, -1.0, 2.0)]


def test_rebinding_the_rows_follows_the_recorder():
    """After the recorder's arrays change (a streamed run's flush), bind_rows points the plan
    at the new ones, with their capacity and the rows already written."""
    s, insts, conns, sched, rec = three_instances()
    np_ = native.NativePlan(s, conns, sched, rec, ALGORITHMS["gauss-seidel"](conns))
    rec.values = np.zeros((7, 4))
    rec.times = np.zeros(7)
    rec.rows = 3
    np_.bind_rows()
    p = np_.plan
    assert (p.values, p.times, p.capacity, p.rows) == (
        rec.values.ctypes.data,
        rec.times.ctypes.data,
        7,
        3,
    )
    rec.values = np.zeros((7, 4), order="F")
    with pytest.raises(AssertionError):
        np_.bind_rows()
    rec.values = np.zeros((7, 4), dtype=np.float32)
    with pytest.raises(AssertionError):
        np_.bind_rows()


def test_the_plan_keeps_what_it_points_into():
    """Every array and entry point the tables point into is kept alive by the plan; an empty
    list still gets an array (C reads no element of it, but the pointer is valid)."""
    s, insts, conns, sched, rec = three_instances()
    np_ = native.NativePlan(s, conns, sched, rec, ALGORITHMS["gauss-seidel"](conns))
    kept = {ctypes.addressof(k) for k in np_.keep if isinstance(k, ctypes.Array)}
    p = np_.plan
    for field in (
        "insts",
        "phases",
        "due_list",
        "reads_list",
        "transfers",
        "sets",
        "reads",
        "copies",
        "box_cols",
        "box_lo",
        "box_hi",
    ):
        assert getattr(p, field) in kept, field
    empty = [k for k in np_.keep if isinstance(k, ctypes.Array) and ctypes.addressof(k) == p.box_lo]
    assert len(empty[0]) == 1
    fns = [k for k in np_.keep if not isinstance(k, ctypes.Array)]
    assert insts[0].raw_untyped("fmi2GetReal") in fns and insts[1].raw_untyped("fmi2SetReal") in fns


# -- what the Python side does with each return of the C loop ---------------------------------


class ScriptedLib:
    """``cosim_run`` as a script: each call logs its arguments and applies the next action
    ``(n, rows, code)`` to the plan (the base step reached, the rows written), or raises."""

    def __init__(self, *actions):
        self.actions = list(actions)
        self.calls: list[tuple] = []
        self.rows_in: list[int] = []  # the plan's row count each call starts from

    def cosim_run(self, pp, n0, n1, next_progress, resume, budget):
        self.calls.append((n0, n1, next_progress, resume, budget))
        self.rows_in.append(pp._obj.rows)
        action = self.actions.pop(0)
        if isinstance(action, BaseException):
            raise action
        n, rows, code, *more = action
        p = pp._obj
        p.n, p.rows = n, rows
        for k, v in (more[0] if more else {}).items():
            setattr(p, k, v)
        return code


class Rec:
    """The recorder's part :func:`native.run` uses (a streamed one's ``flush_due``: see
    :class:`StreamRec`)."""

    def __init__(self):
        self.rows, self.log = 0, []

    def sample(self, which):
        self.log.append(("sample", tuple(which)))

    def record(self, t):
        self.log.append(("record", t))
        self.rows += 1

    def flush(self):
        self.log.append(("flush", self.rows))

    def check_row(self, r):
        self.log.append(("check_row", r))

    def nonfinite_stop(self, r):
        return Stop(DIVERGED, 1, f"non-finite in row {r}", keep_row=True)


class StreamRec(Rec):
    """A streamed run's recorder: asked whether a flush is due between calls."""

    def __init__(self, flush_due):
        super().__init__()
        self.due = flush_due

    def flush_due(self):
        return self.due


def c_run(monkeypatch, lib, n_steps=4, progress=None, every=None, rec=None, phases=None):
    """native.run over a two-instance schedule of base step 0.5 s from t = 1 s."""
    monkeypatch.setattr(native, "library", lambda: lib)
    rec = rec or Rec()
    binds = []
    np_ = SimpleNamespace(
        plan=native._Plan(),
        recorder=rec,
        bind_rows=lambda: binds.append(rec.rows),
        conns=SimpleNamespace(nonfinite_input=lambda i, j: (i + 10, f"input {j} of {i}")),
    )
    s = SimpleNamespace(start_time=1.0, stop_time=1.0 + 0.5 * n_steps, base_step=0.5)
    phases = phases or [((1, 0), (1,), True), ((1,), (0,), False)]
    sched = SimpleNamespace(n_steps=n_steps, period=len(phases), phases=phases, order=(1, 0))
    control = RunControl(s, sched, rec, progress, every)
    return native.run(np_, control), rec, binds, np_


def test_chunks_of_at_most_CHUNK_steps_then_the_last_point(monkeypatch):
    """300 base steps: calls for [0, 128), [128, 256), [256, 300) each resuming at 0 with
    the time budget, then the stop time's row with every instance sampled."""
    lib = ScriptedLib((128, 64, native.DONE), (256, 128, native.DONE), (300, 150, native.DONE))
    reports = []
    n, rec, binds, _ = c_run(monkeypatch, lib, 300, progress=lambda *a: reports.append(a))
    assert n == 300
    assert lib.calls == [
        (0, 128, 0, 0, 0.005),
        (128, 256, 0, 0, 0.005),
        (256, 300, 0, 0, 0.005),
    ]
    assert (native.CHUNK, native.BUDGET) == (128, 0.005)
    assert rec.log == [("sample", (1, 0)), ("record", 151.0)] and rec.rows == 151
    assert reports == [(151.0, 1.0, 151.0)]
    assert binds == []


def test_no_progress_callback_is_never_due(monkeypatch):
    lib = ScriptedLib((4, 2, native.DONE))
    c_run(monkeypatch, lib, 4)
    assert lib.calls[0][2] == 5  # next progress beyond the last base step


def test_a_pause_reports_progress_and_resumes_the_step(monkeypatch):
    """PAUSED at base step 2 (progress due): the report at that point's time, the next due
    one counted on by ``every``, and the next call resumes at 2 (sampled, recorded and
    reported: step it)."""
    lib = ScriptedLib((0, 1, native.PAUSED), (2, 2, native.PAUSED), (4, 3, native.DONE))
    reports = []
    n, rec, _, _ = c_run(monkeypatch, lib, 4, progress=lambda *a: reports.append(a[0]), every=2)
    assert n == 4
    assert [c[:4] for c in lib.calls] == [(0, 4, 0, 0), (0, 4, 2, 2), (2, 4, 4, 2)]
    assert reports == [1.0, 2.0, 3.0]


def test_full_rows_are_flushed_and_rebound(monkeypatch):
    """NEED_FLUSH: the recorder flushes and the plan is pointed at its rows again; a streamed
    run whose flush is due after a chunk flushes too, but only with rows to write."""
    lib = ScriptedLib((2, 5, native.NEED_FLUSH), (4, 6, native.DONE))
    _, rec, binds, _ = c_run(monkeypatch, lib, 4)
    assert rec.log[0] == ("flush", 5) and binds == [5]
    assert lib.calls[1][:4] == (2, 4, 5, 0)
    lib = ScriptedLib((2, 5, native.DONE), (4, 6, native.DONE))
    _, rec, binds, _ = c_run(monkeypatch, lib, 4, rec=StreamRec(flush_due=True))
    assert [x for x in rec.log if x[0] == "flush"] == [("flush", 5), ("flush", 6)]
    assert binds == [5, 6]
    lib = ScriptedLib((2, 0, native.DONE), (4, 0, native.DONE))
    _, rec, binds, _ = c_run(monkeypatch, lib, 4, rec=StreamRec(flush_due=True))
    assert not [x for x in rec.log if x[0] == "flush"] and binds == []
    lib = ScriptedLib((2, 5, native.DONE), (4, 6, native.DONE))
    _, rec, binds, _ = c_run(monkeypatch, lib, 4, rec=StreamRec(flush_due=False))
    assert not [x for x in rec.log if x[0] == "flush"] and binds == []


def test_a_row_the_stop_condition_lets_pass_is_counted_and_resumed(monkeypatch):
    lib = ScriptedLib((1, 1, native.CHECK_ROW), (4, 3, native.DONE))
    _, rec, _, np_ = c_run(monkeypatch, lib, 4)
    assert rec.log[0] == ("check_row", 1)
    assert lib.calls[1][:4] == (1, 4, 5, 1)  # resumed after the record
    assert rec.rows == 4 and np_.plan.rows == 3
    assert lib.rows_in == [0, 2]  # the row let pass counted before the loop goes on


def test_a_signal_after_a_row_let_pass_keeps_it(monkeypatch):
    """The row the stop condition let pass is counted in the recorder too: a signal found
    right after it stops with that row (and records no second row of the point)."""

    class Signalling(ScriptedLib):
        def cosim_run(self, pp, *a):
            code = super().cosim_run(pp, *a)
            signals.STATE.signum = signal.SIGTERM
            return code

    lib = Signalling((1, 1, native.CHECK_ROW))
    rec = Rec()
    with pytest.raises(Stop) as e:
        c_run(monkeypatch, lib, 4, rec=rec)
    assert (e.value.steps, e.value.time, e.value.rows) == (1, 1.5, 2)
    assert rec.log == [("check_row", 1)]


def test_a_stop_condition_answer_stops_where_the_loop_is(monkeypatch):
    class Answering(Rec):
        def check_row(self, r):
            raise Stop(DIVERGED, None, "out of the box", keep_row=True)

    lib = ScriptedLib((3, 2, native.CHECK_ROW))
    with pytest.raises(Stop) as e:
        c_run(monkeypatch, lib, 4, rec=Answering())
    assert (e.value.steps, e.value.time, e.value.rows) == (3, 2.5, 3)


@pytest.mark.parametrize(
    "code, fields, status, instance, message",
    [
        (
            native.READ_FAILED,
            {"status": FMI2_ERROR, "instance": 1},
            ERROR,
            1,
            "reading recorded variables returned Error",
        ),
        (
            native.GET_FAILED,
            {"status": FMI2_DISCARD, "instance": 0},
            DIVERGED,
            0,
            "getting outputs returned Discard",
        ),
        (
            native.SET_FAILED,
            {"status": FMI2_ERROR, "instance": 1},
            ERROR,
            1,
            "setting inputs returned Error",
        ),
        (
            native.NONFINITE_INPUT,
            {"instance": 1, "index": 3},
            DIVERGED,
            11,
            "non-finite value: input 3 of 1",
        ),
        (
            native.STEP_FAILED,
            {"status": FMI2_ERROR, "instance": 0, "h": 0.25},
            ERROR,
            0,
            "fmi2DoStep(t=2.0, h=0.25) returned Error",
        ),
        (native.ROW_NONFINITE, {}, DIVERGED, 1, "non-finite in row 2"),
    ],
)
def test_each_failure_code_stops_with_its_message(
    monkeypatch, code, fields, status, instance, message
):
    """Stopped at base step 2 (t = 2 s) with 2 rows written."""
    lib = ScriptedLib((2, 2, code, fields))
    with pytest.raises(Stop) as e:
        c_run(monkeypatch, lib, 4)
    stop = e.value
    assert (stop.status, stop.instance, stop.message) == (status, instance, message)
    assert (stop.steps, stop.time) == (2, 2.0)
    assert stop.rows == (3 if code == native.ROW_NONFINITE else 2)


def test_an_unknown_code_is_a_bug_said_plainly(monkeypatch):
    lib = ScriptedLib((2, 2, 99))
    with pytest.raises(RuntimeError) as e:
        c_run(monkeypatch, lib, 4)
    assert str(e.value) == "cosim: the C loop returned an unknown code 99"


def test_a_python_error_left_by_a_callback(monkeypatch):
    """An exception out of the call: an error of no instance naming the base steps of the
    call and the exception, stopped where the plan's counter is."""

    class Raising(ScriptedLib):
        def cosim_run(self, pp, *a):
            pp._obj.n = 3
            return super().cosim_run(pp, *a)

    lib = Raising(ValueError("bad value"))
    with pytest.raises(Stop) as e:
        c_run(monkeypatch, lib, 4)
    assert (e.value.status, e.value.instance) == (ERROR, None)
    assert e.value.message == (
        "a Python error was left set by an FMU callback during base steps 0 to 3: "
        "ValueError: bad value"
    )
    assert (e.value.steps, e.value.time) == (0, 1.0)


def test_a_keyboard_interrupt_in_the_call(monkeypatch):
    """Ctrl-C with no handler: interrupted where the C loop got to, its rows kept."""

    class Raising(ScriptedLib):
        def cosim_run(self, pp, *a):
            pp._obj.n, pp._obj.rows = 3, 2
            return super().cosim_run(pp, *a)

    lib = Raising((2, 1, native.DONE), KeyboardInterrupt())
    lib.actions = [(2, 1, native.DONE), KeyboardInterrupt()]
    with pytest.raises(Stop) as e:
        c_run(monkeypatch, lib, 4)
    assert (e.value.status, e.value.message) == (signals.INTERRUPTED, "interrupted at t = 2.5")
    assert (e.value.steps, e.value.time, e.value.rows) == (3, 2.5, 2)


def test_a_signal_between_calls_records_this_point_and_stops(monkeypatch):
    """SIGTERM found before a call at base step 2 (phase 0: read instance 1, a record
    point): the point's row is recorded, then an interrupted stop at t = 2 s."""

    class Signalling(ScriptedLib):
        def cosim_run(self, pp, *a):
            code = super().cosim_run(pp, *a)
            signals.STATE.signum = signal.SIGTERM
            return code

    lib = Signalling((2, 1, native.DONE))
    rec = Rec()
    rec.rows = 1
    with pytest.raises(Stop) as e:
        c_run(monkeypatch, lib, 4, rec=rec)
    assert e.value.message == "interrupted by SIGTERM at t = 2.0"
    assert rec.log == [("sample", (1,)), ("record", 2.0)]
    assert (e.value.steps, e.value.time, e.value.rows) == (2, 2.0, 2)


def test_a_signal_after_a_resumable_return_records_nothing_more(monkeypatch):
    """After a pause (the C loop recorded the point already) the signal stops without a
    second row of that point."""

    class Signalling(ScriptedLib):
        def cosim_run(self, pp, *a):
            code = super().cosim_run(pp, *a)
            signals.STATE.signum = signal.SIGINT
            return code

    lib = Signalling((2, 2, native.PAUSED))
    rec = Rec()
    with pytest.raises(Stop) as e:
        c_run(monkeypatch, lib, 4, rec=rec, progress=lambda *a: None, every=2)
    assert e.value.message == "interrupted by SIGINT at t = 2.0"
    assert rec.log == []


def test_a_signal_at_the_stop_time(monkeypatch):
    class Signalling(ScriptedLib):
        def cosim_run(self, pp, *a):
            code = super().cosim_run(pp, *a)
            signals.STATE.signum = signal.SIGINT
            return code

    lib = Signalling((4, 2, native.DONE))
    rec = Rec()
    with pytest.raises(Stop) as e:
        c_run(monkeypatch, lib, 4, rec=rec)
    assert e.value.message == "interrupted by SIGINT at t = 3.0"
    assert (e.value.steps, e.value.time) == (4, 3.0) and rec.log == []


def test_recording_the_point_where_the_loop_stops():
    """_record_point: the phase of base step n: its reads sampled, its row recorded when it
    is a record point; nothing at a point that is not."""
    rec = Rec()
    sched = SimpleNamespace(period=2, phases=[((0,), (1, 0), True), ((0,), (), True)])
    native._record_point(rec, sched, 2, 3.0)
    native._record_point(rec, sched, 3, 3.5)
    assert rec.log == [("sample", (1, 0)), ("record", 3.0), ("record", 3.5)]
    sched.phases = [((0,), (1,), False)] * 2
    native._record_point(rec, sched, 1, 4.0)
    assert rec.log[3:] == []


def test_the_native_loop_runs_its_plan(monkeypatch):
    seen = []
    monkeypatch.setattr(native, "run", lambda plan, control: seen.append((plan, control)) or 7)
    loop = native.NativeLoop("plan")
    assert loop.name == "c" and loop.native_plan == "plan"
    assert loop.run("control") == 7 and seen == [("plan", "control")]
