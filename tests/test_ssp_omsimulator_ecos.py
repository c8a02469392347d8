"""The exported paper system runs unchanged in OMSimulator and in Ecos, with our results.

* OMSimulator (its command line, ``OMSimulator paper.ssp --stopTime=0.5``) reads its master
  from the ``oms:FixedStepMaster`` annotation ``cosim export-ssp`` writes on the root system
  (its command line refuses the SSP without it), detects the algebraic loop of the PDC's
  ``Gamma_prev`` from the FMUs' declared dependencies and solves it at every step (KINSOL): it
  equals ``cosim run --master jacobi --coupling iterate`` (it has no delay mode). Found through
  ``COSIM_OMSIMULATOR`` (cosim/config.py) or the PATH (docs/using-the-fmus.md,
  "OMSimulator"). Skipped where it is not installed.
* Ecos (ecospy) applies one named parameter set per run: every ``.ssv`` of the export carries
  the system's name, so that one set applies every instance's values (here a payload, a
  controller tuning and a trajectory period, none the FMUs' defaults). Ecos is Jacobi with the
  loops delayed: it equals ``cosim run --master jacobi``. Skipped without ecospy or its
  ``libtbb.so.12`` (Debian's libtbb12).

Both compare the plant's joint and end-effector positions and velocities at every
communication point, to 1e-9 m (m/s). The runs are subprocesses: one Python interpreter per
process serves all the FMUs, and a crash must not take pytest with it.
"""

from __future__ import annotations

import csv
import os
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from cosim.ssp import SSD_NAME, importers, qualified
from tests.hostile.corpus import cosim, ensure_paper_fmus

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "scenarios" / "paper.toml"
TOL = 1e-9
COMPARED = ["plant.x", "plant.y", "plant.q1", "plant.q2", "plant.dq1", "plant.dq2"]
#: a value unlike the FMU's default in every instance's parameter set
SETS = ["--payload", "1.632", "--set", "controller.omega=40", "--set", "trajectory.period=0.55"]


def _export(tmp: Path, *options: str) -> Path:
    ensure_paper_fmus()
    ssp = tmp / "paper.ssp"
    p = cosim("export-ssp", PAPER, "--eps", "1e-3", "--master", "jacobi", *options, "-O", ssp, "-q")
    assert p.returncode == 0, p.stderr[-3000:]
    return ssp


def _ours(tmp: Path, *options: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    out = tmp / "ours"
    p = cosim(
        "run", PAPER, "--eps", "1e-3", "--master", "jacobi", *options,
        "--no-plots", "-q", "--output-dir", out,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr[-3000:]
    with (out / "results.csv").open(newline="") as f:
        rows = list(csv.reader(f))
    data = np.array(rows[1:], dtype=float)
    return data[:, 0], {n: data[:, k] for k, n in enumerate(rows[0])}


def _max_diff(theirs, ours: dict, names: list[str]) -> float:
    return max(float(np.max(np.abs(theirs[n] - ours[n]))) for n in names)


# -- what the export carries ---------------------------------------------------------------


def test_export_names_every_set_after_the_system_and_writes_the_omsimulator_master(tmp_path):
    ssp = _export(tmp_path, *SETS)
    assert importers.parameter_set_names(ssp) == ["paper"]
    with zipfile.ZipFile(ssp) as z:
        root = ET.fromstring(z.read(SSD_NAME))
        ssv = sorted(n for n in z.namelist() if n.endswith(".ssv"))
        assert ssv == [
            "resources/controller.ssv",
            "resources/plant.ssv",
            "resources/trajectory.ssv",
        ]
        assert {ET.fromstring(z.read(n)).get("name") for n in ssv} == {"paper"}
    system = root.find(qualified("ssd:System"))
    master = system.find(
        f"{qualified('ssd:Annotations')}/{qualified('ssc:Annotation')}[@type='org.openmodelica']"
        f"/{qualified('oms:Annotations')}/{qualified('oms:SimulationInformation')}"
        f"/{qualified('oms:FixedStepMaster')}"
    )
    assert master is not None, "no oms:FixedStepMaster on the root system"
    assert master.get("description") == "oms-ma"
    assert float(master.get("stepSize")) == 1e-3  # --eps
    assert float(master.get("relativeTolerance")) == 1e-8  # [coupling] tolerance
    # the prefixes are literal for OMSimulator's parser (pugixml)
    assert b"<oms:FixedStepMaster " in zipfile.ZipFile(ssp).read(SSD_NAME)


def test_the_export_stays_valid_ssp_and_reads_back(tmp_path):
    from fmpy.ssp.ssd import read_ssd

    ssp = _export(tmp_path, "--name", "biglide")
    read_ssd(str(ssp), validate=True)  # the SSP 1.0 schemas: the annotation is allowed
    assert importers.parameter_set_names(ssp) == ["biglide"]
    p = cosim("check", ssp)
    assert p.returncode == 0, p.stderr[-3000:]


# -- Ecos ----------------------------------------------------------------------------------


def test_ecos_applies_every_parameter_set_and_equals_ours(tmp_path):
    why = importers.ecos_unavailable()
    if why:
        pytest.skip(f"Ecos cannot run here: {why}")
    ssp = _export(tmp_path, *SETS)
    applied = ["plant.delta_m", "controller.omega", "trajectory.period"]
    theirs = importers.run_isolated("ecos", ssp, COMPARED + applied)
    assert [float(theirs[n][0]) for n in applied] == [1.632, 40.0, 0.55]
    time, ours = _ours(tmp_path, *SETS)
    assert len(theirs.time) == len(time) == 501
    assert float(np.max(np.abs(theirs.time - time))) < 1e-12
    diff = _max_diff(theirs, ours, COMPARED)
    assert diff <= TOL, f"Ecos vs cosim run --master jacobi: max |difference| = {diff:.3g}"
    assert np.ptp(ours["plant.x"]) > 1e-2  # the robot really goes round


# -- OMSimulator ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def omsimulator() -> str:
    exe = importers.omsimulator_executable()
    if exe is None:
        pytest.skip(
            "OMSimulator not found: install it (docs/using-the-fmus.md, 'OMSimulator') and "
            "set COSIM_OMSIMULATOR to the executable, or put it on the PATH"
        )
    return exe


@pytest.mark.parametrize("sets", [[], SETS], ids=["paper", "payload-1.632"])
def test_omsimulator_command_line_runs_the_export_unchanged(tmp_path, omsimulator, sets):
    ssp = _export(tmp_path, *sets)
    applied = ["plant.delta_m", "controller.omega", "trajectory.period"]
    theirs = importers.run_omsimulator(
        ssp,
        COMPARED + applied,
        stop_time=0.5,
        executable=omsimulator,
        options=["--addParametersToCSV=true"],  # the parameters as columns: what it applied
    )
    expected = [1.632, 40.0, 0.55] if sets else [0.0, 50.0, 0.5]
    assert [float(theirs[n][-1]) for n in applied] == expected
    time, ours = _ours(tmp_path, "--coupling", "iterate", *sets)
    assert len(theirs.time) == len(time) == 501
    assert float(np.max(np.abs(theirs.time - time))) < 1e-12
    diff = _max_diff(theirs, ours, COMPARED)
    assert diff <= TOL, (
        f"OMSimulator vs cosim run --coupling iterate: max |difference| = {diff:.3g}"
    )
    assert np.ptp(ours["plant.x"]) > 1e-2


def test_omsimulator_refuses_the_export_without_its_annotation(tmp_path, omsimulator):
    """Why the annotation is written: without it OMSimulator's command line does not run the
    system (it aborts), so the test above would not be a test of the export."""
    ssp = _export(tmp_path)
    bare = tmp_path / "bare.ssp"
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(bare, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == SSD_NAME:
                root = ET.fromstring(data)
                system = root.find(qualified("ssd:System"))
                system.remove(system.find(qualified("ssd:Annotations")))
                data = ET.tostring(root, xml_declaration=True, encoding="utf-8")
            dst.writestr(item, data)
    with pytest.raises(importers.ImporterError):
        importers.run_omsimulator(bare, COMPARED, stop_time=0.5, executable=omsimulator)


def test_omsimulator_is_found_through_the_environment(tmp_path, monkeypatch):
    exe = tmp_path / "OMSimulator"
    exe.write_text("#!/bin/sh\nexit 0\n")
    exe.chmod(0o755)
    monkeypatch.setenv("COSIM_OMSIMULATOR", str(exe))
    assert importers.omsimulator_executable() == str(exe)
    monkeypatch.setenv("COSIM_OMSIMULATOR", str(tmp_path / "absent"))
    assert importers.omsimulator_executable() is None  # named but not there: not the PATH's
    monkeypatch.setenv("COSIM_OMSIMULATOR", "")
    monkeypatch.setenv("PATH", str(tmp_path) + os.pathsep + os.environ.get("PATH", ""))
    assert importers.omsimulator_executable() == str(exe)
