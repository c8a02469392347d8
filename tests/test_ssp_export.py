"""``cosim export-ssp``: the SSP archive (structure, SSP 1.0 schema, parameter values, default
experiment, annotations), its CLI, and fmpy's ``simulate_ssp`` on it giving our results.

The systems below are shared with tests/test_libcosim_equality.py (``SYSTEMS``, ``system``):
tiny test FMUs (tests/fmus_src) and the plant FMU, Jacobi, 1 ms.

fmpy's ``simulate_ssp`` (fmpy 0.3.x) starts every connection at 0.0 instead of the source's
initial output, and ignores the SSD's parameter bindings (we pass them, read from the SSP, as
its ``parameter_set``); its results equal ours exactly where connected outputs start at 0 (the
``chain`` and ``plant_open`` systems). In a loop whose outputs start elsewhere (``plant_loop``,
the paper's system) the first step differs: see docs/using-the-fmus.md.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

import cosim
from cosim import scenario
from cosim.app import export_ssp
from cosim.ssp import SSD_NAME, importers, qualified, read as ssp_read, write as ssp_write

TOL = 1e-12
REPO_SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"

#: name -> scenario text; {Model} is replaced by the path of that FMU.
SYSTEMS = {
    # a clock drives a chain of two first-order lags: every connected output starts at 0
    "chain": """
description = "clock -> lag1 -> lag2"
[simulation]
stop_time = 0.2
base_step = 1e-3
algorithm = "jacobi"
[fmus.clock]
path = "{CosimTestClock}"
[fmus.lag1]
path = "{CosimTestLag}"
parameters = { a = 3.0, b = 2.0 }
[fmus.lag2]
path = "{CosimTestLag}"
parameters = { a = 0.5, b = 0.1 }
[[connections]]
from = "clock.t"
to = "lag1.u"
[[connections]]
from = "lag1.x"
to = "lag2.u"
[record]
variables = ["clock.t", "lag1.x", "lag2.x"]
""",
    # the plant driven open-loop by a ramp (clock -> lag with a ~ 0 -> Gamma1): stick-slip of
    # actuator 1 within the workspace; a parameter and a constant input as SSP bindings
    "plant_open": """
description = "ramp force into the Biglide plant"
[simulation]
stop_time = 0.5
base_step = 1e-3
algorithm = "jacobi"
[fmus.clock]
path = "{CosimTestClock}"
[fmus.drive]
path = "{CosimTestLag}"
parameters = { a = 0.001, b = 40.0 }
[fmus.plant]
path = "{BiglidePlant}"
parameters = { delta_m = 0.3 }
inputs = { Gamma2 = -1.0 }
[[connections]]
from = "clock.t"
to = "drive.u"
[[connections]]
from = "drive.x"
to = "plant.Gamma1"
[record]
variables = ["plant.*", "drive.x"]
""",
    # a feedback loop through the plant whose connected outputs start away from 0
    "plant_loop": """
description = "plant q1 fed back through a lag into Gamma1"
[simulation]
stop_time = 0.5
base_step = 1e-3
algorithm = "jacobi"
[fmus.fb]
path = "{CosimTestLag}"
parameters = { a = 30.0, b = -200.0, x0 = 5.0 }
[fmus.plant]
path = "{BiglidePlant}"
inputs = { Gamma2 = -1.0 }
[[connections]]
from = "plant.q1"
to = "fb.u"
[[connections]]
from = "fb.x"
to = "plant.Gamma1"
[record]
variables = ["plant.*", "fb.x"]
""",
}


def _closed_loop(controller: str, stop: float = 1.0) -> str:
    """A stand-in for the paper's system until scenarios/paper.toml exists: the trajectory's
    joint-space reference and the plant's measurements into a controller, its commands into
    the plant (and, for the PDC, the applied forces back as Gamma_prev), Jacobi, 1 ms."""
    refs = ("q1_ref", "q2_ref", "dq1_ref", "dq2_ref", "ddq1_ref", "ddq2_ref")
    conns = [(f"trajectory.{r}", f"controller.{r}") for r in refs]
    conns += [(f"plant.{v}", f"controller.{v}") for v in ("q1", "q2", "dq1", "dq2")]
    conns += [("controller.Gamma1", "plant.Gamma1"), ("controller.Gamma2", "plant.Gamma2")]
    if controller == "Pdc":
        conns += [
            ("plant.Gamma1_applied", "controller.Gamma1_prev"),
            ("plant.Gamma2_applied", "controller.Gamma2_prev"),
        ]
    text = f"""
description = "trajectory -> {controller} controller -> plant (stand-in for the paper's system)"
[simulation]
stop_time = {stop}
base_step = 1e-3
algorithm = "jacobi"
[fmus.trajectory]
path = "{{BiglideTrajectory}}"
[fmus.controller]
path = "{{Biglide{controller}Controller}}"
[fmus.plant]
path = "{{BiglidePlant}}"
[record]
variables = ["plant.x", "plant.y", "plant.q1", "plant.q2", "plant.dq1", "plant.dq2",
             "plant.lambda1", "plant.lambda2", "plant.mode1", "plant.mode2",
             "controller.Gamma1", "controller.Gamma2", "trajectory.x_ref", "trajectory.y_ref"]
"""
    for a, b in conns:
        text += f'[[connections]]\nfrom = "{a}"\nto = "{b}"\n'
    return text


SYSTEMS["closed_loop_ctc"] = _closed_loop("Ctc")
SYSTEMS["closed_loop_pdc"] = _closed_loop("Pdc")


def system(name: str, directory: Path, fmus: dict[str, Path], **edits) -> scenario.Scenario:
    """Write ``SYSTEMS[name]`` into ``directory`` and load it validated."""
    text = SYSTEMS[name]
    for model, path in fmus.items():
        text = text.replace("{" + model + "}", Path(path).as_posix())
    path = Path(directory) / f"{name}.toml"
    path.write_text(text)
    s = scenario.load(path)
    for key, value in edits.items():
        setattr(s, key, value)
    scenario.validate(s)
    return s


def max_abs_diff(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, (a.shape, b.shape)
    d = np.abs(a - b)
    return float(np.max(d)) if d.size else 0.0


@pytest.fixture(scope="module")
def fmus(test_fmus, project_fmus) -> dict[str, Path]:  # noqa: F811
    return {**test_fmus, **project_fmus}


def _ssd(ssp: Path) -> ET.Element:
    with zipfile.ZipFile(ssp) as z:
        return ET.fromstring(z.read(SSD_NAME))


def _q(tag: str) -> str:
    return qualified(tag)


# -- the archive ---------------------------------------------------------------------------


def test_archive_contents_and_schema(tmp_path, fmus):
    from fmpy.ssp.ssd import read_ssd

    s = system("plant_open", tmp_path, fmus)
    ssp = ssp_write.export(s, tmp_path / "out" / "plant_open.ssp")
    with zipfile.ZipFile(ssp) as z:
        names = set(z.namelist())
        assert names == {
            "SystemStructure.ssd",
            "resources/CosimTestClock.fmu",
            "resources/CosimTestLag.fmu",
            "resources/BiglidePlant.fmu",
            "resources/drive.ssv",
            "resources/plant.ssv",
        }
        assert z.read("resources/BiglidePlant.fmu") == fmus["BiglidePlant"].read_bytes()
    # fmpy validates the SSD (and each SSV it reads) against the SSP 1.0 XSD
    ssd = read_ssd(str(ssp), validate=True)
    comps = {c.name: c for c in ssd.system.elements}
    assert set(comps) == {"clock", "drive", "plant"}
    assert comps["plant"].source == "resources/BiglidePlant.fmu"
    plant_connectors = {c.name: c.kind for c in comps["plant"].connectors}
    # the connected input and every recorded output; the constant input Gamma2 is a binding
    assert plant_connectors["Gamma1"] == "input" and "Gamma2" not in plant_connectors
    assert plant_connectors["q1"] == "output" and plant_connectors["mode1"] == "output"
    conns = {
        (c.startElement, c.startConnector, c.endElement, c.endConnector)
        for c in ssd.system.connections
    }
    assert conns == {("clock", "t", "drive", "u"), ("drive", "x", "plant", "Gamma1")}
    units = {u.name for u in ssd.units}
    assert {"N", "m", "m/s", "J"} <= units


def test_parameter_values_default_experiment_and_annotations(tmp_path, fmus):
    s = system("plant_open", tmp_path, fmus)
    s.fmus["plant"].parameters["k_t"] = 1234.5678901234567  # exact round trip of floats
    s.fmus["plant"].step = 2e-3
    s.record_interval = 2e-3
    ssp = ssp_write.export(s, tmp_path / "p.ssp")
    bindings = {(b.component, b.name): b.value for b in ssp_read.read_parameter_bindings(ssp)}
    assert bindings == {
        ("drive", "a"): 0.001,
        ("drive", "b"): 40.0,
        ("plant", "delta_m"): 0.3,
        ("plant", "k_t"): 1234.5678901234567,
        ("plant", "Gamma2"): -1.0,
    }
    de = ssp_read.default_experiment(ssp)
    assert de == {"start_time": 0.0, "stop_time": 0.5, "base_step": 1e-3, "algorithm": "jacobi"}
    root = _ssd(ssp)
    plant = [c for c in root.iter(_q("ssd:Component")) if c.get("name") == "plant"][0]
    hint = plant.find(f".//{_q('osp:StepSizeHint')}")
    assert float(hint.get("value")) == 2e-3
    assert float(plant.find(f".//{_q('cosim:Step')}").get("value")) == 2e-3
    exp = root.find(f".//{_q('cosim:Experiment')}")
    assert float(exp.get("recordInterval")) == 2e-3
    assert [r.get("variable") for r in exp.iter(_q("cosim:Record"))] == s.record
    fixed = root.find(f".//{_q('osp:FixedStepAlgorithm')}")
    assert float(fixed.get("baseStepSize")) == 1e-3


def test_inline_parameters(tmp_path, fmus):
    from fmpy.ssp.ssd import read_ssd

    s = system("chain", tmp_path, fmus)
    ssp = ssp_write.export(s, tmp_path / "inline.ssp", parameters="inline")
    with zipfile.ZipFile(ssp) as z:
        assert not [n for n in z.namelist() if n.endswith(".ssv")]
    read_ssd(str(ssp), validate=True)
    bindings = {(b.component, b.name): b.value for b in ssp_read.read_parameter_bindings(ssp)}
    assert bindings == {
        ("lag1", "a"): 3.0,
        ("lag1", "b"): 2.0,
        ("lag2", "a"): 0.5,
        ("lag2", "b"): 0.1,
    }


def test_one_member_per_fmu_file(tmp_path, fmus):
    s = system("chain", tmp_path, fmus)
    ssp = ssp_write.export(s, tmp_path / "chain.ssp")
    with zipfile.ZipFile(ssp) as z:
        fmu_members = [n for n in z.namelist() if n.endswith(".fmu")]
    assert sorted(fmu_members) == ["resources/CosimTestClock.fmu", "resources/CosimTestLag.fmu"]
    sources = {c.get("name"): c.get("source") for c in _ssd(ssp).iter(_q("ssd:Component"))}
    assert sources["lag1"] == sources["lag2"] == "resources/CosimTestLag.fmu"


# -- the command line ----------------------------------------------------------------------


def test_cli_writes_the_archive_with_run_presets(tmp_path, fmus, capsys):
    s = system("plant_open", tmp_path, fmus)
    out = tmp_path / "cli.ssp"
    code = export_ssp.main(
        [str(Path(s.source)), "--output", str(out), "--set", "plant.delta_m=0.7", "-d", "0.25"]
    )
    assert code == 0, capsys.readouterr().err
    assert "wrote" in capsys.readouterr().out
    bindings = {(b.component, b.name): b.value for b in ssp_read.read_parameter_bindings(out)}
    assert bindings[("plant", "delta_m")] == 0.7
    assert ssp_read.default_experiment(out)["stop_time"] == 0.25


def test_cli_notes_that_other_importers_run_jacobi(tmp_path, fmus, capsys):
    s = system("chain", tmp_path, fmus)
    code = export_ssp.main(
        [
            str(Path(s.source)),
            "--output",
            str(tmp_path / "gs.ssp"),
            "--master",
            "gauss-seidel",
            "-q",
        ]
    )
    assert code == 0
    assert "Jacobi" in capsys.readouterr().err
    assert ssp_read.default_experiment(tmp_path / "gs.ssp")["algorithm"] == "gauss-seidel"


def test_cli_bad_input_is_exit_status_2(tmp_path, fmus, capsys):
    assert (
        export_ssp.main([str(tmp_path / "missing.toml"), "--output", str(tmp_path / "x.ssp")]) == 2
    )
    assert "not found" in capsys.readouterr().err
    s = system("chain", tmp_path, fmus)
    code = export_ssp.main(
        [str(Path(s.source)), "--output", str(tmp_path / "x.ssp"), "--set", "lag1.nope=1"]
    )
    assert code == 2
    assert "no variable 'nope'" in capsys.readouterr().err
    assert not (tmp_path / "x.ssp").exists()


def test_cli_entry_through_cosim(tmp_path, fmus):
    """``cosim export-ssp`` reaches this module (cosim.app.cli's plugin table)."""
    from cosim.app import cli

    s = system("chain", tmp_path, fmus)
    out = tmp_path / "via_cosim.ssp"
    assert cli.main(["export-ssp", str(Path(s.source)), "--output", str(out), "-q"]) == 0
    assert zipfile.is_zipfile(out)


# -- fmpy's simulate_ssp ---------------------------------------------------------------------


@pytest.mark.parametrize("name", ["chain", "plant_open"])
def test_fmpy_simulate_ssp_equals_ours(tmp_path, fmus, name):
    s = system(name, tmp_path, fmus)
    ours = cosim.run(s)
    assert ours.ok, ours.message
    ssp = ssp_write.export(s, tmp_path / f"{name}.ssp")
    names = [n for n in ours.names]
    theirs = importers.run_fmpy(ssp, names)
    assert len(theirs.time) == len(ours.time)
    assert max_abs_diff(theirs.time, ours.time) < 1e-15  # fmpy accumulates t += h
    # row 0 (the initial values) is not reported by fmpy
    diff = max_abs_diff(theirs.values[1:], ours.values[1:])
    assert diff <= TOL, f"fmpy vs ours: max |difference| = {diff:.3g}"
    if name == "plant_open":
        assert np.ptp(ours["plant.q1"]) > 1e-3 and set(ours["plant.mode1"]) >= {0.0, 1.0}


def test_fmpy_starts_connections_at_zero(tmp_path, fmus):
    """The documented limit: in a loop whose outputs start away from 0, fmpy's first step
    sees 0.0 on every connected input (here plant.Gamma1 = 0 instead of fb.x(0) = 5 N)."""
    s = system("plant_loop", tmp_path, fmus)
    ours = cosim.run(s)
    assert ours.ok, ours.message
    ssp = ssp_write.export(s, tmp_path / "loop.ssp")
    theirs = importers.run_fmpy(ssp, ["plant.Gamma1_applied", "plant.q1"])
    g = ours["plant.Gamma1_applied"]
    assert g[0] == 5.0 and theirs["plant.Gamma1_applied"][1] != ours["plant.Gamma1_applied"][1]
    assert max_abs_diff(theirs["plant.q1"][1:], ours["plant.q1"][1:]) > 1e-6


# -- round trip: cosim run system.ssp ----------------------------------------------------------


@pytest.mark.parametrize(
    "name,algorithm",
    [("chain", "gauss-seidel"), ("plant_open", "jacobi"), ("plant_loop", "gauss-seidel")],
)
def test_round_trip_cosim_run_ssp(tmp_path, fmus, name, algorithm):
    """``cosim run system.ssp`` gives the results of the scenario it was exported from."""
    from cosim.app import cli
    from cosim.observer import results

    s = system(name, tmp_path, fmus, algorithm=algorithm)
    s.fmus[list(s.fmus)[-1]].step = 2e-3
    scenario.validate(s)
    ssp = ssp_write.export(s, tmp_path / f"{name}.ssp")
    ours = cosim.run(s)
    out = tmp_path / "run"
    assert cli.main(["run", str(ssp), "--output-dir", str(out), "--no-plots", "-q"]) == 0
    data = results.read_csv(out / results.RESULTS_CSV)
    assert list(data)[1:] == ours.names
    assert np.array_equal(data["time"], ours.time)
    for k, n in enumerate(ours.names):
        assert np.array_equal(data[n], ours.values[:, k]), n
