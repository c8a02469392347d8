"""Benchmark of ``cosim sweep``: parallel efficiency of a local Dask cluster and the per-run
overhead of Dask (and of the per-run process isolation) against a plain loop.

    .venv/bin/python benchmarks/run.py sweep [--quick]
    .venv/bin/python benchmarks/bench_sweep.py [--quick]       # the same, standalone

The workload: one sweep of N runs of the BiglidePlant FMU alone (constant forces, base step
0.1 ms; N = 16 runs of 2 s, or 8 of 1 s with --quick), identical runs apart from the forces,
so every run costs the same. Medians of 3 interleaved rounds (1 with --quick). Measured, on the same sweep, from the first submission to the
last row written (cluster start-up excluded, reported apart):

* ``loop``: :func:`cosim.sweep.run_in_process` for each run, one after the other, in this
  process (no Dask, no isolation) -- the reference;
* Dask LocalCluster with 1 worker and with 2 workers (``isolation = "subprocess"``, the
  default): parallel efficiency = T(1 worker) / (2 T(2 workers));
* Dask LocalCluster with 1 worker, ``isolation = "worker"`` (in the worker process).

Per-run overhead = (T(dask, 1 worker) - T(loop)) / N.
"""

from __future__ import annotations

import logging
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

SCENARIO = """
[simulation]
stop_time = {duration}
base_step = 1e-4
record_interval = 1e-3
[fmus.plant]
path = "{fmu}"
inputs = {{ Gamma1 = 1.0, Gamma2 = -1.0 }}
[record]
variables = ["plant.x", "plant.y", "plant.q1", "plant.q2"]
"""


def _study(directory: Path, fmu: Path, n: int, duration: float):
    from cosim.sweep.study import load_study

    (directory / "plant.toml").write_text(SCENARIO.format(duration=duration, fmu=fmu.as_posix()))
    forces = ", ".join(f"{0.5 + 0.05 * k:.2f}" for k in range(n))
    (directory / "bench.toml").write_text(
        f'[study]\nscenario = "plant.toml"\nname = "bench"\n[grid]\n"plant.Gamma1" = [{forces}]\n'
    )
    return load_study(directory / "bench.toml")


def _timed_sweep(study, out: Path, workers: int | None, isolation: str | None) -> dict:
    from distributed import Client, LocalCluster

    from cosim import sweep as sw

    t0 = time.perf_counter()
    if workers is None:
        t1 = time.perf_counter()
        summary = sw.sweep(study, out, serial=True, isolation="worker", plots=False, quiet=True)
        return {"startup": 0.0, "run": time.perf_counter() - t1, "summary": summary}
    with (
        LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
            silence_logs=logging.ERROR,
        ) as cluster,
        Client(cluster) as client,
    ):
        client.wait_for_workers(workers)
        startup = time.perf_counter() - t0
        t1 = time.perf_counter()
        summary = sw.sweep(study, out, client=client, isolation=isolation, plots=False, quiet=True)
        run = time.perf_counter() - t1
    return {"startup": startup, "run": run, "summary": summary}


def bench_sweep(quick: bool = False) -> dict:
    from fmus import build_all

    n, duration = (8, 1.0) if quick else (16, 2.0)
    load0 = os.getloadavg()[0]
    tmp = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    try:
        fmu = [p for p in build_all(tmp / "fmus", names=["BiglidePlant"])][0]
        study = _study(tmp, fmu, n, duration)
        reps = 1 if quick else 3
        plan = [
            ("loop", None, None),
            ("dask1", 1, "subprocess"),
            ("dask2", 2, "subprocess"),
            ("dask1_worker", 1, "worker"),
        ]
        runs: dict[str, list] = {name: [] for name, _, _ in plan}
        hw: list[float] = []
        for rep in range(reps):  # interleaved: one of each configuration per round
            for name, workers, iso in plan:
                r = _timed_sweep(study, tmp / f"out-{name}-{rep}", workers, iso)
                counts = r["summary"]["status_counts"]
                assert counts == {"ok": n}, (name, counts)
                r["busy"] = _busy_time(tmp / f"out-{name}-{rep}")
                r["inner"] = _inner_overhead(tmp / f"out-{name}-{rep}")
                runs[name].append(r)
            hw.append(hardware_parallel_efficiency(10_000_000 if quick else 20_000_000))
        res = {
            name: {
                "run": statistics.median(x["run"] for x in rs),
                "startup": statistics.median(x["startup"] for x in rs),
                "busy": statistics.median(x["busy"] for x in rs),
                "inner": statistics.median(x["inner"] for x in rs),
            }
            for name, rs in runs.items()
        }
        sim_wall = _mean_sim_wall(tmp / "out-loop-0")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    t_loop = res["loop"]["run"]
    t1, t2, t1w = res["dask1"]["run"], res["dask2"]["run"], res["dask1_worker"]["run"]
    eff = t1 / (2 * t2)
    figures = {
        "runs in the sweep": (n, ""),
        f"one run (plant FMU, {duration:g} s simulated at 0.1 ms), master wall time": (
            sim_wall,
            "s",
        ),
        "plain loop in one process, whole sweep": (t_loop, "s"),
        "Dask, 1 worker (subprocess isolation), whole sweep": (t1, "s"),
        "Dask, 2 workers (subprocess isolation), whole sweep": (t2, "s"),
        "Dask, 1 worker (in-worker runs), whole sweep": (t1w, "s"),
        "parallel efficiency, 2 workers vs 1: T1 / (2 T2)": (eff, ""),
        "throughput, 1 worker": (n / t1, "runs/s"),
        "throughput, 2 workers": (n / t2, "runs/s"),
        "per-run overhead, Dask + subprocess isolation vs plain loop": (
            (t1 - t_loop) / n * 1e3,
            "ms",
        ),
        "per-run overhead, Dask in-worker vs plain loop": ((t1w - t_loop) / n * 1e3, "ms"),
        "mean run wall time in the worker, 1 worker / 2 workers": (
            f"{res['dask1']['busy'] / n:.3f} / {res['dask2']['busy'] / n:.3f}",
            "s",
        ),
        "machine ceiling: CPU-bound loop alone / two at once (separate processes)": (
            statistics.median(hw),
            "",
        ),
        "parallel efficiency relative to the machine ceiling": (eff / statistics.median(hw), ""),
        "Dask dispatch overhead per run, 1 worker: (T1 - sum of run wall times) / N": (
            (t1 - res["dask1"]["busy"]) / n * 1e3,
            "ms",
        ),
        "Dask dispatch overhead per run, 2 workers: (2 T2 - sum of run wall times) / N": (
            (2 * t2 - res["dask2"]["busy"]) / n * 1e3,
            "ms",
        ),
        "per-run cost around the master, subprocess isolation (fork, FMU load, result)": (
            res["dask1"]["inner"] * 1e3,
            "ms",
        ),
        "per-run cost around the master, in-worker runs (FMU load, result)": (
            res["dask1_worker"]["inner"] * 1e3,
            "ms",
        ),
        "per-run cost around the master, plain loop": (res["loop"]["inner"] * 1e3, "ms"),
        "worker utilisation, 2 workers: sum of run wall times / (2 T2)": (
            res["dask2"]["busy"] / (2 * t2),
            "",
        ),
        "LocalCluster start-up (2 workers)": (res["dask2"]["startup"], "s"),
        "load average (1 min) before / after": (f"{load0:.2f} / {os.getloadavg()[0]:.2f}", ""),
    }
    notes = (
        f"Medians of {reps} interleaved rounds. Efficiency target >= 0.85 (issue 6); it "
        "needs an otherwise idle machine (2 workers on 2 cores: any other load shows "
        "directly; see the load average). The overheads include the journal write "
        "(fsync) and the table rewrite per finished run, on the client side, and the "
        "fork of a warm run process per run (subprocess isolation)."
    )
    return {"figures": figures, "notes": notes}


_SPIN = "import time\nt=time.perf_counter()\nx=0\nfor i in range({n}): x += i*i\nprint(time.perf_counter()-t)"


def hardware_parallel_efficiency(n: int = 20_000_000) -> float:
    """The machine's own ceiling: a CPU-bound Python loop alone, then two copies at once
    (separate processes); returns t_alone / t_together (1.0 = two truly free cores)."""
    import subprocess

    cmd = [sys.executable, "-c", _SPIN.format(n=n)]
    alone = float(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout)
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True) for _ in range(2)]
    together = max(float(p.communicate()[0]) for p in procs)
    return alone / together


def _busy_time(out: Path) -> float:
    """Sum of the runs' wall times as measured in the workers."""
    from cosim import sweep as sw

    return sum(r.get("wall_time_s") or 0.0 for r in sw.read_journal(out / sw.JOURNAL))


def _inner_overhead(out: Path) -> float:
    """Mean over the runs of (run wall time in the worker - the master's own wall time)."""
    from cosim import sweep as sw

    rows = sw.read_journal(out / sw.JOURNAL)
    d = [
        r["wall_time_s"] - r["sim_wall_time_s"]
        for r in rows
        if r.get("sim_wall_time_s") is not None
    ]
    return sum(d) / len(d) if d else float("nan")


def _mean_sim_wall(out: Path) -> float:
    from cosim import sweep as sw

    rows = sw.read_journal(out / sw.JOURNAL)
    vals = [r["sim_wall_time_s"] for r in rows if r.get("sim_wall_time_s") is not None]
    return sum(vals) / len(vals) if vals else float("nan")


if __name__ == "__main__":
    quick = "--quick" in sys.argv
    r = bench_sweep(quick)
    for label, (value, unit) in r["figures"].items():
        shown = f"{value:.3g}" if isinstance(value, float) else str(value)
        print(f"| {label} | {shown} | {unit} |")
    print(r["notes"])
