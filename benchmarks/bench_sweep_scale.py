"""Benchmark of the sweep driver at scale: what one run costs the client, and the throughput of
short runs through Dask.

    .venv/bin/python benchmarks/run.py sweep_scale [--quick]

Two parts, each measured side by side in one process:

* **Driver costs per run** at growing run counts (100, 1000, 10 000; 100 and 1000 with
  --quick): synthetic finished rows (the shape of a paper run's row: 40 columns) handed to the
  client's sink (:class:`cosim.sweep.execution._Sink`) as Dask would hand them, journal and
  periodic table rewrites included; and one full rewrite of ``sweep.csv`` + ``sweep.parquet``
  at that size. No FMU, no cluster: this is the ceiling of the client alone.
* **Throughput of one-step runs** (the BiglidePlant FMU alone, one 0.1 ms step each) through a
  LocalCluster of 2 workers, 2000 runs (400 with --quick): batched tasks (the default) and one
  run per task (``MAX_BATCH = 1``), alternated, medians of 3 rounds (1 with --quick).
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
stop_time = 1e-4
base_step = 1e-4
[fmus.plant]
path = "{fmu}"
inputs = {{ Gamma1 = 1.0, Gamma2 = -1.0 }}
[record]
variables = ["plant.x"]
"""


def _study(directory: Path, fmu: Path, n: int):
    from cosim.sweep.study import load_study

    (directory / "plant.toml").write_text(SCENARIO.format(fmu=fmu.as_posix()))
    values = ", ".join(f"{0.5 + 1e-4 * k:.6f}" for k in range(n))
    (directory / f"s{n}.toml").write_text(
        f'[study]\nscenario = "plant.toml"\nname = "scale"\n[grid]\n"plant.Gamma1" = [{values}]\n'
    )
    return load_study(directory / f"s{n}.toml")


def _row(k: int) -> dict:
    row = {
        "run_id": f"{k:012x}",
        "index": k,
        "plant.Gamma1": 0.5 + 1e-4 * k,
        "status": "ok",
        "message": "",
        "worker": "tcp://127.0.0.1:40000",
        "host": "h",
        "pid": 1,
        "finished_at": "2026-12-17T00:00:00",
        "isolation": "worker",
        "batch": 64,
        "wall_time_s": 0.003,
        "sim_wall_time_s": 0.002,
    }
    for j in range(27):
        row[f"metric_{j}"] = k * 1e-3 + j
    return row


def _driver_cost(tmp: Path, fmu: Path, n: int) -> dict:
    from cosim.sweep import execution as ex
    from cosim.sweep.journal import prepare_output, write_tables

    study = _study(tmp, fmu, n)
    out = tmp / f"driver{n}"
    prepare_output(study, out, False)
    sink = ex._Sink(study, out, {}, ex._Progress(n, True))
    t0 = time.perf_counter()
    for k in range(n):
        sink.add({"row": _row(k), "signals": None})
    sink.close()
    total = time.perf_counter() - t0
    t1 = time.perf_counter()
    write_tables(study, out, sink.rows)
    rewrite = time.perf_counter() - t1
    t2 = time.perf_counter()
    for k in range(min(n, 1000)):
        sink.journal.append(_row(k))
    sink.journal.close()
    journal = (time.perf_counter() - t2) / min(n, 1000)
    return {"per_run": total / n, "rewrite": rewrite, "journal": journal}


def _throughput(tmp: Path, study, client, batched: bool, tag: str) -> float:
    from cosim import sweep as sw
    from cosim.sweep import execution as ex

    saved = ex.MAX_BATCH
    ex.MAX_BATCH = saved if batched else 1
    try:
        t0 = time.perf_counter()
        summary = sw.sweep(study, tmp / f"thr-{tag}", client=client, plots=False, quiet=True)
        dt = time.perf_counter() - t0
    finally:
        ex.MAX_BATCH = saved
    assert summary["status_counts"] == {"ok": len(study.runs)}, summary["status_counts"]
    return len(study.runs) / dt


def bench_sweep_scale(quick: bool = False) -> dict:
    from distributed import Client, LocalCluster

    from fmus import build_all

    load0 = os.getloadavg()[0]
    tmp = Path(tempfile.mkdtemp(prefix="bench-sweep-scale-"))
    figures: dict = {}
    try:
        fmu = [p for p in build_all(tmp / "fmus", names=["BiglidePlant"])][0]
        _driver_cost(tmp, fmu, 10)  # imports (pandas, pyarrow) and caches, not measured
        for n in (100, 1000) if quick else (100, 1000, 10_000):
            d = _driver_cost(tmp, fmu, n)
            figures[f"driver, {n} runs: client time per run (journal, tables, progress)"] = (
                d["per_run"] * 1e3,
                "ms",
            )
            figures[f"driver, {n} runs: one rewrite of sweep.csv + sweep.parquet"] = (
                d["rewrite"],
                "s",
            )
            if n == 1000:
                figures["driver: one journal append (write + flush; fsync grouped)"] = (
                    d["journal"] * 1e6,
                    "us",
                )
        n = 400 if quick else 2000
        study = _study(tmp, fmu, n)
        rounds = 1 if quick else 3
        thr: dict[str, list[float]] = {"batched": [], "single": []}
        with (
            LocalCluster(
                n_workers=2,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
                scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                silence_logs=logging.ERROR,
            ) as cluster,
            Client(cluster) as client,
        ):
            client.wait_for_workers(2)
            for r in range(rounds):
                order = ("batched", "single") if r % 2 == 0 else ("single", "batched")
                for mode in order:
                    thr[mode].append(
                        _throughput(tmp, study, client, mode == "batched", f"{mode}{r}")
                    )
        b, s = statistics.median(thr["batched"]), statistics.median(thr["single"])
        # labels without the count, so that a quick run's figure is the same figure
        figures["one-step runs timed"] = (n, "runs")
        figures["one-step runs, 2 workers, batched tasks (default)"] = (b, "runs/s")
        figures["one-step runs, 2 workers, one run per task"] = (s, "runs/s")
        figures["batched / one run per task"] = (b / s, "")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    notes = (
        f"load average {load0:.2f} before, {os.getloadavg()[0]:.2f} after; the "
        f"throughput rounds alternate the two modes on one LocalCluster"
    )
    return {"figures": figures, "notes": notes}


if __name__ == "__main__":
    import json

    print(json.dumps(bench_sweep_scale("--quick" in sys.argv), indent=1, default=str))
