"""Several of our FMUs in one interpreter, the first one's folder deleted (as libcosim does).

pythonfmu runs every FMU of a process in one embedded interpreter, so ``biglide`` and
``biglide_fmu_support`` are imported once, from the first FMU's unzipped resources. A host may
delete that folder when it is done with that FMU; the FMUs loaded afterwards must still work:
nothing may be imported or read lazily from the first folder.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

HOST = r"""
import json, shutil, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

def instance(path):
    md = read_model_description(path)
    d = extract(path)
    f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=md.modelName)
    f.instantiate(loggingOn=True)
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    return f, d, {v.name: v.valueReference for v in md.modelVariables}

paths = json.loads(sys.argv[1])
first, rest = paths[0], paths[1:]
f, d, _ = instance(first)
f.doStep(0.0, 1e-3)
f.terminate(); f.freeInstance()
shutil.rmtree(d)                       # the host is done with the first FMU and deletes it
out = {}
for p in rest:
    f, d, vr = instance(p)
    try:
        f.doStep(0.0, 1e-3)       # fmpy raises on any status but fmi2OK
        status = 0
    except Exception as e:
        status = repr(e)
    fault = f.getInteger([vr["fault_code"]])[0]
    out[p] = [status, fault]
    f.terminate(); f.freeInstance()
print(json.dumps(out))
"""


def test_fmus_work_after_the_first_fmus_folder_is_deleted(project_fmus):  # noqa: F811
    order = ["BiglideTrajectory", "BiglidePlant", "BiglidePdcController", "BiglideCtcController"]
    paths = [str(project_fmus[n]) for n in order if n in project_fmus]
    assert len(paths) == 4
    proc = subprocess.run(
        [sys.executable, "-c", HOST, json.dumps(paths)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=Path(__file__).resolve().parents[1] / "tests",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    for p, (status, fault) in result.items():
        assert (status, fault) == (0, 0), (p, status, fault, proc.stderr[-2000:])
