"""Benchmark of whole ``cosim run`` processes: what the plots cost, and the fixed cost.

    .venv/bin/python benchmarks/run.py cli [--quick]

Interleaved rounds (5; 2 with --quick), each one process of:

* ``cosim run --eps 1e-3`` (the paper's scenario, five figures) and the same with
  ``--no-plots``: their ratio is what the plots add to a run; also with ``COSIM_PLOTS=inline``
  (the plots drawn in the run's own process after the run, as before the plotting process);
* ``cosim run --eps 1e-3 --duration 1e-3 --no-plots`` (one step) against
  ``python -c "import numpy"``: the fixed cost of a run in units of a bare numpy import.

Medians of the rounds. The FMUs are built once before (``cosim build``).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _timed(cmd: list[str]) -> float:
    env = None
    if cmd[0] == "COSIM_PLOTS=inline":
        cmd, env = cmd[1:], dict(os.environ, COSIM_PLOTS="inline")
    t0 = time.perf_counter()
    subprocess.run(
        cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT, env=env
    )
    return time.perf_counter() - t0


def bench_cli(quick: bool = False) -> dict:
    from benchmarks import built_cosim

    cosim = built_cosim()
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench-cli-") as tmp:
        cmds = {
            "plots": [cosim, "run", "--eps", "1e-3", "--output-dir", f"{tmp}/p"],
            "inline": [
                "COSIM_PLOTS=inline",
                cosim,
                "run",
                "--eps",
                "1e-3",
                "--output-dir",
                f"{tmp}/i",
            ],
            "no_plots": [cosim, "run", "--eps", "1e-3", "--no-plots", "--output-dir", f"{tmp}/n"],
            "one_step": [
                cosim,
                "run",
                "--eps",
                "1e-3",
                "--duration",
                "1e-3",
                "--no-plots",
                "--output-dir",
                f"{tmp}/o",
            ],
            "numpy": [sys.executable, "-c", "import numpy"],
        }
        times: dict[str, list[float]] = {k: [] for k in cmds}
        for r in range(2 if quick else 5):
            for k in cmds if r % 2 == 0 else reversed(list(cmds)):
                times[k].append(_timed(cmds[k]))
    med = {k: statistics.median(v) for k, v in times.items()}
    figures = {
        "cosim run --eps 1e-3 (5 figures)": (med["plots"], "s"),
        "cosim run --eps 1e-3 --no-plots": (med["no_plots"], "s"),
        "**with plots / --no-plots**": (med["plots"] / med["no_plots"], ""),
        "the same, plots drawn in the run's process (COSIM_PLOTS=inline)": (med["inline"], "s"),
        "with inline plots / --no-plots": (med["inline"] / med["no_plots"], ""),
        "cosim run, one step, --no-plots": (med["one_step"], "s"),
        'python -c "import numpy"': (med["numpy"], "s"),
        "**fixed cost: one-step run / import numpy**": (med["one_step"] / med["numpy"], ""),
    }
    notes = f"load average {load0:.2f} before, {os.getloadavg()[0]:.2f} after"
    return {"figures": figures, "notes": notes}


if __name__ == "__main__":
    import json

    print(json.dumps(bench_cli("--quick" in sys.argv), indent=1))
