"""The project's robot in the application: what the generic ``cosim`` command line knows of
the Biglide, in this one place.

The master library (everything in ``cosim/`` outside ``app/``) runs any FMI co-simulation
system and knows nothing of the robot. The command line adds the project's defaults and
commands from here: the default scenario (``cosim run`` without SYSTEM), the FMU builder
(``cosim build``: :func:`fmus.build_all`), and the plug-in commands ``table1`` (the paper's
experiment) and ``design`` (the controller gains). Another robot would replace this module.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import tempfile
from importlib import resources
from pathlib import Path
from typing import Any

from .. import config
from .exit_status import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, Fail

__all__ = [
    "REPO",
    "DEFAULT_SCENARIO_NAME",
    "DATA_KINDS",
    "CACHE_ENV",
    "DESCRIPTION",
    "COMMANDS",
    "in_checkout",
    "project_files",
    "default_scenario",
    "default_build_dir",
    "add_commands",
    "cmd_build",
    "PDC_DESIGN_INPUTS",
    "pdc_design",
    "register_designs",
    "cmd_init",
    "design",
]

REPO = Path(__file__).resolve().parents[2]
"""the checkout this package is in, when it is one (:func:`in_checkout`)"""
DEFAULT_SCENARIO_NAME = "paper.toml"
"""what ``cosim run``, ``check``, ``export-ssp`` run without SYSTEM (in ``scenarios/``)"""
DATA_KINDS = ("scenarios", "studies")
"""the folders the package ships to start from (``cosim init`` copies them)"""
CACHE_ENV = "BIGLIDE_PROJECT_CACHE"
"""where an installed package keeps its working copy of the default scenarios and their FMUs"""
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


PDC_DESIGN_INPUTS = ("omega", "design", "decay_ratio", "disk_ratio", "u_max", "e_max")
"""the PDC controller FMU's parameters that make a design's specification in a study
(docs/sweep.md, "Design inputs in a grid"): the tuning frequency, the objective code and,
where the FMU declares them, the pole region and saturation ratios"""


def pdc_design(spec: dict) -> tuple[str, dict]:
    """The PDC FMU's parameter set for a study's specification (the design provider ``pdc``).

    Parameters
    ----------
    spec : dict
        The run's values of :data:`PDC_DESIGN_INPUTS` (``omega`` in rad/s, ``design`` the
        objective code, the ratios dimensionless, ``u_max`` in N, ``e_max`` in m) and of the
        controller's nominal model (:data:`biglide.parameters.MODEL_NAMES`, SI) where the run
        sets them: a computed design is for that model.

    Returns
    -------
    tuple
        ``(label, {parameter: value})``: no values when the FMU's embedded design is the one
        asked for (an embedded omega, every other input at its default: the run is the run
        without a provider, bit for bit); else the set of
        ``biglide.pdc_design.design_parameters``.

    Raises
    ------
    Exception
        An infeasible specification (``PdcInfeasibleError``, naming the failed set), or a
        value the design refuses; the sweep makes it the run's row.
    """
    import dataclasses
    import math

    from biglide import pdc_design as pd
    from biglide.parameters import MODEL_NAMES

    omega = float(spec.get("omega", pd.DEFAULT_OMEGA))
    objective = pd.objective_of_code(int(spec.get("design", 0)))
    defaults = {f.name: f.default for f in dataclasses.fields(pd.PdcDesignSpec)}
    # the run's controller model: a computed design is for it (the FMU checks the certificate
    # on its own nominal model); an embedded design is the nominal plant's, as without a study
    plant = {k: float(v) for k, v in spec.items() if k in MODEL_NAMES}
    others = {k: v for k, v in spec.items() if k not in ("omega", "design") and k not in plant}
    embedded = any(math.isclose(omega, w, rel_tol=1e-9) for w in pd.EMBEDDED_OMEGAS)
    label = f"omega={omega:g} {objective}" + "".join(f" {k}={v!r}" for k, v in others.items())
    if embedded and all(defaults.get(k) == v for k, v in others.items()):
        return f"embedded {label}", {}
    design_parameters = getattr(pd, "design_parameters", None)
    if design_parameters is None:
        raise RuntimeError(
            f"{label}: not an embedded design, and this build of biglide has no "
            f"pdc_design.design_parameters (the PDC FMU taking its design as parameters)"
        )
    wanted = pd.PdcDesignSpec(omega=omega, objective=objective, **others)
    if plant:
        label += " plant " + ",".join(f"{k}={v:g}" for k, v in sorted(plant.items()))
    return label, dict(design_parameters(wanted, plant or None))


def register_designs() -> None:
    """Register the robot's design providers with the master's sweep
    (:mod:`cosim.sweep.designs`): ``pdc``, for the PDC controller FMU. Called by ``cosim
    sweep`` (:mod:`cosim.app.sweep`) before it reads a study (not at import: the sweep's
    modules take a third of a second to import, every other command would pay it)."""
    from biglide.parameters import MODEL_NAMES

    from ..sweep.designs import DesignProvider, register

    register(
        DesignProvider(
            name="pdc",
            model="BiglidePdcController",
            inputs=PDC_DESIGN_INPUTS,
            plant=MODEL_NAMES,
            function="cosim.app.robot:pdc_design",
        )
    )


def _packaged(kind: str) -> Path:
    """Where an installed package holds ``kind`` (setup.py copies it there)."""
    return Path(str(resources.files(__package__).joinpath("data", kind)))


def in_checkout() -> bool:
    """True when this package runs from its repository (an editable install, or the source
    tree on the path): the repository's own scenarios/ and studies/ are then the ones read.
    An installed package holds its copies in ``cosim/app/data/``."""
    if _packaged("scenarios").is_dir():
        return False
    return (REPO / "pyproject.toml").is_file() and (REPO / "scenarios").is_dir()


def project_files(kind: str) -> Path:
    """The folder of the shipped ``kind`` (one of :data:`DATA_KINDS`): the package's data in
    an installed package, the repository's folder in a checkout.

    Parameters
    ----------
    kind : str
        ``"scenarios"`` or ``"studies"``.

    Returns
    -------
    Path
        An existing directory.

    Raises
    ------
    ScenarioError
        Neither the package nor a checkout holds it (a package installed without its data).
    """
    from ..scenario import ScenarioError

    if kind not in DATA_KINDS:
        raise ValueError(f"kind={kind!r}: allowed are {', '.join(map(repr, DATA_KINDS))}")
    packaged = _packaged(kind)
    if packaged.is_dir():
        return packaged
    if in_checkout():
        return REPO / kind
    raise ScenarioError(
        f"the package holds no {kind} (looked in {packaged}) and does not run from its "
        f"repository: install it from its wheel or sdist (python -m build), which ship them"
    )


def _source_digest() -> str:
    """A digest of what the default scenario's FMUs are built from (the model, the FMU
    scripts and their builder, the scenarios, the version, the interpreter): a change of any
    gives a new working copy, so an older one is never reused by mistake."""
    import biglide
    import fmus

    from .. import build

    h = hashlib.sha256(f"{config.__version__}\n{sys.implementation.cache_tag}\n".encode())
    h.update(str(getattr(sys, "_base_executable", sys.executable)).encode())
    roots = [Path(biglide.__file__).parent, Path(fmus.__file__).parent]
    roots += [Path(build.__file__).parent, project_files("scenarios")]
    for root in roots:
        for f in sorted(root.rglob("*")):
            if f.is_file() and "__pycache__" not in f.parts and f.suffix != ".pyc":
                h.update(f"\n{root.name}/{f.relative_to(root).as_posix()}\n".encode())
                h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _working_copy() -> Path:
    """An installed package's working folder: a copy of its scenarios in the user's cache
    (``$BIGLIDE_PROJECT_CACHE``, default ``$XDG_CACHE_HOME/biglide-cosim/project``), in a
    folder named by :func:`_source_digest`, where the scenarios' ``../build/fmus`` puts the
    FMUs: the package's own folder is never written. Made once (atomically: runs may start
    at once), and said on stderr."""
    from ..build.buildenv import user_cache_dir

    root = user_cache_dir(CACHE_ENV, "project")
    copy = root / _source_digest()
    if (copy / "scenarios" / DEFAULT_SCENARIO_NAME).is_file():
        return copy
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=root, prefix=".copy-"))
    try:
        shutil.copytree(project_files("scenarios"), tmp / "scenarios")
        try:
            os.rename(tmp, copy)
        except OSError:  # another run made it first (or a stale empty folder: replaced)
            if not (copy / "scenarios" / DEFAULT_SCENARIO_NAME).is_file():
                shutil.rmtree(copy, ignore_errors=True)
                os.rename(tmp, copy)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(
        f"cosim: the package's default scenarios run from {copy / 'scenarios'}; their FMUs "
        f"are built in {copy / 'build'} (cosim init DIR copies the scenarios to edit them)",
        file=sys.stderr,
    )
    return copy


def default_scenario() -> Path:
    """The scenario ``cosim run`` runs without SYSTEM: the repository's
    ``scenarios/paper.toml`` in a checkout, else the working copy's (:func:`_working_copy`).
    Raises ScenarioError (no scenarios shipped)."""
    from ..scenario import ScenarioError

    if in_checkout():
        return REPO / "scenarios" / DEFAULT_SCENARIO_NAME
    try:
        return _working_copy() / "scenarios" / DEFAULT_SCENARIO_NAME
    except OSError as e:  # a cache that cannot be written: said, with the way out
        raise ScenarioError(
            f"cannot make the working copy of the default scenarios in the user's cache: {e}; "
            f"allowed: ${CACHE_ENV} or $XDG_CACHE_HOME naming a writable folder, or "
            f"`cosim init DIR` and `cosim run DIR/scenarios/{DEFAULT_SCENARIO_NAME}`"
        ) from None


def default_build_dir(fmi_version: int = 2) -> Path:
    """Where ``cosim build`` writes the FMUs without ``--output-dir``: where the default
    scenario finds them (``build/fmus``, ``build/fmus3`` for FMI 3.0)."""
    leaf = "fmus3" if fmi_version == 3 else "fmus"
    return default_scenario().parent.parent / "build" / leaf


def add_commands(sub) -> None:
    """Add the robot's own parsed commands (``cosim build``) to the subparsers ``sub``."""
    p = sub.add_parser("build", help="build the project's FMUs")
    p.add_argument(
        "--output-dir",
        default=None,
        metavar="DIR",
        help="default: build/fmus (build/fmus3 for --fmi-version 3) in the repository, or "
        "beside the installed package's working copy of its scenarios",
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
    p = sub.add_parser(
        "init",
        help="copy the shipped scenarios and studies into DIR, to start from",
        description="Copy the package's scenarios/ and studies/ into DIR (created if "
        "missing). Existing files are never overwritten: if any of them exists, nothing is "
        "copied. The copies build their FMUs into DIR/build/fmus when first run.",
    )
    p.add_argument("directory", metavar="DIR", help="where scenarios/ and studies/ go")
    p.set_defaults(handler=cmd_init)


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
    from fmus import BINARIES, BINARY_ENV

    from ..scenario import ScenarioError
    from ..scenario.checks import check_output_dir

    try:
        out = Path(args.output_dir) if args.output_dir else default_build_dir(args.fmi_version)
    except ScenarioError as e:
        raise Fail(EXIT_BAD_INPUT, str(e)) from None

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


def cmd_init(args) -> int:
    """``cosim init DIR``: copy :data:`DATA_KINDS` from :func:`project_files` into ``DIR``,
    refusing (exit 2, nothing written) if any file to be written exists already."""
    from ..scenario import ScenarioError
    from ..scenario.checks import check_output_dir

    out = Path(args.directory)
    try:
        check_output_dir(out, "DIR")
        sources = {kind: project_files(kind) for kind in DATA_KINDS}
    except ScenarioError as e:
        raise Fail(EXIT_BAD_INPUT, str(e)) from None
    copies = [
        (f, out / kind / f.name)
        for kind, src in sources.items()
        for f in sorted(src.iterdir())
        if f.is_file() and f.suffix in (".toml", ".py")
    ]
    existing = [str(dest) for _, dest in copies if dest.exists() or dest.is_symlink()]
    if existing:
        raise Fail(
            EXIT_BAD_INPUT,
            f"DIR {out}: {len(existing)} file(s) to be copied exist already, nothing copied "
            f"(allowed: a directory without them): {', '.join(existing[:5])}"
            + (" ..." if len(existing) > 5 else ""),
        )
    for src, dest in copies:
        dest.parent.mkdir(parents=True, exist_ok=True)
        try:
            with open(dest, "xb") as f:  # "x": a file that appeared meanwhile is not replaced
                f.write(src.read_bytes())
        except FileExistsError:
            raise Fail(
                EXIT_BAD_INPUT, f"DIR {out}: {dest} appeared while copying; not replaced"
            ) from None
    print(
        f"copied {len(copies)} files into {out}: run `cosim run {out / 'scenarios' / DEFAULT_SCENARIO_NAME}` "
        f"or `cosim sweep {out / 'studies' / 'smoke.toml'}` (FMUs built into {out / 'build'})"
    )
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
