"""Instantiate/free an FMU N times in this process; print a JSON report of the RSS (psutil).

    python tests/fault_cases/instantiate_cycles.py BiglidePlant.fmu [N]

Each cycle: instantiate, initialise, 5 steps of 1 ms, save/restore the FMU state, terminate,
free. The library stays loaded (one FMU2Slave), as in a master that re-creates instances.
"""

from __future__ import annotations

import gc
import json
import sys
from pathlib import Path

import psutil

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from tests.conftest_fmus import extracted  # noqa: E402


def main(argv):
    fmu = Path(argv[1])
    n = int(argv[2]) if len(argv) > 2 else 200
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=extracted(fmu),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="cycle",
    )
    proc = psutil.Process()
    rss = []
    for i in range(n):
        slave.instantiate(loggingOn=False)
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        slave.setReal([vr["Gamma1"], vr["Gamma2"]], [2.0, -2.0])
        t = 0.0
        for _ in range(5):
            slave.doStep(t, 1e-3)
            t += 1e-3
        st = slave.getFMUstate()
        slave.setFMUstate(st)
        slave.freeFMUstate(st)
        slave.terminate()
        slave.freeInstance()
        if i % 10 == 9:
            gc.collect()
            rss.append(proc.memory_info().rss)
    slave.freeLibrary()
    warm = rss[min(1, len(rss) - 1)]  # after the first 20 cycles (imports, caches)
    report = {
        "cycles": n,
        "rss_first_mb": rss[0] / 2**20,
        "rss_last_mb": rss[-1] / 2**20,
        "growth_after_warmup_mb": (rss[-1] - warm) / 2**20,
        "growth_per_cycle_kb": (rss[-1] - warm) / 1024 / max(1, n - 20),
        "sys_path_entries": len(sys.path),
    }
    print(json.dumps(report), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
