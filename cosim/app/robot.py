"""The project's robot in the application: what the generic ``cosim`` command line knows of
the Biglide, in this one place.

The master library (everything in ``cosim/`` outside ``app/``) runs any FMI co-simulation
system and knows nothing of the robot. The command line adds the project's defaults and
commands from here: the default scenario (``cosim run`` without SYSTEM), the FMU builder
(``cosim build``: :func:`fmus.build_all`), and the plug-in commands ``table1`` (the paper's
experiment) and ``design`` (the controller gains). Another robot would replace this module.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .. import config
from .exit_status import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, Fail

__all__ = [
    "REPO",
    "DEFAULT_SCENARIO",
    "DEFAULT_BUILD_DIR",
    "DESCRIPTION",
    "COMMANDS",
    "add_commands",
    "cmd_build",
    "design",
]

REPO = Path(__file__).resolve().parents[2]
"""the repository this package is in"""
DEFAULT_SCENARIO = REPO / "scenarios" / "paper.toml"
"""what ``cosim run``, ``check``, ``export-ssp`` run without SYSTEM"""
DEFAULT_BUILD_DIR = REPO / "build" / "fmus"
"""where ``cosim build`` writes the FMI 2.0 FMUs (``build/fmus3`` for FMI 3.0)"""
DESCRIPTION = "Co-simulate the Biglide parallel robot (and any FMI 2.0 co-simulation system)."
"""the first sentence of ``cosim --help``"""

COMMANDS: dict[str, tuple[str, str]] = {
    # command: ("module:function", help), as cosim.app.cli.PLUGIN_COMMANDS
    "table1": ("cosim.app.table1:main", "reproduce the paper's Table 1 ([--output-dir DIR])"),
    "design": (
        "cosim.app.robot:design",
        "compute the controller gains (design pdc|ctc [--omega W] [--output FILE.json|FILE.ssv])",
    ),
}
"""the robot's plug-in commands"""


def add_commands(sub) -> None:
    """Add the robot's own parsed commands (``cosim build``) to the subparsers ``sub``."""
    p = sub.add_parser("build", help="build the project's FMUs")
    p.add_argument(
        "--output-dir",
        default=None,
        metavar="DIR",
        help="default: build/fmus (build/fmus3 for --fmi-version 3) in the repository",
    )
    p.add_argument("--force", action="store_true", help="rebuild even if up to date")
    p.add_argument(
        "--fmi-version",
        type=int,
        choices=(2, 3),
        default=2,
        help="FMI 2.0 (default) or FMI 3.0 co-simulation FMUs (default directory build/fmus3)",
    )
    p.add_argument(
        "--binary",
        choices=("auto", "native"),
        default=None,
        help="the FMUs' binary: the project's native one (auto is the same name for it; "
        "default $BIGLIDE_FMU_BINARY, else native)",
    )
    p.set_defaults(handler=cmd_build)


def cmd_build(args) -> int:
    """``cosim build``: the project's FMUs into ``--output-dir`` (:func:`fmus.build_all`)."""
    try:
        from fmus import build_all
    except ImportError as e:
        raise Fail(
            EXIT_BAD_INPUT, f"the FMU builder (fmus.build_all) is not available: {e}"
        ) from None
    kwargs: dict[str, Any] = {"force": True} if args.force else {}
    if args.binary:
        kwargs["binary"] = args.binary
    if args.fmi_version == 3:
        kwargs["fmi_version"] = 3
    out = (
        Path(args.output_dir)
        if args.output_dir
        else (DEFAULT_BUILD_DIR.parent / "fmus3" if args.fmi_version == 3 else DEFAULT_BUILD_DIR)
    )
    from fmus import BINARIES, BINARY_ENV

    from ..scenario import ScenarioError
    from ..scenario.checks import check_output_dir

    binary = kwargs.get("binary") or config.value(BINARY_ENV) or "auto"
    if binary not in BINARIES:
        raise Fail(
            EXIT_BAD_INPUT, f"{BINARY_ENV}={binary!r}: allowed are {', '.join(map(repr, BINARIES))}"
        )
    try:
        check_output_dir(out)
    except ScenarioError as e:
        raise Fail(EXIT_BAD_INPUT, str(e)) from None
    try:
        paths = build_all(out, **kwargs)
    except Exception as e:  # noqa: BLE001 - a failed build is reported, not a traceback
        raise Fail(EXIT_FAILED, f"build failed: {type(e).__name__}: {e}") from None
    for p in paths or []:
        print(p)
    return EXIT_OK


def design(argv: list[str]) -> int:
    """``cosim design pdc|ctc ...``: :func:`biglide.pdc_design.design_main`, with the SSP
    parameter-set writer for an output ending in ``.ssv`` (the model package does not know
    the master's formats).

    Parameters
    ----------
    argv : list of str
        The arguments after ``design``.

    Returns
    -------
    int
        The exit status.
    """
    from biglide.pdc_design import design_main

    from ..ssp.write import write_parameter_set

    return design_main(argv, write_ssv=write_parameter_set)
