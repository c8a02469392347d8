"""The ``cosim`` command line: a thin layer over the library.

Exit status: 0 the run completed, 1 the run failed or diverged (partial results kept),
2 bad input (scenario, FMU, options, output directory).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import sys
from pathlib import Path
from typing import Any

from . import info, robot
from .exit_status import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, Fail as _Fail

PLUGIN_COMMANDS: dict[str, tuple[str, str]] = {
    # command: ("module:function", help). The function takes the remaining argv (a list of
    # strings) and returns an exit status. Imported only when the command is used. The
    # project's robot adds its own (robot.COMMANDS).
    "sweep": (
        "cosim.app.sweep:main",
        "run a study on Dask (SWEEP [--scheduler ADDRESS] [--output-dir DIR])",
    ),
    "export-ssp": ("cosim.app.export_ssp:main", "write a system as SSP (SYSTEM --output FILE.ssp)"),
    **robot.COMMANDS,
}


def _err(message: str) -> None:
    print(f"cosim: error: {message}", file=sys.stderr)


# --------------------------------------------------------------------------------------
# parser


def _add_system_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "system",
        nargs="?",
        metavar="SYSTEM",
        help="scenario file (.toml), SSP file (.ssp/.ssd) or one FMU (.fmu, run on its "
        "own: its default experiment, every output recorded); default: the shipped "
        f"scenarios/{robot.DEFAULT_SCENARIO_NAME}",
    )
    g = p.add_argument_group("experiment")
    g.add_argument(
        "-b",
        "--begin-time",
        type=float,
        metavar="SECONDS",
        help="start time (keeps the duration unless -d is given)",
    )
    g.add_argument(
        "-d",
        "--duration",
        type=float,
        metavar="SECONDS",
        help="duration of the run (stop = begin + duration)",
    )
    g.add_argument(
        "--master",
        choices=("gauss-seidel", "jacobi"),
        help="co-simulation algorithm (default: the scenario's)",
    )
    g.add_argument(
        "--coupling",
        choices=("delay", "iterate"),
        help="algebraic loops: broken by the algorithm's delay, or solved at every "
        "communication point (default: the scenario's [coupling])",
    )
    g.add_argument(
        "--step-control",
        choices=("fixed", "adaptive"),
        help="macro step: the base step, or adaptive from a step-doubling error "
        "estimate ([coupling] rtol, atol, max_step; default: the scenario's)",
    )
    g.add_argument(
        "--record-interval",
        type=float,
        metavar="SECONDS",
        help="record every SECONDS (a multiple of the base step; default: the scenario's)",
    )
    g.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="INSTANCE.VAR=VALUE",
        help="set a parameter (repeatable), e.g. --set plant.delta_m=0.5",
    )
    g = p.add_argument_group("scenario presets (defined by the scenario's [options] table)")
    g.add_argument(
        "--controller",
        metavar="NAME",
        help="select a scenario variant ([options.controller]), e.g. pdc or ctc",
    )
    g.add_argument("--payload", type=float, metavar="KG", help="payload mass ([options.payload])")
    g.add_argument(
        "--eps",
        type=float,
        metavar="SECONDS",
        help="communication step of the feedback loop, epsilon_t ([options.eps])",
    )
    g.add_argument(
        "--preview",
        metavar="on|off",
        help="the reference the controller gets over [t, t + eps]: on (the default) "
        "at t + eps, a one-step preview; off at t ([options.preview])",
    )
    g.add_argument(
        "-o",
        "--option",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="any other [options.NAME] preset of the scenario (repeatable)",
    )
    p.add_argument(
        "--input",
        metavar="CSV",
        help="with an FMU as SYSTEM: its inputs from this CSV file (header "
        "time,NAME,...; linear in time)",
    )
    p.add_argument(
        "--no-build",
        action="store_true",
        help="do not build missing FMUs even if the scenario has a [build] hook",
    )
    p.add_argument(
        "--allow-hooks",
        action="store_true",
        help="run the hooks an SSP names (its stop condition, post-processing and "
        "plots: Python code); without it only the hooks installed packages "
        "register (entry points cosim.hooks) run. A scenario TOML's hooks "
        "always run",
    )
    p.add_argument(
        "--fmi-version",
        type=int,
        choices=(2, 3),
        default=2,
        help="run the FMI 3.0 builds of the scenario's FMUs ([build] "
        "output_dir_fmi3; built when missing); default 2",
    )


def _add_parameter_sets_option(p: argparse.ArgumentParser, flag: str = "--parameters") -> None:
    """``--parameters [INSTANCE=]FILE.ssv`` (repeatable): SSP parameter sets for the instances
    (docs/master.md, "Parameter sets")."""
    p.add_argument(
        flag,
        action="append",
        default=[],
        dest="parameter_sets",
        metavar="[INSTANCE=]FILE.ssv",
        help="apply an SSP parameter set (repeatable): to INSTANCE, or to the one instance "
        "whose FMU declares every parameter of the set; stronger than the scenario's "
        "values, weaker than --set and the presets",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cosim",
        description=f"{robot.DESCRIPTION} Exit status: 0 ok, 1 run failed or diverged, 2 bad "
        f"input.",
    )
    parser.add_argument("--version", action=info.VersionAction)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser(
        "run",
        help="run a scenario (TOML) or an SSP system",
        description="Run a co-simulation and write results.csv, metrics.json "
        "and the post-processing outputs to --output-dir.",
    )
    _add_system_options(p)
    _add_parameter_sets_option(p)
    p.add_argument(
        "--output-dir",
        default="out/run",
        metavar="DIR",
        help="where to write the results (default: out/run)",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the plot hooks")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no summary")
    p.add_argument(
        "--real-time",
        nargs="?",
        type=float,
        const=1.0,
        default=None,
        metavar="FACTOR",
        help="pace the run to the wall clock (FACTOR simulated "
        "seconds per second, default 1); the lag goes to "
        "metrics.json",
    )
    p.add_argument(
        "--stream",
        action="store_true",
        help="write the rows as the run goes (memory bounded); implied by "
        "--format parquet and --csv-per-instance",
    )
    p.add_argument(
        "--format",
        choices=("csv", "parquet"),
        default="csv",
        help="results.csv (default) or results.parquet",
    )
    p.add_argument(
        "--csv-per-instance",
        action="store_true",
        help="also one CSV per instance, <instance>.csv, Time first (OSP cosim-cli style)",
    )
    p.set_defaults(handler=cmd_run)

    p = sub.add_parser(
        "check",
        help="validate a scenario; show the schedule and the delay of every connection",
        description="Validate without running (the FMUs are initialized, not "
        "stepped: what a run refuses, check refuses): instances, "
        "steps, order and the delay each connection gets "
        "(epsilon_t).",
    )
    _add_system_options(p)
    _add_parameter_sets_option(p)
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument(
        "--stream",
        action="store_true",
        help="check the run as `cosim run --stream` makes it (its rows need not fit in memory)",
    )
    p.set_defaults(handler=cmd_check)

    p = sub.add_parser("inspect", help="list an FMU's variables and capabilities")
    p.add_argument("fmu", metavar="FMU")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(handler=cmd_inspect)

    robot.add_commands(sub)
    info.add_commands(sub)

    for name, (_target, help_text) in PLUGIN_COMMANDS.items():
        p = sub.add_parser(name, help=help_text, add_help=False)
        p.add_argument("rest", nargs=argparse.REMAINDER)
        p.set_defaults(handler=cmd_plugin, plugin=name)
    return parser


# --------------------------------------------------------------------------------------
# preparing a scenario from the command line


def prepare(args, build: bool = True) -> Any:
    """The scenario the command line names (``args``: a namespace of :func:`_add_system_options`;
    no SYSTEM: the project's default scenario), prepared by
    :func:`cosim.scenario.prepare.prepare`; built and validated unless ``build`` is false (then
    call :func:`finish_prepare`). Raises ScenarioError."""
    from ..scenario import ScenarioError
    from ..scenario.prepare import prepare as prepare_scenario

    path = Path(args.system) if args.system else robot.default_scenario()
    if not args.system and not path.exists():
        raise ScenarioError(f"no SYSTEM given and the default scenario {path} does not exist")
    s = prepare_scenario(
        path,
        input_file=args.input,
        options=args.option,
        controller=args.controller,
        payload=args.payload,
        eps=args.eps,
        preview=getattr(args, "preview", None),
        begin_time=args.begin_time,
        duration=args.duration,
        algorithm=args.master,
        record_interval=getattr(args, "record_interval", None),
        coupling=getattr(args, "coupling", None),
        step_control=getattr(args, "step_control", None),
        sets=args.set,
        parameter_sets=getattr(args, "parameter_sets", None) or (),
        fmi_version=getattr(args, "fmi_version", 2),
        allow_hooks=bool(getattr(args, "allow_hooks", False)),
        build=False,
    )
    return finish_prepare(args, s) if build else s


def finish_prepare(args, s) -> Any:
    """What :func:`prepare` leaves for later with ``build=False`` (``--no-build``: nothing
    built)."""
    from ..scenario.prepare import finish_prepare as finish

    return finish(s, build=not args.no_build)


NUMBER_OPTIONS = ("--eps", "--payload", "-b", "--begin-time", "-d", "--duration")
"""options whose value may be a negative number (then refused with the option's own message,
not argparse's "expected one argument")"""


def _join_negative_values(argv: list[str]) -> list[str]:
    """``--eps -1e-4`` -> ``--eps=-1e-4``: argparse takes "-1e-4" for an option."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a in NUMBER_OPTIONS and i + 1 < len(argv) and argv[i + 1].startswith("-"):
            try:
                float(argv[i + 1])
            except ValueError:
                pass
            else:
                out.append(f"{a}={argv[i + 1]}")
                i += 2
                continue
        out.append(a)
        i += 1
    return out


# --------------------------------------------------------------------------------------
# commands


def cmd_run(args) -> int:
    from ..observer import plotting
    from ..scenario import load_hook
    from ..scenario.checks import output_dir_argument

    s = prepare(args, build=False)
    out = output_dir_argument(args.output_dir)
    plots = [] if args.no_plots else [(h, load_hook(h, s.base_dir)) for h in s.plots]
    # forked before the FMUs are checked and loaded: it imports what the plots need on the
    # other core meanwhile (a scenario refused below only closes it)
    try:
        plotter = plotting.start(plots, out, plots=True, scenario=s)
    except ValueError as e:
        raise _Fail(EXIT_BAD_INPUT, str(e)) from None
    try:
        s = finish_prepare(args, s)
        _note_replaced_values(s)
        return _checked_run(args, s, out, plots, plotter)
    finally:
        if plotter is not None:
            plotter.close()


def _checked_run(args, s, out: Path, plots, plotter) -> int:
    from ..algorithm import signals
    from ..observer import locks, results
    from ..scenario import load_hook
    from ..scenario.prepare import check_before_writing

    check_before_writing(
        s,
        out,
        args.real_time,
        plots=False,  # bad input: nothing written
        streamed=args.stream or args.format != "csv" or args.csv_per_instance,
    )
    hooks = [(h, load_hook(h, s.base_dir)) for h in s.postprocess]
    created = _missing_dirs(out)
    try:
        with locks.locked(out, "cosim run"), signals.deferred() as sig, _streamed_dir(out, args):
            try:
                results.check_writable(out)
            except OSError as e:
                raise _Fail(EXIT_BAD_INPUT, str(e)) from None
            return _run_and_write(args, s, out, (hooks, plots, plotter), sig)
    except _Fail as e:
        if e.code == EXIT_BAD_INPUT:  # a refusal writes nothing: not even the parents
            for d in created:
                _remove_empty(d)
        raise


def _missing_dirs(out: Path) -> list[Path]:
    """``out`` and those of its parents that do not exist yet, deepest first (what taking
    the lock creates)."""
    missing = []
    p = Path(out)
    while not p.exists() and p != p.parent:
        missing.append(p)
        p = p.parent
    return missing


def _remove_empty(directory: Path) -> None:
    try:
        directory.rmdir()
    except OSError:
        pass


def _write(path: Path, write) -> None:
    """``write(path)``; an OSError becomes a :class:`~cosim.observer.results.WriteError` naming
    ``path``."""
    from ..observer.results import WriteError

    try:
        write(path)
    except WriteError:
        raise
    except OSError as e:
        raise WriteError(path, e) from None


def _run_and_write(args, s, out: Path, all_hooks, sig) -> int:
    from ..algorithm import execution, signals
    from ..observer import results

    hooks, plots, plotter = all_hooks
    bar = None
    progress = None
    if not args.quiet and sys.stderr.isatty():
        from tqdm import tqdm

        total = s.stop_time - s.start_time
        bar = tqdm(
            total=total,
            unit="s",
            file=sys.stderr,
            leave=False,
            bar_format="{l_bar}{bar}| {n:.4g}/{total:.4g} s [{elapsed}<{remaining}]",
        )

        def progress(t, t0, t1):
            bar.n = min(t - t0, total)
            bar.refresh()

    from ..observer import stream

    streaming = args.stream or args.format != "csv" or args.csv_per_instance
    earlier = _earlier_files(out)  # read before this run replaces its metrics.json
    sinks = (
        stream.make_sinks(out, s.record, args.format, args.csv_per_instance) if streaming else None
    )
    try:
        result = execution.run(s, progress=progress, sinks=sinks, real_time=args.real_time)
    finally:
        if bar is not None:
            bar.close()
    refused = initialization_refusal(result)
    if refused:  # the FMUs refused their parameters or start values: bad input, nothing written
        raise _Fail(EXIT_BAD_INPUT, refused)

    if streaming:  # the rows are on disk already (or could not be written): read them back
        _read_back(args, s, out, result, earlier, hooks, plots)
    metrics = result.metrics()
    metrics["engine"] = info.engine_record(result)  # what ran fast, and what did not
    try:
        if not streaming:
            _write(out / results.RESULTS_CSV, lambda p: results.write_result_csv(result, p))
        _write(out / "units.json", lambda p: stream.write_units(p, s, s.record))
        _write(out / results.LOG_TXT, lambda p: results.write_log(p, result))
        _write(out / results.METRICS_JSON, lambda p: results.write_json(p, metrics))
    except results.WriteError as e:
        return _write_failed(e, result, metrics, out)

    hook_errors = []
    for _, extra, error in _call_hooks(args, s, out, result, all_hooks):
        metrics.update(extra)
        if error:
            hook_errors.append(error)
    if hook_errors:
        metrics["postprocess_errors"] = hook_errors
    metrics["files"] = _files_written(args, s, streaming, metrics)
    failed = _write_metrics(out, result, metrics)
    if failed is not None:
        return failed
    _remove_stale(out, earlier, metrics["files"])

    if result.status == signals.INTERRUPTED:
        signum = sig.signum
        _err(
            f"{result.message}; {_row_count(result)} rows kept in {out} (metrics.json: status "
            f"interrupted)"
        )
        return signals.exit_status(signum)
    if result.ok and not hook_errors:
        if not args.quiet:
            _say_ok(result, out, metrics)
        return EXIT_OK
    if not result.ok:
        where = f" in {result.failed_instance}" if result.failed_instance else ""
        _err(f"run {result.status}{where} at t = {result.stop_time:g} s: {result.message}")
        if result.failed_instance:
            for line in result.log_lines(result.failed_instance)[-10:]:
                print(f"  {line}", file=sys.stderr)
        print(f"cosim: partial results ({_row_count(result)} rows) in {out}", file=sys.stderr)
    for err in hook_errors:
        _err(f"post-processing hook failed: {err}")
    return EXIT_FAILED


def _say_ok(result, out: Path, metrics: dict) -> None:
    """The finished run in one line, then a hook's one-line summary of the metrics that
    matter (``metrics["summary"]``: a robot's headline), if it gave one."""
    print(
        f"ok: {result.steps} base steps, t = {result.start_time:g} .. "
        f"{result.stop_time:g} s in {result.wall_time_s:.3g} s wall time; results "
        f"in {out}" + (f" ({result.message})" if result.message else "")
    )
    if isinstance(metrics.get("summary"), str):
        print(f"   {metrics['summary']}")


def initialization_refusal(result) -> str | None:
    """The message of a run the FMUs refused at initialization (their parameters or start
    values: bad input), None if they accepted it; ``cosim run`` and ``cosim check`` say the
    same."""
    from ..algorithm import signals

    if result.initialized or result.status == signals.INTERRUPTED:
        return None
    where = f"{result.failed_instance}: " if result.failed_instance else ""
    return f"{where}initialization failed: {result.message}"


def _row_count(result) -> int:
    """The rows a run recorded (a streamed run's are in its file, not in ``result.time``)."""
    return result.rows_written if result.rows_written is not None else len(result.time)


#: what every run writes into its directory, besides its figures (and its streamed files)
_RUN_FILES = ("results.csv", "results.parquet", "units.json", "fmu_messages.log", "metrics.json")


def _write_metrics(out: Path, result, metrics: dict) -> int | None:
    """metrics.json; the exit status if it could not be written, else None."""
    from ..observer import results
    from ..observer.results import WriteError

    try:
        _write(out / results.METRICS_JSON, lambda p: results.write_json(p, metrics))
    except WriteError as e:
        return _write_failed(e, result, metrics, out)
    return None


def _earlier_files(out: Path) -> set[str]:
    """The files an earlier run wrote in ``out``: its metrics.json's ``files`` (older versions:
    the fixed names and its ``figures``). Empty for a new directory."""
    try:
        m = json.loads((out / "metrics.json").read_text())
    except (OSError, ValueError, RecursionError):  # (nested past the JSON reader's depth)
        m = {}
    listed = m.get("files") if isinstance(m, dict) else None
    if not isinstance(listed, list):
        listed = [*_RUN_FILES, *(m.get("figures") or [] if isinstance(m, dict) else [])]
    return {f for f in listed if isinstance(f, str) and f and Path(f).name == f}


def _files_written(args, s, streaming: bool, metrics: dict) -> list[str]:
    """The files this run wrote in its directory (metrics.json's ``files``)."""
    names = {
        "units.json",
        "fmu_messages.log",
        "metrics.json",
        "results.parquet" if streaming and args.format == "parquet" else "results.csv",
    }
    if args.csv_per_instance:
        names |= {f"{n.partition('.')[0]}.csv" for n in s.record}
    names |= {f for f in metrics.get("figures") or [] if isinstance(f, str)}
    return sorted(names)


def _remove_stale(out: Path, earlier: set[str], now: list[str]) -> None:
    """Remove what an earlier run wrote here and this one did not (its figures after a
    --no-plots run, its results.parquet after a CSV run): they would pass for this run's. Other
    files are left alone."""
    for name in sorted(earlier - set(now)):
        path = out / name
        try:
            if path.is_file() and not path.is_symlink():
                path.unlink()
        except OSError as e:
            _err(f"could not remove {path} (an earlier run's, not this one's): {e.strerror or e}")


def _call_hooks(args, s, out: Path, result, all_hooks) -> list[tuple]:
    """The post-processing hooks' then the plot hooks' ``(spec, metrics, error)``; the plots
    are drawn in the plotting process (if there is one) while the others run here."""
    from ..observer.plotting import run_inline

    hooks, plots, plotter = all_hooks
    drawn = _plotted(result) if plots else result
    if plotter is not None:
        plotter.submit(drawn)
    answers = run_inline(hooks, result, out, plots=not args.no_plots, scenario=s)
    if plotter is not None:
        return answers + plotter.collect()
    return answers + run_inline(plots, drawn, out, plots=True, scenario=s)


#: rows a figure of a streamed run is drawn from at most (evenly strided; far more points
#: than a figure's pixels)
PLOT_ROWS = 20_000


def _read_back(args, s, out: Path, result, earlier: set[str], hooks, plots) -> None:
    """A streamed run's rows for its post-processing: its file, read a chunk at a time
    (``result.chunks``) by the hooks that say they read only that (``hook.reads_chunks``,
    as ``biglide.metrics:hook``); read whole into ``result.time``/``values`` when another
    hook needs them (that hook's memory then grows with the run). Rows that could not be
    written end the command here (:func:`_stream_failed`: exit 1)."""
    from ..observer import stream

    if result.write_error is not None:
        raise _Fail(EXIT_FAILED, _stream_failed(args, s, out, result, earlier))
    if not (hooks or plots):
        return
    result.rows_file = stream.StreamedRows(out / stream.RESULT_FILES[args.format], result.names)
    whole = [k for k, (_, h) in enumerate(hooks) if not getattr(h, "reads_chunks", False)]
    if whole:
        refusal = _too_large(result)
        if refusal is None:
            result.time, result.values = result.rows_file.load()
        else:
            for k in whole:  # reported as these hooks' failures
                hooks[k] = (hooks[k][0], _refused_hook(refusal))


def _too_large(result) -> str | None:
    """Why a streamed run's rows cannot be read whole into memory (the bound of
    :func:`cosim.scenario.checks.check_result_size`), or None."""
    from ..scenario.checks import _memory_bound, _size

    need = 8.0 * _row_count(result) * (len(result.names) + 1)
    if need <= _memory_bound():
        return None
    return (
        f"it takes the whole run in memory ({_size(need)}; allowed "
        f"{_size(_memory_bound())}) and does not read it in chunks (hook.reads_chunks)"
    )


def _refused_hook(reason: str):
    """A hook that fails with ``reason`` (a post-processing error: the results stay)."""

    def refused(result, output_dir, **_):
        raise MemoryError(reason)

    return refused


def _plotted(result):
    """What the plot hooks draw: the run itself, or for a streamed run not held in memory a
    decimated read of its file (:data:`PLOT_ROWS` rows at most)."""
    import dataclasses

    if result.rows_file is None or len(result.time):
        return result
    t, v = result.rows_file.decimated(PLOT_ROWS)
    return dataclasses.replace(result, time=t, values=v)


def _write_failed(error, result, metrics: dict, out: Path) -> int:
    """An output could not be written: say which and why, and try to leave a metrics.json
    that says the results are incomplete."""
    from ..observer import results

    _err(str(error))
    metrics = dict(
        metrics, run_status=result.status, results_incomplete=True, write_error=str(error)
    )
    if result.status == "ok":
        metrics["status"] = "error"
        metrics["message"] = f"results incomplete: {error}"
    try:
        results.write_json(out / results.METRICS_JSON, metrics)
        print(f"cosim: metrics.json in {out} says the results are incomplete", file=sys.stderr)
    except OSError:
        pass
    return EXIT_FAILED


@contextlib.contextmanager
def _streamed_dir(out: Path, args):
    """While a run writes into ``out`` (its lock held): first say what an earlier run that
    did not finish left there (its partial rows, moved out of this run's way, never removed:
    docs/master.md "One writer per output directory"); a streamed run keeps back the space
    its own small files need if the disk fills while the rows stream (``.cosim.reserve``),
    given back however the run ends."""
    from ..observer import stream

    for old, new, cut in stream.keep_partials(out):
        trimmed = f", an incomplete last line of {cut} bytes removed" if cut else ""
        print(
            f"cosim: {old} holds the partial rows of an earlier run ({new.stat().st_size} "
            f"bytes{trimmed}); kept as {new}",
            file=sys.stderr,
        )
    _release_reserve(out)  # a killed run's: zeros, its own
    if args.stream or args.format != "csv" or args.csv_per_instance:
        try:
            stream.take_reserve(out)
        except OSError:  # no room even for that (or no write permission: refused next)
            _release_reserve(out)
    try:
        yield
    finally:
        _release_reserve(out)


def _release_reserve(out: Path) -> None:
    """Remove ``out/.cosim.reserve`` if it is there (a failure to is not the run's)."""
    from ..observer import stream

    try:
        stream.release_reserve(out)
    except OSError:
        pass


def _stream_failed(args, s, out: Path, result, earlier: set[str]) -> str:
    """A streamed run whose rows could not be written (its writer died, the disk is full):
    the partial file kept (a CSV's incomplete last line removed), and beside it
    ``units.json``, ``fmu_messages.log`` and ``metrics.json`` with ``"results_incomplete":
    true``. The post-processing hooks do not run (they would take a part of the run for the
    whole). Returns the one line to say: the file, the cause, the time reached, the rows
    kept."""
    from ..observer import results, stream

    error = result.write_error
    partial = stream.partial_path(
        out / ("results.parquet" if args.format == "parquet" else "results.csv")
    )
    # a writer killed before it created its file leaves none: nothing to salvage or to list
    written = partial.exists()
    rows = stream.salvage(partial) if written else 0
    stream.release_reserve(out)  # the room for what follows, if the disk is full
    metrics: dict[str, Any] = dict(
        result.metrics(),
        run_status=result.status,
        results_incomplete=True,
        write_error=str(error),
        results_file=partial.name,
        rows_written=rows,
    )
    if result.status != "error":
        metrics["status"] = "error"
        metrics["message"] = f"results incomplete: {error}"
    files = ["metrics.json", *([partial.name] if written else [])]
    for name, write in (
        ("units.json", lambda p: stream.write_units(p, s, s.record)),
        (results.LOG_TXT, lambda p: results.write_log(p, result)),
    ):
        try:
            write(out / name)
            files.append(name)
        except OSError:
            pass
    if args.csv_per_instance:
        instances = sorted({f"{n.partition('.')[0]}.partial.csv" for n in s.record})
        for name in instances:
            stream.salvage(out / name)  # their incomplete last lines removed too
        files += instances
    metrics["files"] = sorted(set(files))
    try:
        results.write_json(out / results.METRICS_JSON, metrics)
        said = "metrics.json: results_incomplete"
    except OSError as e:
        said = f"metrics.json could not be written either: {e.strerror or e}"
    _remove_stale(out, earlier, metrics["files"])
    kept = (
        f"{partial} not written: its writer stopped before it created the file (no rows kept)"
        if not written
        else f"{rows} rows kept in {partial}"
        if rows is not None
        else f"{partial} kept, not readable (no Parquet footer: its writer stopped before it "
        f"could write one)"
    )
    return f"{error}; the run stopped at t = {result.stop_time:g} s; {kept} ({said})"


def cmd_check(args) -> int:
    from ..algorithm import execution
    from ..algorithm.delays import connection_delays, schedule_summary
    from ..scenario.prepare import check_before_writing

    s = prepare(args)
    # what `cosim run` refuses too: no "valid" for a scenario it refuses
    check_before_writing(s, streamed=args.stream)
    # and what the FMUs refuse at the start of a run (a parameter they reject): instantiated
    # and initialized, not stepped, nothing written
    refused = initialization_refusal(execution.run(s, initialize_only=True))
    if refused:
        raise _Fail(EXIT_BAD_INPUT, refused)
    delays = connection_delays(s)
    from ..algorithm.loops import loop_summary

    loops = loop_summary(s)
    from ..scenario.parametersets import describe_sets

    if args.json:
        print(
            json.dumps(
                {
                    "source": s.source,
                    "algorithm": s.algorithm,
                    "start_time": s.start_time,
                    "stop_time": s.stop_time,
                    "base_step": s.base_step,
                    "instances": schedule_summary(s),
                    "record": s.record,
                    "delays": [d.as_dict() for d in delays],
                    "coupling": s.coupling.as_dict(),
                    "algebraic_loops": loops,
                    "parameter_sets": describe_sets(s),
                },
                indent=2,
            )
        )
        return EXIT_OK
    print(f"{s.source}: valid")
    print(
        f"  {s.algorithm}, t = {s.start_time:g} .. {s.stop_time:g} s, base step "
        f"{s.base_step:g} s ({s.n_steps} steps), record every "
        f"{s.record_multiple * s.base_step:g} s"
    )
    print("  instances (in order):")
    for e in schedule_summary(s):
        print(
            f"    {e['order'] + 1}. {e['instance']:<16} step {e['step']:g} s "
            f"(x{e['base_steps']})  {s.fmus[e['instance']].path}"
        )
    print("  connections and their delays:")
    solved = {v for lp in loops for v in lp["variables"]} if s.coupling.iterate else set()
    for d in delays:
        note = (
            "; with iterate: 0 s (the loop is solved at each communication point)"
            if d.connection.target_name in solved
            else ""
        )
        print(f"    {d}{note}")
    print(f"  algebraic loops ({len(loops)}):" if loops else "  algebraic loops: none")
    for k, lp in enumerate(loops):
        print(f"    {k + 1}. {' -> '.join(lp['connections'])}")
        print(f"       variables {', '.join(lp['variables'])}; {lp['treatment']}")
    if s.options:
        print("  options:")
        for o in s.options.values():
            if o.variants:
                what = f"choices {', '.join(o.variants)}"
            else:
                what = "sets " + ", ".join(
                    [f"simulation.{f}" for f in o.simulation]
                    + ([f"the step of {', '.join(o.step)}"] if o.step else [])
                    + o.set
                )
            print(f"    --{o.name}: {what}" + (f"  ({o.help})" if o.help else ""))
    _print_parameter_sets(s)
    print(f"  recording {len(s.record)} variables")
    return EXIT_OK


#: the changed values ``cosim check`` lists per parameter set (``--json`` lists them all)
SHOWN_VALUES = 12


def _print_parameter_sets(s) -> None:
    """``cosim check``'s lines on the parameter sets in use: file, instance, number of values,
    the values that differ from the FMU's start values, what replaced what."""
    from ..scenario.parametersets import describe_sets

    sets = describe_sets(s)
    if not sets:
        return
    print(f"  parameter sets ({len(sets)}):")
    for d in sets:
        changed = d["changed"]
        print(
            f"    {d['instance']} <- {d['origin']} {d['file']}: {d['values']} values, "
            f"{len(changed)} differ from the FMU's start values"
        )
        for name, (start, value) in list(changed.items())[:SHOWN_VALUES]:
            print(f"      {name} = {value!r} (FMU start {start if start is not None else 'none'})")
        if len(changed) > SHOWN_VALUES:
            print(f"      ... and {len(changed) - SHOWN_VALUES} more (--json lists them all)")
        for name, by in d["replaced"].items():
            print(f"      {name}: not applied, {by} is stronger")
        for name, old in d["replaces"].items():
            print(f"      {name}: replaces fmus.{d['instance']}.parameters.{name} = {old!r}")


def _note_replaced_values(s) -> None:
    """Say on stderr which values of the parameter sets a stronger source replaced, and which
    scenario values a command-line set replaced (none is replaced without a word)."""
    for ps in s.parameter_sets:
        for name, by in ps.replaced.items():
            print(
                f"cosim: note: {ps.label}: {ps.instance}.{name} not applied: {by} is stronger",
                file=sys.stderr,
            )
        for name, old in ps.replaces.items():
            print(
                f"cosim: note: {ps.label}: {ps.instance}.{name} = {ps.values[name]!r} replaces "
                f"the scenario's {old!r}",
                file=sys.stderr,
            )


def cmd_inspect(args) -> int:
    from ..fmi import fmuinfo

    info = fmuinfo.describe(args.fmu)
    if args.json:
        print(json.dumps(info, indent=2, default=str))
    else:
        print(fmuinfo.format_text(info))
    return EXIT_OK


def cmd_plugin(args) -> int:
    return run_plugin(args.plugin, list(args.rest))


def run_plugin(command: str, argv: list[str]) -> int:
    """Import the command's module and call its function with the remaining arguments."""
    target, _ = PLUGIN_COMMANDS[command]
    mod_name, _, func_name = target.partition(":")
    try:
        module = importlib.import_module(mod_name)
    except ModuleNotFoundError as e:
        if e.name and mod_name.startswith(e.name):
            raise _Fail(
                EXIT_BAD_INPUT, f"'cosim {command}' is not available yet ({mod_name} not found)"
            ) from None
        raise
    func = getattr(module, func_name, None)
    if func is None:
        raise _Fail(EXIT_BAD_INPUT, f"'cosim {command}': {mod_name} has no {func_name}()")
    code = func(argv)
    return int(code or 0)


# --------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    """The console script. Called without ``argv`` (as a program), it ends the process itself
    once everything is written (see :func:`cosim.exit_process`)."""
    code = _main(sys.argv[1:] if argv is None else list(argv))
    if argv is None:
        from ..fmi.files import exit_process

        exit_process(code)
    return code


def _main(argv: list[str]) -> int:
    from ..observer import float_text
    from ..scenario import ScenarioError

    parser = build_parser()
    try:
        try:
            float_text.choice()  # read where the results are written: refused before any work
            from ..algorithm.native import loop_choice

            loop_choice()
        except ValueError as e:
            raise _Fail(EXIT_BAD_INPUT, str(e)) from None
        if argv and argv[0] in PLUGIN_COMMANDS:
            # the command parses its own arguments (argparse.REMAINDER would refuse a
            # leading option)
            return run_plugin(argv[0], argv[1:])
        args = parser.parse_args(_join_negative_values(argv))
        if args.command is None:
            parser.print_help()
            return EXIT_OK
        return args.handler(args)
    except ScenarioError as e:
        _err(str(e))
        return EXIT_BAD_INPUT
    except _Fail as e:
        _err(str(e))
        return e.code
    except KeyboardInterrupt:
        from ..algorithm.signals import STATE, exit_status

        _err("interrupted")
        return exit_status(STATE.signum)
    except BrokenPipeError:  # e.g. `cosim inspect X.fmu | head`
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
