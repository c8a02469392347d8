"""Non-Python hosts: small C hosts compiled here with the system compiler. tests/c_host/fmi2_host.c
(dlopen plus the FMI 2 functions) runs each of the project's FMUs for 100 steps;
tests/c_host/fmi2_loop.c, a Gauss-Seidel master in C, runs the paper's closed loop of four FMUs.

The native binary (the default build) needs nothing from its host: the C hosts run in a
minimal environment (``env -i`` with only ``PATH``: no ``LD_PRELOAD``, no ``PYTHONHOME``, no
``PYTHONPATH``), the FMU finds the interpreter recorded at its build and configures its home
(docs/using-the-fmus.md).

The host's values equal, bit for bit, those of the same calls made from Python through fmpy,
and the C master's closed loop equals ``cosim run`` of the paper's scenario.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sysconfig
from pathlib import Path

import pytest

from tests.conftest_native import binary_of

LOOP_SOURCE = Path(__file__).parent / "c_host" / "fmi2_loop.c"
ROOT = Path(__file__).resolve().parents[1]

SOURCE = Path(__file__).parent / "c_host" / "fmi2_host.c"
STEPS = 100
H = 1e-3

#: plausible inputs for the project's FMUs (SI): the workspace centre, a moving plant
INPUTS = {"Gamma1": 3.0, "Gamma2": -1.0, "q1": 0.072, "q2": 0.147, "q1_ref": 0.072, "q2_ref": 0.147}


def libpython() -> Path:
    """The shared libpython of this interpreter (what a host must preload)."""
    libdir = sysconfig.get_config_var("LIBDIR")
    name = sysconfig.get_config_var("LDLIBRARY")
    return Path(libdir) / name


def _binary(path: Path) -> str:
    """The binary of an FMU file or of an unzipped FMU directory."""
    info = Path(path) / "resources" / "build_info.json"
    if info.is_file():
        import json

        return json.loads(info.read_text()).get("binary", "pythonfmu")
    return binary_of(path)


def minimal_environment() -> dict[str, str]:
    """``env -i PATH=...``: what a C host needs for natively built FMUs (nothing)."""
    return {"PATH": os.environ.get("PATH", "/usr/bin:/bin")}


def host_environment(fmu: Path | None = None) -> dict[str, str]:
    """The environment a C host needs for ``fmu``: nothing for the native binary; for pythonfmu's
    binary, libpython preloaded (see docs/using-the-fmus.md)."""
    if fmu is not None and _binary(fmu) == "native":
        return minimal_environment()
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
        pytest.skip(
            f"this Python has no shared libpython ({libpython()}): pythonfmu FMUs need "
            f"one in a non-Python host"
        )
    exe = tmp_path_factory.mktemp("c_host") / "fmi2_host"
    proc = subprocess.run(
        [cc, "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", "-o", str(exe), str(SOURCE), "-ldl"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, f"compilation failed:\n{proc.stdout}\n{proc.stderr}"
    return exe


def _extract(fmu: Path) -> tuple[str, object]:
    from fmpy import read_model_description

    from tests.conftest_fmus import fresh_extracted

    md = read_model_description(str(fmu))
    return str(fresh_extracted(fmu, "host")), md


def _plan(md):
    sets = {
        v.valueReference: INPUTS[v.name]
        for v in md.modelVariables
        if v.causality == "input" and v.type == "Real" and v.name in INPUTS
    }
    gets = [
        v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"
    ]
    return sets, gets


def run_host(host: Path, directory: str, md, sets: dict, gets: list, env=None):
    args = [str(host), directory, md.coSimulation.modelIdentifier, md.guid, str(STEPS), repr(H)]
    args += [f"set:{vr}={value!r}" for vr, value in sets.items()]
    args += [f"get:{vr}" for vr in gets]
    return subprocess.run(
        args,
        capture_output=True,
        text=True,
        timeout=120,
        env=host_environment(Path(directory)) if env is None else env,
    )


def run_fmpy(directory: str, md, sets: dict, gets: list) -> dict[int, float]:
    """The same calls as the C host, from Python through fmpy."""
    from fmpy.fmi2 import FMU2Slave

    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=directory,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="host",
    )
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
    for name, fmu in fmus.items():
        env = host_environment(fmu)
        env["PYTHONVERBOSE"] = "1"
        directory, md = _extract(fmu)
        sets, gets = _plan(md)
        proc = run_host(host, directory, md, sets, gets, env=env)
        lines = proc.stderr.splitlines()
        # what the interpreter's start-up imports (site, .pth files) is not the FMU's
        first = next((k for k, line in enumerate(lines) if directory in line), None)
        assert first is not None, f"{name}: no import from {directory} in the verbose log"
        from_site = [
            line for line in lines[first:] if line.startswith("# code object from") and site in line
        ]
        assert not from_site, f"{name} imports from {site}: {from_site[:5]}"
        assert proc.returncode == 0, (
            f"{name}: host exited with {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
        )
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
    from biglide.kinematics import inverse_kinematics

    start = {v.name: float(v.start) for v in md.modelVariables if v.name in ("x0", "y0", "a")}
    q1_start = inverse_kinematics(start["a"], start["x0"], start["y0"])[0]
    assert abs(values[vr["q1"]] - q1_start) > 1e-3  # Gamma1 = 3 N moved slider 1 by over 1 mm
    assert values[vr["Gamma1_applied"]] == 3.0


def test_without_libpython_preloaded_the_fmu_loads_and_runs(host, any_plant_fmu):  # noqa: F811
    """In a minimal environment (no LD_PRELOAD, no PYTHONHOME) the binary loads, finds its
    Python and runs."""
    directory, md = _extract(any_plant_fmu)
    proc = run_host(host, directory, md, {}, [], env=minimal_environment())
    assert proc.returncode == 0, (proc.stdout, proc.stderr)
    assert proc.stdout.splitlines()[-1] == f"done {STEPS}"


def test_a_plant_fault_in_the_c_host_is_reported(host, any_plant_fmu):  # noqa: F811
    """Driven out of its workspace, the plant's fmi2DoStep returns fmi2Error with the cause
    logged; the host terminates cleanly (exit status 1, no signal)."""
    directory, md = _extract(any_plant_fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    proc = run_host(host, directory, md, {vr["Gamma1"]: -50.0, vr["Gamma2"]: 50.0}, [])
    assert proc.returncode == 1, (proc.returncode, proc.stdout, proc.stderr)
    assert "fail fmi2DoStep error" in proc.stdout
    assert "left the rails' stroke" in proc.stdout


# -- the paper's closed loop in a C master -------------------------------------------------------
@pytest.fixture(scope="module")
def loop_host(tmp_path_factory) -> Path:
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler (cc/gcc) on this machine")
    exe = tmp_path_factory.mktemp("c_loop") / "fmi2_loop"
    proc = subprocess.run(
        [
            cc,
            "-std=c99",
            "-O1",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-o",
            str(exe),
            str(LOOP_SOURCE),
            "-ldl",
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, f"compilation failed:\n{proc.stdout}\n{proc.stderr}"
    return exe


RECORDED = (
    "plant.x",
    "plant.y",
    "plant.Gamma1_applied",
    "controller.Gamma1",
    "controller.Gamma2",
    "controller.lambda1_hat",
    "trajectory.x_ref",
)


def test_the_paper_loop_runs_to_the_end_in_a_c_master(loop_host, project_fmus, tmp_path):  # noqa: F811
    """scenarios/paper.toml's four FMUs and connections in a C master, in ``env -i PATH=...``
    (nothing preloaded, no PYTHONHOME): 5000 steps of 0.1 ms to t = 0.5 s, and the trajectory,
    forces and internal forces equal ``cosim run``'s bit for bit (same FMUs, same Gauss-Seidel
    order and initialisation)."""
    import sys
    import tomllib

    from fmpy import read_model_description

    scenario = tomllib.loads((ROOT / "scenarios" / "paper.toml").read_text())
    sim = scenario["simulation"]
    order = sim["order"]
    steps = round((sim["stop_time"] - sim["start_time"]) / sim["base_step"])
    model = {
        "plant": "BiglidePlant",
        "controller": "BiglidePdcController",
        "trajectory": "BiglideTrajectory",
    }
    mds, args = {}, [str(loop_host), str(steps), repr(sim["base_step"])]
    for inst in order:
        fmu = project_fmus[model[inst]]
        mds[inst] = read_model_description(str(fmu))
        directory, _ = _extract(fmu)
        args.append(f"{directory}:{mds[inst].coSimulation.modelIdentifier}:{mds[inst].guid}")
    args.append("--")
    vr = {i: {v.name: v.valueReference for v in md.modelVariables} for i, md in mds.items()}
    for c in scenario["connections"]:
        (si, sv), (ti, tv) = c["from"].split("."), c["to"].split(".")
        args.append(f"conn:{order.index(si)}:{vr[si][sv]}:{order.index(ti)}:{vr[ti][tv]}")
    types = {i: {v.name: v.type for v in md.modelVariables} for i, md in mds.items()}
    for inst, values in ((i, scenario["fmus"][i].get("parameters", {})) for i in order):
        args += [
            f"set:{order.index(inst)}:{vr[inst][k]}={float(v)!r}"
            if types[inst][k] == "Real"
            else f"seti:{order.index(inst)}:{vr[inst][k]}={int(v)}"
            for k, v in values.items()
        ]
    for name in RECORDED:
        inst, var = name.split(".")
        args.append(f"rec:{order.index(inst)}:{vr[inst][var]}")
    proc = subprocess.run(
        args, capture_output=True, text=True, timeout=600, env=minimal_environment()
    )
    assert proc.returncode == 0, (proc.stdout[-3000:], proc.stderr[-3000:])
    lines = proc.stdout.splitlines()
    assert lines[-1] == f"done {steps}"
    assert not [m for m in lines if m.startswith(("log error", "log fatal"))]
    rows = [list(map(float, line.split()[3:])) for line in lines if line.startswith("row ")]
    assert len(rows) == steps + 1

    # the same system through our master
    fmu_dir = Path(project_fmus["BiglidePlant"]).parent.as_posix()
    system = tmp_path / "paper.toml"
    system.write_text(
        (ROOT / "scenarios" / "paper.toml").read_text().replace("../build/fmus", fmu_dir)
    )
    out = tmp_path / "out"
    p = subprocess.run(
        [sys.executable, "-m", "cosim", "run", str(system), "--no-plots", "--output-dir", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr
    from cosim.observer.results import read_csv

    ours = read_csv(out / "results.csv")
    assert len(ours["time"]) == steps + 1
    for k, name in enumerate(RECORDED):
        theirs = [r[k] for r in rows]
        assert list(ours[name]) == theirs, (
            name,
            max(abs(a - b) for a, b in zip(ours[name], theirs)),
        )
