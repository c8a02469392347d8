"""Iterated algebraic loops against the delay: the paper's scenario (PDC) at eps = 1 ms.

Interleaved blocks (one ``coupling = "delay"`` run, then one ``"iterate"`` run of
``scenarios/paper.toml --eps 1e-3`` through :func:`cosim.run`), medians over blocks;
the stepping loop alone is a run minus a one-step run of the same scenario (same set-up).
Reports the ratio iterate / delay and the loop evaluations per communication point.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EPS = 1e-3


def _scenario(coupling: str, duration: float | None = None):
    from cosim import scenario as sc
    from cosim.scenario.coupling import set_coupling
    from cosim.scenario.prepare import build_missing

    s = sc.load(ROOT / "scenarios" / "paper.toml")
    s = sc.apply_option(s, "eps", EPS)
    if duration is not None:
        sc.set_times(s, None, duration)
    set_coupling(s, coupling)
    build_missing(s)
    sc.validate(s)
    return s


def _run(coupling: str, duration: float | None = None):
    import cosim

    s = _scenario(coupling, duration)
    t0 = time.perf_counter()
    r = cosim.run(s)
    wall = time.perf_counter() - t0
    if not r.ok:
        raise RuntimeError(f"{coupling}: {r.message}")
    return wall, r


def bench_coupling(quick: bool = False) -> dict:
    blocks = 3 if quick else 9
    walls = {"delay": [], "iterate": []}
    loops = {"delay": [], "iterate": []}
    last = {}
    for _ in range(blocks):
        for c in ("delay", "iterate"):
            w, r = _run(c)
            w1, _ = _run(c, duration=EPS)
            walls[c].append(w)
            loops[c].append(w - w1)
            last[c] = r
    med = {c: statistics.median(v) for c, v in walls.items()}
    loop = {c: statistics.median(v) for c, v in loops.items()}
    it = last["iterate"].metrics()["loop_iterations"]
    from biglide.metrics import hook

    d, i = (hook(last[c], None, scenario=last[c].scenario) for c in ("delay", "iterate"))
    return {
        "figures": {
            "delay: whole run": (med["delay"], "s"),
            "iterate: whole run": (med["iterate"], "s"),
            "ratio iterate / delay, whole run": (med["iterate"] / med["delay"], "x"),
            "ratio iterate / delay, stepping loop": (loop["iterate"] / loop["delay"], "x"),
            "loop evaluations per communication point, mean": (it["mean"], ""),
            "loop evaluations per communication point, max": (it["max"], ""),
            "IAE delay / iterate": (f"{d['IAE']:.6e} / {i['IAE']:.6e}", "m*s"),
        },
        "notes": f"{blocks} interleaved blocks, medians; scenarios/paper.toml --eps 1e-3, "
        f"500 communication points",
    }
