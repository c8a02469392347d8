"""The messages of the FMI 3.0 FMUs name the FMI 3.0 functions and statuses, those of the FMI 2.0
FMUs keep naming the FMI 2.0 ones.

The adapters, the Python runtime and the model code are the same behind both binaries; the
instance learns which FMI version runs it from the runtime (``_fmi_version``), and the adapter
takes the names of its messages from one table. Each case here provokes such a message through
fmpy, in a subprocess, with the FMI 2.0 and the FMI 3.0 FMU: a NaN input then a step, a step the
plant rejects, a parameter that makes initialisation fail, a getter that fails, a state of
another FMU and a corrupt state given to SetFMUState, a serialisation buffer one byte short, and
resources without the variable table.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

from tests.conftest_fmus import run_isolated
from tests.test_fmi3_fmus import fmi3_fmus  # noqa: F401 (fixture)

ROOT = Path(__file__).resolve().parents[1]

CASES = r'''
import ctypes, json, os, shutil, sys
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException

version, plant, controller = int(sys.argv[1]), sys.argv[2], sys.argv[3]
H = 1e-3
log = []


def call(f, *a):
    try:
        return 0, f(*a)
    except FMICallException as e:
        return int(e.status), None


class Run:
    """One instance of an FMU (FMI 2.0 or 3.0) through fmpy, its messages in ``log``."""

    def __init__(self, fmu, unzipped=None):
        self.md = read_model_description(fmu)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        d = unzipped or extract(fmu)
        kw = dict(guid=self.md.guid, unzipDirectory=d, instanceName="t",
                  modelIdentifier=self.md.coSimulation.modelIdentifier)
        if version == 3:
            from fmpy.fmi3 import FMU3Slave
            self.s = FMU3Slave(**kw)
            self.s.instantiate(loggingOn=True,
                               logMessage=lambda env, status, category, message: log.append(
                                   (message or b"").decode()))
        else:
            from fmpy.fmi2 import FMU2Slave
            from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
            from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
            from fmpy import calloc, free
            from fmpy.logging import addLoggerProxy
            self.s = FMU2Slave(**kw)
            self.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, message:
                                                 log.append((message or b"").decode()))
            self.cb = fmi2CallbackFunctions()
            self.cb.logger = self.logger
            self.cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            self.cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            addLoggerProxy(ctypes.byref(self.cb))
            self.s.instantiate(callbacks=self.cb, loggingOn=True)

    def init(self, **params):
        if version == 3:
            self.s.enterInitializationMode(startTime=0.0)
        else:
            self.s.setupExperiment(startTime=0.0)
            self.s.enterInitializationMode()
        if params:
            self.set(**params)
        return call(self.s.exitInitializationMode)[0]

    def set(self, **values):
        f = self.s.setFloat64 if version == 3 else self.s.setReal
        f([self.vr[k] for k in values], [float(v) for v in values.values()])

    def get(self, name):
        f = self.s.getFloat64 if version == 3 else self.s.getReal
        return call(f, [self.vr[name]])

    def get_unsigned(self, name):
        f = self.s.getUInt32 if version == 3 else self.s.getInteger
        return call(f, [self.vr[name]])

    def get_state(self):
        return (self.s.getFMUState if version == 3 else self.s.getFMUstate)()

    def set_state(self, state):
        return call(self.s.setFMUState if version == 3 else self.s.setFMUstate, state)[0]

    def serialize(self, state):
        return bytes((self.s.serializeFMUState if version == 3 else self.s.serializeFMUstate)(state))

    def deserialize(self, blob):
        return (self.s.deserializeFMUState if version == 3 else self.s.deSerializeFMUstate)(blob)

    def serialize_short(self, state):
        """Serialise into a buffer one byte shorter than the size the FMU asks for."""
        size = ctypes.c_size_t()
        if version == 3:
            self.s.fmi3SerializedFMUStateSize(self.s.component, state, ctypes.byref(size))
            raw = self.s.fmi3SerializeFMUState
        else:
            self.s.fmi2SerializedFMUstateSize(self.s.component, state, ctypes.byref(size))
            raw = self.s.fmi2SerializeFMUstate
        buffer = ((ctypes.c_uint8 if version == 3 else ctypes.c_char) * size.value)()
        return size.value, call(raw, self.s.component, state, buffer, size.value - 1)[0]

    def free(self):
        self.s.freeInstance()


out = {}


def case(name, f):
    del log[:]
    out[name] = {"result": f(), "log": list(log)}


def nan_input():
    r = Run(plant)
    r.init()
    first = call(r.s.doStep, 0.0, H)[0]
    r.set(Gamma1=float("nan"))
    return [first, call(r.s.doStep, H, H)[0]]


def rejected_step():
    r = Run(plant)
    r.init()
    return [call(r.s.doStep, 0.0, 200.0)[0]]  # more RK4 sub-steps than a step may take


def bad_parameter():
    r = Run(plant)
    return [r.init(J1=0.0)]


def safe_command():
    r = Run(controller)
    r.init()
    r.set(q1=0.0)  # off the rails: a loop not closed yet, the safe command and a warning
    return [call(r.s.doStep, 0.0, H)[0]]


def getter():
    r = Run(controller)
    r.init()
    r.set(dq1=1e155)  # the command overflows: the law raises
    return [r.get("Gamma1")[0], r.get_unsigned("premise_violation")[0]]


def foreign_and_corrupt_state():
    r = Run(plant)
    r.init()
    state = r.get_state()
    blob = r.serialize(state)
    k = blob.index(b'["biglide-fmu-state/')  # after the binary's header: the adapter's JSON
    head, body = blob[:k], json.loads(blob[k:])
    body[1] = "NotThisFmu"  # the model name
    foreign = r.set_state(r.deserialize(head + json.dumps(body).encode()))
    body[1] = json.loads(blob[k:])[1]
    body[10] = [1.0]  # the model's own state: too short to restore
    corrupt = r.set_state(r.deserialize(head + json.dumps(body).encode()))
    return [foreign, corrupt]


def short_buffer():
    r = Run(plant)
    r.init()
    return list(r.serialize_short(r.get_state()))


def no_variable_table():
    d = extract(plant)
    os.remove(os.path.join(d, "resources", "biglide_variables.txt"))
    try:
        Run(plant, unzipped=d)
        return "instantiated"
    except Exception:
        return "refused"
    finally:
        shutil.rmtree(d, ignore_errors=True)


for name, f in [("nan_input", nan_input), ("rejected_step", rejected_step),
                ("bad_parameter", bad_parameter), ("safe_command", safe_command), ("getter", getter),
                ("state", foreign_and_corrupt_state), ("short_buffer", short_buffer),
                ("no_variable_table", no_variable_table)]:
    case(name, f)
print(json.dumps(out))
'''


def _messages(version: int, fmus: dict) -> dict:
    proc = run_isolated(
        [
            sys.executable,
            "-c",
            CASES,
            str(version),
            str(fmus["BiglidePlant"]),
            str(fmus["BiglidePdcController"]),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-3000:])
    return json.loads(proc.stdout.splitlines()[-1])


@pytest.fixture(scope="module")
def messages3(fmi3_fmus) -> dict:  # noqa: F811
    return _messages(3, fmi3_fmus)


@pytest.fixture(scope="module")
def messages2(project_fmus, fmi3_fmus) -> dict:  # noqa: F811 (fmi3_fmus: skipped without the native binary)
    return _messages(2, project_fmus)


#: case -> (the expected results, what one of its messages says under FMI 2.0 / FMI 3.0)
EXPECTED = {
    "nan_input": (
        [0, 3],
        [
            (
                "non-finite input force",
                "restore a saved FMU state ({SetFMUState}) or reset it ({Reset}); "
                "{DoStep} returns {Error}, fault_code = 2",
            )
        ],
    ),
    "rejected_step": (
        [2],
        [("step rejected at t=0.0 s", "a smaller communication step may succeed ({Discard})")],
    ),
    "bad_parameter": (
        [3],
        [
            (
                "exit_initialization_mode: initialisation failed at t=0.0 s",
                "The instance will refuse every step ({ExitInitializationMode} returns {Error})",
            )
        ],
    ),
    "safe_command": ([0], [("step at t=0.0 s", "{DoStep} returns {Warning}. Logged once")]),
    "getter": (
        [3, 3],
        [
            ("{GetReal} failed at t=0.0 s for Gamma1", "not finite"),
            ("{GetUInt32} failed at t=0.0 s for premise_violation", "not finite"),
        ],
    ),
    "state": (
        [3, 3],
        [
            ("{SetFMUState} failed at t=", "the state belongs to FMU 'NotThisFmu'"),
            ("{SetFMUState} failed while restoring", "plant state: expected 15 values"),
        ],
    ),
    "short_buffer": (
        None,
        [("{SerializeFMUState}: buffer of {short} bytes for a state of {size} ", "")],
    ),
    "no_variable_table": (
        "refused",
        [("cannot read the FMU's resources/biglide_variables.txt", "({ResourceLocation})")],
    ),
}
NAMES = {
    2: {
        "SetFMUState": "fmi2SetFMUstate",
        "Reset": "fmi2Reset",
        "DoStep": "fmi2DoStep",
        "Error": "fmi2Error",
        "Discard": "fmi2Discard",
        "Warning": "fmi2Warning",
        "GetReal": "fmi2GetReal",
        "GetUInt32": "fmi2GetInteger",
        "ExitInitializationMode": "fmi2ExitInitializationMode",
        "SerializeFMUState": "fmi2SerializeFMUstate",
        "ResourceLocation": "in fmuResourceLocation",
    },
    3: {
        "SetFMUState": "fmi3SetFMUState",
        "Reset": "fmi3Reset",
        "DoStep": "fmi3DoStep",
        "Error": "fmi3Error",
        "Discard": "fmi3Discard",
        "Warning": "fmi3Warning",
        "GetReal": "fmi3GetFloat64",
        "GetUInt32": "fmi3GetUInt32",
        "ExitInitializationMode": "fmi3ExitInitializationMode",
        "SerializeFMUState": "fmi3SerializeFMUState",
        "ResourceLocation": "in resourcePath",
    },
}


def _check(version: int, messages: dict, case: str) -> list[str]:
    result, wanted = EXPECTED[case]
    r = messages[case]
    if case == "short_buffer":
        size, status = r["result"]
        assert status == 3
        if (
            version == 2
        ):  # the runtime's message, as it was: its sizes leave out the binary's header
            found = [
                m
                for m in r["log"]
                if re.match(
                    r"fmi2SerializeFMUstate: buffer of (\d+) bytes for a "
                    r"state of (\d+)$",
                    m,
                )
            ]
            assert found and all(
                int(m.split()[3]) + 1 == int(m.split()[-1]) < size for m in found
            ), r["log"]
            return r["log"]
        names = {**NAMES[version], "size": size, "short": size - 1}  # the sizes the caller sees
    else:
        assert r["result"] == result, r
        names = NAMES[version]
    for head, detail in wanted:
        head, detail = head.format(**names), detail.format(**names)
        assert any(head in m and detail in m for m in r["log"]), (head, detail, r["log"])
    return r["log"]


@pytest.mark.parametrize("case", sorted(EXPECTED))
def test_fmi3_messages_name_fmi3_functions(messages3, case):
    log = _check(3, messages3, case)
    assert log and not [m for m in log if "fmi2" in m], log
    assert not [m for m in log if "fmuResourceLocation" in m], log


@pytest.mark.parametrize("case", sorted(EXPECTED))
def test_fmi2_messages_are_unchanged(messages2, case):
    log = _check(2, messages2, case)
    assert not [m for m in log if "fmi3" in m], log


def test_fmi3_log_categories_name_fmi3_statuses(fmi3_fmus):  # noqa: F811
    from fmpy import read_model_description

    for name, fmu in fmi3_fmus.items():
        md = read_model_description(str(fmu))
        descriptions = {c.name: c.description for c in md.logCategories}
        assert descriptions["logStatusWarning"] == "Log messages with fmi3Warning status.", name
        assert not [d for d in descriptions.values() if d and "fmi2" in d], (name, descriptions)
