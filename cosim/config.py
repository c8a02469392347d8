"""The environment variables the project reads, in one place: each one's name, meaning and
default (:data:`KNOBS`). The code asks :func:`value` for them, when it needs them (not at
import: a test or a host may set one between two runs).

Each reader refuses a value it does not allow with a message naming the variable and what is
allowed (the CLI checks those of a run before any work); this module only reads.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

__all__ = ["__version__", "VERSION", "Knob", "KNOBS", "value"]

__version__ = "0.1.0"
"""the project's version: the one place it is written (pyproject.toml reads it, the FMU
builds write it into each modelDescription, ``cosim --version`` prints it; CHANGELOG.md)"""
VERSION = __version__
"""the same (the name the code has used)"""


@dataclass(frozen=True)
class Knob:
    """One environment variable the project reads.

    Attributes
    ----------
    name : str
        The variable's name.
    default : str or None
        What :func:`value` returns when the variable is unset (None: no default here; the
        reader says what unset means).
    meaning : str
        What it chooses, the values allowed, and who reads it.
    """

    name: str
    default: str | None
    meaning: str


KNOBS: dict[str, Knob] = {
    k.name: k
    for k in (
        Knob(
            "COSIM_LOOP",
            "c",
            "the fixed-step loop: 'c' (compiled, the default; also when empty) or 'python' "
            "(cosim.algorithm.native.loop_choice)",
        ),
        Knob(
            "COSIM_LOOP_CACHE",
            None,
            "where the compiled C helpers (the loop, the float formatter) are cached; unset: "
            "$XDG_CACHE_HOME/biglide-cosim/loop (cosim.build.buildenv.user_cache_dir)",
        ),
        Knob(
            "COSIM_FLOAT_TEXT",
            "c",
            "how the results' numbers are written: 'c' (compiled formatter) or 'python', the same "
            "text (cosim.observer.float_text.choice)",
        ),
        Knob(
            "COSIM_PLOTS",
            "process",
            "where the plot hooks run: 'process' (a forked process that gets ready during the "
            "run) or 'inline' (cosim.observer.plotting.start)",
        ),
        Knob(
            "COSIM_MAX_RESULT_BYTES",
            None,
            "the bound of a run's rows held in memory, in bytes (> 0); unset or empty: from the "
            "machine's memory (cosim.scenario.checks)",
        ),
        Knob(
            "COSIM_WORKER_START",
            "forkserver",
            "how a local Dask cluster starts its workers: 'forkserver' or 'spawn' "
            "(cosim.sweep.execution)",
        ),
        Knob(
            "COSIM_OMSIMULATOR",
            None,
            "the OMSimulator executable the cross-checks run an exported SSP with; unset or "
            "empty: OMSimulator on the PATH (cosim.ssp.importers.omsimulator_executable)",
        ),
        Knob(
            "CC",
            "cc",
            "the C compiler, looked up on the PATH (gcc if it is not found) "
            "(cosim.build.buildenv.c_compiler)",
        ),
        Knob(
            "XDG_CACHE_HOME",
            None,
            "the user's cache directory; unset or empty: ~/.cache (cosim.build.buildenv)",
        ),
        Knob(
            "BIGLIDE_COMPILE_CACHE",
            None,
            "where the model's Cython-compiled modules are cached; unset: "
            "$XDG_CACHE_HOME/biglide-cosim/compiled (cosim.build.fmucompile.cache_dir)",
        ),
        Knob(
            "BIGLIDE_PROJECT_CACHE",
            None,
            "where an installed package keeps its working copy of the default scenarios and "
            "the FMUs built for them, one folder per content hash of the sources; unset: "
            "$XDG_CACHE_HOME/biglide-cosim/project (cosim.app.robot.default_scenario)",
        ),
        Knob(
            "BIGLIDE_FMU_COMPILE",
            None,
            "whether the FMUs ship the model compiled: 'auto' (when unset or empty), 'on' or "
            "'off' (fmus.build_all, cosim.build.fmucompile.COMPILE_MODES)",
        ),
        Knob(
            "BIGLIDE_FMU_BINARY",
            None,
            "the FMUs' linux64 binary: 'auto' (when unset or empty), 'native' or 'pythonfmu' "
            "(cosim build, fmus.build_all)",
        ),
        Knob(
            "BIGLIDE_FMU_PYTHONS",
            None,
            "the other CPython interpreters (':'-separated paths) the native binary gets a "
            "runtime for, one per minor version; unset: every CPython >= 3.10 found on the PATH "
            "and in pyenv's versions; empty: the building one only "
            "(cosim.build.fmubuild.python_targets)",
        ),
        Knob(
            "PATH",
            "",
            "where the FMU build looks for python3.N interpreters to carry runtimes for "
            "(cosim.build.fmubuild.discovered_pythons)",
        ),
        Knob(
            "PYENV_ROOT",
            None,
            "pyenv's root, whose versions/ the FMU build looks in for interpreters; unset: "
            "~/.pyenv (cosim.build.fmubuild.discovered_pythons)",
        ),
    )
}
"""every environment variable the project reads, by name"""


def value(name: str) -> str | None:
    """The value of the environment variable ``name`` now, or its default if it is unset.

    Parameters
    ----------
    name : str
        One of :data:`KNOBS` (KeyError for another: every variable read is documented here).

    Returns
    -------
    str or None
        ``os.environ[name]`` as it is (an empty string stays empty), else
        ``KNOBS[name].default``.
    """
    return os.environ.get(name, KNOBS[name].default)
