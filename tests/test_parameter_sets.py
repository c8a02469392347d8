"""Parameter sets with the paper's FMUs: a set changes a run exactly as the same values given by
name do, a scenario's own set, the export to SSP and back, and a study whose grid varies a
design input (a design provider registered by the test: tests/design_fakes.py)."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim import scenario
from cosim.algorithm import execution
from cosim.scenario.prepare import prepare
from cosim.ssp import importers, write as ssp_write
from cosim.sweep import designs
from cosim.sweep.execution import sweep
from cosim.sweep.study import load_study
from tests.hostile.corpus import PAPER, REPO, ensure_paper_fmus
from tests.test_parameter_set_files import write_ssv

DURATION = 0.02  # s: 200 steps of the paper's system


@pytest.fixture(autouse=True)
def _only_this_modules_providers(monkeypatch):
    """Each test starts with no design provider registered: the registry is the process's,
    and an in-process ``cosim sweep`` of an earlier test registers the robot's."""
    from cosim.sweep import designs as _designs

    monkeypatch.setattr(_designs, "_REGISTERED", {})
    _designs.clear()
    yield
    _designs.clear()


@pytest.fixture(scope="module", autouse=True)
def _paper_fmus():
    ensure_paper_fmus()


def _run(**edits):
    s = prepare(PAPER, duration=DURATION, **edits)
    result = execution.run(s)
    assert result.status == "ok", result.message
    return s, result


def test_a_set_changes_the_run_as_the_same_value_given_by_name(tmp_path):
    ssv = write_ssv(tmp_path / "payload.ssv", {"delta_m": ("Real", "0.816")})
    s, with_set = _run(parameter_sets=[f"plant={ssv}"])
    assert s.fmus["plant"].parameters["delta_m"] == 0.816
    assert s.parameter_sets[0].replaces == {"delta_m": 0.0}  # the scenario's value, said
    _, by_name = _run(sets=["plant.delta_m=0.816"])
    _, nominal = _run()
    assert with_set.names == by_name.names
    assert np.array_equal(with_set.values, by_name.values)  # bit for bit
    assert not np.array_equal(with_set.values, nominal.values)


def test_set_is_weaker_than_set_option_and_the_instance_is_found(tmp_path):
    ssv = write_ssv(tmp_path / "payload.ssv", {"delta_m": ("Real", "0.816")})
    s = prepare(PAPER, duration=DURATION, parameter_sets=[str(ssv)], sets=["plant.delta_m=0.5"])
    assert s.parameter_sets[0].instance == "plant"  # the only FMU declaring delta_m
    assert s.fmus["plant"].parameters["delta_m"] == 0.5
    assert s.parameter_sets[0].replaced == {"delta_m": "the command line (0.5)"}


def _paper_copy(tmp_path: Path, plant_lines: str) -> Path:
    """The paper's scenario in ``tmp_path`` (its FMUs and hooks where they are), with
    ``plant_lines`` added to its [fmus.plant] table."""
    text = PAPER.read_text().replace('"../build/', f'"{REPO}/build/')
    text = text.replace('path = "' + f"{REPO}/build/fmus/BiglidePlant.fmu" + '"', "")
    text = text.replace(
        "[fmus.plant]\n",
        f'[fmus.plant]\npath = "{REPO}/build/fmus/BiglidePlant.fmu"\n{plant_lines}\n',
    )
    path = tmp_path / "paper_copy.toml"
    path.write_text(text)
    return path


def test_a_scenario_names_its_sets_relative_to_itself(tmp_path):
    write_ssv(tmp_path / "stiff.ssv", {"k_t": ("Real", "7760.0"), "delta_m": ("Real", "0.3")})
    path = _paper_copy(tmp_path, 'parameter_sets = ["stiff.ssv"]')
    s = scenario.load(path)
    scenario.validate(s)
    # k_t from the set; delta_m: the table of the same file is stronger than its set
    assert s.fmus["plant"].parameters["k_t"] == 7760.0
    assert s.fmus["plant"].parameters["delta_m"] == 0.0
    assert s.parameter_sets[0].replaced == {"delta_m": "fmus.plant.parameters (0.0)"}


def test_export_carries_the_set_and_our_reader_applies_it_back(tmp_path):
    from fmpy.ssp.ssd import read_ssd

    ssv = write_ssv(tmp_path / "payload.ssv", {"delta_m": ("Real", "0.816")})
    s = prepare(PAPER, duration=DURATION, parameter_sets=[f"plant={ssv}"], algorithm="jacobi")
    ssp = ssp_write.export(s, tmp_path / "x.ssp")
    member = "resources/parameter-sets/plant/payload.ssv"
    with zipfile.ZipFile(ssp) as z:
        assert member in z.namelist()
        own = z.read("resources/plant.ssv").decode()
    # the instance's own (last) set repeats it: an importer applying one named set per run
    # keeps only a component's last set of that name
    assert 'name="delta_m"' in own and "0.816" in own
    ssd = read_ssd(str(ssp), validate=True)  # the SSP 1.0 schema
    (plant,) = [c for c in ssd.system.elements if c.name == "plant"]
    assert [b.source for b in plant.parameterBindings][0] == member
    fmpy_values = {p.name: p.value for p in importers.fmpy_parameter_set(ssp).parameters}
    assert fmpy_values["plant.delta_m"] == 0.816
    back = scenario.load(ssp)
    scenario.validate(back)
    assert back.fmus["plant"].parameters["delta_m"] == 0.816
    ours = execution.run(s)
    again = execution.run(back)
    assert np.array_equal(ours.values, again.values)


# -- designs in a study ----------------------------------------------------------------------


FAKE = designs.DesignProvider(
    "fake", "BiglidePdcController", ("omega",), "tests.design_fakes:gamma_for_omega"
)


@pytest.fixture
def fake_provider():
    designs.register(FAKE)
    designs.clear()
    yield FAKE
    designs.unregister(FAKE.name)


def _study(tmp_path: Path, grid: str, isolation: str = "worker") -> Path:
    path = tmp_path / "designs.toml"
    path.write_text(
        f'[study]\nscenario = "{PAPER}"\nname = "designs"\nisolation = "{isolation}"\n'
        f'[base]\n"simulation.duration" = {DURATION}\n[grid]\n{grid}\n'
    )
    return path


def test_a_grid_over_a_design_input_designs_each_specification_once(tmp_path, fake_provider):
    study = load_study(
        _study(tmp_path, '"controller.omega" = [40.0, 50.0, 60.0]\n"plant.delta_m" = [0.0, 0.5]')
    )
    assert list(study.designs) == ["controller"]
    summary = sweep(study, tmp_path / "out", serial=True, plots=False, quiet=True)
    assert summary["status_counts"] == {"ok": 4, "error": 2}
    assert designs.COMPUTED[FAKE.function] == 3  # 6 runs, 3 specifications
    df = pd.read_csv(tmp_path / "out" / "sweep.csv")
    by = {(r["controller.omega"], r["plant.delta_m"]): r for _, r in df.iterrows()}
    assert by[(50.0, 0.0)]["design.controller"] == "fake:omega=50"
    assert by[(60.0, 0.5)]["design.controller"] == "fake:omega=60"
    bad = by[(40.0, 0.0)]
    assert bad["status"] == "error" and bad["design.controller"] == "fake: failed"
    assert "no design satisfies the LMIs at omega = 40" in bad["message"]
    # the design's set is applied: the run equals the one given Gamma_max = 0.25 N by name
    s, by_name = _run(sets=["controller.omega=50", "controller.Gamma_max=0.25"])
    assert by[(50.0, 0.0)]["ISV"] == _metrics(s, by_name, tmp_path)["ISV"]
    _, nominal = _run()
    assert by[(50.0, 0.0)]["ISV"] != _metrics(s, nominal, tmp_path)["ISV"]


def _metrics(s, result, tmp_path: Path) -> dict:
    from cosim.observer.postprocess import call_hook

    return call_hook(
        scenario.load_hook(s.postprocess[0], s.base_dir), result, tmp_path, plots=False, scenario=s
    )


def test_a_study_without_a_design_input_is_not_designed(tmp_path, fake_provider):
    study = load_study(_study(tmp_path, '"plant.delta_m" = [0.0, 0.5]'))
    assert study.designs == {}


@pytest.mark.slow
def test_on_a_dask_cluster_each_worker_designs_each_specification_once(
    tmp_path, fake_provider, monkeypatch
):
    from tests.design_fakes import LOG_ENV

    log = tmp_path / "designs.log"
    monkeypatch.setenv(LOG_ENV, str(log))
    # subprocess isolation: each run in a child process, its design made in the worker
    study = load_study(
        _study(
            tmp_path,
            '"controller.omega" = [40.0, 50.0, 60.0]\n"plant.delta_m" = [0.0, 0.5]',
            isolation="subprocess",
        )
    )
    summary = sweep(study, tmp_path / "out", workers=1, plots=False, quiet=True)
    assert summary["status_counts"] == {"ok": 4, "error": 2}
    calls = log.read_text().split()
    pids, omegas = calls[0::2], calls[1::2]
    assert sorted(omegas) == ["40", "50", "60"]  # 6 runs, 3 designs, in one worker
    assert len(set(pids)) == 1
    df = pd.read_csv(tmp_path / "out" / "sweep.csv")
    assert set(df["design.controller"]) == {"fake:omega=50", "fake:omega=60", "fake: failed"}
