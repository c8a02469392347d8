"""Peak memory of the whole ``cosim run --stream`` command against the run's duration: the
paper's scenario (eps = 0.1 ms, every base step recorded: 10 000 rows of 36 columns per
simulated second) for 2 s and 200 s (``--quick``: 20 s), with ``--no-plots`` and with the
figures.

Each command runs in a fresh interpreter that only waits for it; the figure is that
interpreter's ``RUSAGE_CHILDREN`` ``ru_maxrss``: the largest resident set of any process of the
command (the run, its writer process, its plotting process). The promise (docs/master.md
"Streaming results"): 200 s within 30 MB of 2 s.

Besides the figures it returns, the benchmark writes its table into docs/performance.md,
between the lines ``<!-- stream_memory: begin -->`` and ``<!-- stream_memory: end -->``, with
the command, the date and the durations it ran: the document holds what was measured, never a
figure typed by hand.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "performance.md"
BEGIN, END = "<!-- stream_memory: begin -->", "<!-- stream_memory: end -->"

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


def _record(rows: list[tuple], long: float, command: str) -> None:
    """The table into docs/performance.md between the markers."""
    lines = [
        BEGIN,
        f"Measured {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} by `{command}` "
        f"(written by the benchmark; longest duration run: {long:g} s).",
        "",
        "| command | -d 2: peak RSS | -d " + f"{long:g}" + ": peak RSS | difference | "
        "wall time (2 s / " + f"{long:g} s) |",
        "|---|---:|---:|---:|---:|",
    ]
    for label, (a, wa), (b, wb) in rows:
        lines.append(
            f"| {label} | {a:.1f} MB | {b:.1f} MB | {b - a:+.1f} MB | {wa:.1f} s / {wb:.1f} s |"
        )
    lines.append(END)
    text = DOC.read_text(encoding="utf-8")
    if BEGIN in text and END in text:
        head, _, rest = text.partition(BEGIN)
        _, _, tail = rest.partition(END)
        text = head + "\n".join(lines) + tail
    else:
        text = text.rstrip("\n") + "\n\n" + "\n".join(lines) + "\n"
    DOC.write_text(text, encoding="utf-8")


def bench_stream_memory(quick: bool = False) -> dict:
    """Peak RSS [MB] of ``cosim run --stream`` at 2 s and 200 s (quick: 20 s)."""
    long = 20.0 if quick else 200.0
    rows, figures = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, plots in (
            ("`cosim run --stream --no-plots`", False),
            ("`cosim run --stream` (the figures drawn)", True),
        ):
            a = peak(2.0, plots, Path(tmp) / f"short{plots}")
            b = peak(long, plots, Path(tmp) / f"long{plots}")
            rows.append((label, a, b))
            key = "no plots" if not plots else "with figures"
            figures[f"{key}: peak RSS -d 2"] = (a[0], "MB")
            figures[f"{key}: peak RSS -d {long:g}"] = (b[0], "MB")
            figures[f"{key}: difference"] = (b[0] - a[0], "MB")
    _record(rows, long, "benchmarks/run.py stream_memory" + (" --quick" if quick else ""))
    return {
        "figures": figures,
        "notes": f"promise: -d {long:g} within 30 MB of -d 2 (tested at 20 s: 20 MB); "
        f"table written to {DOC.relative_to(ROOT)}",
    }
