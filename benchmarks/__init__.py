"""The project's benchmarks (``benchmarks/run.py``)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def built_cosim() -> str:
    """The ``cosim`` command of this interpreter's environment, after ``cosim build`` (the
    FMUs up to date before a whole-process benchmark times anything)."""
    cosim = str(Path(sys.executable).parent / "cosim")
    subprocess.run([cosim, "build"], check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
    return cosim
