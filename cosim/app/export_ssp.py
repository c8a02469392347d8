"""``cosim export-ssp SYSTEM --output FILE.ssp``: a scenario, with the presets and edits of
``cosim run``, written as an SSP 1.0 archive (:func:`cosim.ssp.write.export`)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from ..scenario import ScenarioError
from ..ssp.write import ExportError, export
from .exit_status import EXIT_BAD_INPUT, EXIT_OK

__all__ = ["add_arguments", "build_parser", "main"]


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add ``export-ssp``'s arguments: SYSTEM and the same presets as ``cosim run``."""
    from .cli import _add_parameter_sets_option, _add_system_options

    _add_system_options(parser)
    # `--parameters` is the archive's layout here (ssv or inline): the sets are --parameter-set
    _add_parameter_sets_option(parser, "--parameter-set")
    parser.add_argument(
        "--output", "-O", required=True, metavar="FILE.ssp", help="the SSP archive to write"
    )
    parser.add_argument(
        "--parameters",
        choices=("ssv", "inline"),
        default="ssv",
        help="parameter values as resources/<instance>.ssv files (default) or inline in the SSD",
    )
    parser.add_argument(
        "--name", metavar="NAME", help="system name in the SSD (default: the scenario file's stem)"
    )
    parser.add_argument("-q", "--quiet", action="store_true", help="no summary")
    return parser


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cosim export-ssp",
        description="Write a scenario (TOML, with the presets and edits of 'cosim run') as an "
        "SSP 1.0 archive: the FMUs in resources/, the connections, the parameter "
        "values and the default experiment. Exit status: 0 written, 2 bad input.",
    )
    return add_arguments(parser)


def main(args: Sequence[str] | argparse.Namespace | None = None) -> int:
    """``cosim export-ssp``: ``args`` is an argv list (or a namespace already parsed with
    :func:`add_arguments`). Returns the exit status."""
    from ..algorithm.execution import check_run
    from ..scenario.checks import check_output_dir
    from ..scenario.datafiles import check_output_file, check_path_name
    from .cli import prepare

    if not isinstance(args, argparse.Namespace):
        args = build_parser().parse_args(list(sys.argv[1:] if args is None else args))
    try:
        if args.name is not None and not args.name.strip():
            raise ExportError(
                f"--name {args.name!r}: empty; allowed: a system name (default: "
                f"the scenario file's stem)"
            )
        if args.name is not None:
            check_path_name(args.name, "--name")  # a system name, also a file name to others
        out = Path(args.output)
        if out.is_dir() or not str(args.output).strip():
            raise ExportError(
                f"--output {args.output!r}: a directory; allowed: the path of "
                f"the .ssp file to write"
            )
        check_output_file(out, "--output")  # a FIFO, a device, a link: left as they are
        check_output_dir(out.parent, "--output")
        s = prepare(args)
        check_run(s)  # a scenario `cosim run` would refuse (its stop condition, its loops)
        replaced = out.exists()
        path = export(s, args.output, parameters=args.parameters, name=args.name)
    except (ScenarioError, ExportError) as e:
        print(f"cosim export-ssp: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as e:
        print(f"cosim export-ssp: error: cannot write {args.output}: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if replaced:
        print(f"cosim export-ssp: note: replaced the existing {path}", file=sys.stderr)
    if not args.quiet:
        n_conn = len(s.connections)
        print(
            f"wrote {path}: {len(s.fmus)} components, {n_conn} connections, "
            f"t = {s.start_time:g} .. {s.stop_time:g} s, base step {s.base_step:g} s, "
            f"{s.algorithm}"
        )
    if s.algorithm != "jacobi":
        print(
            f"cosim export-ssp: note: the system is {s.algorithm}; libcosim and fmpy run an "
            f"SSP with a Jacobi fixed-step algorithm: for their results to equal those of "
            f"'cosim run', export with --master jacobi",
            file=sys.stderr,
        )
    return EXIT_OK
