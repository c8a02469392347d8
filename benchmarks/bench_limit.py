"""The co-simulation against its limit: the same models compiled in one monolithic loop.

Three ways to run the paper's scenario at epsilon_t = 1 ms (PDC and CTC, 0.5 s), timed in
interleaved blocks (medians):

* ``co-simulation``: ``scenarios/paper.toml --eps 1e-3`` through :func:`cosim.run`
  (3 FMUs with their compiled models, Gauss-Seidel, every step recorded); the stepping loop is
  the run minus a one-step run (as ``bench_cosim``).
* ``pure``: :func:`benchmarks.limit_loop.run` on the pure-Python models (``biglide``).
* ``limit``: the same function and the same models compiled by Cython from the same source
  (:mod:`cosim.build.fmucompile`, the modules the FMUs ship compiled, ``fmus.COMPILED_MODULES``,
  plus the loop), in a copy of the package named ``biglide_limit`` (one process holds both).

The three give the same trajectory bit for bit (checked). The calls between the compiled loop
and the compiled models stay Python calls (the models' public methods); what the limit leaves
out is FMI, the adapters and the master.
"""

from __future__ import annotations

import importlib
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EPS = 1e-3
T = 0.5
LIMIT_PACKAGE = "biglide_limit"


def _compiled_copy(tmp: Path) -> str:
    """biglide copied to tmp/biglide_limit, its hot modules and the loop compiled there."""
    import biglide
    import fmus
    from cosim.build.fmucompile import compile_sources, extension_suffix

    pkg = tmp / LIMIT_PACKAGE
    shutil.copytree(
        Path(biglide.__file__).parent, pkg, ignore=shutil.ignore_patterns("__pycache__", "*.so")
    )
    loop = (ROOT / "benchmarks" / "limit_loop.py").read_text()
    (pkg / "limit_loop.py").write_text(
        loop.replace("from biglide import cython_shim", "from . import cython_shim")
    )
    names = [m.split(".", 1)[1] for m in fmus.COMPILED_MODULES if m.startswith("biglide.")] + [
        "limit_loop"
    ]  # the model (not the adapters)
    # the FMUs' Cython declarations too (their C calls between modules)
    declarations = {f"{LIMIT_PACKAGE}.{p.stem}": p.read_bytes() for p in pkg.glob("*.pxd")}
    built = compile_sources(
        {f"{LIMIT_PACKAGE}.{n}": (pkg / f"{n}.py").read_bytes() for n in names}, declarations
    )
    for module, data in built.items():
        (pkg / (module.split(".", 1)[1] + extension_suffix())).write_bytes(data)
    return LIMIT_PACKAGE


def _models(package: str, controller: str, s):
    """(trajectory, controller, plant) of ``package`` with the scenario's parameters."""
    control = importlib.import_module(f"{package}.control")
    parameters = importlib.import_module(f"{package}.parameters")
    plant_mod = importlib.import_module(f"{package}.plant")
    trajectory = importlib.import_module(f"{package}.trajectory")
    design = importlib.import_module(f"{package}.pdc_design")
    NOMINAL = parameters.NOMINAL
    tp, pp, cp = (s.fmus[k].parameters for k in ("trajectory", "plant", "controller"))
    tr = trajectory.CircleTrajectory(
        tp["xc"],
        tp["yc"],
        tp["radius"],
        tp["period"],
        phase0=tp["phase0"],
        direction=tp["direction"],
        profile=tp["profile"],
    )
    plant = plant_mod.AugmentedPlant(
        NOMINAL.with_(delta_m=pp.get("delta_m", 0.0)), pp["x0"], pp["y0"]
    )
    cparams = NOMINAL.with_(m_L1=NOMINAL.m1 - NOMINAL.m_a, m_L2=NOMINAL.m2 - NOMINAL.m_a)
    if controller == "pdc":
        ctrl = control.PdcController(
            design.embedded_gains(float(cp["omega"])),
            cparams,
            mode=("tracking", "paper")[int(cp.get("mode", 0))],
            Gamma_max=cp["Gamma_max"],
        )
    else:
        ctrl = control.CtcController(float(cp["omega"]), cparams, Gamma_max=cp["Gamma_max"])
    return tr, ctrl, plant


def _loop(package: str, loop_module, controller: str, s):
    tr, ctrl, plant = _models(package, controller, s)
    n = int(round((s.stop_time - s.start_time) / s.base_step))
    t0 = time.perf_counter()
    rows = loop_module.run(tr, ctrl, plant, n, s.start_time, s.base_step, controller == "pdc")
    return time.perf_counter() - t0, rows


def bench_limit(quick: bool = False) -> dict:
    import numpy as np

    from benchmarks import limit_loop
    from benchmarks.bench_cosim import _cosim, _scenario

    blocks = 3 if quick else 9
    figures: dict = {}
    tmp = Path(tempfile.mkdtemp(prefix="bench_limit_"))
    try:
        t_build = time.perf_counter()
        package = _compiled_copy(tmp)
        build = time.perf_counter() - t_build
        sys.path.insert(0, str(tmp))
        compiled_loop = importlib.import_module(f"{package}.limit_loop")
        if not compiled_loop.__file__.endswith(".so"):
            raise RuntimeError(f"the compiled loop was not loaded: {compiled_loop.__file__}")
        figures["compiling the limit's modules (Cython + cc; cached after the first time)"] = (
            build,
            "s",
        )
        for controller in ("pdc", "ctc"):
            s = _scenario(controller)
            _cosim(controller)  # warm-up
            co, co1, pure, lim = [], [], [], []
            for _ in range(blocks):
                co.append(_cosim(controller)[0])
                co1.append(_cosim(controller, EPS)[0])
                w, rows_pure = _loop("biglide", limit_loop, controller, s)
                pure.append(w)
                w, rows_lim = _loop(package, compiled_loop, controller, s)
                lim.append(w)
            r = _cosim(controller)[1]
            x_co = np.asarray(r["plant.x"])[1:]
            same = rows_pure == rows_lim
            x_lim = np.array([row[0] for row in rows_lim])
            loop = max(statistics.median(co) - statistics.median(co1), 1e-9)
            p, li = statistics.median(pure), statistics.median(lim)
            n = int(round(T / EPS))
            L = controller.upper()
            figures[f"{L}: co-simulation stepping loop, per 1 ms step"] = (loop / n * 1e6, "us")
            figures[f"{L}: pure-Python models in one loop, per step"] = (p / n * 1e6, "us")
            figures[f"{L}: compiled models in one compiled loop (the limit), per step"] = (
                li / n * 1e6,
                "us",
            )
            figures[f"{L}: real-time factor of the limit"] = (T / li, "")
            figures[f"{L}: co-simulation / limit"] = (loop / li, "")
            figures[f"{L}: pure loop / limit"] = (p / li, "")
            figures[f"{L}: limit rows == pure rows (bit for bit)"] = (float(same), "")
            figures[f"{L}: max |x_cosim - x_limit|"] = (float(np.max(np.abs(x_co - x_lim))), "m")
    finally:
        if str(tmp) in sys.path:
            sys.path.remove(str(tmp))
        shutil.rmtree(tmp, ignore_errors=True)
    return {
        "figures": figures,
        "notes": f"{blocks} interleaved blocks, medians. Target: co-simulation / limit <= 10.",
    }
