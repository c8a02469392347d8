"""The paper's co-simulation at epsilon_t = 1 ms: real-time factor and the master's overhead.

Measured in one run, interleaved (a block = one co-simulation run, then one in-process run of
the same models), medians over blocks:

* ``co-simulation``: ``scenarios/paper.toml`` (PDC) or ``paper_ctc.toml`` with ``--eps 1e-3``
  through :func:`cosim.run`, exactly as ``cosim run`` does (3 FMUs, Gauss-Seidel,
  35 (PDC) or 26 (CTC) recorded variables at every step). The wall time of a run includes
  instantiating and initialising the three FMUs; the stepping loop alone is the run minus a
  one-step run of the same scenario (same set-up cost).
* ``in-process``: the same models without FMI, in one Python loop:
  :class:`biglide.trajectory.CircleTrajectory`, :class:`biglide.control.PdcController` /
  :class:`~biglide.control.CtcController` and :class:`biglide.plant.AugmentedPlant`, with the
  co-simulation's data flow (the trajectory at ``t + h``, the plant's outputs and applied force
  at ``t``, the controller's integrator advanced by its doStep before its command is read, the
  command applied over ``[t, t + h]``) and the same values kept per step. Its end-effector
  trajectory is checked against the co-simulation's recorded one (identical: 0.0 m).

Real-time factor = simulated time / wall time (0.5 s of simulated time per run). Overhead =
co-simulation time / in-process time.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EPS = 1e-3
T = 0.5


def _scenario(controller: str, duration: float | None = None, fmu_dir: str | Path | None = None):
    """The paper's scenario at EPS, validated; its FMUs built if out of date, or (``fmu_dir``)
    the ones in that directory, as they are (e.g. built from an older commit)."""
    from cosim import scenario as sc
    from cosim.scenario.prepare import build_missing

    s = sc.load(ROOT / "scenarios" / "paper.toml")
    s = sc.apply_option(s, "controller", controller)
    s = sc.apply_option(s, "eps", EPS)
    if duration is not None:
        sc.set_times(s, None, duration)
    if fmu_dir is None:
        build_missing(s)
    else:
        for f in s.fmus.values():
            f.path = Path(fmu_dir) / f.path.name
    sc.validate(s)
    return s


def _cosim(controller: str, duration: float | None = None):
    import cosim

    s = _scenario(controller, duration)
    t0 = time.perf_counter()
    r = cosim.run(s)
    wall = time.perf_counter() - t0
    if not r.ok:
        raise RuntimeError(f"co-simulation failed: {r.message}")
    return wall, r


def _inprocess(controller: str, s):
    """The same models, one Python loop; returns (wall time, x samples)."""
    from biglide.control import CtcController, PdcController
    from biglide.parameters import NOMINAL
    from biglide.pdc_design import embedded_gains
    from biglide.plant import AugmentedPlant
    from biglide.trajectory import CircleTrajectory

    tp = s.fmus["trajectory"].parameters
    pp = s.fmus["plant"].parameters
    cp = s.fmus["controller"].parameters
    h = s.base_step
    n = int(round((s.stop_time - s.start_time) / h))
    t_start = time.perf_counter()
    tr = CircleTrajectory(
        tp["xc"],
        tp["yc"],
        tp["radius"],
        tp["period"],
        phase0=tp["phase0"],
        direction=tp["direction"],
        profile=tp["profile"],
    )
    plant = AugmentedPlant(NOMINAL.with_(delta_m=pp.get("delta_m", 0.0)), pp["x0"], pp["y0"])
    pdc = controller == "pdc"
    # the controller FMUs build their model as m_L = m_i - m_a from their parameters (rounding
    # included), so does this loop
    cparams = NOMINAL.with_(m_L1=NOMINAL.m1 - NOMINAL.m_a, m_L2=NOMINAL.m2 - NOMINAL.m_a)
    if pdc:
        ctrl = PdcController(
            embedded_gains(float(cp["omega"])),
            cparams,
            mode=("tracking", "paper")[int(cp.get("mode", 0))],
            Gamma_max=cp["Gamma_max"],
        )
    else:
        ctrl = CtcController(float(cp["omega"]), cparams, Gamma_max=cp["Gamma_max"])
    compute, commit, step, evaluate = ctrl.compute, ctrl.commit, plant.step, tr.evaluate
    rows = []
    xs = [plant.x]
    t0 = s.start_time
    for k in range(n):
        t = t0 + k * h
        r = evaluate(t + h)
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
        if pdc:
            args = args + (plant.Gamma1_applied, plant.Gamma2_applied)
        # as the controller FMU under Gauss-Seidel: doStep integrates with the output for the
        # step's inputs, and the command read after it uses the new integrator state
        commit(h, compute(*args))
        out = compute(*args)
        step(h, out.Gamma1, out.Gamma2)
        # keep what the co-simulation records
        rows.append(
            (
                plant.x,
                plant.y,
                plant.dx,
                plant.dy,
                plant.q1,
                plant.q2,
                plant.dq1,
                plant.dq2,
                plant.Gamma1_applied,
                plant.Gamma2_applied,
                plant.lambda1,
                plant.lambda2,
                out,
                r.x_ref,
                r.y_ref,
                r.dx_ref,
                r.dy_ref,
                r.q1_ref,
                r.q2_ref,
            )
        )
        xs.append(plant.x)
    return time.perf_counter() - t_start, xs


def bench_cosim(quick: bool = False) -> dict:
    import numpy as np

    blocks = 3 if quick else 9
    figures = {}
    notes = []
    for controller in ("pdc", "ctc"):
        _cosim(controller)  # warm-up: imports, unzipping, the FMUs' interpreters
        s = _scenario(controller)
        co, co1, ip = [], [], []
        x_co = x_ip = None
        for _ in range(blocks):
            wall, r = _cosim(controller)
            co.append(wall)
            x_co = np.asarray(r["plant.x"])
            wall1, _ = _cosim(controller, EPS)
            co1.append(wall1)
            wall_ip, x_ip = _inprocess(controller, s)
            ip.append(wall_ip)
        c, c1, i = statistics.median(co), statistics.median(co1), statistics.median(ip)
        loop = max(c - c1, 1e-9)
        n = int(round(T / EPS))
        diff = float(np.max(np.abs(x_co - np.asarray(x_ip))))
        L = controller.upper()
        figures[f"{L}: co-simulation run, 0.5 s at eps = 1 ms (wall, incl. set-up)"] = (c, "s")
        figures[f"{L}: set-up (instantiate + initialise 3 FMUs, 1 step)"] = (c1, "s")
        figures[f"{L}: real-time factor, whole run"] = (T / c, "")
        figures[f"{L}: real-time factor, stepping loop"] = (T / loop, "")
        figures[f"{L}: co-simulation, per 1 ms step (loop)"] = (loop / n * 1e6, "us")
        figures[f"{L}: in-process models, per 1 ms step"] = (i / n * 1e6, "us")
        figures[f"{L}: real-time factor, in-process models"] = (T / i, "")
        figures[f"{L}: overhead co-simulation / in-process, whole run"] = (c / i, "")
        figures[f"{L}: overhead co-simulation / in-process, loop"] = (loop / i, "")
        figures[f"{L}: max |x_cosim - x_inprocess|"] = (diff, "m")
        notes.append(f"{L}: {blocks} interleaved blocks, medians.")
    notes.append(
        "Targets: real-time factor >= 20 at eps = 1 ms, overhead <= 1.10. "
        "See docs/performance.md for the reading."
    )
    return {"figures": figures, "notes": " ".join(notes)}
