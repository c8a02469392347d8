"""Cost of the PDC design (LMIs, incl. cvxpy compilation) and of one controller step.

* :func:`bench_pdc_design`: in a fresh subprocess (so that imports are counted once, as in a
  ``cosim design pdc`` run): import of cvxpy, the premise bounds, the first LMI design (cvxpy
  compilation + Clarabel), a second design at another omega, and the full ``cosim design pdc``
  path (bounds + LMIs). Target: LMI design < 1 s.
* :func:`bench_controller_step`: one communication step of each controller (the output for new
  inputs + the state update), in-process (``compute`` + ``commit`` on plain floats) and through
  the FMU with fmpy (setReal of the inputs, getReal of the outputs, doStep), over the inputs of a
  closed-loop run on the default circle, interleaved blocks, medians.

Register in ``benchmarks/run.py``: ``"pdc_design": "benchmarks.bench_controllers:bench_pdc_design"``,
``"controller_step": "benchmarks.bench_controllers:bench_controller_step"``.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_DESIGN_SCRIPT = r"""
import json, time, warnings
warnings.simplefilter("ignore")
t0 = time.perf_counter()
import cvxpy
t_import = time.perf_counter() - t0
from biglide.pdc_design import PdcDesignSpec, design_pdc
from biglide.ts_model import compute_lambda_bounds
from biglide.parameters import NOMINAL
t0 = time.perf_counter(); b = compute_lambda_bounds(NOMINAL); t_bounds = time.perf_counter() - t0
t0 = time.perf_counter(); d1 = design_pdc(PdcDesignSpec(omega=50.0), bounds=b); t_first = time.perf_counter() - t0
t0 = time.perf_counter(); d2 = design_pdc(PdcDesignSpec(omega=70.0), bounds=b); t_second = time.perf_counter() - t0
print(json.dumps({"import": t_import, "bounds": t_bounds, "first": t_first, "second": t_second,
                  "lmi_first": d1.times["lmi"], "status": d1.status, "solver": d1.solver}))
"""


def bench_pdc_design(quick: bool = False) -> dict:
    runs = 1 if quick else 3
    res = []
    for _ in range(runs):
        p = subprocess.run(
            [sys.executable, "-c", _DESIGN_SCRIPT],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        )
        res.append(json.loads(p.stdout.strip().splitlines()[-1]))
    med = {
        k: statistics.median(r[k] for r in res)
        for k in ("import", "bounds", "first", "second", "lmi_first")
    }
    return {
        "figures": {
            "import cvxpy (fresh process)": (med["import"], "s"),
            "premise bounds (grid 25x25x5 + L-BFGS-B; cached per process)": (med["bounds"], "s"),
            "first LMI design, omega 50 (cvxpy compile + Clarabel)": (med["first"], "s"),
            "second LMI design, omega 70 (new problem: compiled again)": (med["second"], "s"),
            "design from scratch = bounds + first LMI design": (med["bounds"] + med["first"], "s"),
            "solver / status": (f"{res[0]['solver']} / {res[0]['status']}", ""),
        },
        "notes": f"median of {runs} fresh processes; target: LMI design < 1 s (the bounds do not depend on omega "
        f"and are computed once per process and stored in the gains file).",
    }


def _loop_inputs(n):
    """The controller inputs of a CTC closed loop on the default circle (realistic values)."""
    from biglide.control import CtcController
    from biglide.parameters import NOMINAL
    from biglide.plant import AugmentedPlant
    from biglide.trajectory import CircleTrajectory

    tr = CircleTrajectory()
    p0 = tr.evaluate(0.0)
    plant = AugmentedPlant(NOMINAL, p0.x_ref, p0.y_ref)
    c = CtcController(50.0)
    rows = []
    for k in range(n):
        r = tr.evaluate(k * 1e-3)
        args = (
            plant.q1,
            plant.q2,
            plant.dq1,
            plant.dq2,
            r.q1_ref,
            r.q2_ref,
            r.dq1_ref,
            r.dq2_ref,
            r.ddq1_ref,
            r.ddq2_ref,
        )
        out = c.compute(*args)
        rows.append(args + (plant.Gamma1_applied, plant.Gamma2_applied))
        plant.step(1e-3, out.Gamma1, out.Gamma2)
        c.commit(1e-3, out)
    return rows


def bench_controller_step(quick: bool = False) -> dict:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    import fmus
    from biglide.control import CtcController, PdcController
    from biglide.pdc_design import embedded_gains

    n, blocks = (500, 3) if quick else (500, 20)
    rows = _loop_inputs(n)
    g = embedded_gains()
    inproc = {
        "CTC": (lambda: CtcController(50.0), 10),
        "PDC tracking": (lambda: PdcController(g), 12),
        "PDC paper": (lambda: PdcController(g, mode="paper"), 12),
    }
    times = {k: [] for k in list(inproc) + ["CTC FMU (fmpy)", "PDC FMU (fmpy)"]}
    with tempfile.TemporaryDirectory(prefix="bench_ctrl_") as tmp:
        t0 = time.perf_counter()
        paths = {
            p.stem: p
            for p in fmus.build_all(
                Path(tmp) / "fmus", names=["BiglideCtcController", "BiglidePdcController"]
            )
        }
        t_build = time.perf_counter() - t0
        slaves = {}
        for name, nin, label in (
            ("BiglideCtcController", 10, "CTC FMU (fmpy)"),
            ("BiglidePdcController", 12, "PDC FMU (fmpy)"),
        ):
            md = read_model_description(str(paths[name]))
            vr = {v.name: v.valueReference for v in md.modelVariables}
            ins = [v.name for v in md.modelVariables if v.causality == "input"]
            assert len(ins) == nin
            outs = ["Gamma1", "Gamma2"] + (
                ["lambda1_hat", "lambda2_hat", "h1", "h2", "h3", "h4"]
                if name == "BiglidePdcController"
                else []
            )
            s = FMU2Slave(
                guid=md.guid,
                unzipDirectory=extract(str(paths[name]), unzipdir=Path(tmp) / name),
                modelIdentifier=name,
                instanceName="bench",
            )
            s.instantiate(loggingOn=False)
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            s.exitInitializationMode()
            slaves[label] = (s, [vr[i] for i in ins], [vr[o] for o in outs], nin, s.getFMUstate())
        for _ in range(blocks):
            for label, (make, nin) in inproc.items():
                c = make()
                t0 = time.perf_counter()
                for row in rows:
                    c.commit(1e-3, c.compute(*row[:nin]))
                times[label].append((time.perf_counter() - t0) / n)
            for label, (s, vin, vout, nin, st) in slaves.items():
                s.setFMUstate(st)
                set_real, get_real, do_step = s.setReal, s.getReal, s.doStep
                t = 0.0
                t0 = time.perf_counter()
                for row in rows:
                    set_real(vin, list(row[:nin]))
                    get_real(vout)
                    do_step(t, 1e-3)
                    t += 1e-3
                times[label].append((time.perf_counter() - t0) / n)
        for s, *_rest, st in slaves.values():
            s.freeFMUstate(st)
            s.terminate()
            s.freeInstance()
            s.freeLibrary()
    figures = {
        f"one step, {k} (compute + commit)"
        if "FMU" not in k
        else f"one step, {k} (setReal inputs, getReal outputs, doStep)": (
            statistics.median(v) * 1e6,
            "us",
        )
        for k, v in times.items()
    }
    figures["build of the two controller FMUs"] = (t_build, "s")
    return {
        "figures": figures,
        "notes": f"{blocks} interleaved blocks of {n} steps (inputs of a closed-loop run on the default circle), "
        f"medians per step.",
    }


if __name__ == "__main__":
    for f in (bench_pdc_design, bench_controller_step):
        r = f(quick="--quick" in sys.argv)
        print(f.__name__)
        for k, (v, u) in r["figures"].items():
            print(f"  {k}: {v:.4g} {u}" if isinstance(v, float) else f"  {k}: {v} {u}")
