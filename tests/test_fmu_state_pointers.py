"""The native FMU binaries (fmus/native) refuse what the standard forbids before they use it:
an FMU-state pointer they did not hand out (another instance's, a freed one, a forged block
that looks like a state, an address made up) is looked up in the instance's own list, never
dereferenced, and refused with fmi2Error / fmi3Error and a message; so is NULL where the
standard requires a pointer (a status's value, the state pointer of fmi2FreeFMUstate, the
outputs of fmi3DoStep). Each case runs in its own process through ctypes: a crash is a
failure of the case, not of the test session."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

FMI2 = r"""
import json, sys
sys.path.insert(0, {root!r})
from ctypes import byref, c_double, c_int, c_size_t, c_uint, c_void_p, cast
from pathlib import Path
from tests.conftest_fmus import FmuRun

a, b = FmuRun(Path({fmu!r}), "a"), FmuRun(Path({fmu!r}), "b")
d = a.fmu.dll
for r in (a, b):
    c = r.fmu.component
    assert d.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) == 0
    assert d.fmi2EnterInitializationMode(c) == 0 and d.fmi2ExitInitializationMode(c) == 0
ca, cb = a.fmu.component, b.fmu.component
state = c_void_p()
assert d.fmi2GetFMUstate(ca, byref(state)) == 0
case = {case!r}
if case == "own_state":
    statuses = [d.fmi2SetFMUstate(ca, state), d.fmi2FreeFMUstate(ca, byref(state))]
elif case == "another_instances_state":
    statuses = [d.fmi2SetFMUstate(cb, state)]
elif case == "forged_state":  # a block that starts as the binary's states do
    block = (c_uint * 64)(0x42475354)
    statuses = [d.fmi2SetFMUstate(ca, cast(block, c_void_p))]
elif case == "made_up_address":
    statuses = [d.fmi2SetFMUstate(ca, c_void_p(0x10))]
elif case == "freed_state":
    old = c_void_p(state.value)
    assert d.fmi2FreeFMUstate(ca, byref(state)) == 0 and state.value is None
    statuses = [d.fmi2SerializedFMUstateSize(ca, old, byref(c_size_t()))]
elif case == "freed_twice":
    old = c_void_p(state.value)
    assert d.fmi2FreeFMUstate(ca, byref(state)) == 0
    statuses = [d.fmi2FreeFMUstate(ca, byref(old))]
elif case == "null_state":
    statuses = [d.fmi2SetFMUstate(ca, None)]
elif case == "null_free_pointer":
    statuses = [d.fmi2FreeFMUstate(ca, None)]
elif case == "null_free_state":  # *FMUstate NULL: the standard says ignore the call
    statuses = [d.fmi2FreeFMUstate(ca, byref(c_void_p()))]
elif case == "null_real_status":
    statuses = [d.fmi2GetRealStatus(ca, 2, None)]
elif case == "null_boolean_status":
    statuses = [d.fmi2GetBooleanStatus(ca, 3, None)]
elif case == "null_status":
    statuses = [d.fmi2GetStatus(ca, 0, None)]
a.free(); b.free()
print(json.dumps({{"statuses": statuses, "log": a.log + b.log}}))
"""

#: case -> (statuses, what the last error message says)
CASES2 = {
    "own_state": ([0, 0], None),
    "another_instances_state": ([3], "fmi2SetFMUstate: not a state this instance handed out"),
    "forged_state": ([3], "fmi2SetFMUstate: not a state this instance handed out"),
    "made_up_address": ([3], "fmi2SetFMUstate: not a state this instance handed out"),
    "freed_state": ([3], "fmi2SerializedFMUstateSize: not a state this instance handed out"),
    "freed_twice": ([3], "fmi2FreeFMUstate: not a state this instance handed out"),
    "null_state": ([3], "fmi2SetFMUstate: not a state this instance handed out"),
    "null_free_pointer": ([3], "fmi2FreeFMUstate: NULL FMU state pointer"),
    "null_free_state": ([0], None),
    "null_real_status": ([3], "fmi2GetRealStatus: NULL value pointer"),
    "null_boolean_status": ([3], "fmi2GetBooleanStatus: NULL value pointer"),
    "null_status": ([3], "fmi2GetStatus: NULL value pointer"),
}


def _native(project_fmus):  # noqa: F811
    fmu = project_fmus["BiglidePlant"]
    import zipfile

    names = zipfile.ZipFile(fmu).namelist()
    if not any(n.endswith("biglide_pyrt_cp{}{}.so".format(*sys.version_info[:2])) for n in names):
        pytest.skip("the FMUs were built with pythonfmu's binary, not the native one")
    return fmu


def _run(code: str) -> dict:
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT
    )
    assert proc.returncode == 0, (proc.returncode, proc.stdout[-2000:], proc.stderr[-2000:])
    return json.loads(proc.stdout.splitlines()[-1])


@pytest.mark.parametrize("case", sorted(CASES2))
@pytest.mark.rule("reader-fmu-state-pointers")
def test_fmi2_state_pointers_and_null(project_fmus, case):  # noqa: F811
    fmu = _native(project_fmus)
    report = _run(FMI2.format(root=str(ROOT), fmu=str(fmu), case=case))
    statuses, message = CASES2[case]
    assert report["statuses"] == statuses, report
    errors = [m for s, _, m in report["log"] if s == "error"]
    if message is None:
        assert not errors, errors
    else:
        assert len(errors) == 1 and message in errors[0], errors


FMI3 = r"""
import json, sys
from ctypes import byref, c_bool, c_double, c_uint, c_void_p, cast
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave

fmu, case = sys.argv[1], sys.argv[2]
md = read_model_description(fmu)
d = extract(fmu)
log = []
def logger(env, status, category, message):
    log.append([int(status), (message or b"").decode()])
s = []
for name in ("a", "b"):
    x = FMU3Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    x.instantiate(loggingOn=True, logMessage=logger)
    x.enterInitializationMode(startTime=0.0); x.exitInitializationMode()
    s.append(x)
a, b = s
dll = a.dll
state = a.getFMUState()
if case == "own_state":
    statuses = [dll.fmi3SetFMUState(a.component, state)]
elif case == "another_instances_state":
    statuses = [dll.fmi3SetFMUState(b.component, state)]
elif case == "forged_state":
    block = (c_uint * 64)(0x42475354)
    statuses = [dll.fmi3SetFMUState(a.component, cast(block, c_void_p))]
elif case == "made_up_address":
    statuses = [dll.fmi3SetFMUState(a.component, c_void_p(0x10))]
elif case == "freed_state":
    old = c_void_p(state.value)
    a.freeFMUState(state)
    statuses = [dll.fmi3SetFMUState(a.component, old)]
elif case == "null_step_outputs":
    e, t, r, last = c_bool(), c_bool(), c_bool(), c_double()
    statuses = [dll.fmi3DoStep(a.component, 0.0, 1e-3, True, None, byref(t), byref(r),
                               byref(last)),
                dll.fmi3DoStep(b.component, 0.0, 1e-3, True, byref(e), byref(t), byref(r),
                               None)]
print(json.dumps({"statuses": statuses, "log": log}))
"""

CASES3 = {
    "own_state": ([0], None),
    "another_instances_state": ([3], "fmi3SetFMUState: not a state this instance handed out"),
    "forged_state": ([3], "fmi3SetFMUState: not a state this instance handed out"),
    "made_up_address": ([3], "fmi3SetFMUState: not a state this instance handed out"),
    "freed_state": ([3], "fmi3SetFMUState: not a state this instance handed out"),
    "null_step_outputs": ([3, 3], "fmi3DoStep: NULL eventHandlingNeeded, terminateSimulation"),
}

_FMI3: dict[str, Path] = {}


@pytest.fixture(scope="module")
def fmi3_plant(tmp_path_factory, project_fmus):  # noqa: F811
    _native(project_fmus)
    if not _FMI3:
        import fmus

        out = tmp_path_factory.mktemp("fmus3")
        _FMI3.update({p.stem: p for p in fmus.build_all(out, fmi_version=3)})
    return _FMI3["BiglidePlant"]


@pytest.mark.parametrize("case", sorted(CASES3))
@pytest.mark.rule("reader-fmu-state-pointers")
def test_fmi3_state_pointers_and_null(fmi3_plant, case):
    proc = subprocess.run(
        [sys.executable, "-c", FMI3, str(fmi3_plant), case],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert proc.returncode == 0, (proc.returncode, proc.stdout[-2000:], proc.stderr[-2000:])
    report = json.loads(proc.stdout.splitlines()[-1])
    statuses, message = CASES3[case]
    assert report["statuses"] == statuses, report
    errors = [m for st, m in report["log"] if st == 3]
    if message is None:
        assert not errors, errors
    else:
        assert errors and all(message in m for m in errors), errors
