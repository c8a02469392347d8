"""The native FMU binary in hosts this project did not write, and in the ways they misuse it.

* **Finding Python.** ``$BIGLIDE_FMU_PYTHON`` pointing at a missing interpreter, at incompatible
  ones (another minor version, a free-threaded build, a script that is no Python) gives
  ``fmi2Instantiate`` = NULL after one message through the importer's logger that says what
  was tried and how to fix it; no crash. Pointing at a compatible interpreter or at its
  libpython works. A Python host of another minor version is refused the same way.
* **The FMI 2.0 state machine.** A table of illegal call sequences, for every FMU, each in a
  subprocess: fmi2Error and a logged message, and the process exits normally. The one
  legitimate jump of the communication point (after fmi2SetFMUstate) is accepted.
* **Two builds in one process.** Two plant FMUs built from trees that differ in one model
  default, loaded in one process, each behave as built (their own process's numbers, bit for
  bit).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from tests.conftest_fmus import run_isolated
from tests.conftest_native import binary_of
from tests.test_c_host import _extract, host, minimal_environment, run_host  # noqa: F401

ROOT = Path(__file__).resolve().parents[1]
PYENV = Path(os.environ.get("PYENV_ROOT", "/root/.pyenv")) / "versions"


@pytest.fixture(autouse=True)
def _native_only(project_fmus):  # noqa: F811
    if binary_of(project_fmus["BiglidePlant"]) != "native":
        pytest.skip("these are properties of the native binary (the default build)")


def _other_python(minor: int) -> Path | None:
    """A CPython 3.<minor> executable on this machine (pyenv's), if any."""
    for d in sorted(PYENV.glob(f"3.{minor}.*")):
        exe = d / "bin" / f"python3.{minor}"
        if exe.is_file():
            return exe
    found = shutil.which(f"python3.{minor}")
    return Path(found) if found else None


def _errors(stdout: str) -> list[str]:
    """The host's "log error" messages, with their continuation lines."""
    messages, current = [], None
    for line in stdout.splitlines():
        if line.startswith(("log ", "fail ", "done ", "value ", "trace ", "version ")):
            current = None
            if line.startswith("log error"):
                messages.append(line)
                current = len(messages) - 1
        elif current is not None:
            messages[current] += "\n" + line
    return messages


def _instantiate_in_c_host(host, fmu, env):  # noqa: F811
    directory, md = _extract(fmu)
    proc = run_host(host, directory, md, {}, [], env=env)
    return proc, _errors(proc.stdout)


@pytest.fixture(scope="session")
def one_runtime_plant_fmu(tmp_path_factory) -> Path:
    """A plant FMU with the building interpreter's runtime only (``$BIGLIDE_FMU_PYTHONS``
    empty): the default build carries one for every CPython >= 3.10 on the machine, so the
    refusal of another minor version is seen on this one."""
    import fmus
    from cosim.build.fmubuild import EXTRA_PYTHONS_ENV

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(EXTRA_PYTHONS_ENV, "")
        (fmu,) = fmus.build_all(tmp_path_factory.mktemp("one-runtime"), names=["BiglidePlant"])
    return fmu


# -- finding Python ------------------------------------------------------------------------------
def _refused(proc, errors, *expected):
    assert proc.returncode == 1, (proc.returncode, proc.stdout, proc.stderr)  # not a signal
    assert "fail fmi2Instantiate null" in proc.stdout
    assert len(errors) == 1, errors  # one message, through the logger (not stderr)
    for text in expected:
        assert text in errors[0], errors[0]
    assert "Fix:" in errors[0] or "Run the FMU" in errors[0]


@pytest.mark.rule("fmus-python-not-found")
def test_override_pointing_at_a_missing_interpreter(host, plant_fmu, tmp_path):  # noqa: F811
    from cosim.fmi.fmuinfo import describe

    env = {**minimal_environment(), "BIGLIDE_FMU_PYTHON": str(tmp_path / "no" / "python3")}
    carried = describe(plant_fmu)["pythonRuntimes"]  # every CPython >= 3.10 of the build
    _refused(
        *_instantiate_in_c_host(host, plant_fmu, env),
        "BIGLIDE_FMU_PYTHON",
        str(tmp_path / "no" / "python3"),
        "not found",
        f"CPython {', '.join(carried)}",
    )


def test_override_pointing_at_a_missing_libpython(host, plant_fmu, tmp_path):  # noqa: F811
    lib = tmp_path / "libpython3.11.so.1.0"
    env = {**minimal_environment(), "BIGLIDE_FMU_PYTHON": str(lib)}
    _refused(*_instantiate_in_c_host(host, plant_fmu, env), str(lib), "does not exist")


@pytest.mark.parametrize("minor", [12, 9, 13])
def test_override_pointing_at_another_minor_version(host, one_runtime_plant_fmu, minor):  # noqa: F811
    exe = _other_python(minor)
    if exe is None:
        pytest.skip(f"no CPython 3.{minor} on this machine")
    env = {**minimal_environment(), "BIGLIDE_FMU_PYTHON": str(exe)}
    _refused(
        *_instantiate_in_c_host(host, one_runtime_plant_fmu, env),
        str(exe),
        f"this FMU has no runtime for 3.{minor}",
    )


def _fake_python(tmp_path: Path, **record) -> Path:
    """An executable that answers the FMU's query like an interpreter with ``record``."""
    exe = tmp_path / "python3"
    lines = "".join(f"echo '{k}={v}'\n" for k, v in record.items())
    exe.write_text(f"#!/bin/sh\n{lines}")
    exe.chmod(0o755)
    return exe


def test_override_pointing_at_a_free_threaded_build(host, plant_fmu, tmp_path):  # noqa: F811
    real = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    exe = _fake_python(
        tmp_path,
        version="3.11.7",
        executable="/x/python3.11t",
        prefix="/x",
        libpython=real,
        shared=1,
        gil_disabled=1,
    )
    env = {**minimal_environment(), "BIGLIDE_FMU_PYTHON": str(exe)}
    _refused(*_instantiate_in_c_host(host, plant_fmu, env), "free-threaded")


def test_override_pointing_at_a_static_build(host, plant_fmu, tmp_path):  # noqa: F811
    exe = _fake_python(
        tmp_path,
        version="3.11.2",
        executable="/usr/bin/python3.11",
        prefix="/usr",
        libpython="",
        shared=0,
        gil_disabled=0,
    )
    env = {**minimal_environment(), "BIGLIDE_FMU_PYTHON": str(exe)}
    _refused(*_instantiate_in_c_host(host, plant_fmu, env), "no shared library")


def test_override_pointing_at_something_that_is_no_python(host, plant_fmu):  # noqa: F811
    env = {**minimal_environment(), "BIGLIDE_FMU_PYTHON": shutil.which("false")}
    _refused(*_instantiate_in_c_host(host, plant_fmu, env), "did not run as a Python interpreter")


@pytest.mark.rule("fmus-python-not-found")
def test_no_python_anywhere(host, plant_fmu, tmp_path):  # noqa: F811
    """No override, the build's record pointing nowhere (as on another machine), no python3
    on PATH: every place tried is listed."""
    directory, md = _extract(plant_fmu)
    record = Path(directory) / "resources" / "biglide_python.txt"
    record.write_text(record.read_text().replace(sys.base_prefix, str(tmp_path / "gone")))
    env = {"PATH": str(tmp_path)}  # no python3 there
    proc = run_host(host, directory, md, {}, [], env=env)
    _refused(
        proc,
        _errors(proc.stdout),
        "$BIGLIDE_FMU_PYTHON: not set",
        "the build's interpreter",
        "python3.11 on PATH: not found",
        "python3 on PATH: not found",
    )


def test_override_pointing_at_a_compatible_interpreter_or_its_library(host, plant_fmu):  # noqa: F811
    exe = Path(getattr(sys, "_base_executable", sys.executable))
    lib = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    for value in (exe, lib):
        env = {**minimal_environment(), "BIGLIDE_FMU_PYTHON": str(value)}
        proc, errors = _instantiate_in_c_host(host, plant_fmu, env)
        assert proc.returncode == 0 and not errors, (value, proc.stdout, proc.stderr)
        assert proc.stdout.splitlines()[-1].startswith("done")


def test_python_on_path_when_the_record_is_gone(host, plant_fmu, tmp_path):  # noqa: F811
    """The FMU moved to a machine where the build's interpreter does not exist: python3.11 on
    PATH is found."""
    directory, md = _extract(plant_fmu)
    (Path(directory) / "resources" / "biglide_python.txt").unlink()
    bindir = tmp_path / "bin"
    bindir.mkdir()
    (bindir / "python3.11").symlink_to(Path(getattr(sys, "_base_executable", sys.executable)))
    proc = run_host(host, directory, md, {}, [], env={"PATH": str(bindir)})
    assert proc.returncode == 0, (proc.stdout, proc.stderr)
    assert "python3.11 on PATH" not in proc.stdout  # found: no failure listed


OTHER_HOST = r"""
import ctypes, json, sys
lib = ctypes.CDLL(sys.argv[1] + "/binaries/linux64/BiglidePlant.so")
messages = []
LOGGER = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                          ctypes.c_char_p, ctypes.c_char_p)
@LOGGER
def log(env, name, status, category, fmt, arg):
    messages.append([status, (arg or b"").decode()])
class Callbacks(ctypes.Structure):
    _fields_ = [("logger", LOGGER), ("allocate", ctypes.c_void_p), ("free", ctypes.c_void_p),
                ("step_finished", ctypes.c_void_p), ("env", ctypes.c_void_p)]
cb = Callbacks(log, None, None, None, None)
lib.fmi2Instantiate.restype = ctypes.c_void_p
c = lib.fmi2Instantiate(b"x", 1, sys.argv[2].encode(), ("file://" + sys.argv[1] + "/resources").encode(),
                        ctypes.byref(cb), 0, 0)
print(json.dumps({"component": bool(c), "messages": messages}))
"""


@pytest.mark.rule("fmus-host-python-version")
def test_a_python_host_of_another_version_is_refused(one_runtime_plant_fmu, tmp_path):  # noqa: F811
    exe = _other_python(12) or _other_python(10)
    if exe is None:
        pytest.skip("no CPython 3.12 or 3.10 on this machine")
    directory, md = _extract(one_runtime_plant_fmu)
    proc = subprocess.run(
        [str(exe), "-c", OTHER_HOST, directory, md.guid], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert not report["component"]
    ((status, text),) = report["messages"]
    assert status == 3 and "this process already runs CPython 3.1" in text and "3.11" in text


# -- the FMI 2.0 state machine -------------------------------------------------------------------
SEQUENCE = r"""
import json, sys
sys.path.insert(0, {root!r})
from pathlib import Path
from tests.conftest_fmus import FmuRun

r = FmuRun(Path({fmu!r}), "seq")
d, c = r.fmu.dll, r.fmu.component
vr = r.vr
real_out = next(v for v in r.md.modelVariables if v.causality == "output" and v.type == "Real")
real_par = next(v for v in r.md.modelVariables if v.causality == "parameter" and v.type == "Real")
H = 1e-3
from ctypes import byref, c_double, c_int, c_uint, c_char_p, c_void_p

def vrs(*v):
    return (c_uint * len(v))(*v)

def setup():
    return d.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0)

def init():
    assert setup() == 0 and d.fmi2EnterInitializationMode(c) == 0
    assert d.fmi2ExitInitializationMode(c) == 0

def step(t, h=H):
    return d.fmi2DoStep(c, t, h, 1)

def get_real(v):
    out = (c_double * 1)()
    return d.fmi2GetReal(c, vrs(v), 1, out)

case = {case!r}
statuses = []
if case == "exit_init_without_enter":
    statuses = [setup(), d.fmi2ExitInitializationMode(c)]
elif case == "enter_init_twice":
    statuses = [setup(), d.fmi2EnterInitializationMode(c), d.fmi2EnterInitializationMode(c)]
elif case == "setup_after_init":
    init(); statuses = [setup()]
elif case == "step_before_init":
    statuses = [setup(), step(0.0)]
elif case == "step_in_initialization_mode":
    statuses = [setup(), d.fmi2EnterInitializationMode(c), step(0.0)]
elif case == "step_jumps_ahead":
    init(); statuses = [step(0.0), step(3 * H)]
elif case == "step_goes_back":
    init(); statuses = [step(0.0), step(H), step(0.0)]
elif case == "step_of_zero_size":
    init(); statuses = [step(0.0, 0.0)]
elif case == "step_after_terminate":
    init(); statuses = [step(0.0), d.fmi2Terminate(c), step(H)]
elif case == "step_after_an_error":
    init(); statuses = [step(0.0, -H), step(0.0)]
elif case == "terminate_twice":
    init(); statuses = [d.fmi2Terminate(c), d.fmi2Terminate(c)]
elif case == "get_before_init":
    statuses = [get_real(real_out.valueReference)]
elif case == "unknown_value_reference":
    init(); statuses = [get_real(99999)]
elif case == "wrong_type":
    init(); out = (c_int * 1)(); statuses = [d.fmi2GetInteger(c, vrs(real_out.valueReference), 1, out)]
elif case == "string_access":
    init(); out = (c_char_p * 1)(); statuses = [d.fmi2GetString(c, vrs(0), 1, out)]
elif case == "set_an_output":
    init(); statuses = [d.fmi2SetReal(c, vrs(real_out.valueReference), 1, (c_double * 1)(1.0))]
elif case == "set_a_fixed_parameter_after_init":
    init(); statuses = [d.fmi2SetReal(c, vrs(real_par.valueReference), 1, (c_double * 1)(1.0))]
elif case == "cancel_step":
    init(); statuses = [d.fmi2CancelStep(c)]
elif case == "rollback_is_legal":
    init()
    state = c_void_p()
    statuses = [d.fmi2GetFMUstate(c, byref(state)), step(0.0), step(H),
                d.fmi2SetFMUstate(c, state), step(0.0), step(H), step(3 * H)]
r.free()
print(json.dumps({{"statuses": statuses, "log": r.log}}))
"""

#: case -> the statuses the calls return (0 OK, 3 Error)
SEQUENCES = {
    "exit_init_without_enter": [0, 3],
    "enter_init_twice": [0, 0, 3],
    "setup_after_init": [3],
    "step_before_init": [0, 3],
    "step_in_initialization_mode": [0, 0, 3],
    "step_jumps_ahead": [0, 3],
    "step_goes_back": [0, 0, 3],
    "step_of_zero_size": [3],
    "step_after_terminate": [0, 0, 3],
    "step_after_an_error": [3, 3],
    "terminate_twice": [0, 3],
    "get_before_init": [3],
    "unknown_value_reference": [3],
    "wrong_type": [3],
    "string_access": [3],
    "set_an_output": [3],
    "set_a_fixed_parameter_after_init": [3],
    "cancel_step": [3],
    "rollback_is_legal": [0, 0, 0, 0, 0, 0, 3],
}
#: what the message of the refused call says
MESSAGES = {
    "exit_init_without_enter": "fmi2ExitInitializationMode: not permitted in the state instantiated",
    "enter_init_twice": "fmi2EnterInitializationMode: not permitted in the state initializationMode",
    "setup_after_init": "fmi2SetupExperiment: not permitted in the state stepComplete",
    "step_before_init": "fmi2DoStep: not permitted in the state instantiated",
    "step_in_initialization_mode": "fmi2DoStep: not permitted in the state initializationMode",
    "step_jumps_ahead": "currentCommunicationPoint 0.0030000000000000001, expected 0.001",
    "step_goes_back": "currentCommunicationPoint 0, expected 0.002",
    "step_of_zero_size": "expected finite values and a step > 0",
    "step_after_terminate": "fmi2DoStep: not permitted in the state terminated",
    "step_after_an_error": "fmi2DoStep: not permitted in the state error",
    "terminate_twice": "fmi2Terminate: not permitted in the state terminated",
    "get_before_init": "fmi2GetReal: not permitted in the state instantiated",
    "unknown_value_reference": "unknown value reference 99999",
    "wrong_type": "is a Real variable, not Integer",
    "string_access": "this FMU has no String variables",
    "set_an_output": "cannot be set in the state stepComplete",
    "set_a_fixed_parameter_after_init": "after initialisation only inputs and tunable parameters",
    "cancel_step": "fmi2CancelStep: not permitted in the state stepComplete",
    "rollback_is_legal": "currentCommunicationPoint 0.0030000000000000001, expected 0.002",
}


@pytest.mark.parametrize("case", sorted(SEQUENCES))
@pytest.mark.rule("fmus-fixed-parameters", "fmus-state-machine", "fmus-value-references")
def test_illegal_call_sequences(project_fmus, case):  # noqa: F811
    for name, fmu in sorted(project_fmus.items()):
        code = SEQUENCE.format(root=str(ROOT), fmu=str(fmu), case=case)
        proc = run_isolated(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=120
        )
        assert proc.returncode == 0, (name, proc.stdout[-2000:], proc.stderr[-2000:])
        report = json.loads(proc.stdout.splitlines()[-1])
        assert report["statuses"] == SEQUENCES[case], (name, report)
        errors = [m for s, _, m in report["log"] if s == "error"]
        # one message per refused call, the last one saying why
        assert len(errors) == SEQUENCES[case].count(3) and MESSAGES[case] in errors[-1], (
            name,
            errors,
        )


# -- two builds in one process -------------------------------------------------------------------
BUILD = r"""
import sys
from pathlib import Path
sys.path.insert(0, {tree!r})
import biglide, fmus
assert Path(biglide.__file__).resolve().is_relative_to(Path({tree!r}).resolve()), biglide.__file__
from cosim.build.fmubuild import build_fmu
print(build_fmu(fmus._spec(fmus.entry("BiglidePlant"), "native"), {out!r}, force=True))
"""

RUN_BOTH = r"""
import json, sys
sys.path.insert(0, {root!r})
from pathlib import Path
from tests.conftest_fmus import FmuRun

runs = [FmuRun(Path(p), f"plant{{i}}") for i, p in enumerate({fmus!r})]
for r in runs:
    r.initialize(x0=0.1165, y0=0.05910795208768444)
    r.set(Gamma1=3.0, Gamma2=-1.0)
for _ in range(200):
    for r in runs:
        r.step(1e-3)
print(json.dumps([r.get("x", "y", "g") for r in runs]))
for r in runs:
    r.free()
"""


@pytest.mark.rule("fmus-module-names")
def test_two_builds_in_one_process_each_behave_as_built(tmp_path):
    """A second tree whose model differs in one default (g = 9.0 instead of 9.81) builds a second
    plant FMU; both in one process give what each gives alone, and differ from each other."""
    tree = tmp_path / "tree"
    shutil.copytree(
        ROOT / "biglide", tree / "biglide", ignore=shutil.ignore_patterns("__pycache__")
    )
    shutil.copytree(ROOT / "fmus", tree / "fmus", ignore=shutil.ignore_patterns("__pycache__"))
    params = tree / "biglide" / "parameters.py"
    text = params.read_text()
    old = "9.81"
    assert text.count(old) >= 1
    params.write_text(text.replace(old, "9.0", 1))
    builds = []
    for n, src in enumerate((ROOT, tree)):
        out = tmp_path / f"build{n}"
        proc = subprocess.run(
            [sys.executable, "-c", BUILD.format(tree=str(src), out=str(out))],
            capture_output=True,
            text=True,
            timeout=300,
            cwd=tmp_path,
        )
        assert proc.returncode == 0, proc.stderr
        builds.append(proc.stdout.strip().splitlines()[-1])

    def run(paths):
        code = RUN_BOTH.format(root=str(ROOT), fmus=list(paths))
        proc = run_isolated(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=300
        )
        assert proc.returncode == 0, proc.stderr
        return json.loads(proc.stdout.splitlines()[-1])

    (alone_a,), (alone_b,) = run([builds[0]]), run([builds[1]])
    together = run(builds)
    assert alone_a[2] == 9.81 and alone_b[2] == 9.0  # each FMU's own default
    assert together == [alone_a, alone_b]  # bit for bit, as built
    assert alone_a[:2] != alone_b[:2]  # and the two models really differ


# -- runtimes for more CPython versions ----------------------------------------------------------
def test_runtimes_for_other_versions_give_the_same_numbers(host, tmp_path, monkeypatch):  # noqa: F811
    """``$BIGLIDE_FMU_PYTHONS`` adds a runtime per listed interpreter; the plant FMU then runs
    under each of them (a C host, ``$BIGLIDE_FMU_PYTHON`` choosing it) with the same values as
    under the building interpreter, bit for bit. An interpreter older than 3.10 is refused at
    build time."""
    import fmus
    from cosim.build.fmubuild import EXTRA_PYTHONS_ENV, BuildError, read_build_info

    others = [p for p in (_other_python(m) for m in (10, 12, 13)) if p is not None]
    if not others:
        pytest.skip("no CPython 3.10, 3.12 or 3.13 on this machine")
    monkeypatch.setenv(EXTRA_PYTHONS_ENV, ":".join(map(str, others)))
    (fmu,) = fmus.build_all(tmp_path / "multi", names=["BiglidePlant"], force=True)
    runtimes = read_build_info(fmu)["native"]["runtimes"]
    assert set(runtimes) == {"cp311"} | {f"cp3{p.name.split('.')[1]}" for p in others}
    directory, md = _extract(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    sets, gets = {vr["Gamma1"]: 3.0, vr["Gamma2"]: -1.0}, [vr["x"], vr["y"], vr["lambda1"]]
    results = {}
    for exe in [Path(getattr(sys, "_base_executable", sys.executable))] + others:
        env = {**minimal_environment(), "BIGLIDE_FMU_PYTHON": str(exe)}
        proc = run_host(host, directory, md, sets, gets, env=env)
        assert proc.returncode == 0, (exe, proc.stdout[-2000:], proc.stderr[-2000:])
        assert f"CPython 3.{exe.name.split('.')[1]} (" in proc.stdout  # the one asked for
        results[exe.name] = [line for line in proc.stdout.splitlines() if line.startswith("value ")]
    assert len({tuple(v) for v in results.values()}) == 1, results
    old = _other_python(9)
    if old is not None:
        monkeypatch.setenv(EXTRA_PYTHONS_ENV, str(old))
        with pytest.raises(BuildError, match="needs CPython >= 3.10"):
            fmus.build_all(tmp_path / "old", names=["BiglidePlant"], force=True)


def test_the_default_build_carries_a_runtime_for_every_python_found(plant_fmu):  # noqa: F811
    """With ``$BIGLIDE_FMU_PYTHONS`` unset the build adds a runtime for every CPython >= 3.10
    it finds (the PATH, pyenv's versions), and ``cosim inspect`` names them."""
    from cosim.build.fmubuild import EXTRA_PYTHONS_ENV, read_build_info
    from cosim.fmi.fmuinfo import describe

    if os.environ.get(EXTRA_PYTHONS_ENV) is not None:
        pytest.skip(f"${EXTRA_PYTHONS_ENV} is set: the build takes those only")
    others = [m for m in (10, 12, 13, 14) if _other_python(m) is not None]
    if not others:
        pytest.skip("no CPython 3.10, 3.12, 3.13 or 3.14 on this machine")
    runtimes = set(read_build_info(plant_fmu)["native"]["runtimes"])
    assert {f"cp3{m}" for m in others} | {"cp311"} <= runtimes
    assert {f"3.{m}" for m in others} <= set(describe(plant_fmu)["pythonRuntimes"])
