"""Preparing a scenario for a run: load the system, apply the edits a user asks for (presets,
times, algorithm, coupling, ``--set`` assignments), build what is missing, validate; and
everything a run refuses before its first FMU call.

The command line (``cosim run``, ``check``, ``export-ssp``, ``table1``) and the library
(studies, SSP export, scripts) prepare a scenario the same way, through :func:`prepare`, whose
keyword arguments are plain values. The refusals name the command-line options (``--set``,
``-o``, ``--input``) since that is where the edits come from for a user; a script calling
:func:`prepare` reads them as the argument of the same name.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable
from pathlib import Path

from . import Scenario, ScenarioError

__all__ = ["prepare", "finish_prepare", "check", "check_before_writing", "build_missing"]


def prepare(
    system: str | Path,
    *,
    input_file: str | Path | None = None,
    options: Iterable[str] = (),
    controller: str | None = None,
    payload: float | None = None,
    eps: float | None = None,
    preview: str | None = None,
    begin_time: float | None = None,
    duration: float | None = None,
    algorithm: str | None = None,
    record_interval: float | None = None,
    coupling: str | None = None,
    step_control: str | None = None,
    sets: Iterable[str] = (),
    parameter_sets: Iterable[str] = (),
    fmi_version: int = 2,
    allow_hooks: bool = False,
    build: bool = True,
) -> Scenario:
    """Load ``system`` and apply every edit; build what is missing and validate.

    Parameters
    ----------
    system : str or Path
        A scenario (``.toml``), an SSP (``.ssp``/``.ssd``) or one FMU (``.fmu``: run on its
        own, docs/master.md "One FMU on its own").
    input_file : str or Path, optional
        With an FMU as ``system``: its inputs from this CSV file (refused otherwise).
    options : iterable of str
        ``NAME=VALUE`` presets of the scenario's ``[options]`` table (``-o``).
    controller, preview : str, optional
        The ``controller`` and ``preview`` variants (``--controller``, ``--preview``).
    payload : float, optional
        The ``payload`` preset, kg (``--payload``).
    eps : float, optional
        The ``eps`` preset, the feedback loop's communication step, s (``--eps``).
    begin_time, duration : float, optional
        Start time and duration, s (``-b``, ``-d``).
    algorithm : str, optional
        ``"gauss-seidel"`` or ``"jacobi"`` (``--master``).
    record_interval : float, optional
        Record every so many seconds, a multiple of the base step (``--record-interval``).
    coupling, step_control : str, optional
        ``"delay"``/``"iterate"`` and ``"fixed"``/``"adaptive"`` (``--coupling``,
        ``--step-control``).
    sets : iterable of str
        ``INSTANCE.VAR=VALUE`` assignments (``--set``), applied last.
    parameter_sets : iterable of str
        ``[INSTANCE=]FILE.ssv`` parameter files (``--parameters``), relative to the current
        directory: stronger than the scenario's values, weaker than ``sets`` and the presets
        (:mod:`cosim.scenario.parametersets`).
    fmi_version : int
        2, or 3 for the FMI 3.0 builds of the scenario's FMUs (``--fmi-version``).
    allow_hooks : bool
        Run the hooks a data file (an SSP) names (``--allow-hooks``).
    build : bool
        Build the missing FMUs and validate now; if false, call :func:`finish_prepare` later.

    Returns
    -------
    Scenario
        The edited scenario (validated when ``build`` is true).

    Raises
    ------
    ScenarioError
        Anything refused, with a one-line message naming the option and what is allowed.
    """
    from . import allow_data_file_hooks, apply_set, load, use_fmi_version

    # before any file is read: an SSP naming a hook is refused when it is loaded
    allow_data_file_hooks(bool(allow_hooks))
    path = Path(system)
    if path.suffix.lower() == ".fmu":
        from .single import scenario_for_fmu

        s = scenario_for_fmu(path, input_file)  # one FMU on its own (docs/master.md)
    elif input_file is not None:
        raise ScenarioError(
            f"--input {input_file}: allowed only with an FMU as SYSTEM "
            f"(cosim run MODEL.fmu --input FILE.csv)"
        )
    else:
        s = load(path)
    sets = list(sets)
    generic = _named_values(options)
    _check_contradictions(
        {"eps": eps, "payload": payload, "controller": controller, "preview": preview}, generic
    )
    s = _apply_variants(s, controller, preview, generic)
    _apply_run_edits(s, begin_time, duration, algorithm, record_interval, coupling, step_control)
    s = _apply_presets(s, eps, payload, generic)
    _add_parameter_sets(s, parameter_sets)
    _check_set_contradictions({"eps": eps, "payload": payload, **dict(generic)}, sets, s)
    for assignment in sets:
        apply_set(s, assignment)
    use_fmi_version(s, fmi_version)
    return finish_prepare(s) if build else s


def finish_prepare(s: Scenario, build: bool = True) -> Scenario:
    """What :func:`prepare` leaves for later with ``build=False``: build the missing FMUs
    (unless ``build`` is false: ``--no-build``) and validate ``s`` against them.

    Parameters
    ----------
    s : Scenario
        A scenario from :func:`prepare` with ``build=False``.
    build : bool, optional
        Build the missing FMUs first.

    Returns
    -------
    Scenario
        ``s``, validated.
    """
    from . import validate

    if build:
        build_missing(s)
    validate(s)
    return s


def check_before_writing(
    s: Scenario,
    out: Path | None = None,
    real_time: float | None = None,
    plots: bool = True,
    streamed: bool = False,
) -> None:
    """Everything a run refuses before its first FMU call, checked before anything is
    written (ScenarioError): the time grid, the output directory and result size
    (:func:`cosim.scenario.checks.preflight`), the loops, coupling, pacing and stop condition
    (:func:`cosim.algorithm.execution.check_run`), the hooks (they import, and the columns they
    declare they read are recorded: :func:`cosim.algorithm.execution.check_hook_columns`).

    Parameters
    ----------
    s : Scenario
        A prepared scenario.
    out : Path, optional
        The output directory of the run, if it writes one.
    real_time : float, optional
        The real-time factor of a paced run (simulated seconds per wall-clock second).
    plots : bool
        Check the plot hooks too.
    streamed : bool
        The rows are streamed to disk (they need not fit in memory).
    """
    from ..algorithm.execution import check_hook_columns, check_run
    from . import checks, load_hook

    checks.preflight(s, out, streamed)  # a streamed run's rows need not fit in memory
    check_run(s, real_time)
    for h in (*s.postprocess, *(s.plots if plots else ())):
        hook = load_hook(h, s.base_dir)
        check_hook_columns(
            s, h, hook, "postprocess.hooks" if h in s.postprocess else "postprocess.plots"
        )


def check(s: Scenario) -> None:
    """Refuse, before anything is written, what a run of ``s`` refuses before its first step.

    The scenario's time grid, the size of its results, its loops, coupling and stop
    condition, its hooks (:func:`check_before_writing`), then what its
    FMUs refuse when they are instantiated and initialized with its parameters (nothing is
    stepped): what ``cosim check`` checks.

    Parameters
    ----------
    s : Scenario
        A prepared scenario (:func:`prepare`).

    Raises
    ------
    ScenarioError
        The first refusal, in one line.
    """
    from ..algorithm.execution import run
    from ..algorithm.signals import INTERRUPTED

    check_before_writing(s)
    result = run(s, initialize_only=True)
    if not result.initialized and result.status != INTERRUPTED:
        where = f"{result.failed_instance}: " if result.failed_instance else ""
        raise ScenarioError(f"{where}initialization failed: {result.message}")


def build_missing(s: Scenario) -> list[Path]:
    """Call the scenario's [build] hook for FMUs that are missing or out of date.

    With ``[build] output_dir`` the hook runs on every call: a builder that caches by content
    (``fmus:build_all`` does, ~0.2 s when nothing changed) then rebuilds FMUs whose sources
    changed, so a run never uses a stale FMU. Without it the hook runs only for missing FMUs.

    Parameters
    ----------
    s : Scenario
        The scenario (its ``[build]`` hook and FMU paths).

    Returns
    -------
    list of Path
        What the hook says it built (empty if it did not run).
    """
    from . import load_hook, missing_fmus

    missing = missing_fmus(s)
    if not s.build_hook or (not missing and s.build_dir is None):
        return []
    out_dir = s.build_dir or missing[0].parent
    if missing:
        print(
            f"cosim: building the missing FMUs ({', '.join(p.name for p in missing)}) into "
            f"{out_dir} with {s.build_hook}",
            file=sys.stderr,
        )
    hook = load_hook(s.build_hook, s.base_dir)
    try:
        built = hook(out_dir, fmi_version=3) if s.build_fmi_version == 3 else hook(out_dir)
    except Exception as e:  # noqa: BLE001
        raise ScenarioError(
            f"build hook {s.build_hook!r} failed: {type(e).__name__}: {e}"
        ) from None
    return [Path(p) for p in (built or [])]


def _add_parameter_sets(s: Scenario, arguments: Iterable[str]) -> None:
    """Read the ``--parameters [INSTANCE=]FILE`` files into ``s.parameter_sets`` (command-line
    level; checked against the FMUs by :func:`validate`)."""
    from .parametersets import (
        COMMAND_LINE_LEVEL,
        parse_parameters_argument,
        read_parameter_set,
    )

    for text in arguments:
        instance, path = parse_parameters_argument(text)
        if instance is not None and instance not in s.fmus:
            raise ScenarioError(
                f"--parameters {text}: unknown instance {instance!r} (instances: "
                f"{', '.join(s.fmus)}); allowed: FILE.ssv or INSTANCE=FILE.ssv"
            )
        s.parameter_sets.append(
            read_parameter_set(path, "--parameters", instance, COMMAND_LINE_LEVEL)
        )


def _named_values(options: Iterable[str]) -> list[tuple[str, str]]:
    """``["NAME=VALUE", ...]`` (``-o``) as ``[(NAME, VALUE), ...]``; ScenarioError without
    ``=``."""
    generic = []
    for item in options:
        name, sep, value = item.partition("=")
        if not sep:
            raise ScenarioError(f"--option {item!r}: expected NAME=VALUE")
        generic.append((name.strip(), value))
    return generic


def _apply_variants(
    s: Scenario, controller: str | None, preview: str | None, generic: list[tuple[str, str]]
) -> Scenario:
    """The variant options first: the ones that replace the scenario by a file, then the ones
    that edit it (:func:`cosim.scenario.variant_rank`)."""
    from . import apply_option, variant_rank

    variants = [("controller", controller)] if controller is not None else []
    variants += [(n, v) for n, v in generic if n in s.options and s.options[n].variants]
    if preview is not None:
        variants.append(("preview", preview))
    variants.sort(key=lambda nv: variant_rank(s, *nv) or 0)
    for name, value in variants:
        s = apply_option(s, name, value)
    return s


def _apply_run_edits(
    s: Scenario,
    begin_time: float | None,
    duration: float | None,
    algorithm: str | None,
    record_interval: float | None,
    coupling: str | None,
    step_control: str | None,
) -> None:
    """The times [s], the algorithm, the record interval [s] and the coupling, in place."""
    from . import check as check_scenario, set_algorithm, set_times

    set_times(s, begin_time, duration)
    if algorithm:
        set_algorithm(s, algorithm)
    if record_interval is not None:
        s.record_interval = float(record_interval)
        check_scenario(s)
    if coupling or step_control:
        from .coupling import set_coupling

        set_coupling(s, coupling, step_control=step_control)


def _apply_presets(
    s: Scenario, eps: float | None, payload: float | None, generic: list[tuple[str, str]]
) -> Scenario:
    """The presets that are not variants: ``eps`` [s], ``payload`` [kg], then the ``-o``
    ones."""
    from . import apply_option

    if eps is not None:
        s = apply_option(s, "eps", eps)
    if payload is not None:
        s = apply_option(s, "payload", payload)
    for name, value in generic:
        if not (name in s.options and s.options[name].variants):
            s = apply_option(s, name, value)
    return s


def _check_contradictions(own: dict, generic: list[tuple[str, str]]) -> None:
    """Refuse options that contradict each other (``--eps`` with ``-o eps=``, the same
    ``-o NAME`` twice with different values). ``own``: the presets given by their own
    option (``eps``, ``payload``, ``controller``, ``preview``; None when not given)."""
    seen: dict[str, str] = {}
    for name, value in generic:
        if own.get(name) is not None:
            raise ScenarioError(
                f"--{name} {own[name]!r} and -o {name}={value}: the same "
                f"option given twice; allowed: one of them"
            )
        if name in seen and seen[name] != value:
            raise ScenarioError(
                f"-o {name}={seen[name]} and -o {name}={value}: "
                f"contradicting values; allowed: one value"
            )
        seen[name] = value


def _check_set_contradictions(given: dict, sets: list[str], s: Scenario) -> None:
    """Refuse ``--set NAME=...`` given twice with different values, and a ``--set`` of a
    variable that an option given on the command line (``--payload``, ``-o NAME=``) also sets:
    one of them would be dropped without a word. ``given``: the options by name (``eps``,
    ``payload`` and the ``-o`` ones)."""
    by_option = {
        target: name
        for name, value in given.items()
        if value is not None and name in s.options
        for target in s.options[name].set
    }
    seen: dict[str, str] = {}
    for assignment in sets:
        name, _, value = assignment.partition("=")
        name = name.strip()
        if name in seen and seen[name] != value.strip():
            raise ScenarioError(
                f"--set {name}={seen[name]} and --set {name}={value.strip()}: "
                f"contradicting values; allowed: one value"
            )
        seen[name] = value.strip()
        if name in by_option:
            option = by_option[name]
            shown = (
                f"--{option} {given[option]}"
                if option in ("eps", "payload")
                else f"-o {option}={given[option]}"
            )
            raise ScenarioError(
                f"{shown} and --set {assignment}: both set {name}; allowed: one of them"
            )
