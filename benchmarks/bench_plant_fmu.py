"""Cost of one 1 ms communication step of the plant, and the FMI boundary's overhead.

Four ways of stepping the same model over the same input sequence from the same state, timed
side by side (interleaved blocks, medians over blocks):

* ``in-process``: ``AugmentedPlant.step(1e-3, G1, G2)`` and reading the 16 outputs of docs/interface.md
  as attributes (what a master linking the model package directly would do);
* ``adapter``: the FMU class itself, called in-process (set_real / do_step / get_real of the
  pythonfmu object, no FMI, no ctypes): the adapter's own overhead;
* ``FMU (raw ctypes)``: BiglidePlant.fmu through fmi2SetReal / fmi2DoStep / fmi2GetReal with
  preallocated ctypes arrays (the FMI boundary itself: C glue, GIL, list building);
* ``FMU (fmpy)``: the same through fmpy's ``FMU2Slave.setReal/doStep/getReal`` (what our master
  does; fmpy builds its ctypes arrays on every call).

The overhead ratio is FMU time / in-process time for one step (set inputs, step, read outputs).

Before/after a change of the FMU's binary: ``BIGLIDE_BENCH_BASELINE=old/BiglidePlant.fmu``
adds that FMU through raw ctypes, interleaved with the others, and the ratio of today's raw
step to it (docs/performance.md).
"""

from __future__ import annotations

import math
import os
import statistics
import tempfile
import time
from ctypes import c_double, c_uint
from pathlib import Path

OUTPUTS = (
    "Gamma1_applied",
    "Gamma2_applied",
    "q1",
    "q2",
    "dq1",
    "dq2",
    "qa1",
    "qa2",
    "dqa1",
    "dqa2",
    "x",
    "y",
    "dx",
    "dy",
    "lambda1",
    "lambda2",
)
H = 1e-3


def _inputs(n: int) -> list[tuple[float, float]]:
    return [
        (
            0.497 + 5.0 * math.cos(2 * math.pi * 5.0 * k * H),
            -0.497 + 4.0 * math.cos(2 * math.pi * 4.0 * k * H),
        )
        for k in range(n)
    ]


def _block_inprocess(plant, state0, inputs):
    plant.set_state(state0)
    step, applied = plant.step, plant.applied_forces
    t0 = time.perf_counter()
    for G1, G2 in inputs:
        step(H, G1, G2)
        _ = (
            applied(G1, G2),
            plant.q1,
            plant.q2,
            plant.dq1,
            plant.dq2,
            plant.qa1,
            plant.qa2,
            plant.dqa1,
            plant.dqa2,
            plant.x,
            plant.y,
            plant.dx,
            plant.dy,
            plant.lambda1,
            plant.lambda2,
        )
    return (time.perf_counter() - t0) / len(inputs), plant.get_state()


def _block_adapter(obj, state0, inputs, vr_in, vr_out):
    obj._set_fmu_state(state0)
    set_real, do_step, get_real = obj.set_real, obj.do_step, obj.get_real
    t = 0.0
    t0 = time.perf_counter()
    for G1, G2 in inputs:
        set_real(vr_in, [G1, G2])
        do_step(t, H)
        get_real(vr_out)
        t += H
    return (time.perf_counter() - t0) / len(inputs), obj._model.get_state()


def _block_raw(slave, state0, inputs, vr_in, vr_out):
    slave.setFMUstate(state0)
    comp = slave.component
    set_real, do_step, get_real = slave.fmi2SetReal, slave.fmi2DoStep, slave.fmi2GetReal
    vin = (c_uint * 2)(*vr_in)
    vout = (c_uint * len(vr_out))(*vr_out)
    uin = (c_double * 2)()
    yout = (c_double * len(vr_out))()
    nout = len(vr_out)
    t = 0.0
    t0 = time.perf_counter()
    for G1, G2 in inputs:
        uin[0] = G1
        uin[1] = G2
        set_real(comp, vin, 2, uin)
        do_step(comp, t, H, 1)
        get_real(comp, vout, nout, yout)
        t += H
    return (time.perf_counter() - t0) / len(inputs), list(yout)


def _block_raw3(slave, state0, inputs, vr_in, vr_out):
    """The FMI 3.0 plant through fmi3SetFloat64 / fmi3DoStep / fmi3GetFloat64 (raw ctypes)."""
    from ctypes import byref, c_bool

    slave.setFMUState(state0)
    comp = slave.component
    set_f, do_step, get_f = slave.fmi3SetFloat64, slave.fmi3DoStep, slave.fmi3GetFloat64
    vin = (c_uint * 2)(*vr_in)
    vout = (c_uint * len(vr_out))(*vr_out)
    uin = (c_double * 2)()
    yout = (c_double * len(vr_out))()
    nout = len(vr_out)
    ev, term, early, last = c_bool(), c_bool(), c_bool(), c_double()
    pev, pterm, pearly, plast = byref(ev), byref(term), byref(early), byref(last)
    t = 0.0
    t0 = time.perf_counter()
    for G1, G2 in inputs:
        uin[0] = G1
        uin[1] = G2
        set_f(comp, vin, 2, uin, 2)
        do_step(comp, t, H, True, pev, pterm, pearly, plast)
        get_f(comp, vout, nout, yout, nout)
        t += H
    return (time.perf_counter() - t0) / len(inputs), list(yout)


def _block_fmpy(slave, state0, inputs, vr_in, vr_out):
    slave.setFMUstate(state0)
    set_real, do_step, get_real = slave.setReal, slave.doStep, slave.getReal
    t = 0.0
    t0 = time.perf_counter()
    for G1, G2 in inputs:
        set_real(vr_in, [G1, G2])
        do_step(t, H)
        get_real(vr_out)
        t += H
    return (time.perf_counter() - t0) / len(inputs), get_real(vr_out)


def bench_plant_fmu_step(quick: bool = False) -> dict:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    import fmus
    from biglide.kinematics import workspace_centre
    from biglide.parameters import NOMINAL
    from biglide.plant import AugmentedPlant

    n_steps, blocks = (250, 6) if quick else (250, 60)  # 0.25 s from rest: stays in the workspace
    inputs = _inputs(n_steps)
    with tempfile.TemporaryDirectory(prefix="bench_plant_") as tmp:
        t_build = time.perf_counter()
        (fmu,) = fmus.build_all(Path(tmp) / "fmus", names=["BiglidePlant"])
        t_build = time.perf_counter() - t_build
        md = read_model_description(str(fmu))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        vr_in, vr_out = [vr["Gamma1"], vr["Gamma2"]], [vr[n] for n in OUTPUTS]

        # in-process model
        x0, y0 = workspace_centre(NOMINAL.a)
        plant = AugmentedPlant(NOMINAL, x0, y0)
        s_plant = plant.get_state()
        # the adapter class, in-process
        cls = fmus.load_class("BiglidePlant")
        obj = cls(instance_name="bench_adapter")
        obj.setup_experiment(0.0)
        obj.enter_initialization_mode()
        obj.x0, obj.y0 = x0, y0
        obj.exit_initialization_mode()
        s_obj = obj._get_fmu_state()
        # the FMU
        slave = FMU2Slave(
            guid=md.guid,
            unzipDirectory=extract(str(fmu), unzipdir=Path(tmp) / "x"),
            modelIdentifier="BiglidePlant",
            instanceName="bench",
        )
        slave.instantiate(loggingOn=False)
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.setReal([vr["x0"], vr["y0"]], [x0, y0])  # all four from the workspace centre
        slave.exitInitializationMode()
        s_fmu = slave.getFMUstate()
        baseline = os.environ.get("BIGLIDE_BENCH_BASELINE")
        if baseline:
            bmd = read_model_description(baseline)
            base = FMU2Slave(
                guid=bmd.guid,
                unzipDirectory=extract(baseline, unzipdir=Path(tmp) / "b"),
                modelIdentifier="BiglidePlant",
                instanceName="baseline",
            )
            base.instantiate(loggingOn=False)
            base.setupExperiment(startTime=0.0)
            base.enterInitializationMode()
            base.setReal([vr["x0"], vr["y0"]], [x0, y0])
            base.exitInitializationMode()
            s_base = base.getFMUstate()

        # the FMI 3.0 plant (same adapter and model), if it can be built here
        slave3 = None
        try:
            from fmpy.fmi3 import FMU3Slave

            (fmu3,) = fmus.build_all(Path(tmp) / "fmus3", names=["BiglidePlant"], fmi_version=3)
            md3 = read_model_description(str(fmu3))
            slave3 = FMU3Slave(
                guid=md3.guid,
                unzipDirectory=extract(str(fmu3), unzipdir=Path(tmp) / "x3"),
                modelIdentifier="BiglidePlant",
                instanceName="bench3",
            )
            slave3.instantiate(loggingOn=False)
            slave3.enterInitializationMode(startTime=0.0)
            slave3.setFloat64([vr["x0"], vr["y0"]], [x0, y0])
            slave3.exitInitializationMode()
            s_fmu3 = slave3.getFMUState()
        except Exception as exc:  # noqa: BLE001 - reported, the rest still runs
            slave3, why3 = None, f"{type(exc).__name__}: {exc}"

        times = {"in-process": [], "adapter": [], "raw": [], "fmpy": [], "baseline": [], "raw3": []}
        finals = {}
        for _ in range(blocks):  # interleaved: each block runs all four back to back
            dt, finals["in-process"] = _block_inprocess(plant, s_plant, inputs)
            times["in-process"].append(dt)
            dt, finals["adapter"] = _block_adapter(obj, s_obj, inputs, vr_in, vr_out)
            times["adapter"].append(dt)
            dt, finals["raw"] = _block_raw(slave, s_fmu, inputs, vr_in, vr_out)
            times["raw"].append(dt)
            dt, finals["fmpy"] = _block_fmpy(slave, s_fmu, inputs, vr_in, vr_out)
            times["fmpy"].append(dt)
            if baseline:
                dt, finals["baseline"] = _block_raw(base, s_base, inputs, vr_in, vr_out)
                times["baseline"].append(dt)
            if slave3 is not None:
                dt, finals["raw3"] = _block_raw3(slave3, s_fmu3, inputs, vr_in, vr_out)
                times["raw3"].append(dt)
        slave.freeFMUstate(s_fmu)
        slave.terminate()
        slave.freeInstance()
        slave.freeLibrary()

    # same trajectory everywhere (bit-identical final state)
    same = (
        finals["in-process"] == finals["adapter"]
        and finals["raw"] == finals["fmpy"]
        and finals["raw"][2] == plant.q1
    )
    med = {k: statistics.median(v) * 1e6 for k, v in times.items() if v}
    ratio_pairs = {
        k: statistics.median(a / b for a, b in zip(times[k], times["in-process"]))
        for k in ("adapter", "raw", "fmpy")
    }
    figures = {
        "one 1 ms step, in-process model (step + 16 outputs)": (med["in-process"], "us"),
        "one 1 ms step, FMU class in-process (set_real/do_step/get_real)": (med["adapter"], "us"),
        "one 1 ms step, FMU via raw ctypes (fmi2SetReal/DoStep/GetReal)": (med["raw"], "us"),
        "one 1 ms step, FMU via fmpy FMU2Slave": (med["fmpy"], "us"),
        "overhead ratio adapter / in-process": (ratio_pairs["adapter"], "1"),
        "overhead ratio FMU (raw ctypes) / in-process": (ratio_pairs["raw"], "1"),
        "overhead ratio FMU (fmpy) / in-process": (ratio_pairs["fmpy"], "1"),
        "FMI boundary cost per step (raw - adapter)": (med["raw"] - med["adapter"], "us"),
        "sub-steps per 1 ms step (plant.h_max)": (math.ceil(H / plant.h_max - 1e-9), "1"),
        "build of BiglidePlant.fmu (uncached)": (t_build, "s"),
        "identical trajectories in all four": (same, ""),
    }
    if times["raw3"]:
        figures["one 1 ms step, FMI 3.0 FMU via raw ctypes (fmi3SetFloat64/DoStep/GetFloat64)"] = (
            statistics.median(times["raw3"]) * 1e6,
            "us",
        )
        figures["ratio FMI 3.0 / FMI 2.0 raw step"] = (
            statistics.median(a / b for a, b in zip(times["raw3"], times["raw"])),
            "1",
        )
        figures["FMI 3.0 trajectory identical to FMI 2.0"] = (finals["raw3"] == finals["raw"], "")
    else:
        figures["FMI 3.0 FMU"] = ("not built: " + why3, "")
    if times["baseline"]:
        figures["baseline FMU via raw ctypes ($BIGLIDE_BENCH_BASELINE)"] = (
            statistics.median(times["baseline"]) * 1e6,
            "us",
        )
        figures["ratio raw ctypes step / baseline's"] = (
            statistics.median(a / b for a, b in zip(times["raw"], times["baseline"])),
            "1",
        )
        figures["baseline's trajectory identical"] = (finals["baseline"] == finals["raw"], "")
    return {
        "figures": figures,
        "notes": f"{blocks} interleaved blocks of {n_steps} steps of 1 ms each, medians; "
        f"ratios are medians of the per-block ratios (target <= 1.10).",
    }
