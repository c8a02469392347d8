"""Your own controller, end to end, as a control engineer does it with the command line: design
a PDC for another omega (and for another plant), run it in our master, in fmpy and libcosim
through an exported SSP, see a tampered design refused by the FMU's certificate check, and a
study over design inputs that designs each specification once."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest

from tests.hostile.corpus import PAPER, cosim, ensure_paper_fmus

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")
POSITIONS = ["plant.x", "plant.y", "plant.q1", "plant.q2"]


@pytest.fixture(scope="module")
def design65(tmp_path_factory) -> Path:
    ensure_paper_fmus()
    d = tmp_path_factory.mktemp("design65")
    p = cosim("design", "pdc", "--omega", "65", "--output", "d.ssv", cwd=d)
    assert p.returncode == 0, p.stderr
    assert "omega 65 rad/s: usable: the certificate holds" in p.stdout
    assert (d / "d.ssv").is_file() and (d / "d.md").is_file()
    return d / "d.ssv"


def _metrics(out: Path) -> dict:
    return json.loads((out / "metrics.json").read_text())


def _positions(out: Path) -> np.ndarray:
    with open(out / "results.csv") as f:
        return np.array([[float(r[n]) for n in POSITIONS] for r in csv.DictReader(f)])


def test_a_design_at_omega_65_runs_and_tracks(design65, tmp_path):
    p = cosim("run", "--parameters", design65, "--no-plots", "--output-dir", "r65", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    p60 = cosim(
        "run", "--set", "controller.omega=60", "--no-plots", "--output-dir", "r60", cwd=tmp_path
    )
    assert p60.returncode == 0, p60.stderr
    m65, m60 = _metrics(tmp_path / "r65"), _metrics(tmp_path / "r60")
    assert m65["status"] == "ok"
    assert m65["max_radial_error"] <= 2 * m60["max_radial_error"]
    # it is the given design that ran, not an embedded one
    assert m65["max_radial_error"] != m60["max_radial_error"]


def test_the_design_through_an_exported_ssp_equals_ours_in_fmpy_and_libcosim(design65, tmp_path):
    from cosim.ssp import importers

    p = cosim(
        "export-ssp",
        "--master",
        "jacobi",
        "--parameter-set",
        design65,
        "-O",
        "d.ssp",
        "-q",
        cwd=tmp_path,
    )
    assert p.returncode == 0, p.stderr
    p = cosim(
        "run",
        "--master",
        "jacobi",
        "--parameters",
        design65,
        "--no-plots",
        "--output-dir",
        "ours",
        cwd=tmp_path,
    )
    assert p.returncode == 0, p.stderr
    ours = _positions(tmp_path / "ours")
    # fmpy's simulate_ssp does not apply the SSD's bindings: importers.run_fmpy passes them as
    # its start values (parameter_set)
    fmpy = importers.run_fmpy(tmp_path / "d.ssp", POSITIONS)
    libcosim = importers.run_libcosim(tmp_path / "d.ssp", POSITIONS)
    assert fmpy.values.shape == libcosim.values.shape == ours.shape
    assert np.max(np.abs(fmpy.values[1:] - ours[1:])) <= 1e-9  # (fmpy reports no row 0)
    assert np.max(np.abs(libcosim.values - ours)) <= 1e-9


def test_the_gains_times_three_are_refused_at_initialisation(design65, tmp_path):
    text = design65.read_text()
    tampered, n = re.subn(
        r'(<ssv:Parameter name="K\[[^"]*\]">\s*<ssv:Real value=")([^"]*)"',
        lambda m: f'{m.group(1)}{3 * float(m.group(2))!r}"',
        text,
    )
    assert n == 48
    (tmp_path / "x3.ssv").write_text(tampered)
    p = cosim("run", "--parameters", "x3.ssv", "--no-plots", "--output-dir", "r", cwd=tmp_path)
    assert p.returncode == 2, p.stderr
    assert "initialization failed" in p.stderr and "certificate fails: LMI " in p.stderr
    assert re.search(r"rules? \d( and \d)?\) violated: largest eigenvalue", p.stderr)
    assert "margin -" in p.stderr
    assert (
        not (tmp_path / "r" / "results.csv").exists() or _metrics(tmp_path / "r")["status"] != "ok"
    )


def test_a_design_for_a_longer_link_tracks_that_plant_and_the_nominal_design_is_reported(tmp_path):
    ensure_paper_fmus()
    a = 0.07 * 1.05
    p = cosim(
        "design",
        "pdc",
        "--omega",
        "50",
        "--set",
        f"plant.a={a!r}",
        "--output",
        "a.ssv",
        cwd=tmp_path,
    )
    assert p.returncode == 0, p.stderr
    assert "usable: the certificate holds" in p.stdout
    assert "beside it: the nominal plant's design is NOT certified on this plant" in p.stdout
    report = (tmp_path / "a.md").read_text()
    assert "## The nominal design on this plant" in report and f"| a | 0.07 | {a!r} |" in report
    plant = ["--set", f"plant.a={a!r}", "--set", f"trajectory.a={a!r}"]
    p = cosim(
        "run", "--parameters", "a.ssv", *plant, "--no-plots", "--output-dir", "own", cwd=tmp_path
    )
    assert p.returncode == 0, p.stderr
    own = _metrics(tmp_path / "own")
    assert own["status"] == "ok" and own["max_radial_error"] < 0.5e-3  # tracks: < 0.5 mm
    # the run used the design's plant: the controller's model is the longer link's
    assert own["controller_model"]["a"] == pytest.approx(a)


def test_a_study_over_omega_designs_each_specification_once(tmp_path):
    ensure_paper_fmus()
    from cosim.app.robot import register_designs
    from cosim.sweep import designs
    from cosim.sweep.execution import sweep
    from cosim.sweep.study import load_study

    study = tmp_path / "omegas.toml"
    study.write_text(
        f'[study]\nscenario = "{PAPER}"\nname = "omegas"\n[base]\n"simulation.duration" = 0.05\n'
        '[grid]\n"controller.omega" = [45.0, 55.0, 65.0]\n"options.payload" = [0.0, 1.632]\n'
    )
    register_designs()
    designs.clear()
    try:
        summary = sweep(load_study(study), tmp_path / "out", serial=True, plots=False, quiet=True)
        computed = dict(designs.COMPUTED)
    finally:  # the registry is the process's: the next tests register their own providers
        designs.unregister("pdc")
        designs.clear()
    assert summary["status_counts"] == {"ok": 6}
    assert computed["cosim.app.robot:pdc_design"] == 3  # 6 runs, 3 designs
    import pandas as pd

    df = pd.read_csv(tmp_path / "out" / "sweep.csv")
    assert sorted(set(df["design.controller"])) == [
        "pdc:omega=45 min_gain",
        "pdc:omega=55 min_gain",
        "pdc:omega=65 min_gain",
    ]
