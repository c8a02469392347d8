"""The state machine of the FMI fronts (fmus/native/biglide_fmi2.c, biglide_fmi3.c), function
by function and state by state: in which states each FMI function is permitted (docs/fmus.md,
"The FMI 2.0 state machine" and the FMI 3.0 section), every state included, also those the
model cannot be driven into (stepFailed and stepCanceled of FMI 2.0, a discarded step of FMI
3.0).

Each state is entered the same way: a state saved in step mode is serialised, its header's
state field is set to the state wanted, and a fresh instance restores it (the front checks that
the field is one of its states). The call under test then runs on that instance with arguments
that stop before the model (no value references, no state pointer); it counts as refused by the
state machine when it logs "<function>: not permitted in the state <state>". Each FMI version
runs in one subprocess."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from tests.conftest_fmus import run_isolated
from tests.conftest_native import binary_of
from tests.test_fmi3_fmus import fmi3_fmus  # noqa: F401 (fixture)

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = r'''
import json, struct, sys
from ctypes import (POINTER, byref, c_bool, c_char, c_char_p, c_double, c_int, c_size_t,
                    c_void_p)
from fmpy import extract, read_model_description

fmu, version, calls = sys.argv[1], int(sys.argv[2]), json.loads(sys.argv[3])
md = read_model_description(fmu)
d = extract(fmu)
log = []

if version == 2:
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
    from fmpy import calloc, free
    from fmpy.logging import addLoggerProxy

    def logger(env, name, status, category, message):
        log.append((message or b"").decode("utf-8", "replace"))
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(cb))

    def make(name):
        s = FMU2Slave(guid=md.guid, unzipDirectory=d,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        s.instantiate(callbacks=cb, loggingOn=False)
        return s
    def step_mode(s):
        s.setupExperiment(startTime=0.0); s.enterInitializationMode(); s.exitInitializationMode()
else:
    from fmpy.fmi3 import FMU3Slave

    def logger(env, status, category, message):
        log.append((message or b"").decode("utf-8", "replace"))
    def make(name):
        s = FMU3Slave(guid=md.instantiationToken, unzipDirectory=d,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        s.instantiate(loggingOn=False, logMessage=logger)
        return s
    def step_mode(s):
        s.enterInitializationMode(startTime=0.0); s.exitInitializationMode()

F = "fmi%d" % version
a = make("saved")
step_mode(a)
blob = bytes(a.serializeFMUState(a.getFMUState()))
a.terminate(); a.freeInstance()

def entered(flag):
    """A new instance in the state whose flag (the header's state field) is `flag`, or None
    when the front refuses the flag."""
    s = make("s")
    dll, c = s.dll, s.component
    header = bytearray(blob); header[4:8] = struct.pack("<i", flag)
    state = c_void_p()
    buf = (c_char * len(header)).from_buffer_copy(bytes(header))
    des = getattr(dll, F + ("DeSerializeFMUstate" if version == 2 else "DeserializeFMUState"))
    des.argtypes = [c_void_p, c_void_p, c_size_t, POINTER(c_void_p)]
    if des(c, buf, len(header), byref(state)) != 0:
        s.freeInstance(); return None
    st = getattr(dll, F + ("SetFMUstate" if version == 2 else "SetFMUState"))
    st.argtypes = [c_void_p, c_void_p]
    if st(c, state) != 0:
        s.freeInstance(); return None
    return s

def call(s, name):
    """Call `name` with arguments that stop before the model; True when the state machine
    refused it."""
    dll, c = s.dll, c_void_p(s.component)  # a Python int would be passed as a C int
    f = getattr(dll, name)
    f.restype = c_int
    z, dbl = c_size_t(0), c_double
    args = {
        "SetDebugLogging": (c, 0, z, None),
        "SetupExperiment": (c, 0, dbl(0), dbl(0), 0, dbl(0)),
        "DoStep": (c, dbl(0), dbl(1e-3), 1) if version == 2 else
                  (c, dbl(0), dbl(1e-3), c_bool(1), byref(c_bool()), byref(c_bool()),
                   byref(c_bool()), byref(c_double())),
        "EnterInitializationMode": (c,) if version == 2 else
                                   (c, c_bool(0), dbl(0), dbl(0), c_bool(0), dbl(0)),
        "UpdateDiscreteStates": (c, *[byref(c_bool()) for _ in range(5)], byref(c_double())),
        "GetFMUstate": (c, None), "GetFMUState": (c, None),
        "SetFMUstate": (c, None), "SetFMUState": (c, None),
        "FreeFMUstate": (c, None), "FreeFMUState": (c, None),
        "SerializedFMUstateSize": (c, None, None), "SerializedFMUStateSize": (c, None, None),
        "SerializeFMUstate": (c, None, None, z), "SerializeFMUState": (c, None, None, z),
        "DeSerializeFMUstate": (c, None, z, None), "DeserializeFMUState": (c, None, z, None),
        "GetStatus": (c, 0, byref(c_int())), "GetRealStatus": (c, 2, byref(c_double())),
        "GetIntegerStatus": (c, 0, byref(c_int())), "GetBooleanStatus": (c, 3, byref(c_int())),
        "GetStringStatus": (c, 0, byref(c_char_p())),
        "SetRealInputDerivatives": (c, None, z, None, None),
        "GetRealOutputDerivatives": (c, None, z, None, None),
        "GetDirectionalDerivative": (c, None, z, None, z, None, None) if version == 2 else
                                    (c, None, z, None, z, None, z, None, z),
        "GetBinary": (c, None, z, None, None, z), "SetBinary": (c, None, z, None, None, z),
        "GetClock": (c, None, z, None), "SetClock": (c, None, z, None),
    }
    short = name[4:]
    a = args.get(short)
    if a is None:
        a = (c, None, z, None) if version == 2 else (c, None, z, None, z)
        if short in ("Terminate", "Reset", "ExitInitializationMode", "CancelStep",
                     "EnterEventMode", "EnterStepMode"):
            a = (c,)
    f.argtypes = None  # fmpy's declarations would convert the NULLs and ints differently
    del log[:]
    f(*a)
    return any(m.startswith(name + ": not permitted in the state") for m in log)

# which header flags are states of this front, and their names (from a call refused everywhere
# but in one state: fmi2CancelStep nowhere, fmi3EnterStepMode in Event Mode only)
probe = F + ("CancelStep" if version == 2 else "EnterStepMode")
states = {}
for bit in range(16):
    s = entered(1 << bit)
    if s is None:
        continue
    call(s, probe)
    names = [m.split("not permitted in the state ", 1)[1].split(" (")[0] for m in log
             if "not permitted in the state" in m]
    states[names[0] if names else "Event Mode"] = 1 << bit
    s.freeInstance()
out = {}
for name in calls:
    for state, flag in states.items():
        s = entered(flag)
        out.setdefault(name, {})[state] = not call(s, name)
        s.freeInstance()
print(json.dumps({"states": sorted(states), "permitted": out}))
'''

_ALL2 = {
    "instantiated",
    "initializationMode",
    "stepComplete",
    "stepFailed",
    "stepCanceled",
    "terminated",
    "error",
}
_GET2 = _ALL2 - {"instantiated"}
_SET2 = {"instantiated", "initializationMode", "stepComplete"}
_STATUS2 = {"stepComplete", "stepFailed", "terminated"}
#: FMI 2.0.4, section 4.2.4 (docs/fmus.md has the table): where each function is permitted
TABLE2 = {
    "fmi2SetDebugLogging": _ALL2,
    "fmi2SetupExperiment": {"instantiated"},
    "fmi2EnterInitializationMode": {"instantiated"},
    "fmi2ExitInitializationMode": {"initializationMode"},
    "fmi2Terminate": {"stepComplete", "stepFailed"},
    "fmi2Reset": _ALL2,
    **{f"fmi2Get{t}": _GET2 for t in ("Real", "Integer", "Boolean", "String")},
    **{f"fmi2Set{t}": _SET2 for t in ("Real", "Integer", "Boolean", "String")},
    **{
        f"fmi2{f}": _ALL2
        for f in (
            "GetFMUstate",
            "SetFMUstate",
            "FreeFMUstate",
            "SerializedFMUstateSize",
            "SerializeFMUstate",
            "DeSerializeFMUstate",
        )
    },
    "fmi2DoStep": {"stepComplete"},
    "fmi2CancelStep": set(),  # only in stepInProgress, never entered: fmi2DoStep is synchronous
    **{f"fmi2Get{t}Status": _STATUS2 for t in ("", "Real", "Integer", "Boolean", "String")},
    "fmi2SetRealInputDerivatives": _SET2,
    "fmi2GetRealOutputDerivatives": _GET2 - {"initializationMode"},
    "fmi2GetDirectionalDerivative": _GET2,
}

_ALL3 = {
    "Instantiated",
    "Initialization Mode",
    "Event Mode",
    "Step Mode",
    "Step Mode after a discarded step",
    "Terminated",
    "error",
}
_GET3 = _ALL3 - {"Instantiated"}
_SET3 = {"Instantiated", "Initialization Mode", "Event Mode", "Step Mode"}
_TYPES3 = (
    "Float32",
    "Float64",
    "Int8",
    "UInt8",
    "Int16",
    "UInt16",
    "Int32",
    "UInt32",
    "Int64",
    "UInt64",
    "Boolean",
    "String",
    "Binary",
    "Clock",
)
#: FMI 3.0, sections 2.3.5 and 4.2 (co-simulation; docs/fmus.md, "FMI 3.0"); the functions this
#: FMU does not support are refused as such in every state, not by the state machine
TABLE3 = {
    "fmi3SetDebugLogging": _ALL3,
    "fmi3EnterInitializationMode": {"Instantiated"},
    "fmi3ExitInitializationMode": {"Initialization Mode"},
    "fmi3EnterEventMode": {"Step Mode"},
    "fmi3UpdateDiscreteStates": {"Event Mode"},
    "fmi3EnterStepMode": {"Event Mode"},
    "fmi3Terminate": {"Event Mode", "Step Mode", "Step Mode after a discarded step"},
    "fmi3Reset": _ALL3,
    "fmi3DoStep": {"Step Mode"},
    **{f"fmi3Get{t}": _GET3 for t in _TYPES3},
    **{f"fmi3Set{t}": _SET3 for t in _TYPES3},
    **{
        f"fmi3{f}": _ALL3
        for f in (
            "GetFMUState",
            "SetFMUState",
            "FreeFMUState",
            "SerializedFMUStateSize",
            "SerializeFMUState",
            "DeserializeFMUState",
        )
    },
    **{
        f"fmi3{f}": _ALL3
        for f in (
            "EnterConfigurationMode",
            "ExitConfigurationMode",
            "EnterContinuousTimeMode",
            "EvaluateDiscreteStates",
            "GetDirectionalDerivative",
            "GetAdjointDerivative",
        )
    },
}


def _permitted(fmu: Path, version: int, table: dict) -> dict:
    p = run_isolated(
        [sys.executable, "-c", SCRIPT, str(fmu), str(version), json.dumps(sorted(table))],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
    )
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.splitlines()[-1])


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.rule("fmus-unsupported", "fmus-state-machine", "fmus-fmi3-state-machine")
def test_every_function_in_every_state(project_fmus, fmi3_fmus, version):  # noqa: F811
    if binary_of(project_fmus["BiglideTrajectory"]) != "native":
        pytest.skip("the native binary's state machine")
    fmu = (project_fmus if version == 2 else fmi3_fmus)["BiglideTrajectory"]
    table, every = (TABLE2, _ALL2) if version == 2 else (TABLE3, _ALL3)
    r = _permitted(fmu, version, table)
    assert set(r["states"]) == every, r["states"]
    # function -> {state: permitted} where the front differs from the table
    wrong = {
        f: w
        for f in table
        if (w := {s: ok for s, ok in r["permitted"][f].items() if ok != (s in table[f])})
    }
    assert wrong == {}
