"""The fixed costs under the ratios of whole processes, and the best ratios they leave.

    .venv/bin/python benchmarks/run.py floors [--quick]

Three of the speed figures are ratios of whole processes whose simulated work is now short:
``cosim run`` with plots / without (the paper at 1 ms: 500 steps), ``studies/smoke.toml`` on 2
workers / 1 worker (four runs of 0.1 s) and the 2-worker efficiency of twelve 1 s runs. This
benchmark measures, side by side (interleaved rounds, medians), the costs that no change of
ours removes from them, and computes the best ratio each figure could reach if everything else
cost nothing:

* interpreter start (``python -c pass``) and the libraries' imports, each in a new process:
  numpy; matplotlib's Agg canvas and Figure (what the figures need); distributed (the local
  cluster); pandas and pyarrow (the sweep's tables);
* ``cosim run --eps 1e-3`` with and without plots, and the drawing of the five figures from
  that run's results (matplotlib already imported, the better of the two halves drawn by the
  two plotting processes: what the second core adds after the import);
* the smoke study on one worker: the runs' wall times in the worker, the first (which loads
  the FMUs and their Python into the worker) and the others.

The floors, each an optimistic bound (perfect overlap, nothing else costs anything):

* plots / no plots >= (t_mpl + t_draw) / T_no_plots when the import cannot overlap more than
  the run (the import starts at the fork, after the scenario is read: t_fork);
  precisely max(T_no_plots, t_fork + t_mpl) + t_draw, over T_no_plots;
* smoke, 2 / 1 workers >= (t_numpy + first + min(rest)) / (t_numpy + first + sum(rest)): the
  driver imports at least numpy, and some process pays a first run (the FMUs' load) before
  any run ends, with one worker or two; two workers then share the other three runs;
* 12-run efficiency <= (F + 12 r) / (2 (F + 6 r)), r the measured wall time of one 1 s run in
  a warm worker, F the fixed cost: with the sweep's libraries, F = t_distributed + t_pandas
  (the driver imports both before its first table, while the other core is busy); with a
  driver that imported neither (a process pool, tables without pandas), F = t_numpy + first.
"""

from __future__ import annotations

import json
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

IMPORTS = {
    "python": "pass",
    "numpy": "import numpy",
    "matplotlib": "import matplotlib.backends.backend_agg, matplotlib.figure",
    "distributed": "import distributed",
    "pandas": "import pandas, pyarrow.parquet",
}

#: draws the five figures from a run's results.csv, in two halves; prints the seconds of each
_DRAW = r"""
import sys, time, json
sys.path.insert(0, sys.argv[1])
import numpy as np
from biglide import plots
from cosim.observer.results import read_csv
from cosim.scenario import load
plots.preload()
cols = read_csv(sys.argv[2]); t = cols.pop("time")
class R:  # what the hook reads of a result
    names = list(cols); time = t; scenario = None
    def __getitem__(self, k): return cols[k]
sc = load(sys.argv[3]); out = []
for k in (0, 1, 0, 1):  # the first two warm the caches
    t0 = time.perf_counter(); plots.hook(R(), sys.argv[4], scenario=sc, part=(k, 2))
    out.append(time.perf_counter() - t0)
print(json.dumps(out[2:]))
"""


def _timed(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT)
    return time.perf_counter() - t0


def _smoke_runs(cosim: str, out: Path) -> tuple[float, list[float]]:
    """The smoke study on one worker: (first run's wall time, the others')."""
    subprocess.run(
        [
            cosim,
            "sweep",
            "studies/smoke.toml",
            "--workers",
            "1",
            "-q",
            "--no-plots",
            "--output-dir",
            str(out),
        ],
        check=True,
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    rows = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    walls = [r["wall_time_s"] for r in rows]
    return walls[0], walls[1:]


def _one_second_run(cosim: str, out: Path) -> float:
    """Wall time of a warm worker's 1 s run of the paper at 0.1 ms (the 12-run study's)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    study = out.parent / "two.toml"
    study.write_text(
        f'[study]\nscenario = "{(ROOT / "scenarios/paper.toml").as_posix()}"\n'
        'name = "two"\n[base]\n"simulation.duration" = 1.0\n'
        '[grid]\n"options.payload" = [0.0, 0.816]\n'
    )
    subprocess.run(
        [
            cosim,
            "sweep",
            str(study),
            "--workers",
            "1",
            "-q",
            "--no-plots",
            "--output-dir",
            str(out),
        ],
        check=True,
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    rows = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    return rows[-1]["wall_time_s"]


def _measure(cosim: str, tmp: Path, rounds: int) -> dict[str, list]:
    py = sys.executable
    cmds = {k: [py, "-c", v] for k, v in IMPORTS.items()}
    cmds["run_plots"] = [cosim, "run", "--eps", "1e-3", "--output-dir", f"{tmp}/p"]
    cmds["run_no_plots"] = [cosim, "run", "--eps", "1e-3", "--no-plots", "--output-dir", f"{tmp}/n"]
    times: dict[str, list] = {k: [] for k in cmds}
    times.update(draw=[], first=[], rest=[], one_second=[])
    for r in range(rounds):
        for k in cmds if r % 2 == 0 else reversed(list(cmds)):
            times[k].append(_timed(cmds[k]))
        halves = json.loads(
            subprocess.run(
                [
                    py,
                    "-c",
                    _DRAW,
                    str(ROOT),
                    f"{tmp}/n/results.csv",
                    "scenarios/paper.toml",
                    f"{tmp}/d",
                ],
                check=True,
                capture_output=True,
                text=True,
                cwd=ROOT,
            ).stdout
        )
        times["draw"].append(max(halves))
        first, rest = _smoke_runs(cosim, tmp / f"smoke{r}")
        times["first"].append(first)
        times["rest"].append(rest)
        times["one_second"].append(_one_second_run(cosim, tmp / f"one{r}" / "out"))
    return times


def bench_floors(quick: bool = False) -> dict:
    from benchmarks import built_cosim

    cosim = built_cosim()
    load0 = os.getloadavg()[0]
    rounds = 2 if quick else 5
    with tempfile.TemporaryDirectory(prefix="bench-floors-") as tmp:
        tmp = Path(tmp)
        (tmp / "d").mkdir()
        times = _measure(cosim, tmp, rounds)
    m = {k: statistics.median(v) for k, v in times.items() if k != "rest"}
    rest = [statistics.median(x) for x in zip(*times["rest"])]  # the 2nd, 3rd, 4th run
    t_fork = m["python"] + 0.07  # the plotting process is forked once the scenario is read
    plots_floor = (max(m["run_no_plots"], t_fork + m["matplotlib"]) + m["draw"]) / m["run_no_plots"]
    one = m["numpy"] + m["first"]
    smoke_floor = (one + min(rest)) / (one + sum(rest))
    r = m["one_second"]

    def ceiling(f):
        return (f + 12 * r) / (2 * (f + 6 * r))

    figures = {f'`python -c "{IMPORTS[k]}"`': (m[k], "s") for k in IMPORTS}
    figures.update(
        {
            "cosim run --eps 1e-3, with plots / --no-plots": (
                f"{m['run_plots']:.3f} / {m['run_no_plots']:.3f}",
                "s",
            ),
            "plots / no plots, measured": (m["run_plots"] / m["run_no_plots"], ""),
            "drawing half of the five figures, warm (the longer half)": (m["draw"], "s"),
            "**plots / no plots, floor** (target <= 1.5)": (plots_floor, ""),
            "smoke on 1 worker: first run / each other run, in the worker": (
                f"{m['first']:.3f} / " + ", ".join(f"{x:.3f}" for x in rest),
                "s",
            ),
            "**smoke, 2 / 1 workers, floor** (target <= 0.7)": (smoke_floor, ""),
            "one 1 s run at 0.1 ms in a warm worker": (r, "s"),
            "**12 x 1 s, 2-worker efficiency, ceiling with Dask and pandas** (target >= 0.9)": (
                ceiling(m["distributed"] + m["pandas"]),
                "",
            ),
            "12 x 1 s, 2-worker efficiency, ceiling of a driver without them": (ceiling(one), ""),
        }
    )
    notes = (
        f"{rounds} interleaved rounds, medians; load average {load0:.2f} before, "
        f"{os.getloadavg()[0]:.2f} after. Floors and ceilings: see the module's text."
    )
    return {"figures": figures, "notes": notes}


if __name__ == "__main__":
    print(json.dumps(bench_floors("--quick" in sys.argv), indent=1))
