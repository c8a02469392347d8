"""``cosim sweep SWEEP [options]``: the command line of :func:`cosim.sweep.execution.sweep`.

Exit status: 0 every run finished ``ok`` or ``diverged`` (divergence is a result of a study);
1 some run ended in ``error``/``crashed``/``timeout``; 2 bad input (study, scenario, output
directory, scheduler address, a directory in use by another command); 130 (SIGINT) or 143
(SIGTERM) interrupted, the finished runs kept (run again to resume).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..sweep.execution import sweep
from ..sweep.journal import FAILED, SWEEP_CSV, SWEEP_PARQUET
from ..sweep.study import Study, StudyError, load_study
from .exit_status import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK

__all__ = ["add_arguments", "build_parser", "main"]


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The ``cosim sweep`` options (for the CLI's subcommand)."""
    parser.add_argument("study", metavar="SWEEP", help="study file (TOML)")
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="use the Dask scheduler at ADDRESS (e.g. tcp://host:8786) instead of a local cluster",
    )
    parser.add_argument(
        "--output-dir",
        metavar="DIR",
        help="where to write the results (default: out/sweeps/<study name>)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="size of the local cluster (default: the machine's cores)",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="the output directory holds a different study: move its results "
        "to previous-<time>/ and start afresh",
    )
    parser.add_argument(
        "--retry-failed",
        action="store_true",
        help="re-run the runs that ended in error, crashed or timeout",
    )
    parser.add_argument(
        "--isolation",
        choices=("auto", "subprocess", "worker"),
        help="override the study's isolation: auto (default: in the worker, "
        "a run that crashes or hangs its worker again in a child "
        "process), subprocess (a child process per run) or worker",
    )
    parser.add_argument(
        "--serial", action="store_true", help="no Dask: run the runs one by one in this process"
    )
    parser.add_argument(
        "--dry-run", action="store_true", help="validate the study and list its runs; run nothing"
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the plots")
    parser.add_argument(
        "--allow-hooks",
        action="store_true",
        help="run the hooks an SSP base scenario names (Python code); without "
        "it only the hooks installed packages register run",
    )
    parser.add_argument(
        "--parameters",
        action="append",
        default=[],
        dest="parameter_sets",
        metavar="[INSTANCE=]FILE.ssv",
        help="apply an SSP parameter set to every run (repeatable; as cosim run --parameters)",
    )
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no summary")
    return parser


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="cosim sweep",
        description="Run a study (a grid of co-simulations) on Dask; resumable. Exit status: "
        "0 every run ok or diverged, 1 some run failed, 2 bad input, 130/143 "
        "interrupted by SIGINT/SIGTERM (run again to resume).",
    )
    return add_arguments(p)


def _default_output(study: Study) -> Path:
    return Path("out") / "sweeps" / study.name


def _print_summary(summary: dict, study: Study, out: Path) -> None:
    """The summary lines on stderr: runs made, statuses, duplicates dropped, plots, orders."""
    counts = summary["status_counts"]
    parts = ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
    print(
        f"cosim sweep: {summary['ran']} run(s) made in {summary['wall_time_s']:.1f} s, "
        f"{summary['skipped']} skipped; {len(study.runs)} runs"
        + (f" ({study.duplicates} duplicates dropped)" if study.duplicates else "")
        + f": {parts or 'none'}; "
        f"results in {out}/{SWEEP_CSV} and {SWEEP_PARQUET}"
        + (", summary in summary.md and summary.html" if summary.get("summary") else ""),
        file=sys.stderr,
    )
    if summary.get("summary_error"):
        print(f"cosim sweep: the summary table failed: {summary['summary_error']}", file=sys.stderr)
    if summary.get("plot_error"):
        print(f"cosim sweep: plots failed: {summary['plot_error']}", file=sys.stderr)
    if summary.get("convergence"):
        for g, f in summary["convergence"].items():
            o = f["order"]
            print(
                f"  convergence {g}: order {o:.2f}"
                if o is not None
                else f"  convergence {g}: no fit",
                file=sys.stderr,
            )


def main(args: list[str] | argparse.Namespace | None = None) -> int:
    """``cosim sweep``: takes the argument list (or a Namespace parsed with
    :func:`add_arguments`); returns the exit status."""
    if not isinstance(args, argparse.Namespace):
        try:
            args = build_parser().parse_args(args)
        except SystemExit as e:
            return int(e.code or 0) if e.code in (0, None) else EXIT_BAD_INPUT

    def err(msg: str) -> None:
        print(f"cosim sweep: error: {msg}", file=sys.stderr)

    from ..scenario import ScenarioError, allow_data_file_hooks

    allow_data_file_hooks(bool(getattr(args, "allow_hooks", False)))  # before any file is read
    from .robot import register_designs

    register_designs()  # a study varying a design input: the robot's providers design it
    try:
        study = load_study(args.study, parameter_sets=getattr(args, "parameter_sets", None) or ())
    except (StudyError, ScenarioError) as e:
        err(str(e))
        return EXIT_BAD_INPUT
    if args.workers is not None and args.workers < 1:
        err(f"--workers {args.workers}: expected a positive number")
        return EXIT_BAD_INPUT
    if args.dry_run:
        print(
            f"{study.path}: valid; {len(study.runs)} runs"
            + (f" ({study.duplicates} duplicates dropped)" if study.duplicates else "")
            + f"; swept: {', '.join(study.swept) or 'nothing'}; hash {study.hash()}"
        )
        for r in study.runs:
            print(f"  {r.index:4d} {r.id}  " + ", ".join(f"{k}={v!r}" for k, v in r.varied.items()))
        return EXIT_OK
    if args.output_dir is not None:
        from ..scenario.checks import output_dir_argument

        try:
            out = output_dir_argument(args.output_dir)
        except ScenarioError as e:
            err(str(e))
            return EXIT_BAD_INPUT
    else:
        out = _default_output(study)
    try:
        summary = sweep(
            study,
            out,
            scheduler=args.scheduler,
            workers=args.workers,
            force=args.force,
            retry_failed=args.retry_failed,
            isolation=args.isolation,
            serial=args.serial,
            plots=not args.no_plots,
            quiet=args.quiet,
        )
    except (StudyError, ScenarioError) as e:
        err(str(e))
        return EXIT_BAD_INPUT
    except OSError as e:  # a write error (WriteError names the file), e.g. a full disk
        from ..observer.results import WriteError

        err(str(e) if isinstance(e, WriteError) else f"cannot write in {out}: {e.strerror or e}")
        print(
            f"cosim sweep: the journal {out}/runs.jsonl keeps every run recorded before the "
            f"error; run the same command again to resume",
            file=sys.stderr,
        )
        return EXIT_FAILED
    counts = summary["status_counts"]
    failed = sum(counts.get(s, 0) for s in FAILED)
    if not args.quiet:
        _print_summary(summary, study, out)
    if summary["interrupted"]:
        from ..algorithm.signals import exit_status, signal_name

        how = f" by {signal_name(summary['signal'])}" if summary.get("signal") else ""
        err(
            f"interrupted{how}: {summary['ran']} finished run(s) are kept in {out}; run the "
            f"same command again to resume"
        )
        return exit_status(summary.get("signal") or 0)
    if failed or summary["missing"]:
        return EXIT_FAILED
    return EXIT_OK
