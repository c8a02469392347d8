"""Streaming results against keeping them: the paper's scenario (PDC) at eps = 0.1 ms, 0.5 s,
5001 rows of 35 variables.

Interleaved blocks: ``cosim.run`` keeping the rows (then ``results.write_result_csv``, as
``cosim run`` does), and ``cosim.run`` with a :class:`cosim.observer.stream.CsvSink` (the
rows written as the run goes: the same bytes) and with a
:class:`cosim.observer.stream.ParquetSink`. Medians over blocks. The overhead is the streamed
run against the kept run's stepping loop alone, and against run + write; besides wall times,
the CPU time of the run's own process (``time.process_time``) and of the writer child
processes (``RUSAGE_CHILDREN``), which do not depend on how busy the other core is.
"""

from __future__ import annotations

import resource
import statistics
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _scenario():
    from cosim import scenario as sc
    from cosim.scenario.prepare import build_missing

    s = sc.load(ROOT / "scenarios" / "paper.toml")
    build_missing(s)
    sc.validate(s)
    return s


def _children_cpu() -> float:
    c = resource.getrusage(resource.RUSAGE_CHILDREN)
    return c.ru_utime + c.ru_stime


def _timed(out: list, run):
    """``run()``'s result; appends ``(wall, CPU of this process, CPU of the writer children)``
    to ``out`` (the writers are reaped after the timing: a run's close does not wait for a
    writer's exit once it has reported its file complete)."""
    from cosim.observer import stream

    c0, p0, t0 = _children_cpu(), time.process_time(), time.perf_counter()
    r = run()
    wall, cpu = time.perf_counter() - t0, time.process_time() - p0
    stream._reap(wait=True)
    out.append((wall, cpu, _children_cpu() - c0))
    assert r.ok, r.message
    return r


def bench_stream(quick: bool = False) -> dict:
    import cosim
    from cosim.observer import results, stream

    blocks = 3 if quick else 21
    s = _scenario()
    runs: dict[str, list[tuple[float, float, float]]] = {"kept": [], "csv": [], "parquet": []}
    kept_write = []
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        for _ in range(blocks):
            t0 = time.perf_counter()
            r = _timed(runs["kept"], lambda: cosim.run(s))
            results.write_result_csv(r, d / "kept.csv")
            kept_write.append(time.perf_counter() - t0)
            _timed(
                runs["csv"],
                lambda: cosim.run(s, sinks=[stream.CsvSink(d / "results.csv", s.record)]),
            )
            _timed(
                runs["parquet"],
                lambda: cosim.run(s, sinks=[stream.ParquetSink(d / "results.parquet", s.record)]),
            )
        same = (d / "kept.csv").read_bytes() == (d / "results.csv").read_bytes()

    def med(name: str, k: int) -> float:
        return statistics.median(x[k] for x in runs[name])

    k, kw, st, pq = med("kept", 0), statistics.median(kept_write), med("csv", 0), med("parquet", 0)
    return {
        "figures": {
            "kept: run": (k, "s"),
            "kept: run + write results.csv": (kw, "s"),
            "streamed: run (writing as it goes)": (st, "s"),
            "streamed / kept run": (st / k, "x"),
            "streamed / (kept run + write)": (st / kw, "x"),
            "streamed Parquet / kept run": (pq / k, "x"),
            "CPU of the run's process: streamed CSV / kept": (med("csv", 1) / med("kept", 1), "x"),
            "CPU of the run's process: streamed Parquet / kept": (
                med("parquet", 1) / med("kept", 1),
                "x",
            ),
            "CPU of the CSV writer process": (med("csv", 2), "s"),
            "CPU of the Parquet writer process": (med("parquet", 2), "s"),
            "same bytes": (bool(same), ""),
        },
        "notes": f"{blocks} interleaved blocks, medians; scenarios/paper.toml (0.5 s at 0.1 ms)",
    }
