"""Where the project keeps what it compiles for this machine: ``$<ENV>`` if set, else
``$XDG_CACHE_HOME/biglide-cosim/<leaf>`` (default ``~/.cache/biglide-cosim/<leaf>``)."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["user_cache_dir"]


def user_cache_dir(env: str, leaf: str) -> Path:
    """The cache directory named by the environment variable ``env``, else the user's one."""
    value = os.environ.get(env)
    if value:
        return Path(value)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "biglide-cosim" / leaf
