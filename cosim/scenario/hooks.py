"""The hooks a scenario names (``module:function`` or ``file.py:function``): importing them, and
which a data file may name.

Part of :mod:`cosim.scenario`, which gathers the public names.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Callable
from pathlib import Path

from .model import Scenario, _resolve
from .schema import ScenarioError

#: whether the hooks a data file (an SSP or SSD) names may run: set from the command line's
#: ``--allow-hooks`` (:func:`allow_data_file_hooks`); a scenario TOML's hooks always run
_DATA_FILE_HOOKS = {"allowed": False}


def allow_data_file_hooks(allowed: bool = True) -> None:
    """Let the hooks named by data files (SSP, SSD) run in this process, or not (the default).

    Parameters
    ----------
    allowed
        True for ``--allow-hooks``: every hook an SSP names is imported and run, as a scenario
        TOML's are. False: only the hooks installed packages register
        (:func:`cosim.scenario.datafiles.registered_hooks`)."""
    _DATA_FILE_HOOKS["allowed"] = bool(allowed)


def data_file_hooks_allowed() -> bool:
    """Whether :func:`allow_data_file_hooks` allowed them (passed on to a sweep's workers)."""
    return _DATA_FILE_HOOKS["allowed"]


def hook_fields(s: Scenario) -> list[tuple[str, str]]:
    """``[(field, "module:function"), ...]``: every hook the scenario names."""
    return (
        ([("simulation.stop_condition", s.stop_condition)] if s.stop_condition else [])
        + [("postprocess.hooks", h) for h in s.postprocess]
        + [("postprocess.plots", h) for h in s.plots]
        + ([("build.hook", s.build_hook)] if s.build_hook else [])
    )


def check_data_file_hooks(s: Scenario) -> None:
    """Refuse a scenario read from a data file (an SSP or SSD, which may come from anyone)
    that names a hook neither registered by an installed package nor allowed on the command
    line: importing it would run its code (docs/master.md, "What a data file may do").

    Raises
    ------
    ScenarioError
        Naming the hooks, where they are named and the option that allows them."""
    from .datafiles import ALLOW_HOOKS_OPTION, HOOK_GROUP, registered_hooks

    if _DATA_FILE_HOOKS["allowed"]:
        return
    hooks = hook_fields(s)
    if not hooks:
        return
    registered = registered_hooks()
    foreign = [(f, h) for f, h in hooks if h.replace(" ", "") not in registered]
    if foreign:
        named = ", ".join(f"{h!r} ({f})" for f, h in foreign)
        raise ScenarioError(
            f"{s.source} names the hook(s) {named}: a data file's hook runs code, so it runs "
            f"only with {ALLOW_HOOKS_OPTION} on the command line or if an installed package "
            f"registers it (entry points {HOOK_GROUP}: "
            f"{', '.join(sorted(registered)) or 'none'}); nothing was run"
        )


def load_hook(spec: str, base_dir: Path | None = None) -> Callable:
    """Resolve ``"module:function"`` (or ``"path/to/file.py:function"``, relative to the
    scenario)."""
    mod_name, _, func_name = spec.rpartition(":")
    try:
        if mod_name.endswith(".py"):
            p = _resolve(base_dir or Path.cwd(), mod_name)
            key = f"_cosim_hook_{abs(hash(str(p.resolve())))}"
            module = sys.modules.get(key)
            if module is None:
                loader_spec = importlib.util.spec_from_file_location(key, p)
                if loader_spec is None or loader_spec.loader is None:
                    raise ImportError(f"cannot load {p}")
                module = importlib.util.module_from_spec(loader_spec)
                sys.modules[key] = module
                loader_spec.loader.exec_module(module)
        else:
            module = importlib.import_module(mod_name)
    except Exception as e:  # noqa: BLE001 - reported to the user
        raise ScenarioError(f"hook {spec!r}: cannot import {mod_name!r}: {e}") from None
    func = getattr(module, func_name, None)
    if not callable(func):
        raise ScenarioError(f"hook {spec!r}: module {mod_name!r} has no function {func_name!r}")
    return func
