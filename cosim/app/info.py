"""What runs, and how fast: ``cosim --version`` (the versions that matter), ``cosim info``
(which accelerations are active, and for each that is not, why and how to get it) and the
``engine`` record of a run's metrics.json.

The project has four accelerations, each with a slower path that gives the same results:

* the C loop (``cosim/algorithm/native_loop.c``), else the Python loop;
* the C number formatter of the results' CSV (``cosim/observer/float_text.c``), else ``repr``;
* the model compiled with Cython inside the FMUs, else the same model as Python source;
* the FMUs' native binary (``fmus/native/``), with one Python runtime per CPython it carries.

None of them falls back without a word: ``cosim info`` says which are active, and every run
records in metrics.json's ``engine`` which ones it ran with.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import platform
import sys
import sysconfig
from pathlib import Path
from typing import Any

from .. import config
from .exit_status import EXIT_BAD_INPUT, EXIT_OK, Fail

__all__ = [
    "FMI_VERSIONS",
    "VersionAction",
    "add_commands",
    "cmd_info",
    "engine_record",
    "fmu_engine",
    "version_text",
]

#: the FMI versions the master runs and ``cosim build`` builds (co-simulation)
FMI_VERSIONS = ("2.0", "3.0")
#: the packages whose versions decide a run's behaviour (``cosim --version``)
_PACKAGES = ("fmpy", "numpy", "pythonfmu", "scipy", "Cython")


def _package_version(name: str) -> str:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def version_text() -> str:
    """The lines ``cosim --version`` prints: the project, Python, the packages, FMI.

    Returns
    -------
    str
        One ``name version`` per line.
    """
    lines = [
        f"biglide-cosim {config.__version__}",
        f"Python {platform.python_version()} ({platform.python_implementation()}, "
        f"{sys.executable})",
    ]
    lines += [f"{name} {_package_version(name)}" for name in _PACKAGES]
    lines.append(f"FMI {' and '.join(FMI_VERSIONS)} co-simulation")
    return "\n".join(lines)


class VersionAction(argparse.Action):
    """``--version``: print :func:`version_text` and exit 0 (computed only when asked: it
    reads the installed packages' metadata)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, **kw):
        kw.setdefault(
            "help",
            "print the versions of the project, Python, fmpy, numpy, pythonfmu and FMI, and exit",
        )
        super().__init__(option_strings, dest=dest, default=default, nargs=0, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        print(version_text())
        parser.exit(0)


# -- the accelerations ------------------------------------------------------------------------


def _c_loop() -> tuple[bool, str]:
    from ..algorithm import native

    try:
        choice = native.loop_choice()
    except ValueError as e:
        return False, f"{e}; unset it to run the C loop"
    if choice == "python":
        return False, f"{native.LOOP_ENV}=python asks for the Python loop; unset it for the C one"
    lib = native.library()
    if lib is None:
        return False, (
            "no C compiler (cc or gcc on the PATH, or $CC) compiled cosim/algorithm/"
            "native_loop.c: install one (e.g. gcc) and run again"
        )
    return True, f"compiled: {lib._name}"


def _c_formatter() -> tuple[bool, str]:
    from ..observer import float_text

    try:
        path = float_text.library_path()
    except ValueError as e:
        return False, f"{e}; unset it for the C formatter"
    if path is None:
        if float_text.choice() == "python":
            return False, f"{float_text.FLOAT_TEXT_ENV}=python asks for repr; unset it"
        return False, (
            "no C compiler (cc or gcc on the PATH, or $CC) compiled cosim/observer/"
            "float_text.c, or the compiled file does not load: install gcc and run again"
        )
    return True, f"compiled: {path}"


def fmu_engine(path: Path) -> dict[str, Any]:
    """What an FMU of this project runs with, from its ``resources/build_info.json``.

    Parameters
    ----------
    path : Path
        An FMU file.

    Returns
    -------
    dict
        ``binary`` ("native", "pythonfmu" or "unknown": not built by this project),
        ``runtimes`` (the CPython tags the native binary carries), ``compiled`` (True: the
        model compiled for this interpreter, which runs it in this process) and ``why`` (when
        not compiled: the reason).
    """
    from ..build import fmucompile
    from ..build.fmubuild import read_build_info

    try:
        info = read_build_info(path) or {}
    except Exception as e:  # noqa: BLE001 - a damaged FMU: said, not raised
        info = {"_error": str(e)}
    if not info.get("binary"):
        return {
            "binary": "unknown",
            "runtimes": [],
            "compiled": False,
            "why": "no build record (not built by cosim build)",
        }
    compiled = info.get("compiled") or {}
    native = info.get("native") or {}
    record: dict[str, Any] = {
        "binary": info["binary"],
        "runtimes": sorted(native.get("runtimes") or {}),
    }
    suffix = fmucompile.extension_suffix()
    if compiled.get("status") != "compiled":
        record.update(
            compiled=False,
            why=f"the model ships as Python source ({compiled.get('status', 'not compiled')}): "
            f"with Cython and a C compiler installed, cosim build --force compiles it",
        )
    elif compiled.get("suffix") != suffix:
        record.update(
            compiled=False,
            why=f"compiled for {compiled.get('suffix')}, this Python "
            f"loads {suffix}: rebuild with this Python (cosim build --force)",
        )
    else:
        record["compiled"] = True
    return record


def engine_record(result, formatter: bool | None = None) -> dict[str, Any]:
    """metrics.json's ``engine``: what the run ran with.

    Parameters
    ----------
    result : RunResult
        The run (its ``engine``: the loop, and why not the C one).
    formatter : bool or None
        Whether the results' CSV was written (None: ask :mod:`cosim.observer.float_text`).

    Returns
    -------
    dict
        ``loop`` ("c" or "python"), ``loop_why`` (when "python"), ``formatter`` ("c" or
        "python"), ``fmus_compiled`` (every FMU ran a compiled model), ``native_binary``
        (every FMU has the native binary), ``fmus`` (each instance's :func:`fmu_engine`).
    """
    from ..observer import float_text

    engine: dict[str, Any] = dict(getattr(result, "engine", None) or {})
    try:
        engine["formatter"] = "c" if float_text.library_path() else "python"
    except ValueError:
        engine["formatter"] = "python"
    s = result.scenario
    fmus = {name: fmu_engine(f.path) for name, f in s.fmus.items()} if s is not None else {}
    engine["fmus_compiled"] = bool(fmus) and all(r["compiled"] for r in fmus.values())
    engine["native_binary"] = bool(fmus) and all(r["binary"] == "native" for r in fmus.values())
    engine["python"] = platform.python_version()
    engine["fmus"] = fmus
    return engine


def _fmu_lines(fmu_dir: Path) -> list[str]:
    from ..build import fmucompile
    from ..build.fmubuild import native_toolchain

    fmus = sorted(fmu_dir.glob("*.fmu")) if fmu_dir.is_dir() else []
    if not fmus:
        can_compile = fmucompile.toolchain() is not None and fmucompile.cython_version() != ""
        return [
            f"  FMUs: none built yet in {fmu_dir} (cosim build, or the first cosim run, "
            f"builds them)",
            "  compiled models: "
            + (
                "will be compiled (Cython and a C compiler found)"
                if can_compile
                else "will NOT be compiled: Cython or a C "
                "compiler (or Python.h) is missing; install them"
            ),
            "  native FMU binary: "
            + (
                "can be built (a C compiler and Python.h found)"
                if native_toolchain()
                else "cannot be built: a C compiler and this Python's headers (Python.h) are needed"
            ),
        ]
    lines = [f"  FMUs in {fmu_dir}:"]
    tag = f"cp{sys.version_info[0]}{sys.version_info[1]}"
    for f in fmus:
        r = fmu_engine(f)
        compiled = "compiled model" if r["compiled"] else f"Python model ({r.get('why')})"
        runtimes = ", ".join(r["runtimes"]) or "none"
        note = (
            ""
            if tag in r["runtimes"] or r["binary"] != "native"
            else (f"; not for this Python ({tag}): set BIGLIDE_FMU_PYTHONS or build with it")
        )
        lines.append(f"    {f.name}: {r['binary']} binary (runtimes: {runtimes}{note}), {compiled}")
    return lines


def cmd_info(args) -> int:
    """``cosim info``: the versions, then each acceleration: active, or why not and how."""
    from ..scenario import ScenarioError
    from . import robot

    print(version_text())
    print("accelerations:")
    for name, (active, detail) in (("C loop", _c_loop()), ("C number formatter", _c_formatter())):
        print(f"  {name}: {'active' if active else 'NOT active'} ({detail})")
    try:
        fmu_dir = Path(args.fmus) if args.fmus else robot.default_build_dir()
    except ScenarioError as e:
        raise Fail(EXIT_BAD_INPUT, str(e)) from None
    for line in _fmu_lines(fmu_dir):
        print(line)
    print(f"  this Python's extension suffix: {sysconfig.get_config_var('EXT_SUFFIX')}")
    return EXIT_OK


def add_commands(sub) -> None:
    """Add ``cosim info`` to the subparsers ``sub``."""
    p = sub.add_parser(
        "info",
        help="which accelerations are active (the C loop, the C formatter, compiled FMU "
        "models, the native FMU binary), and how to get those that are not",
    )
    p.add_argument(
        "--fmus",
        metavar="DIR",
        default=None,
        help="the FMUs to describe (default: where cosim build writes them)",
    )
    p.set_defaults(handler=cmd_info)
