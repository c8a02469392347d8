"""This machine's build environment, for what the project compiles here: the C compiler, and
the user cache that keeps the results (``$<ENV>`` if set, else
``$XDG_CACHE_HOME/biglide-cosim/<leaf>``, default ``~/.cache/biglide-cosim/<leaf>``)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

__all__ = ["c_compiler", "user_cache_dir"]


def c_compiler() -> str | None:
    """The C compiler: ``$CC`` (default ``cc``) or ``gcc`` on the PATH, or None."""
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


def user_cache_dir(env: str, leaf: str) -> Path:
    """The cache directory named by the environment variable ``env``, else the user's one."""
    value = os.environ.get(env)
    if value:
        return Path(value)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "biglide-cosim" / leaf
