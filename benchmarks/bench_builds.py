"""FMU builds side by side: the paper's stepping loop with the default FMUs (compiled models),
the same FMUs built with ``compile="off"`` (pure Python), and any other FMU directories in
``$BIGLIDE_BENCH_FMU_DIRS`` (``dir1:dir2``, e.g. FMUs built from an older commit).

Each FMU set runs in its own process: two sets that bundle the same ``biglide`` tree would share
their package in one process (the first one loaded). A process runs ``scenarios/paper.toml
--eps 1e-3`` (0.5 s) and a one-step run 7 times each and reports the median difference (the
stepping loop, as ``bench_cosim``); the processes are alternated ``rounds`` times; medians over
the rounds. Ratios are to the default build.
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_CHILD = r"""
import statistics, sys, time
from benchmarks.bench_cosim import _scenario
import cosim

d, controller = sys.argv[1], sys.argv[2]
run, one = _scenario(controller, 0.5, fmu_dir=d), _scenario(controller, 1e-3, fmu_dir=d)
cosim.run(run)
loops = []
for _ in range(7):
    t0 = time.perf_counter(); r = cosim.run(run); t1 = time.perf_counter(); cosim.run(one)
    t2 = time.perf_counter()
    assert r.ok, r.message
    loops.append((t1 - t0) - (t2 - t1))
print(statistics.median(loops) / 500)
"""


def _per_step(fmu_dir: Path, controller: str) -> float:
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, str(fmu_dir), controller],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=600,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"{fmu_dir}: {proc.stderr[-2000:]}")
    return float(proc.stdout.strip().splitlines()[-1])


def bench_builds(quick: bool = False) -> dict:
    import fmus
    from benchmarks.bench_cosim import _scenario

    rounds = 2 if quick else 4
    tmp = Path(tempfile.mkdtemp(prefix="bench_builds_"))
    try:
        default_dir = _scenario("pdc").fmus["plant"].path.parent  # built if out of date
        fmus.build_all(tmp / "pure", compile="off")
        dirs = {
            "default build (compiled models)": default_dir,
            "compile=off (pure Python)": tmp / "pure",
        }
        extras = filter(None, os.environ.get("BIGLIDE_BENCH_FMU_DIRS", "").split(os.pathsep))
        for k, extra in enumerate(extras, 1):
            # named by position and folder name: a record names no path of the machine
            dirs[f"FMUs {k} of $BIGLIDE_BENCH_FMU_DIRS ({Path(extra).name})"] = Path(extra)
        figures = {}
        for controller in ("pdc", "ctc"):
            times: dict[str, list[float]] = {k: [] for k in dirs}
            for _ in range(rounds):
                for name, d in dirs.items():
                    times[name].append(_per_step(d, controller))
            med = {k: statistics.median(v) for k, v in times.items()}
            base = med["default build (compiled models)"]
            for name, t in med.items():
                L = controller.upper()
                figures[f"{L}: {name}, stepping loop per 1 ms step"] = (t * 1e6, "us")
                figures[f"{L}: {name}, real-time factor"] = (1e-3 / t, "")
                figures[f"{L}: {name} / default build"] = (t / base, "")
        return {
            "figures": figures,
            "notes": f"one process per FMU set, alternated {rounds} times; medians.",
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
