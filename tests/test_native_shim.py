"""The native FMI 2.0 binary (fmus/native/biglide_fmi2.c and biglide_pyrt.c) in the FMUs.

* it is what a native build puts in ``binaries/linux64/``: ``<modelIdentifier>.so`` exports the
  FMI 2 co-simulation functions and needs no Python symbol; ``biglide_pyrt_cp3XY.so``, the
  Python runtime it loads, exports one function; neither links libpython;
* a Python exception escaping a callback of a tiny test FMU (built here, not ours) gives
  fmi2Error with its text logged, and fmi2FreeInstance is safe afterwards (subprocess);
* do_step's int statuses, exit_initialization_mode returning False, a failing constructor, a
  wrong GUID, and messages with ``%`` in them;
* a Python host (fmpy) and the C host that load our FMUs and exit normally exit with status 0
  and no abort, 20 times in a row (pythonfmu 0.7.0's binary can abort at exit, "corrupted
  double-linked list", see docs/fmus.md).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from tests.conftest_fmus import run_isolated
from tests.conftest_native import binary_of

ROOT = Path(__file__).resolve().parents[1]
RUNTIME = f"biglide_pyrt_cp{sys.version_info[0]}{sys.version_info[1]}.so"
FMI2_CS_FUNCTIONS = (
    "fmi2GetTypesPlatform",
    "fmi2GetVersion",
    "fmi2SetDebugLogging",
    "fmi2Instantiate",
    "fmi2FreeInstance",
    "fmi2SetupExperiment",
    "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode",
    "fmi2Terminate",
    "fmi2Reset",
    "fmi2GetReal",
    "fmi2GetInteger",
    "fmi2GetBoolean",
    "fmi2GetString",
    "fmi2SetReal",
    "fmi2SetInteger",
    "fmi2SetBoolean",
    "fmi2SetString",
    "fmi2GetFMUstate",
    "fmi2SetFMUstate",
    "fmi2FreeFMUstate",
    "fmi2SerializedFMUstateSize",
    "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative",
    "fmi2SetRealInputDerivatives",
    "fmi2GetRealOutputDerivatives",
    "fmi2DoStep",
    "fmi2CancelStep",
    "fmi2GetStatus",
    "fmi2GetRealStatus",
    "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus",
    "fmi2GetStringStatus",
)


# -- the binary in the FMUs ----------------------------------------------------------------------
def test_native_binary_in_each_built_fmu(native_fmus, tmp_path):  # noqa: F811
    import pythonfmu

    theirs = (
        Path(pythonfmu.__file__).parent
        / "resources"
        / "binaries"
        / "linux64"
        / "libpythonfmu-export.so"
    ).read_bytes()
    nm = shutil.which("nm")
    assert set(native_fmus) >= {
        "BiglidePlant",
        "BiglidePdcController",
        "BiglideCtcController",
        "BiglideTrajectory",
    }
    for name, fmu in native_fmus.items():
        assert binary_of(fmu) == "native", name
        with zipfile.ZipFile(fmu) as zf:
            names = zf.namelist()
            so = zf.read(f"binaries/linux64/{name}.so")
            runtime = zf.read(f"binaries/linux64/{RUNTIME}")
            assert "resources/slavemodule.txt" in names and "resources/biglide_python.txt" in names
            # nothing shipped that was never run: no win64/darwin64 binary
            assert {n.split("/")[1] for n in names if n.startswith("binaries/")} == {"linux64"}
        assert so != theirs and so[:4] == b"\x7fELF" and runtime[:4] == b"\x7fELF"
        if nm is None:
            continue
        path, rt = tmp_path / f"{name}.so", tmp_path / RUNTIME
        path.write_bytes(so)
        rt.write_bytes(runtime)
        defined = subprocess.run(
            [nm, "-D", "--defined-only", str(path)], capture_output=True, text=True, check=True
        ).stdout.split()
        assert set(FMI2_CS_FUNCTIONS) <= set(defined), set(FMI2_CS_FUNCTIONS) - set(defined)
        assert not [s for s in defined if s.startswith("Py")]  # only the FMI functions exported
        undefined = subprocess.run(
            [nm, "-D", "--undefined-only", str(path)], capture_output=True, text=True, check=True
        ).stdout.split()
        # the FMU's binary loads in any process: no Python symbol to resolve at load time
        assert not [s for s in undefined if s.startswith(("Py", "_Py"))], undefined
        rt_defined = subprocess.run(
            [nm, "-D", "--defined-only", str(rt)], capture_output=True, text=True, check=True
        ).stdout.split()
        rt_undefined = subprocess.run(
            [nm, "-D", "--undefined-only", str(rt)], capture_output=True, text=True, check=True
        ).stdout
        assert "biglide_pyrt_api" in rt_defined and not [
            s for s in rt_defined if s.startswith("fmi2")
        ]
        assert "PyGILState_Ensure" in rt_undefined and "Py_InitializeFromConfig" in rt_undefined
        readelf = shutil.which("readelf")
        if readelf:
            for lib in (path, rt):
                dynamic = subprocess.run(
                    [readelf, "-d", str(lib)], capture_output=True, text=True, check=True
                ).stdout
                assert "libpython" not in dynamic  # not linked: found (or the host's) at run time
                assert "NODELETE" in dynamic  # survives dlclose (fmpy unloads in freeInstance)


def test_the_default_build_records_its_binary(project_fmus):  # noqa: F811
    from fmus import DEFAULT_BINARY

    assert DEFAULT_BINARY == "native"  # the one binary
    for fmu in project_fmus.values():
        assert binary_of(fmu) == "native"


# -- a tiny test FMU whose callbacks misbehave -------------------------------------------------------
TEST_SCRIPT = '''
"""Shim test FMU: what it does wrong is chosen by $SHIMTEST_MODE at instantiation."""
import os
from pythonfmu import Fmi2Causality, Fmi2Slave, Real
from pythonfmu.enums import Fmi2Status


class ShimTestRaiser(Fmi2Slave):
    description = "misbehaving callbacks for the native shim's tests"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.mode = os.environ.get("SHIMTEST_MODE", "")
        if self.mode == "ctor_raises":
            raise ValueError("constructor failed on purpose")
        self.u = 0.0
        self.y = 0.0
        self.statuses = [0, 1, 2, 3, True, False, Fmi2Status.warning]
        self.register_variable(Real("u", causality=Fmi2Causality.input, start=0.0,
                                    description="an input"))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    description="an output"))

    def exit_initialization_mode(self):
        return self.mode != "init_false"

    def get_real(self, vrs):
        if self.mode == "get_raises":
            raise KeyError("no such value in get_real")
        return super().get_real(vrs)

    def do_step(self, current_time, step_size):
        if self.mode == "step_raises":
            self.log("about to fail", Fmi2Status.warning)
            raise RuntimeError("boom in do_step: 100% %s %n")
        if self.mode == "percent":
            self.log("50% done, %s %d %n literally", Fmi2Status.ok)
        if self.mode == "statuses":
            return self.statuses.pop(0)
        self.y = self.u + step_size
        return True
'''

HOST = r"""
import json, os, sys
sys.path.insert(0, {root!r})
from pathlib import Path
from tests.conftest_fmus import FmuRun

report = {{}}
try:
    r = FmuRun(Path({fmu!r}), "t1")
except Exception as exc:
    report["instantiate_failed"] = str(exc)
    print(json.dumps(report))
    sys.exit(0)
mode = os.environ["SHIMTEST_MODE"]
report["init"] = r.initialize()
if mode == "statuses":
    raw = r.fmu.dll.fmi2DoStep  # fmpy's wrapper hides fmi2Warning; argtypes set by fmpy
    start = r.fmu.getFMUstate()  # each step from t = 0: a Discard or an Error ends a run
    report["steps"] = []
    for _ in range(7):
        r.fmu.setFMUstate(start)
        report["steps"].append(raw(r.fmu.component, 0.0, 0.1, 1))
else:
    report["step"] = r.call("doStep", 0.0, 0.1)
report["get"] = r.call("getReal", [r.vr["y"]])
report["terminate"] = r.call("terminate")
r.free()
report["freed"] = True
report["log"] = r.log
print(json.dumps(report))
"""


@pytest.fixture(scope="module")
def raiser_fmu(tmp_path_factory) -> Path:
    from cosim.build.fmubuild import FmuSpec, build_fmu, native_toolchain

    if native_toolchain() is None:
        pytest.skip("no C compiler or Python headers")
    src = tmp_path_factory.mktemp("shimtest_src") / "shimtest_raiser.py"
    src.write_text(textwrap.dedent(TEST_SCRIPT))
    return build_fmu(
        FmuSpec("ShimTestRaiser", src, binary="native"), tmp_path_factory.mktemp("shimtest_fmu")
    )


def _run(fmu: Path, mode: str, guid: str | None = None) -> dict:
    import os

    code = HOST.format(root=str(ROOT), fmu=str(fmu))
    if guid is not None:
        code = code.replace("FmuRun(Path(", "FmuRun_guid(Path(")
        code = code.replace(
            "from tests.conftest_fmus import FmuRun",
            textwrap.dedent(f"""
            from tests.conftest_fmus import FmuRun
            import fmpy
            _read = fmpy.read_model_description
            def _patched(*a, **k):
                md = _read(*a, **k)
                md.guid = {guid!r}
                return md
            fmpy.read_model_description = _patched
            FmuRun_guid = FmuRun"""),
        )
    proc = run_isolated(
        [sys.executable, "-c", code],
        env=dict(os.environ, SHIMTEST_MODE=mode),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, (
        f"{mode}: host exited with {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    )
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.rule("fmus-exception-error")
def test_an_exception_in_do_step_is_an_error_and_free_is_safe(raiser_fmu):
    r = _run(raiser_fmu, "step_raises")
    assert r["init"] == 0 and r["step"] == 3  # fmi2Error, not fmi2Fatal
    # the error state (FMI 2.0): values can still be read, fmi2Terminate is not permitted
    assert r["freed"] and r["get"] == 0 and r["terminate"] == 3
    assert any("fmi2Terminate: not permitted in the state error" in m for _, _, m in r["log"])
    statuses = [s for s, _, _ in r["log"]]
    assert "fatal" not in statuses
    (warning,) = [m for s, _, m in r["log"] if s == "warning"]
    assert warning == "about to fail"  # queued before the exception: still forwarded
    error, refused = [m for s, _, m in r["log"] if s == "error"]
    assert refused.startswith("fmi2Terminate: not permitted")
    assert error.startswith("fmi2DoStep: Python exception (the call returns fmi2Error)")
    assert "RuntimeError: boom in do_step: 100% %s %n" in error and "Traceback" in error
    assert "shimtest_raiser_" in error  # the traceback names the script (its build-unique name)


@pytest.mark.rule("fmus-worst-status", "fmus-exception-error")
def test_an_exception_in_a_getter_is_an_error(raiser_fmu):
    r = _run(raiser_fmu, "get_raises")
    assert r["step"] == 0 and r["get"] == 3 and r["freed"]
    assert any(
        "KeyError" in m and "no such value in get_real" in m for s, _, m in r["log"] if s == "error"
    )


@pytest.mark.rule("fmus-worst-status")
def test_do_step_statuses(raiser_fmu):
    """0, 1, 2, 3, True, False, Fmi2Status.warning -> OK, Warning, Discard, Error, OK, Discard, Warning."""
    r = _run(raiser_fmu, "statuses")
    assert r["steps"] == [0, 1, 2, 3, 0, 2, 1]


def test_exit_initialization_mode_false_is_an_error(raiser_fmu):
    r = _run(raiser_fmu, "init_false")
    assert r["init"] == 3 and r["freed"]


def test_a_failing_constructor_fails_fmi2Instantiate(raiser_fmu):
    r = _run(raiser_fmu, "ctor_raises")
    assert "instantiate_failed" in r


def test_a_wrong_guid_fails_fmi2Instantiate(raiser_fmu):
    r = _run(raiser_fmu, "", guid="{00000000-not-the-guid}")
    assert "instantiate_failed" in r


@pytest.mark.rule("fmus-messages-verbatim")
def test_messages_reach_the_logger_verbatim(raiser_fmu):
    """The shim passes ("%s", message) to the logger: printf directives in a message are text."""
    r = _run(raiser_fmu, "percent")
    assert r["step"] == 0
    assert ["ok", "logAll", "50% done, %s %d %n literally"] in r["log"]


@pytest.mark.rule("fmus-messages-verbatim")
def test_plant_messages_keep_their_percent_signs(native_plant_fmu):  # noqa: F811
    """The adapter does not escape % (the binary passes the message as ("%s", message))."""
    from tests.conftest_fmus import FmuRun

    with FmuRun(native_plant_fmu) as r:
        r.initialize(Gamma_max=-1.0)  # refused by the model: its message goes to the logger
        msgs = r.messages("error") + r.messages("warning")
    assert msgs and any("Gamma_max" in m for m in msgs) and not any("%%" in m for m in msgs), msgs


# -- exiting normally ---------------------------------------------------------------------------------
PY_HOST = r"""
import sys
sys.path.insert(0, {root!r})
from tests.conftest_fmus import FmuRun
from pathlib import Path

runs = []
for fmu in {fmus!r}:
    r = FmuRun(Path(fmu), "exit-check")
    r.initialize()
    for _ in range(10):
        r.step(1e-3)
    runs.append(r)
state = runs[0].fmu.getFMUstate()   # a state left allocated
for r in runs[1:]:
    r.call("terminate")
    r.free()
# runs[0] is left instantiated: the host exits with a live instance
print("done", flush=True)
"""


def _exit_check(code: str) -> subprocess.CompletedProcess:
    return run_isolated([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


def test_a_python_host_exits_normally_20_times(native_fmus):  # noqa: F811
    """fmpy loads the four FMUs, steps them, frees three (one instance and one FMU state left
    alive) and exits normally (no os._exit): exit status 0 and no abort, 20 times in a row."""
    code = PY_HOST.format(root=str(ROOT), fmus=[str(p) for p in native_fmus.values()])
    with ThreadPoolExecutor(max_workers=4) as pool:
        procs = list(pool.map(lambda _: _exit_check(code), range(20)))
    bad = [
        (p.returncode, p.stderr[-500:])
        for p in procs
        if p.returncode != 0
        or "done" not in p.stdout
        or "corrupted" in p.stderr
        or "Aborted" in p.stderr
    ]
    assert not bad, f"{len(bad)} of 20 runs failed at exit: {bad[:3]}"


def test_the_c_host_exits_normally_20_times(native_plant_fmu):  # noqa: F811
    from tests.test_c_host import _extract, _plan, host_environment, libpython

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None or not libpython().exists():
        pytest.skip("no C compiler or no shared libpython")
    exe = Path(native_plant_fmu).parent / "fmi2_host_exit"
    src = ROOT / "tests" / "c_host" / "fmi2_host.c"
    subprocess.run([cc, "-std=c99", "-O1", "-o", str(exe), str(src), "-ldl"], check=True)
    directory, md = _extract(native_plant_fmu)
    sets, gets = _plan(md)
    args = [str(exe), directory, md.coSimulation.modelIdentifier, md.guid, "20", "0.001"]
    args += [f"set:{vr}={value!r}" for vr, value in sets.items()] + [f"get:{vr}" for vr in gets]
    env = host_environment()

    def run(_):
        return subprocess.run(args, capture_output=True, text=True, timeout=120, env=env)

    with ThreadPoolExecutor(max_workers=4) as pool:
        procs = list(pool.map(run, range(20)))
    shutil.rmtree(directory, ignore_errors=True)
    bad = [
        (p.returncode, p.stdout[-300:], p.stderr[-300:])
        for p in procs
        if p.returncode != 0 or not p.stdout.rstrip().endswith("done 20")
    ]
    assert not bad, f"{len(bad)} of 20 runs failed: {bad[:3]}"


VG_HOST = r"""
import sys
sys.path.insert(0, {root!r})
from pathlib import Path
from tests.conftest_fmus import FmuRun

r = FmuRun(Path({fmu!r}), "valgrind")
r.initialize()
for _ in range(10):
    r.step(1e-3)
r.call("terminate")
r.free()
print("done", flush=True)
"""


def test_no_invalid_memory_access_in_the_binary_up_to_process_exit(native_plant_fmu):  # noqa: F811
    """Under valgrind, a Python host's whole life (load, steps, free, interpreter exit, the
    libraries' finalisers): no error whose stack is in the FMU's binary. (pythonfmu 0.7.0's binary
    shows an invalid read in its finalizePythonInterpreter, run by _dl_fini at exit, of a block its
    static destructors freed: the cause of its "corrupted double-linked list" aborts.)"""
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.skip("no valgrind")
    code = VG_HOST.format(root=str(ROOT), fmu=str(native_plant_fmu))
    proc = run_isolated(
        [valgrind, "--error-exitcode=99", sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert "done" in proc.stdout, proc.stderr[-2000:]
    assert proc.returncode in (0, 99), proc.returncode  # 99: valgrind found errors (ld.so's own)
    in_binary = [b for b in proc.stderr.split("== \n") if "binaries/linux64" in b]  # per error
    assert not in_binary, in_binary[:2]
