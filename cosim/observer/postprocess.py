"""Post-processing hooks (``[postprocess] hooks`` and ``plots``): how they are called and
which metric names are the master's own.

A hook is ``hook(result, output_dir, **options) -> dict | None``; it receives only the
options its signature accepts (``plots``, ``scenario``), so that simple hooks can ignore
them. The dict it returns is merged into the run's metrics, except the keys that the master
reports itself (:data:`RESERVED_METRICS`): a hook cannot overwrite a run's status.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

__all__ = ["RESERVED_METRICS", "accepted_kwargs", "call_hook"]

RESERVED_METRICS = ("status", "stop_time", "wall_time_s", "steps")
"""metrics.json keys that only the master writes"""


def accepted_kwargs(func: Callable, **candidates: Any) -> dict:
    """The ``candidates`` that ``func`` accepts as keyword arguments (all with ``**kwargs``)."""
    try:
        params = inspect.signature(func).parameters
    except (TypeError, ValueError):
        return {}
    if any(p.kind == p.VAR_KEYWORD for p in params.values()):
        return candidates
    return {k: v for k, v in candidates.items() if k in params}


def call_hook(hook: Callable, result, output_dir, **options: Any) -> dict:
    """Call a hook with the options it accepts; its metrics (a dict) without the reserved
    keys, or ``{}``."""
    extra = hook(result, output_dir, **accepted_kwargs(hook, **options))
    if not isinstance(extra, dict):
        return {}
    return {k: v for k, v in extra.items() if k not in RESERVED_METRICS}
