"""An FMU state carries the experiment it was taken in (start time, stop time), and a
serialised state whose header is damaged is refused: restored into a fresh instance, a state
used to come back at time 0 with no stop time (a step past the stop time accepted, the right
one refused), and a NaN time in the header passed every later check of the communication
point. FMI 2.0 and FMI 3.0, each instance in a subprocess."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from tests.conftest_fmus import run_isolated
from tests.conftest_native import binary_of
from tests.test_fmi3_fmus import fmi3_fmus  # noqa: F401 (fixture)

CASE = r"""
import json, struct, sys
from fmpy import extract, read_model_description
fmu, version = sys.argv[1], int(sys.argv[2])
md = read_model_description(fmu); d = extract(fmu)
vr = {v.name: v.valueReference for v in md.modelVariables}
out = {}

def make(name):
    if version == 2:
        from fmpy.fmi2 import FMU2Slave
        s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=name)
        s.instantiate()
    else:
        from fmpy.fmi3 import FMU3Slave
        s = FMU3Slave(guid=md.instantiationToken, unzipDirectory=d,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        s.instantiate()
    return s

def init(s, t0, t1):
    if version == 2:
        s.setupExperiment(startTime=t0, stopTime=t1); s.enterInitializationMode()
    else:
        s.enterInitializationMode(startTime=t0, stopTime=t1)
    s.exitInitializationMode()

def ok(f, *a):
    try:
        f(*a); return True
    except Exception:
        return False

a = make("a"); init(a, 0.5, 0.6)
blob = bytes(a.serializeFMUState(a.getFMUState()))
b = make("b")
b.setFMUState(b.deserializeFMUState(blob))
out["step_from_start"] = ok(b.doStep, 0.5, 0.05)
out["step_past_stop"] = ok(b.doStep, 0.55, 0.1)
bad = bytearray(blob); bad[8:16] = struct.pack("<d", float("nan"))
c = make("c")
out["nan_header"] = ok(lambda: c.setFMUState(c.deserializeFMUState(bytes(bad))))
print(json.dumps(out))
"""


def _case(fmu: Path, version: int) -> dict:
    p = run_isolated(
        [sys.executable, "-c", CASE, str(fmu), str(version)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.splitlines()[-1])


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.rule("fmus-state-header")
def test_a_restored_state_keeps_its_experiment_and_a_damaged_header_is_refused(
    project_fmus, fmi3_fmus, version
):  # noqa: F811
    fmu = (project_fmus if version == 2 else fmi3_fmus)["BiglideTrajectory"]
    if binary_of(project_fmus["BiglideTrajectory"]) != "native":
        pytest.skip("the native binary's state header")
    r = _case(fmu, version)
    assert r == {"step_from_start": True, "step_past_stop": False, "nan_header": False}, r
