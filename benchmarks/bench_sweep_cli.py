"""Whole ``cosim sweep`` processes on 1 and 2 local workers: what a user waits for, cluster
start, imports and tables included.

    .venv/bin/python benchmarks/run.py sweep_cli [--quick]

Two studies of the paper's system (scenarios/paper.toml, PDC, base step 0.1 ms):

* ``studies/smoke.toml``: 4 runs of 0.1 s; the figure is T(2 workers) / T(1 worker);
* a study of 12 runs of ``DURATION`` seconds each (payloads 0 .. 1.632 kg): the 2-worker
  efficiency T(1) / (2 T(2)). ``DURATION`` = 1 s (the issue's "1 s runs") and 4 s (runs of
  about one second of wall time each: what a 1 s run cost when the figure was set, at the
  stepping loop's real-time factor of 0.9 then).

``cosim sweep STUDY --workers N -q --no-plots --output-dir NEW`` as a subprocess, 1 and 2
workers alternated (3 rounds; 1 with --quick), medians; each with the workers forked from a
preloaded server (``forkserver``, the default) and started as new interpreters
(``COSIM_WORKER_START=spawn``, Dask's default), side by side. Needs an otherwise idle
machine: the 2-worker runs take both cores.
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
if str(ROOT) not in sys.path:  # (run standalone)
    sys.path.insert(0, str(ROOT))
METHODS = ("forkserver", "spawn")

STUDY = """[study]
scenario = "{scenario}"
name = "twelve"
[base]
"simulation.duration" = {duration}
[grid]
"options.payload" = [{payloads}]
"""


def _study(directory: Path, duration: float) -> Path:
    payloads = ", ".join(f"{1.632 * k / 11:.4f}" for k in range(12))
    path = directory / f"twelve_{duration:g}.toml"
    path.write_text(
        STUDY.format(
            scenario=(ROOT / "scenarios" / "paper.toml").as_posix(),
            duration=duration,
            payloads=payloads,
        )
    )
    return path


def _timed(study: Path, workers: int, out: Path, method: str) -> float:
    cosim = str(Path(sys.executable).parent / "cosim")
    t0 = time.perf_counter()
    subprocess.run(
        [
            cosim,
            "sweep",
            str(study),
            "--workers",
            str(workers),
            "-q",
            "--no-plots",
            "--output-dir",
            str(out),
        ],
        check=True,
        cwd=ROOT,
        env=dict(os.environ, COSIM_WORKER_START=method),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    return time.perf_counter() - t0


def bench_sweep_cli(quick: bool = False) -> dict:
    from benchmarks import built_cosim

    built_cosim()  # the FMUs up to date; _timed finds the same command itself
    load0 = os.getloadavg()[0]
    rounds = 1 if quick else 3
    with tempfile.TemporaryDirectory(prefix="bench-sweep-cli-") as tmp:
        tmp = Path(tmp)
        studies = {
            "smoke": ROOT / "studies" / "smoke.toml",
            "12 x 1 s": _study(tmp, 1.0),
            "12 x 4 s": _study(tmp, 4.0),
        }
        times = {(k, w, m): [] for k in studies for w in (1, 2) for m in METHODS}
        n = 0
        for r in range(rounds):
            for k, study in studies.items():
                for w in (1, 2) if r % 2 == 0 else (2, 1):
                    for m in METHODS if r % 2 == 0 else METHODS[::-1]:
                        n += 1
                        times[k, w, m].append(_timed(study, w, tmp / f"o{n}", m))
    med = {key: statistics.median(v) for key, v in times.items()}
    figures = {}
    for m in METHODS:
        for k in studies:
            figures[f"{m}: {k}, 1 worker / 2 workers"] = (
                f"{med[k, 1, m]:.2f} / {med[k, 2, m]:.2f}",
                "s",
            )
    for m in METHODS:
        figures[f"**{m}: smoke, 2 workers / 1 worker**"] = (
            med["smoke", 2, m] / med["smoke", 1, m],
            "",
        )
        for k in ("12 x 1 s", "12 x 4 s"):
            figures[f"**{m}: {k}, 2-worker efficiency T1 / (2 T2)**"] = (
                med[k, 1, m] / (2 * med[k, 2, m]),
                "",
            )
    notes = (
        f"{rounds} rounds, medians; load average {load0:.2f} before, {os.getloadavg()[0]:.2f} after"
    )
    return {"figures": figures, "notes": notes}


if __name__ == "__main__":
    import json

    print(json.dumps(bench_sweep_cli("--quick" in sys.argv), indent=1))
