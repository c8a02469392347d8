"""How the FMI fronts (fmus/native/biglide_fmi2.c, biglide_fmi3.c) are written, so that a
reader finds the state machine where the standard puts it:

* one mask per FMI function, named after it (``MASK_fmi2DoStep``), and every function checks
  its own mask before it does anything;
* the function names in messages come from ``__func__``, not from strings typed beside them;
* one vocabulary of states, named as in the standards and shared by both fronts
  (biglide_front.h);
* one cleanup exit in each instantiation function;
* the parts of the binary called by one name each (front, loader, runtime).

Source reading only; what the masks permit is tested by tests/test_c_front_states.py."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

NATIVE = Path(__file__).resolve().parents[1] / "fmus" / "native"
FRONTS = {2: NATIVE / "biglide_fmi2.c", 3: NATIVE / "biglide_fmi3.c"}
#: the FMI functions that have no instance to check a state of
NO_INSTANCE = {
    "fmi2GetTypesPlatform",
    "fmi2GetVersion",
    "fmi2Instantiate",
    "fmi2FreeInstance",
    "fmi3GetVersion",
    "fmi3InstantiateCoSimulation",
    "fmi3InstantiateModelExchange",
    "fmi3InstantiateScheduledExecution",
    "fmi3FreeInstance",
}
#: the FMI 2.0 and FMI 3.0 co-simulation functions (FMI 2.0.4 fmi2FunctionTypes.h, FMI 3.0
#: fmi3FunctionTypes.h, without model exchange's FMI 2.0 functions)
FMI2 = """GetTypesPlatform GetVersion SetDebugLogging Instantiate FreeInstance SetupExperiment
EnterInitializationMode ExitInitializationMode Terminate Reset GetReal GetInteger GetBoolean
GetString SetReal SetInteger SetBoolean SetString GetFMUstate SetFMUstate FreeFMUstate
SerializedFMUstateSize SerializeFMUstate DeSerializeFMUstate GetDirectionalDerivative
SetRealInputDerivatives GetRealOutputDerivatives DoStep CancelStep GetStatus GetRealStatus
GetIntegerStatus GetBooleanStatus GetStringStatus""".split()
FMI3 = """GetVersion SetDebugLogging InstantiateModelExchange InstantiateCoSimulation
InstantiateScheduledExecution FreeInstance EnterInitializationMode ExitInitializationMode
EnterEventMode Terminate Reset GetFloat32 GetFloat64 GetInt8 GetUInt8 GetInt16 GetUInt16
GetInt32 GetUInt32 GetInt64 GetUInt64 GetBoolean GetString GetBinary GetClock SetFloat32
SetFloat64 SetInt8 SetUInt8 SetInt16 SetUInt16 SetInt32 SetUInt32 SetInt64 SetUInt64
SetBoolean SetString SetBinary SetClock GetNumberOfVariableDependencies GetVariableDependencies
GetFMUState SetFMUState FreeFMUState SerializedFMUStateSize SerializeFMUState
DeserializeFMUState GetDirectionalDerivative GetAdjointDerivative EnterConfigurationMode
ExitConfigurationMode GetIntervalDecimal GetIntervalFraction GetShiftDecimal GetShiftFraction
SetIntervalDecimal SetIntervalFraction SetShiftDecimal SetShiftFraction
EvaluateDiscreteStates UpdateDiscreteStates EnterContinuousTimeMode CompletedIntegratorStep
SetTime SetContinuousStates GetContinuousStateDerivatives GetEventIndicators
GetContinuousStates GetNominalsOfContinuousStates GetNumberOfEventIndicators
GetNumberOfContinuousStates EnterStepMode GetOutputDerivatives DoStep
ActivateModelPartition""".split()
FUNCTIONS = {2: ["fmi2" + f for f in FMI2], 3: ["fmi3" + f for f in FMI3]}


def _code(path: Path) -> str:
    """The source without its comments (a comment may name anything)."""
    text = path.read_text()
    return re.sub(r"/\*.*?\*/|//[^\n]*", " ", text, flags=re.S)


@pytest.mark.parametrize("version", [2, 3])
def test_one_mask_per_function_named_after_it(version):
    code = _code(FRONTS[version])
    defined = set(re.findall(r"#define\s+(MASK_\w+)", code))
    wanted = {"MASK_" + f for f in FUNCTIONS[version] if f not in NO_INSTANCE}
    assert wanted - defined == set(), "functions without a mask of their own"
    # no mask shared under another name (the masks of groups of functions that were here)
    assert not re.findall(r"#define\s+(M_\w+)", code)
    # every check of the state machine names the mask of a function (the macros' own
    # definitions aside)
    begins = re.findall(r"(?<!define )\bBEGIN\(\s*\w+\s*,\s*([^)]*)\)", code)
    assert begins and all(
        re.fullmatch(r"MASK_\w+|MASK_(fmi[23])?##\w+(##\w+)*", b.strip()) for b in begins
    ), begins
    # and a function written out checks its own
    bodies = re.findall(r"\bEXPORT fmi[23]Status (fmi[23]\w+)\((.*?)\n\}", code, flags=re.S)
    assert len(bodies) > 20
    for name, body in bodies:
        assert re.search(rf"BEGIN\(\w+, MASK_{name}\)", body), name


@pytest.mark.parametrize("version", [2, 3])
def test_function_names_in_messages_come_from_func(version):
    code = _code(FRONTS[version])
    # a string that is a function's name, or starts a message with one ("fmi2DoStep: ...")
    typed = re.findall(r'"(fmi[23][A-Z]\w*)(?::[^"]*)?"', code)
    assert typed == [], typed
    # nor made from the macro's arguments by the preprocessor
    assert not re.findall(r"(?<![#\w])#\s*(Function|Verb|Name)\b", code)
    assert "__func__" in code


def test_one_state_vocabulary_named_as_in_the_standards():
    header = _code(NATIVE / "biglide_front.h")
    enum = re.search(r"typedef\s+enum\s*\{([^}]*)\}\s*FrontState\s*;", header)
    assert enum, "the states are one enum, FrontState, in biglide_front.h"
    names = re.findall(r"\b([A-Z]\w*)\s*=", enum.group(1))
    # FMI 2.0.4 section 4.2.4 and FMI 3.0 section 4.2 (co-simulation)
    for name in (
        "Instantiated",
        "InitializationMode",
        "StepComplete",
        "StepInProgress",
        "StepFailed",
        "StepCanceled",
        "Terminated",
        "EventMode",
        "StepMode",
    ):
        assert name in names
    for path in FRONTS.values():
        code = _code(path)
        assert not re.findall(r"\bS_[A-Z]\w*|\bST_[A-Z]\w*", code), path.name
        assert not re.search(r"\benum\s*\{", code), f"{path.name} declares states of its own"


@pytest.mark.parametrize("function", ["fmi2Instantiate", "fmi3InstantiateCoSimulation"])
def test_one_cleanup_exit_in_instantiate(function):
    code = _code(FRONTS[int(function[3])])
    start = code.index(
        f"EXPORT fmi{function[3]}Instance "
        if function[3] == "3"
        else f"EXPORT fmi2Component {function}("
    )
    start = code.index(function, start)
    body = code[code.index("{", start) : code.index("\n}\n", start)]
    assert body.count("free_instance_memory(") == 1, "the cleanup is written once"
    labels = re.findall(r"^\s*(\w+):\s*$", body, flags=re.M)
    assert len(labels) == 1 and body.count(f"goto {labels[0]};") >= 5, labels


def test_one_name_per_part():
    # "shim" was the runtime's old name; only the attribute the runtime sets on the Python
    # instance (read by the adapter) keeps it
    for path in sorted(NATIVE.glob("*.[ch]")):
        text = re.sub(r"_fmi2_shim", "", path.read_text())
        assert not re.search(r"shim", text, flags=re.I), path.name
    # the loader is biglide_loader.c only: the fronts are not called loaders
    for path in (NATIVE / "biglide_pyrt.c", NATIVE / "biglide_pyrt.h"):
        text = path.read_text()
        assert not re.search(r"biglide_fmi2\.c,? the loader|the loader owns", text), path.name
    doc = (NATIVE.parents[1] / "docs" / "fmus.md").read_text()
    for part, source in (
        ("front", "biglide_fmi2.c"),
        ("front", "biglide_fmi3.c"),
        ("loader", "biglide_loader.c"),
        ("runtime", "biglide_pyrt.c"),
    ):
        rows = [
            line
            for line in doc.splitlines()
            if line.startswith("|") and source in line and f"**the {part}" in line.lower()
        ]
        assert rows, f"docs/fmus.md names {source} '{part}' in the table of parts"
    assert "**the loader**: the FMI 2.0 functions" not in doc
