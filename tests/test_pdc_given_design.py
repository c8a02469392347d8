"""A PDC (and a CTC) designed with ``cosim design ... --output X.ssv``, run from its parameter set.

The .ssv's values are given to the paper's system as the controller's start values (the
scenario's ``[fmus.controller.parameters]``, set by the master's instances as any importer
sets start values), and to the PDC FMU alone through fmpy:

* the omega = 65 rad/s design tracks the circle (max radial error at most twice the embedded
  omega = 60 design's);
* every gain x 3 is refused at initialisation (fmi2Error) with the violated LMI named; with
  ``certificate = 1`` it runs, with a warning;
* ``gains_source = 0`` is today's FMU: the paper's results bit for bit (sha256 of results.csv),
  and the default design given as parameters (``gains_source = 1``, nothing else set) gives
  the same results as the embedded one, bit for bit;
* a design for a plant with a +5 % link length (``--set plant.a=...``) tracks that plant (the
  nominal design on it is measured beside);
* the CTC from ``cosim design ctc`` equals the CTC of the same omega, bit for bit.
"""

from __future__ import annotations

import hashlib
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim import scenario
from cosim.ssp import NS
from tests.conftest_fmus import FmuRun
from tests.hostile.corpus import REPO, cosim as cosim_cli, ensure_paper_fmus

PAPER = REPO / "scenarios" / "paper.toml"
PAPER_CTC = REPO / "scenarios" / "paper_ctc.toml"
PAPER_SHA256 = "fa99de134b0d10077ea0f692697f2cfde771fda17134afbdd7dd5df5c681c079"
A_PLUS_5 = 0.07 * 1.05  # m: the link length + 5 %


#: the FMUs of this test session (built from this tree), by model name
FMUS: dict[str, Path] = {}


@pytest.fixture(scope="module", autouse=True)
def _session_fmus(project_fmus):
    """The session's FMUs, built before any FMU of this module runs in this process (a build
    after in-process runs finds the bundled packages already imported); the paper's FMUs in
    build/fmus for the command line."""
    FMUS.update(project_fmus)
    ensure_paper_fmus()


def read_ssv(path: Path) -> dict:
    """An SSP parameter set as {name: int | float}."""
    out: dict = {}
    for p in ET.parse(path).getroot().iter(f"{{{NS['ssv']}}}Parameter"):
        (typed,) = list(p)
        kind = typed.tag.split("}")[1]
        out[p.get("name")] = (
            int(typed.get("value")) if kind == "Integer" else float(typed.get("value"))
        )
    return out


def _design(tmp: Path, name: str, *argv: str) -> dict:
    out = tmp / f"{name}.ssv"
    p = cosim_cli("design", *argv, "--output", str(out), cwd=tmp, timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    assert out.with_suffix(".md").is_file()
    return read_ssv(out)


@pytest.fixture(scope="module")
def designs(tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("designs")
    return {
        "d65": _design(tmp, "d65", "pdc", "--omega", "65"),
        "a5": _design(tmp, "a5", "pdc", "--set", f"plant.a={A_PLUS_5!r}"),
        "ctc": _design(tmp, "ctc", "ctc", "--omega", "50"),
        "dir": tmp,
    }


def _run(controller: dict, plant: dict | None = None, path: Path = PAPER, **kw):
    """The paper's system with these controller (and plant) parameters; a plant's link length
    is the trajectory's too (its inverse kinematics give the joint-space reference)."""
    s = scenario.load(path)
    for f in s.fmus.values():
        f.path = FMUS[f.path.stem]
    s.fmus["controller"].parameters.update(controller)
    if plant:
        s.fmus["plant"].parameters.update(plant)
        if "a" in plant:
            s.fmus["trajectory"].parameters["a"] = plant["a"]
    scenario.validate(s)
    return cosim.run(s, **kw)


def max_radial_error(r) -> float:
    """m: the largest |distance to the circle's centre - radius| (the paper's circle)."""
    x, y = np.asarray(r["plant.x"]), np.asarray(r["plant.y"])
    return float(np.max(np.abs(np.hypot(x - 0.1095, y - 0.05910795208768444) - 0.007)))


def test_the_ssv_is_an_ssp_parameter_set_with_every_given_variable(designs):
    v = designs["d65"]
    assert v["gains_source"] == 1 and v["omega"] == 65.0 and v["design"] == 0
    assert sum(k.startswith("K[") for k in v) == 48 and sum(k.startswith("P[") for k in v) == 36
    root = ET.parse(designs["dir"] / "d65.ssv").getroot()
    assert root.tag == f"{{{NS['ssv']}}}ParameterSet" and root.get("version") == "1.0"
    report = (designs["dir"] / "d65.md").read_text()
    assert "## Certificate" in report and "all hold" in report


def test_design_at_65_tracks(designs):
    r = _run(designs["d65"])
    assert r.ok, r.message
    r60 = _run({"omega": 60.0})
    assert r60.ok, r60.message
    e65, e60 = max_radial_error(r), max_radial_error(r60)
    print(f"max radial error: omega 65 designed {e65 * 1e3:.4f} mm, 60 embedded {e60 * 1e3:.4f} mm")
    assert e65 <= 2 * e60, (e65, e60)


def test_tripled_gains_are_refused_naming_the_lmi(designs):
    bad = {k: (3 * x if k.startswith("K[") else x) for k, x in designs["d65"].items()}
    r = _run(bad, initialize_only=True)
    assert not r.initialized and r.status == cosim.ERROR
    assert "the PDC certificate fails: LMI " in r.message
    assert "violated: largest eigenvalue" in r.message and "margin -" in r.message
    assert "K[1,1,1]=" not in r.message  # the 100 values are counted, not listed
    warned = _run({**bad, "certificate": 1})
    assert warned.ok, warned.message
    assert any("certificate = 1" in line for line in warned.log_lines("controller"))


def test_embedded_source_is_todays_fmu_bit_for_bit(tmp_path):
    p = cosim_cli("run", str(PAPER), "--no-plots", "--output-dir", str(tmp_path / "paper"))
    assert p.returncode == 0, p.stderr[-3000:]
    digest = hashlib.sha256((tmp_path / "paper" / "results.csv").read_bytes()).hexdigest()
    assert digest == PAPER_SHA256
    embedded = _run({"gains_source": 0})
    given = _run({"gains_source": 1})  # the start values: the default embedded design
    assert embedded.ok and given.ok, (embedded.message, given.message)
    for name in embedded.names:
        assert np.array_equal(embedded[name], given[name], equal_nan=True), name


def test_design_for_a_longer_link_tracks_that_plant(designs):
    plant = {"a": A_PLUS_5}
    designed = _run(designs["a5"], plant)
    nominal = _run({}, plant)
    assert designed.ok and nominal.ok, (designed.message, nominal.message)
    assert designs["a5"]["a"] == A_PLUS_5
    e_designed, e_nominal = max_radial_error(designed), max_radial_error(nominal)
    e_paper = max_radial_error(_run({}))
    # the nominal min_gain design's disk LMIs have a margin of only eps = 1e-3 (scaled),
    # and on the longer link's TS model they fail (disk[1,1]): the FMU refuses it there
    print(f"a + 5 %: designed {e_designed * 1e3:.4f} mm, nominal design {e_nominal * 1e3:.4f} mm")
    assert e_designed <= 2 * e_paper, (e_designed, e_paper)
    # the nominal design's certificate does not hold on the longer link's TS model
    r = _run({"gains_source": 1, "a": A_PLUS_5}, plant, initialize_only=True)
    assert not r.initialized and "the PDC certificate fails" in r.message


def test_ctc_design_equals_the_ctc_of_its_omega(designs):
    v = designs["ctc"]
    assert v["gains_source"] == 1 and v["Kp[2]"] == 3 * 50.0**2
    given = _run(v, path=PAPER_CTC)
    ours = _run({}, path=PAPER_CTC)
    assert given.ok and ours.ok
    for name in ours.names:
        assert np.array_equal(ours[name], given[name], equal_nan=True), name
    slower = _run({**v, "Kp[2]": v["Kp[2]"] / 2}, path=PAPER_CTC)
    assert not np.array_equal(slower["plant.q2"], ours["plant.q2"])


def test_every_embedded_design_given_to_the_fmu_initialises():
    """Each feasible embedded design, given as parameters (fmpy start values), passes the FMU's
    certificate and gives the embedded design's premise bounds."""
    from biglide.pdc_design import entry_parameters, load_gains_file

    designs = [d for d in load_gains_file()["designs"] if d.get("feasible", True)]
    for d in designs:
        values = entry_parameters(d)
        with FmuRun(FMUS["BiglidePdcController"], "controller") as f:
            assert f.initialize(**values) == 0, (d["omega"], d["objective"], f.messages())
            assert f.get("lambda2_hi")[0] == pytest.approx(values["a"] * values["lambda_hi[2]"])


def test_the_fmu_alone_through_fmpy(designs):
    """fmpy's start values: the design initialises (the check adds some 10-40 ms to the
    instantiation on a loaded 2-core machine); a tampered gain is refused."""
    v = designs["d65"]
    times = {}
    for label, params in (("embedded", {}), ("given", v)):
        t0 = time.perf_counter()
        with FmuRun(FMUS["BiglidePdcController"], "controller") as f:
            assert f.initialize(**params) == 0, f.messages()
            times[label] = time.perf_counter() - t0
            assert f.get("lambda1_lo")[0] == pytest.approx(v["a"] * v["lambda_lo[1]"])
    print(f"instantiate + initialise: {times}")
    bad = {**v, "K[2,1,3]": 10 * v["K[2,1,3]"]}
    with FmuRun(FMUS["BiglidePdcController"], "controller") as f:
        assert f.initialize(**bad) == 3  # fmi2Error
        assert f.get("fault_code") == [3]
        (error,) = [m for m in f.messages("error") if "certificate" in m]
        assert "LMI " in error and "rule" in error and "margin -" in error
