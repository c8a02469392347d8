"""The paper's scenario in our master against OSP libcosim: the same FMUs, the same steps.

``scenarios/paper.toml`` (trajectory, PDC controller, plant; base step 0.1 ms, 0.5 s) is
exported with ``cosim export-ssp`` twice, as written (Gauss-Seidel) and with ``--master
jacobi``; each run is one fresh Python process (``cosim.ssp.importers.run_isolated``), the
importers alternate, repetitions are interleaved and the medians reported:

* ``cosim (jacobi)``: our master, the same algorithm as libcosim's fixed-step one;
* ``cosim (gauss-seidel)``: our master as the paper's scenario is written;
* ``libcosim``: its SSP loader and fixed-step algorithm (Jacobi, a worker thread per FMU),
  one ``simulate_until``, a time-series observer on the same recorded variables.

Wall time = load (unzip, instantiate), initialise, step, record, tear down, as
``RunResult.wall_time_s``; for libcosim also the ``simulate_until`` call alone. The ratio is
ours / libcosim (target <= 1.0). Without scenarios/paper.toml the closed loop of
tests/test_ssp_export.py (trajectory, PDC, plant at 1 ms) stands in, and the notes say so.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def _paper_or_stand_in(tmp: Path):
    from cosim import scenario
    from cosim.scenario.prepare import build_missing

    paper = ROOT / "scenarios" / "paper.toml"
    if paper.exists():
        s = scenario.load(paper)
        build_missing(s)
        scenario.validate(s)
        return s, "scenarios/paper.toml"
    from fmus import build_all
    from tests.test_ssp_export import system

    built = {p.stem: p for p in build_all(ROOT / "build" / "fmus")}
    return system("closed_loop_pdc", tmp, built), "stand-in closed loop (no scenarios/paper.toml)"


def bench_importers(quick: bool = False) -> dict:
    from cosim import scenario
    from cosim.ssp import importers, write as ssp_write

    reps = 1 if quick else 3
    with tempfile.TemporaryDirectory(prefix="bench-importers-") as tmp:
        tmp = Path(tmp)
        s, what = _paper_or_stand_in(tmp)
        if quick:
            scenario.set_times(s, duration=min(0.1, s.stop_time - s.start_time))
        names = list(s.record)
        gs = s.copy()
        scenario.set_algorithm(gs, "gauss-seidel")
        scenario.validate(gs)
        jac = s.copy()
        scenario.set_algorithm(jac, "jacobi")
        scenario.validate(jac)
        ssp_gs = ssp_write.export(gs, tmp / "paper_gs.ssp")
        ssp_jac = ssp_write.export(jac, tmp / "paper_jacobi.ssp")
        runs = {
            "cosim (jacobi)": ("cosim", ssp_jac),
            "cosim (gauss-seidel)": ("cosim", ssp_gs),
            "libcosim": ("libcosim", ssp_jac),
        }
        walls = {k: [] for k in runs}
        steps_only = []
        results = {}
        for _ in range(reps):
            for label, (importer, ssp) in runs.items():
                r = importers.run_isolated(importer, ssp, names)
                walls[label].append(r.wall_time_s)
                if importer == "libcosim":
                    steps_only.append(r.step_time_s)
                results[label] = r
        med = {k: statistics.median(v) for k, v in walls.items()}
        ours, theirs = results["cosim (jacobi)"], results["libcosim"]
        scale = np.maximum(1.0, np.nanmax(np.abs(ours.values), axis=0))
        diff = float(np.nanmax(np.abs(theirs.values - ours.values) / scale))
        n_steps = s.n_steps
    figures = {
        "communication steps": (n_steps, f"of {s.base_step:g} s"),
        "cosim (jacobi) wall time": (med["cosim (jacobi)"], "s"),
        "cosim (gauss-seidel) wall time": (med["cosim (gauss-seidel)"], "s"),
        "libcosim wall time": (med["libcosim"], "s"),
        "libcosim simulate_until only": (statistics.median(steps_only), "s"),
        "ratio cosim (jacobi) / libcosim": (med["cosim (jacobi)"] / med["libcosim"], "1"),
        "ratio cosim (gauss-seidel) / libcosim": (
            med["cosim (gauss-seidel)"] / med["libcosim"],
            "1",
        ),
        "max |libcosim - cosim (jacobi)| / max(1, |value|)": (diff, "1"),
    }
    notes = (
        f"System: {what}, {len(s.fmus)} FMUs, {len(names)} recorded variables, "
        f"{n_steps} steps; medians of {reps} interleaved fresh-process runs per importer. "
        f"Wall time includes unzipping, instantiation, initialisation and teardown "
        f"(libcosim's simulate_until alone is listed too). Target: ratio <= 1.0."
    )
    return {"figures": figures, "notes": notes}


if __name__ == "__main__":
    out = bench_importers(quick="--quick" in sys.argv)
    for label, (value, unit) in out["figures"].items():
        print(
            f"{label:55s} {value:.4g} {unit}"
            if isinstance(value, float)
            else f"{label:55s} {value} {unit}"
        )
    print(out["notes"])
