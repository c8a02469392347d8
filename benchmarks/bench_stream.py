"""Streaming results against keeping them: the paper's scenario (PDC) at eps = 0.1 ms, 0.5 s,
5001 rows of 35 variables.

Interleaved blocks: ``master.run`` keeping the rows (then ``results.write_result_csv``, as
``cosim run`` does), and ``master.run`` with a :class:`cosim.observer.stream.CsvSink` (the
rows written as the run goes: the same bytes). Medians over blocks. The overhead is the
streamed run against the kept run's stepping loop alone, and against run + write.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _scenario():
    from cosim import scenario as sc
    from cosim.cli import build_missing

    s = sc.load(ROOT / "scenarios" / "paper.toml")
    build_missing(s)
    sc.validate(s)
    return s


def bench_stream(quick: bool = False) -> dict:
    from cosim import master, results
    from cosim.observer import stream

    blocks = 3 if quick else 9
    s = _scenario()
    kept, kept_write, streamed, parquet = [], [], [], []
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        for _ in range(blocks):
            t0 = time.perf_counter()
            r = master.run(s)
            t1 = time.perf_counter()
            results.write_result_csv(r, d / "kept.csv")
            t2 = time.perf_counter()
            kept.append(t1 - t0)
            kept_write.append(t2 - t0)
            t0 = time.perf_counter()
            r2 = master.run(s, sinks=[stream.CsvSink(d / "results.csv", s.record)])
            streamed.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            master.run(s, sinks=[stream.ParquetSink(d / "results.parquet", s.record)])
            parquet.append(time.perf_counter() - t0)
            assert r.ok and r2.ok
        same = (d / "kept.csv").read_bytes() == (d / "results.csv").read_bytes()
    k, kw, st, pq = (statistics.median(x) for x in (kept, kept_write, streamed, parquet))
    return {
        "figures": {
            "kept: run": (k, "s"),
            "kept: run + write results.csv": (kw, "s"),
            "streamed: run (writing as it goes)": (st, "s"),
            "streamed / kept run": (st / k, "x"),
            "streamed / (kept run + write)": (st / kw, "x"),
            "streamed Parquet / kept run": (pq / k, "x"),
            "same bytes": (str(same), ""),
        },
        "notes": f"{blocks} interleaved blocks, medians; scenarios/paper.toml (0.5 s at 0.1 ms)",
    }
