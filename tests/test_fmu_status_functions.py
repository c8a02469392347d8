"""The FMI 2.0 status functions of the project's FMUs (docs/fmus.md): after a step,
``fmi2GetRealStatus(fmi2LastSuccessfulTime)`` is the end of that step,
``fmi2GetBooleanStatus(fmi2Terminated)`` answers false (a Discard means "retry smaller"; a
fault that ends the run is an fmi2Error), and the other status queries return fmi2Discard.
Called through ctypes on the plant's binary, in a subprocess (the FMU's library is loaded)."""

from __future__ import annotations

import json
import sys

import pytest

from tests.conftest_fmus import run_isolated

SCRIPT = r"""
import json, sys
from ctypes import byref, c_char_p, c_double, c_int, c_void_p
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

fmu = sys.argv[1]
md = read_model_description(fmu)
s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu),
              modelIdentifier=md.coSimulation.modelIdentifier, instanceName="plant")
s.instantiate(loggingOn=False)
s.setupExperiment(startTime=0.0)
s.enterInitializationMode()
s.exitInitializationMode()
s.doStep(currentCommunicationPoint=0.0, communicationStepSize=2.5e-3)
c = c_void_p(s.component)
out = {}
for name, kind, value in (("fmi2GetBooleanStatus", 3, c_int(7)),
                          ("fmi2GetRealStatus", 2, c_double(-1.0)),
                          ("fmi2GetStatus", 0, c_int(7)),
                          ("fmi2GetIntegerStatus", 0, c_int(7)),
                          ("fmi2GetStringStatus", 0, c_char_p())):
    f = getattr(s.dll, name)
    f.argtypes = None  # fmpy's declarations would convert differently
    f.restype = c_int
    status = f(c, kind, byref(value))
    out[name] = [status, value.value if not isinstance(value, c_char_p) else None]
print(json.dumps(out))
s.terminate()
s.freeInstance()
"""

OK, DISCARD = 0, 2


@pytest.fixture(scope="module")
def statuses(plant_fmu):
    p = run_isolated(
        [sys.executable, "-c", SCRIPT, str(plant_fmu)], capture_output=True, text=True, timeout=120
    )
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.mark.rule("fmus-status-functions")
def test_terminated_is_false_after_a_step(statuses):
    status, value = statuses["fmi2GetBooleanStatus"]
    assert (status, value) == (OK, 0)


@pytest.mark.rule("fmus-status-functions")
def test_last_successful_time_is_the_end_of_the_last_step(statuses):
    status, value = statuses["fmi2GetRealStatus"]
    assert status == OK and value == pytest.approx(2.5e-3, rel=0, abs=1e-15)


@pytest.mark.rule("fmus-status-functions")
@pytest.mark.parametrize("name", ["fmi2GetStatus", "fmi2GetIntegerStatus", "fmi2GetStringStatus"])
def test_the_other_status_queries_discard(statuses, name):
    assert statuses[name][0] == DISCARD
