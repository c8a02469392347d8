"""The FMI 3.0 FMUs (``build_all(fmi_version=3)``): the same adapters and models as the FMI 2.0
ones behind the project's FMI 3.0 binary (fmus/native/biglide_fmi3.c).

* fmpy's validation reports no problem; names, value references, units and causalities equal
  the FMI 2.0 FMUs'; Real -> Float64, Integer -> Int32 or UInt32 (codes, counters), plus ``time``;
* a C host written for FMI 3.0 (tests/c_host/fmi3_host.c) runs every FMU with nothing preloaded
  (``env -i``), with the FMI 2.0 FMU's values bit for bit;
* statuses and faults with fmpy's FMU3Slave, each case in a subprocess: NaN input (fmi3Error,
  then the error state), illegal call sequences, the state round trip and replay (bit for bit,
  also through serialisation), and 200 instantiate/free cycles without memory growth.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from functools import partial
from pathlib import Path

import pytest

from tests.conftest_fmus import run_isolated
from tests.conftest_native import binary_of
from tests.hostile.corpus import cosim as run_cli

ROOT = Path(__file__).resolve().parents[1]
HOST3 = Path(__file__).parent / "c_host" / "fmi3_host.c"
HOST2 = Path(__file__).parent / "c_host" / "fmi2_host.c"
_FMI3: dict[str, Path] = {}


@pytest.fixture(scope="module")
def fmi3_fmus(tmp_path_factory, project_fmus) -> dict[str, Path]:  # noqa: F811
    from cosim.build.fmubuild import native_toolchain

    if native_toolchain() is None or binary_of(project_fmus["BiglidePlant"]) != "native":
        pytest.skip("FMI 3.0 FMUs need the native binary (a C compiler and the Python headers)")
    if not _FMI3:
        import fmus

        out = tmp_path_factory.mktemp("fmus3")
        _FMI3.update({p.stem: p for p in fmus.build_all(out, fmi_version=3)})
    return _FMI3


def _variables(fmu: Path) -> list:
    from fmpy import read_model_description

    return read_model_description(str(fmu)).modelVariables


def test_fmpy_validation_and_the_same_variables(fmi3_fmus, project_fmus):  # noqa: F811
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    import fmus

    for name, fmu3 in fmi3_fmus.items():
        assert validate_fmu(str(fmu3)) == [], name
        md3, md2 = (
            read_model_description(str(fmu3)),
            read_model_description(str(project_fmus[name])),
        )
        assert md3.fmiVersion == "3.0" and md3.coSimulation.modelIdentifier == name
        v3 = {v.name: v for v in md3.modelVariables}
        (time,) = [v for v in md3.modelVariables if v.causality == "independent"]
        assert time.name == "time" and time.type == "Float64"
        for v in md2.modelVariables:
            w = v3[v.name]
            assert (w.valueReference, w.causality, w.variability, w.unit, w.description) == (
                v.valueReference,
                v.causality,
                v.variability,
                v.unit,
                v.description,
            ), v.name
            expected = {"Real": "Float64", "Boolean": "Boolean"}.get(
                v.type, "UInt32" if v.name in fmus.UNSIGNED_INTEGERS else "Int32"
            )
            assert w.type == expected, v.name
            assert (w.start is None) == (v.start is None) and (
                w.start is None or float(w.start) == float(v.start)
            ), v.name
        deps2 = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md2.outputs}
        deps3 = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md3.outputs}
        assert deps3 == deps2, name
        e2, e3 = md2.defaultExperiment, md3.defaultExperiment
        assert (e3.startTime, e3.stopTime, e3.stepSize) == (e2.startTime, e2.stopTime, e2.stepSize)


def _compile(source: Path, out: Path) -> Path:
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    proc = subprocess.run(
        [cc, "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", "-o", str(out), str(source), "-ldl"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    return out


def _unzip(fmu: Path) -> str:
    from tests.conftest_fmus import fresh_extracted

    return fresh_extracted(fmu, "3")


@pytest.mark.rule("fmus-fmi3-equal")
def test_a_c_host_runs_each_fmi3_fmu_with_nothing_preloaded(fmi3_fmus, project_fmus, tmp_path):  # noqa: F811
    """Each FMI 3.0 FMU, 100 steps of 1 ms in ``env -i PATH=...``, gives the FMI 2.0 FMU's values
    (every Real/Float64 output) bit for bit."""
    from fmpy import read_model_description

    host3 = _compile(HOST3, tmp_path / "fmi3_host")
    host2 = _compile(HOST2, tmp_path / "fmi2_host")
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin")}
    inputs = {"Gamma1": 3.0, "Gamma2": -1.0}
    for name, fmu3 in fmi3_fmus.items():
        md3 = read_model_description(str(fmu3))
        md2 = read_model_description(str(project_fmus[name]))
        outs = [
            v.valueReference
            for v in md2.modelVariables
            if v.causality == "output" and v.type == "Real"
        ]
        sets = [
            f"set:{v.valueReference}={inputs[v.name]!r}"
            for v in md2.modelVariables
            if v.name in inputs and v.causality == "input"
        ]
        gets = [f"get:{vr}" for vr in outs]
        p3 = subprocess.run(
            [str(host3), _unzip(fmu3), name, md3.guid, "100", "0.001", *sets, *gets],
            capture_output=True,
            text=True,
            timeout=120,
            env=env,
        )
        p2 = subprocess.run(
            [str(host2), _unzip(project_fmus[name]), name, md2.guid, "100", "0.001", *sets, *gets],
            capture_output=True,
            text=True,
            timeout=120,
            env=env,
        )
        assert p3.returncode == 0, (name, p3.stdout[-2000:], p3.stderr[-2000:])
        assert (
            p3.stdout.splitlines()[0] == "version 3.0" and p3.stdout.splitlines()[-1] == "done 100"
        )
        values3 = [line for line in p3.stdout.splitlines() if line.startswith("value ")]
        values2 = [line for line in p2.stdout.splitlines() if line.startswith("value ")]
        assert len(values3) == len(outs) and values3 == values2, name


CASE = r"""
import json, sys, math
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave, fmi3Error
from fmpy.fmi1 import FMICallException

fmu, case = sys.argv[1], sys.argv[2]
md = read_model_description(fmu)
vr = {{v.name: v.valueReference for v in md.modelVariables}}
log = []
def logger(env, status, category, message):
    log.append([int(status), (message or b"").decode()])
d = extract(fmu)
s = FMU3Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="t")
s.instantiate(loggingOn=True, logMessage=logger)
def call(f, *a):
    try:
        r = f(*a)
        return 0, r
    except FMICallException as e:
        return int(e.status), None
out = {{}}
H = 1e-3
if case == "nan_input":
    s.enterInitializationMode(startTime=0.0); s.exitInitializationMode()
    out["ok"] = call(s.doStep, 0.0, H)[0]
    s.setFloat64([vr["Gamma1"]], [float("nan")])
    out["step"] = call(s.doStep, H, H)[0]
    out["fault_code"] = s.getUInt32([vr["fault_code"]])[0]
    out["next"] = call(s.doStep, H, H)[0]
elif case == "sequence":
    out["step_before_init"] = call(s.doStep, 0.0, H)[0]
    out["reset"] = call(s.reset)[0]
    s.enterInitializationMode(startTime=0.0); s.exitInitializationMode()
    out["first"] = call(s.doStep, 0.0, H)[0]
    out["jump"] = call(s.doStep, 3 * H, H)[0]
    out["reset2"] = call(s.reset)[0]
    s.enterInitializationMode(startTime=0.0); s.exitInitializationMode()
    out["wrong_type"] = call(s.getInt32, [vr["q1"]])[0]
    out["reset3"] = call(s.reset)[0]
    s.enterInitializationMode(startTime=0.0); s.exitInitializationMode()
    out["set_output"] = call(s.setFloat64, [vr["x"]], [1.0])[0]
elif case == "state":
    s.enterInitializationMode(startTime=0.0); s.exitInitializationMode()
    ins = [v.name for v in md.modelVariables if v.causality == "input" and v.name in ("Gamma1", "Gamma2")]
    if ins:
        s.setFloat64([vr[n] for n in ins], [3.0, -1.0][:len(ins)])
    watch = [v.valueReference for v in md.modelVariables
             if v.causality in ("output", "independent") and v.type == "Float64"]
    for k in range(20):
        s.doStep(k * H, H)
    st = s.getFMUState()
    blob = s.serializeFMUState(st)
    run = []
    for k in range(20, 60):
        s.doStep(k * H, H); run.append(s.getFloat64(watch))
    s.setFMUState(st)
    again = []
    for k in range(20, 60):
        s.doStep(k * H, H); again.append(s.getFloat64(watch))
    st2 = s.deserializeFMUState(blob)
    s.setFMUState(st2)
    third = []
    for k in range(20, 60):
        s.doStep(k * H, H); third.append(s.getFloat64(watch))
    out["replay"] = run == again == third
    out["time"] = run[-1][watch.index(vr["time"])]
    s.freeFMUState(st); s.freeFMUState(st2)
elif case == "cycles":
    import resource
    s.freeInstance()
    rss = []
    for k in range(200):
        s = FMU3Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="t%d" % k)
        s.instantiate(loggingOn=False)
        s.enterInitializationMode(startTime=0.0); s.exitInitializationMode(); s.doStep(0.0, H)
        s.terminate(); s.freeInstance()
        if k in (49, 199):
            rss.append(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
    out["rss_growth_kb"] = rss[1] - rss[0]
    s = None
if s is not None:
    call(s.terminate)
    s.freeInstance()
out["log"] = log
print(json.dumps(out))
"""


def _case(fmu: Path, case: str) -> dict:
    proc = run_isolated(
        [sys.executable, "-c", CASE.format(), str(fmu), case],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert proc.returncode == 0, (case, proc.stdout[-2000:], proc.stderr[-3000:])
    return json.loads(proc.stdout.splitlines()[-1])


def test_nan_input_is_an_error_then_the_error_state(fmi3_fmus):
    r = _case(fmi3_fmus["BiglidePlant"], "nan_input")
    assert r["ok"] == 0 and r["step"] == 3 and r["fault_code"] == 2 and r["next"] == 3
    errors = [m for s, m in r["log"] if s == 3]
    assert "non-finite input force" in errors[0]
    assert any(m.startswith("fmi3DoStep: not permitted in the state error") for m in errors[1:])


@pytest.mark.rule("fmus-fmi3-state-machine")
def test_illegal_call_sequences(fmi3_fmus):
    r = _case(fmi3_fmus["BiglidePlant"], "sequence")
    assert (
        r["step_before_init"],
        r["reset"],
        r["first"],
        r["jump"],
        r["reset2"],
        r["wrong_type"],
        r["reset3"],
        r["set_output"],
    ) == (3, 0, 0, 3, 0, 3, 0, 3)
    errors = [m for s, m in r["log"] if s == 3]
    assert errors[0].startswith("fmi3DoStep: not permitted in the state Instantiated")
    assert "currentCommunicationPoint 0.0030000000000000001, expected 0.001" in errors[1]
    assert (
        "value reference 2 (q1) is a Float64 variable, not Int32" in errors[2]
        or "(q1) is a Float64 variable, not Int32" in errors[2]
    )
    assert "cannot be set in the state Step Mode" in errors[3]


@pytest.mark.parametrize("name", ["BiglidePlant", "BiglidePdcController", "BiglideTrajectory"])
def test_state_round_trip_and_replay(fmi3_fmus, name):
    r = _case(fmi3_fmus[name], "state")
    assert r["replay"] and r["time"] == pytest.approx(0.06, abs=1e-12)


@pytest.mark.rule("fmus-instantiate-cycles")
def test_200_instantiate_free_cycles_without_memory_growth(fmi3_fmus):
    r = _case(fmi3_fmus["BiglidePlant"], "cycles")
    assert r["rss_growth_kb"] < 1024, r["rss_growth_kb"]


# -- the master runs FMI 3.0 FMUs ----------------------------------------------------------------
def _paper(fmu_dir: Path, name: str = "paper.toml", tmp: Path | None = None) -> Path:
    """scenarios/<name> with its FMU paths at ``fmu_dir`` and no [build] hook."""
    text = (ROOT / "scenarios" / name).read_text().replace("../build/fmus", fmu_dir.as_posix())
    a, b = text.index("[build]"), text.index("[options.")
    path = (tmp or Path(tempfile.mkdtemp())) / f"{fmu_dir.name}_{name}"
    path.write_text(text[:a] + text[b:])
    return path


@pytest.mark.parametrize("scenario", ["paper.toml", "paper_ctc.toml"])
@pytest.mark.rule("fmus-fmi3-equal")
def test_the_paper_scenario_with_fmi3_fmus_equals_fmi2_bit_for_bit(
    fmi3_fmus, project_fmus, scenario, tmp_path
):  # noqa: F811
    """Our master runs the FMI 3.0 FMUs through fmpy's FMU3Slave and the raw fmi3 functions;
    every recorded value of the paper's run (PDC and CTC) equals the FMI 2.0 run's."""
    from cosim import scenario as sc
    from cosim.algorithm.execution import run

    runs = {}
    for version, fmus_ in ((2, project_fmus), (3, fmi3_fmus)):
        s = sc.load(_paper(Path(next(iter(fmus_.values()))).parent, scenario, tmp_path))
        r = run(s)
        assert r.status == "ok", (version, r.message)
        runs[version] = r
    assert runs[2].names == runs[3].names
    assert len(runs[2].time) == 5001 and (runs[2].time == runs[3].time).all()
    assert (runs[2].values == runs[3].values).all()


def test_a_system_mixing_fmi2_and_fmi3_fmus(fmi3_fmus, project_fmus, tmp_path):  # noqa: F811
    """The FMI 3.0 plant with the FMI 2.0 controller and trajectory: the same run."""
    from cosim import scenario as sc
    from cosim.algorithm.execution import run

    fmu2 = Path(project_fmus["BiglidePlant"]).parent
    path = _paper(fmu2, "paper.toml", tmp_path)
    text = path.read_text().replace(
        f"{fmu2.as_posix()}/BiglidePlant.fmu", Path(fmi3_fmus["BiglidePlant"]).as_posix()
    )
    mixed = tmp_path / "mixed.toml"
    mixed.write_text(text)
    r2, r3 = run(sc.load(path)), run(sc.load(mixed))
    assert r2.status == r3.status == "ok"
    assert (r2.values == r3.values).all()


def test_the_cli_builds_runs_inspects_and_exports_fmi3(fmi3_fmus, tmp_path):
    """``cosim run --fmi-version 3`` builds the FMI 3.0 FMUs where the scenario says
    ([build] output_dir_fmi3) and gives the FMI 2.0 run's results.csv byte for byte; ``cosim
    inspect`` describes an FMI 3.0 FMU; ``cosim export-ssp --fmi-version 3`` writes an SSP of
    the FMI 3.0 FMUs whose run is the same."""
    text = (
        (ROOT / "scenarios" / "paper.toml")
        .read_text()
        .replace("../build/fmus", (tmp_path / "fmus").as_posix())
    )
    system = tmp_path / "paper.toml"
    system.write_text(text)

    cosim = partial(run_cli, cwd=ROOT, timeout=600)

    p3 = cosim(
        "run",
        system,
        "--fmi-version",
        "3",
        "-d",
        "0.02",
        "--no-plots",
        "--output-dir",
        tmp_path / "r3",
    )
    assert p3.returncode == 0, p3.stderr
    assert (tmp_path / "fmus3" / "BiglidePlant.fmu").is_file()
    p2 = cosim("run", system, "-d", "0.02", "--no-plots", "--output-dir", tmp_path / "r2")
    assert p2.returncode == 0, p2.stderr
    assert (tmp_path / "r2" / "results.csv").read_bytes() == (
        tmp_path / "r3" / "results.csv"
    ).read_bytes()
    info = cosim("inspect", tmp_path / "fmus3" / "BiglidePlant.fmu", "--json")
    assert info.returncode == 0, info.stderr
    assert '"3.0"' in info.stdout and "fault_code" in info.stdout
    ssp = cosim(
        "export-ssp", system, "--fmi-version", "3", "-d", "0.02", "--output", tmp_path / "p3.ssp"
    )
    assert ssp.returncode == 0, ssp.stderr
    r = cosim("run", tmp_path / "p3.ssp", "--no-plots", "--output-dir", tmp_path / "rs")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "rs" / "results.csv").read_bytes() == (
        tmp_path / "r2" / "results.csv"
    ).read_bytes()
    bad = cosim(
        "run",
        tmp_path / "p3.ssp",
        "--fmi-version",
        "3",
        "--no-plots",
        "--output-dir",
        tmp_path / "bad",
    )
    assert bad.returncode == 2 and "output_dir_fmi3" in bad.stderr


def test_fmi3_fmus_in_iterate_mode_equal_fmi2(fmi3_fmus, project_fmus, tmp_path):  # noqa: F811
    """The lambda loop solved at every communication point ([coupling] iterate) with the FMI 3.0
    FMUs gives the FMI 2.0 FMUs' run bit for bit (Float64 loops are solved like Real ones)."""
    from cosim import scenario as sc
    from cosim.algorithm.execution import run

    values = []
    for fmus_ in (project_fmus, fmi3_fmus):
        path = _paper(Path(next(iter(fmus_.values()))).parent, "paper.toml", tmp_path)
        path.write_text(path.read_text() + '\n[coupling]\nalgebraic_loops = "iterate"\n')
        s = sc.load(path)
        sc.set_times(s, None, 0.05)
        r = run(s)
        assert r.status == "ok", r.message
        values.append(r.values)
    assert (values[0] == values[1]).all()
