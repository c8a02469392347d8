"""Non-Python hosts: a small C host (tests/c_host/fmi2_host.c: dlopen plus the FMI 2 functions),
compiled here with the system compiler, runs each of the project's FMUs for 100 steps.

The FMUs' binaries (pythonfmu's, or the project's native FMI shim) do not link libpython (their
Python symbols are undefined): the host process must provide them, globally, before it loads the FMU. For a C host that is
``LD_PRELOAD=<libpython3.X.so>`` (pythonfmu's documentation); the embedded interpreter then
imports the FMU's script from ``resources/`` (which bundles ``biglide``,
``biglide_fmu_support`` and ``pythonfmu``); ``PYTHONPATH`` points at this environment's
site-packages for third-party packages (numpy, for FMUs that need it).

The host's values after 100 steps equal, bit for bit, those of the same calls made from Python
through fmpy.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sysconfig
import tempfile
from pathlib import Path

import pytest

from tests.conftest_fmus import plant_fmu, project_fmus  # noqa: F401 (fixtures)
from tests.conftest_native import any_plant_fmu, binary_of, native_fmus, native_plant_fmu  # noqa: F401

SOURCE = Path(__file__).parent / "c_host" / "fmi2_host.c"
STEPS = 100
H = 1e-3

#: plausible inputs for the project's FMUs (SI): the workspace centre, a moving plant
INPUTS = {"Gamma1": 3.0, "Gamma2": -1.0, "q1": 0.072, "q2": 0.147, "q1_ref": 0.072,
          "q2_ref": 0.147}


def libpython() -> Path:
    """The shared libpython of this interpreter (what a host must preload)."""
    libdir = sysconfig.get_config_var("LIBDIR")
    name = sysconfig.get_config_var("LDLIBRARY")
    return Path(libdir) / name


def host_environment() -> dict[str, str]:
    """The environment a C host needs for pythonfmu FMUs (see docs/using-the-fmus.md)."""
    env = dict(os.environ)
    env["LD_PRELOAD"] = str(libpython())
    site = sysconfig.get_paths()["purelib"]
    env["PYTHONPATH"] = os.pathsep.join(p for p in (site, env.get("PYTHONPATH")) if p)
    return env


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler (cc/gcc) on this machine")
    if not libpython().exists() or not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        pytest.skip(f"this Python has no shared libpython ({libpython()}): pythonfmu FMUs need "
                    f"one in a non-Python host")
    exe = tmp_path_factory.mktemp("c_host") / "fmi2_host"
    proc = subprocess.run([cc, "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", "-o", str(exe),
                           str(SOURCE), "-ldl"], capture_output=True, text=True)
    assert proc.returncode == 0, f"compilation failed:\n{proc.stdout}\n{proc.stderr}"
    return exe


def _extract(fmu: Path) -> tuple[str, object]:
    from fmpy import extract, read_model_description

    md = read_model_description(str(fmu))
    return str(extract(str(fmu), unzipdir=tempfile.mkdtemp(prefix=f"{fmu.stem}_host_"))), md


def _plan(md):
    sets = {v.valueReference: INPUTS[v.name] for v in md.modelVariables
            if v.causality == "input" and v.type == "Real" and v.name in INPUTS}
    gets = [v.valueReference for v in md.modelVariables
            if v.causality == "output" and v.type == "Real"]
    return sets, gets


def run_host(host: Path, directory: str, md, sets: dict, gets: list, env=None):
    args = [str(host), directory, md.coSimulation.modelIdentifier, md.guid, str(STEPS), repr(H)]
    args += [f"set:{vr}={value!r}" for vr, value in sets.items()]
    args += [f"get:{vr}" for vr in gets]
    return subprocess.run(args, capture_output=True, text=True, timeout=120,
                          env=host_environment() if env is None else env)


def run_fmpy(directory: str, md, sets: dict, gets: list) -> dict[int, float]:
    """The same calls as the C host, from Python through fmpy."""
    from fmpy.fmi2 import FMU2Slave

    fmu = FMU2Slave(guid=md.guid, unzipDirectory=directory,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="host")
    fmu.instantiate(loggingOn=True)
    try:
        if sets:
            fmu.setReal(list(sets), list(sets.values()))
        fmu.setupExperiment(startTime=0.0, stopTime=STEPS * H)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        for n in range(STEPS):
            fmu.doStep(n * H, H)
        values = fmu.getReal(gets) if gets else []
        fmu.terminate()
    finally:
        fmu.freeInstance()
        fmu.freeLibrary()
    return dict(zip(gets, values))


def _parse(stdout: str) -> tuple[dict[int, float], list[str]]:
    values, logs = {}, []
    for line in stdout.splitlines():
        if line.startswith("value "):
            _, vr, value = line.split()
            values[int(vr)] = float(value)
        elif line.startswith("log "):
            logs.append(line)
    return values, logs


@pytest.mark.parametrize("build", ["default", "native"])
def test_each_fmu_runs_100_steps_in_the_c_host(host, project_fmus, build, request):  # noqa: F811
    """Every FMU (of the default build, and built with the native FMI shim): 100 steps, no error
    logged, the values of the same calls through fmpy; and no module imported from this
    environment's site-packages (PYTHONVERBOSE lists every import): the FMUs need only the
    standard library and what resources/ bundles."""
    fmus = project_fmus if build == "default" else request.getfixturevalue("native_fmus")
    assert fmus, "no FMU built"
    site = sysconfig.get_paths()["purelib"]
    env = host_environment()
    env["PYTHONVERBOSE"] = "1"
    for name, fmu in fmus.items():
        directory, md = _extract(fmu)
        sets, gets = _plan(md)
        proc = run_host(host, directory, md, sets, gets, env=env)
        lines = proc.stderr.splitlines()
        # what the interpreter's start-up imports (site, .pth files) is not the FMU's
        first = next((k for k, line in enumerate(lines) if directory in line), None)
        assert first is not None, f"{name}: no import from {directory} in the verbose log"
        from_site = [line for line in lines[first:]
                     if line.startswith("# code object from") and site in line]
        assert not from_site, f"{name} imports from {site}: {from_site[:5]}"
        assert proc.returncode == 0, (f"{name}: host exited with {proc.returncode}\n"
                                      f"{proc.stdout}\n{proc.stderr}")
        assert proc.stdout.splitlines()[0] == "version 2.0"
        assert proc.stdout.splitlines()[-1] == f"done {STEPS}", proc.stdout
        values, logs = _parse(proc.stdout)
        assert not [m for m in logs if m.startswith(("log error", "log fatal"))], logs
        assert set(values) == set(gets), name
        assert values == run_fmpy(directory, md, sets, gets), name
        shutil.rmtree(directory, ignore_errors=True)


def test_plant_moves_in_the_c_host(host, plant_fmu):  # noqa: F811
    directory, md = _extract(plant_fmu)
    sets, gets = _plan(md)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    values, _ = _parse(run_host(host, directory, md, sets, gets).stdout)
    assert values[vr["q1"]] != pytest.approx(0.072, abs=1e-3)  # Gamma1 = 3 N moved slider 1
    assert values[vr["Gamma1_applied"]] == 3.0


def test_without_libpython_preloaded_the_fmu_does_not_load(host, any_plant_fmu):  # noqa: F811
    """What a host sees when it does not provide libpython: dlopen fails (exit status 2)."""
    directory, md = _extract(any_plant_fmu)
    env = host_environment()
    del env["LD_PRELOAD"]
    proc = run_host(host, directory, md, {}, [], env=env)
    assert proc.returncode == 2
    assert "undefined symbol: _Py" in proc.stderr or "undefined symbol: Py" in proc.stderr, \
        proc.stderr


def test_a_plant_fault_in_the_c_host_is_reported(host, any_plant_fmu):  # noqa: F811
    """Driven out of its workspace, the plant's fmi2DoStep returns fmi2Discard (pythonfmu's
    binary) or fmi2Error (the native shim) with the cause logged; the host terminates cleanly
    (exit status 1, no signal)."""
    directory, md = _extract(any_plant_fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    proc = run_host(host, directory, md, {vr["Gamma1"]: -50.0, vr["Gamma2"]: 50.0}, [])
    assert proc.returncode == 1, (proc.returncode, proc.stdout, proc.stderr)
    expected = "error" if binary_of(any_plant_fmu) == "native" else "discard"
    assert f"fail fmi2DoStep {expected}" in proc.stdout
    assert "left the rails' stroke" in proc.stdout
