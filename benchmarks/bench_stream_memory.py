"""Peak memory of the whole ``cosim run --stream`` command against the run's duration: the
paper's scenario (eps = 0.1 ms, every base step recorded: 10 000 rows of 36 columns per
simulated second) for 2 s and 200 s (``--quick``: 20 s), with ``--no-plots`` and with the
figures.

Each command runs in a fresh interpreter that only waits for it; the figure is that
interpreter's ``RUSAGE_CHILDREN`` ``ru_maxrss``: the largest resident set of any process of the
command (the run, its writer process, its plotting process). The promise (docs/master.md
"Streaming results"): 200 s within 30 MB of 2 s.

Its figures go into the benchmark's record (``benchmarks/run.py stream_memory --record``) and
from there into docs/performance.md (``benchmarks/report.py``): never a figure typed by hand.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

MEASURE = r"""
import resource, subprocess, sys, time
t0 = time.perf_counter()
p = subprocess.run(sys.argv[1:], stdin=subprocess.DEVNULL, capture_output=True, text=True)
if p.returncode != 0:
    sys.stderr.write(p.stderr)
    sys.exit(p.returncode)
print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, time.perf_counter() - t0)
"""


def peak(duration: float, plots: bool, out: Path) -> tuple[float, float]:
    """``(peak resident set [MB], wall time [s])`` of ``cosim run scenarios/paper.toml
    --stream -d DURATION`` (``--no-plots`` unless ``plots``)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.run(
        [
            sys.executable,
            "-c",
            MEASURE,
            sys.executable,
            "-m",
            "cosim",
            "run",
            str(ROOT / "scenarios" / "paper.toml"),
            "--stream",
            "-d",
            f"{duration:g}",
            "-q",
            *([] if plots else ["--no-plots"]),
            "--output-dir",
            str(out),
        ],
        env=env,
        capture_output=True,
        text=True,
    )
    if p.returncode != 0:
        raise RuntimeError(f"cosim run -d {duration:g} failed: {p.stderr[-2000:]}")
    kb, wall = p.stdout.split()[-2:]
    return int(kb) / 1024.0, float(wall)


def bench_stream_memory(quick: bool = False) -> dict:
    """Peak RSS [MB] of ``cosim run --stream`` at 2 s and 200 s (quick: 20 s)."""
    long = 20.0 if quick else 200.0
    figures: dict = {"long run's duration": (long, "s")}
    with tempfile.TemporaryDirectory() as tmp:
        for plots in (False, True):
            a = peak(2.0, plots, Path(tmp) / f"short{plots}")
            b = peak(long, plots, Path(tmp) / f"long{plots}")
            # labels without the duration, so that a quick run's figure is the same figure
            key = "no plots" if not plots else "with figures"
            figures[f"{key}: peak RSS, 2 s run"] = (a[0], "MB")
            figures[f"{key}: peak RSS, long run"] = (b[0], "MB")
            figures[f"{key}: difference"] = (b[0] - a[0], "MB")
            figures[f"{key}: wall time, 2 s run / long run"] = (f"{a[1]:.1f} / {b[1]:.1f}", "s")
    return {
        "figures": figures,
        "notes": f"promise: -d {long:g} within 30 MB of -d 2 (tested at 20 s: 20 MB)",
    }
