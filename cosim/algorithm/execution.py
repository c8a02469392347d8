"""A run: load the FMUs, initialize them, step them to the stop time with the scenario's
algorithm, record, and report what happened. The one entry function is :func:`run`::

    from cosim import scenario
    from cosim.algorithm import execution
    result = execution.run(scenario.load("system.toml"))
    result.status, result["plant.x"]

(:mod:`cosim` gives the same names.) The pieces: :mod:`cosim.fmi` (the instances),
:mod:`cosim.algorithm` (schedule, connections, Gauss-Seidel and Jacobi),
:mod:`cosim.observer` (the recorder). The master knows nothing of what the FMUs model.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..fmi.files import unzip_fmu
from ..fmi.instance import Instance, LogMessage
from ..fmi.status import DIVERGED, ERROR, FMI2_ERROR, FMI2_FATAL, FMI2_WARNING, OK, Stop
from ..fmi.versions import instance_class
from ..observer.recorder import Recorder, StopCondition
from ..observer.stream import StreamingRecorder
from ..scenario import Scenario, ScenarioError, load_hook, validate
from . import native
from .adaptive import AdaptiveLoop, AdaptiveStats, check_adaptive
from .algorithm import Algorithm, RunControl, RunPlan
from .connections import Connections
from .fixed_step import ALGORITHMS, stepper  # noqa: F401
from .loops import LoopStats, check_iterable, find_loops
from .outcomes import failure_status
from .pacing import Pacing
from .python_loop import PythonLoop
from .rollback import RollbackStats, check_rollback
from .schedule import schedule
from .timegrid import clean_time
from .waveform import WaveformStats, check_waveform

__all__ = ["run", "RunResult", "ProgressCallback", "StopCondition", "OK", "DIVERGED", "ERROR"]

ProgressCallback = Callable[[float, float, float], None]
"""``progress(time, start_time, stop_time)``"""


@dataclass
class RunResult:
    """What :func:`run` returns. ``time`` and ``values`` hold what was recorded, also after a
    failure (up to the last record point before it)."""

    status: str
    """``"ok"``, ``"diverged"`` (fmi2Discard, NaN/inf, stop condition) or ``"error"``"""
    message: str
    """what stopped the run ("" when it reached its stop time)"""
    failed_instance: str | None
    """the instance that failed (None: none, or the master's own stop)"""
    start_time: float
    """the scenario's start time [s]"""
    stop_time: float
    """the time reached: the stop time, or the communication point where the run stopped"""
    steps: int
    """base steps completed (with the adaptive step: the accepted macro steps)"""
    wall_time_s: float
    """the run's wall-clock time [s]"""
    names: list[str]
    """the recorded variables (``instance.variable``), the columns of ``values``"""
    time: np.ndarray
    """the record points [s], shape (rows,)"""
    values: np.ndarray
    """shape (len(time), len(names))"""
    messages: dict[str, list[LogMessage]] = field(default_factory=dict)
    """each instance's log messages (the last :data:`~cosim.fmi.instance.MAX_MESSAGES`)"""
    algorithm: str = ""
    """the scenario's algorithm (``"gauss-seidel"`` or ``"jacobi"``)"""
    scenario: Scenario | None = field(default=None, repr=False)
    """the scenario run (as the checks left it)"""
    initialized: bool = True
    """False: the run stopped in instantiation or initialization (bad input to the FMUs)"""
    loop_stats: LoopStats | None = None
    """with ``[coupling] algebraic_loops = "iterate"``: loop iterations per communication point
    (and the statistics of step rejection, waveform iteration, the adaptive step)"""
    pacing: Pacing | None = None
    """a real-time run's pacing: how far it lagged behind the wall clock"""
    write_error: OSError | None = None
    """a streamed run whose rows could not be written (:mod:`cosim.observer.stream`): the
    :class:`~cosim.observer.results.WriteError` that stopped it, or was found when its file closed"""
    rows_written: int | None = None
    """a streamed run: the rows handed to its sinks (``time`` and ``values`` hold none)"""
    rows_file: Any = field(default=None, repr=False)
    """a streamed run read back from its file (:class:`cosim.observer.stream.StreamedRows`):
    what :meth:`chunks` reads while ``time`` and ``values`` are empty"""
    engine: dict = field(default_factory=dict)
    """the loop that ran: ``{"loop": "c" | "python"}``, with ``"loop_why"`` when not the C
    loop (:func:`cosim.algorithm.native.refusal`)"""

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

    def chunks(self, columns: list[str] | None = None, rows: int = 4096):
        """The recorded rows a chunk at a time: ``(time, {column: values})``, float64 arrays
        of at most ``rows`` rows, in order; ``columns``: the columns wanted (default: all).
        A streamed run's come from its file (``rows_file``), a chunk in memory at a time: a
        post-processing hook that reads only these measures a run of any length in bounded
        memory.

        Parameters
        ----------
        columns : list of str, optional
            Recorded names (``instance.variable``); default all.
        rows : int, optional
            Rows per chunk, at most.

        Yields
        ------
        time : numpy.ndarray, shape (n,)
            The chunk's times [s].
        values : dict of str to numpy.ndarray, shape (n,)
            Each column's values.
        """
        if self.rows_file is not None and len(self.time) == 0:
            yield from self.rows_file.chunks(columns, rows)
            return
        columns = list(self.names if columns is None else columns)
        for a in range(0, len(self.time), rows):
            yield self.time[a : a + rows], {c: self[c][a : a + rows] for c in columns}

    def metrics(self) -> dict:
        """The run's part of metrics.json: status, times, steps, algorithm, message, the
        failed instance, and the coupling's, loops' and pacing's statistics when there are any.

        Returns
        -------
        dict
        """
        return self._loop_metrics(
            {
                "status": self.status,
                "stop_time": self.stop_time,
                "wall_time_s": self.wall_time_s,
                "steps": self.steps,
                "start_time": self.start_time,
                "algorithm": self.algorithm,
                "message": self.message,
                "failed_instance": self.failed_instance,
            }
        )

    def _loop_metrics(self, d: dict) -> dict:
        if self.scenario is not None:
            d["coupling"] = self.scenario.coupling.algebraic_loops
        if self.loop_stats is not None:
            d.update(self.loop_stats.metrics())
        if self.pacing is not None:
            d["real_time"] = self.pacing.as_dict()
        return d

    def log_lines(self, instance: str | None = None) -> list[str]:
        """The log messages as text lines, in order.

        Parameters
        ----------
        instance : str, optional
            One instance's messages only; default every instance's.

        Returns
        -------
        list of str
        """
        names = [instance] if instance else list(self.messages)
        return [str(m) for n in names for m in self.messages.get(n, [])]


def load_stop_condition(s: Scenario, hook: StopCondition | None = None) -> StopCondition | None:
    """``hook``, or the scenario's ``simulation.stop_condition`` loaded; ScenarioError if the
    variables of the box it declares (:data:`~cosim.observer.recorder.StopCondition`) are not
    all recorded: it tests them at every record point."""
    if hook is None and s.stop_condition:
        hook = load_hook(s.stop_condition, s.base_dir)
    box = getattr(hook, "box", None)
    if box is not None:
        missing = [n for n in (box() if callable(box) else box) if n not in s.record]
        if missing:
            what = repr(s.stop_condition) if s.stop_condition else "the stop condition"
            raise ScenarioError(
                f"simulation.stop_condition = {what} tests {', '.join(missing)}, which [record] "
                f"variables does not hold; allowed: record them, or no stop condition"
            )
    return hook


def check_hook_columns(s: Scenario, spec: str, hook, field_name: str = "postprocess.hooks") -> None:
    """Refuse (ScenarioError) a post-processing hook that declares the columns it reads
    (an attribute ``requires``: names, or tuples of alternatives of which one must be
    recorded; or a callable returning them) when ``[record]`` lacks one: it would fail after
    the whole run, on a combination the run accepted."""
    req = getattr(hook, "requires", None)
    if req is None:
        return
    for alternatives in req() if callable(req) else req:
        names = (alternatives,) if isinstance(alternatives, str) else tuple(alternatives)
        if not any(n in s.record for n in names):
            raise ScenarioError(
                f"{field_name}: {spec!r} reads {' or '.join(names)}, which "
                f"[record] does not hold; allowed: record it, or leave the "
                f"hook out"
            )


def run_plan(s: Scenario, real_time: float | None = None) -> RunPlan:
    """The plan of a run of scenario s (refuses, ScenarioError, coupling options the system
    cannot have: loops "iterate" cannot solve, rollback or waveform or the adaptive step
    without the FMUs' capabilities); ``real_time``: the pacing factor, None: not paced."""
    check_adaptive(s)
    if not s.coupling.adaptive:  # the adaptive step handles discards itself
        check_rollback(s)
    check_waveform(s)
    loops = find_loops(s) if s.coupling.iterate else []
    if loops:
        check_iterable(s, loops)
    adaptive = bool(s.coupling.adaptive)
    return RunPlan(
        scenario=s,
        loops=() if adaptive else tuple(loops),
        rollback=not adaptive and s.coupling.on_discard == "retry",
        waveform=not adaptive and bool(s.coupling.waveform),
        adaptive=adaptive,
        real_time=real_time,
    )


def new_stats(plan: RunPlan) -> LoopStats | None:
    """The statistics a run of the plan fills (None: the run keeps none)."""
    if plan.adaptive:
        return LoopStats(adaptive=AdaptiveStats())
    if not (plan.loops or plan.rollback or plan.waveform):
        return None
    return LoopStats(
        iterated=bool(plan.loops),
        rollback=RollbackStats() if plan.rollback else None,
        waveform=WaveformStats() if plan.waveform else None,
    )


def check_run(
    s: Scenario, real_time: float | None = None, stop_condition: StopCondition | None = None
) -> tuple:
    """Every check :func:`run` makes before it loads an FMU (ScenarioError): the scenario, its
    algebraic loops and coupling, the pacing, the stop condition. Returns ``(models, plan,
    stop condition)`` for the run (the plan: :class:`~cosim.algorithm.algorithm.RunPlan`); a
    command calls it before it writes anything."""
    models = validate(s)
    if real_time is not None:
        if not (real_time > 0 and math.isfinite(real_time)):
            raise ScenarioError(f"real time factor {real_time!r}: must be positive and finite")
        if s.coupling.adaptive:
            raise ScenarioError(
                "real-time pacing paces base steps; coupling.step_control = "
                '"adaptive" cannot be paced (allowed with --real-time: '
                'step_control = "fixed")'
            )
        real_time = float(real_time)
    plan = run_plan(s, real_time)
    return models, plan, load_stop_condition(s, stop_condition)


def run(
    scenario: Scenario,
    *,
    progress: ProgressCallback | None = None,
    stop_condition: StopCondition | None = None,
    progress_every: int | None = None,
    workdir: str | Path | None = None,
    sinks: list | None = None,
    real_time: float | None = None,
    initialize_only: bool = False,
) -> RunResult:
    """Run a scenario to its stop time, or until an FMU fails or a stop condition fires.

    Raises :class:`~cosim.scenario.ScenarioError` for bad input (before any FMU is loaded);
    every failure after that is reported in the returned :class:`RunResult`.

    ``sinks`` (:mod:`cosim.observer.stream`): the rows go to them as the run goes (memory
    bounded), and the result holds none. ``real_time``: pace the run to the wall clock times
    this factor (:mod:`cosim.algorithm.pacing`). ``initialize_only``: instantiate and initialize the
    FMUs (parameters, start values, initial outputs passed along the connections), then stop
    without a step: what ``cosim check`` asks of the FMUs, so that it refuses whatever they
    would refuse at the start of a run (``result.initialized`` false).

    Parameters
    ----------
    scenario : Scenario
        The scenario (checked here: :func:`check_run`).
    progress : callable, optional
        ``progress(time, start_time, stop_time)`` [s], called every ``progress_every`` base steps.
    stop_condition : callable, optional
        ``stop(time, values)`` (:data:`~cosim.observer.recorder.StopCondition`); default the
        scenario's ``simulation.stop_condition``.
    progress_every : int, optional
        Base steps between progress calls; default about 200 calls per run.
    workdir : path, optional
        Where the FMUs are unzipped; default the system's temporary directory.
    sinks : list, optional
        Where the rows are streamed (:func:`cosim.observer.stream.make_sinks`).
    real_time : float, optional
        Pacing factor (simulated s per wall-clock s); default not paced.
    initialize_only : bool, optional
        Stop after the initialization.

    Returns
    -------
    RunResult
    """
    s = scenario
    models, plan, hook = check_run(s, real_time, stop_condition)
    loop_stats = new_stats(plan)
    pacing = Pacing(plan.real_time) if plan.real_time is not None else None

    t_wall = _time.perf_counter()
    insts: list[Instance] = []
    status, message, failed, steps = OK, "", None, 0
    t_reached, initialized = s.start_time, True
    recorder = (
        Recorder(s.record, hook) if sinks is None else StreamingRecorder(s.record, hook, sinks)
    )
    engine: dict = {}
    try:
        insts = _instances(s, models, workdir)
        try:
            steps = _initialize_and_step(
                plan,
                loop_stats,
                insts,
                recorder,
                progress,
                progress_every,
                pacing,
                initialize_only,
                engine,
            )
            t_reached = s.start_time if initialize_only else s.stop_time
        except Stop as stop:
            status, message = stop.status, stop.message
            if stop.instance is not None:
                failed = insts[stop.instance].name
                _mark_failed(insts, stop.instance, stop.fmi_status)
            steps, t_reached = stop.steps, s.start_time if stop.time is None else stop.time
            initialized = stop.time is not None
            recorder.rows = stop.rows
    finally:
        for inst in reversed(insts):
            inst.close()
    if failed:
        tail = [
            m
            for m in insts[[i.name for i in insts].index(failed)].messages
            if m.status >= FMI2_WARNING
        ][-3:]
        if tail:
            message += "; FMU said: " + " | ".join(m.message for m in tail)
        status = failure_status(hook, status, message)
    times, values = recorder.result()
    if pacing is not None and pacing.message():
        message = "; ".join(m for m in (message, pacing.message()) if m)
    return RunResult(
        status=status,
        message=message,
        failed_instance=failed,
        start_time=s.start_time,
        stop_time=float(clean_time(t_reached)),
        steps=steps,
        wall_time_s=_time.perf_counter() - t_wall,
        names=list(s.record),
        time=times,
        values=values,
        messages={i.name: list(i.messages) for i in insts},
        algorithm=s.algorithm,
        scenario=s,
        initialized=initialized,
        loop_stats=loop_stats,
        pacing=pacing,
        write_error=getattr(recorder, "write_error", None),
        rows_written=getattr(recorder, "written", None),
        engine=engine,
    )


def _instances(s: Scenario, models: dict, workdir) -> list[Instance]:
    """One :class:`Instance` per scenario instance, its FMU unzipped (once per file)."""
    unzipped: dict[Path, str] = {}
    insts = []
    for k, name in enumerate(s.fmus):
        path = s.fmus[name].path.resolve()
        if path not in unzipped:
            try:
                unzipped[path] = unzip_fmu(path, workdir)
            except Exception as e:  # noqa: BLE001
                raise ScenarioError(f"fmus.{name}.path: cannot extract {path}: {e}") from None
        insts.append(instance_class(models[name])(name, models[name], unzipped[path], k))
    return insts


def _mark_failed(insts: list[Instance], index: int, fmi_status: int) -> None:
    insts[index].mark_failed(fmi_status)
    if fmi_status == FMI2_FATAL:
        # fmi2Fatal: no further call to any instance of the same FMU
        bad = insts[index].md.guid
        for inst in insts:
            if inst.md.guid == bad:
                inst.mark_unusable()


def choose(plan: RunPlan, conns: Connections, sched, recorder) -> Algorithm:
    """The algorithm that runs the plan: the adaptive step, the C loop (a plain fixed-step
    run it can take: :func:`cosim.algorithm.native.plan`), or the Python loop."""
    if plan.adaptive:
        return AdaptiveLoop()
    native_plan = native.plan(plan, conns, sched, recorder)
    if native_plan is not None:  # the same loop in C (cosim/algorithm/native.py)
        return native.NativeLoop(native_plan)
    return PythonLoop()


def _initialize_and_step(
    plan: RunPlan,
    loop_stats: LoopStats | None,
    insts: list[Instance],
    recorder: Recorder,
    progress: ProgressCallback | None,
    progress_every: int | None,
    pacing: Pacing | None = None,
    initialize_only: bool = False,
    engine: dict | None = None,
) -> int:
    """Instantiate, initialize (initial outputs passed to the inputs), step to the stop time
    (not with ``initialize_only``). Returns the base steps done; raises :class:`Stop`.
    ``engine``: filled with the loop that runs (:attr:`RunResult.engine`)."""
    s = plan.scenario
    _initialize(s, insts)
    recorder.attach(insts)
    conns = Connections(s, insts)
    sched = schedule(s, conns.idx, recorder.recorded)
    conns.propagate_initial(sched.order)
    for inst in insts:
        inst.exit_initialization_mode()
    if initialize_only:
        return 0
    recorder.allocate(sched.n_rows)
    algorithm = choose(plan, conns, sched, recorder)
    if engine is not None:
        _describe_loop(engine, algorithm, plan, conns, recorder)
    algorithm.setup(plan, loop_stats)
    algorithm.initialize(conns, sched, recorder)
    return algorithm.run(RunControl(s, sched, recorder, progress, progress_every, pacing))


def _describe_loop(engine: dict, algorithm: Algorithm, plan: RunPlan, conns, recorder) -> None:
    """``engine["loop"]``: "c" or "python", and why not "c" (nothing falls back silently)."""
    engine["loop"] = "c" if isinstance(algorithm, native.NativeLoop) else "python"
    if engine["loop"] == "python":
        engine["loop_why"] = (
            "the adaptive step runs in Python"
            if plan.adaptive
            else native.refusal(plan, conns, recorder)
        )


def _initialize(s: Scenario, insts: list[Instance]) -> None:
    for inst in insts:
        try:
            inst.instantiate()
        except Stop:
            raise
        except Exception as e:  # noqa: BLE001
            raise Stop(ERROR, inst.index, f"fmi2Instantiate failed: {e}", FMI2_ERROR) from None
    for inst in insts:
        f = s.fmus[inst.name]
        inst.set_values(f.parameters)
        inst.set_values(f.inputs)
        inst.setup_experiment(s.tolerance, s.start_time, s.stop_time)
    for inst in insts:
        inst.enter_initialization_mode()
