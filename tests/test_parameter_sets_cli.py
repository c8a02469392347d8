"""``cosim run/check --parameters [INSTANCE=]FILE.ssv`` and ``cosim export-ssp --parameter-set``
as a user runs them: the refusals (exit 2, naming the file, the parameter, the value and what is
allowed, nothing written), what ``cosim check`` shows, the notes of ``cosim run``."""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import pytest

from tests.hostile.corpus import Case, check, cosim, ensure_paper_fmus
from tests.test_parameter_set_files import write_ssv


@pytest.fixture(scope="module", autouse=True)
def _paper_fmus():
    ensure_paper_fmus()


def _files(**sets):
    """``prepare``: write each ``name = {param: (kind, text)}`` as ``{tmp}/name.ssv``."""

    def prepare(tmp: Path) -> None:
        for name, params in sets.items():
            write_ssv(tmp / f"{name}.ssv", params)

    return prepare


RUN = ["run", "-d", "0.001", "--no-plots", "-q", "--output-dir", "{tmp}/out"]

CASES = [
    Case(
        "unknown-name",
        [*RUN, "--parameters", "plant={tmp}/d.ssv"],
        2,
        r"--parameters .*d\.ssv: plant\.delta_mm: 'plant' \(BiglidePlant\.fmu\) has no "
        r"variable 'delta_mm'; did you mean 'delta_m'\?",
        _files(d={"delta_mm": ("Real", "0.5")}),
        absent=["{tmp}/out"],
    ),
    Case(
        "wrong-type",
        [*RUN, "--parameters", "{tmp}/d.ssv"],
        2,
        r"d\.ssv: plant\.delta_m = 'heavy': string given, but 'delta_m' is of type Real",
        _files(d={"delta_m": ("String", "heavy")}),
        absent=["{tmp}/out"],
    ),
    Case(
        "out-of-range",
        [*RUN, "--parameters", "{tmp}/d.ssv"],
        2,
        r"d\.ssv: plant\.delta_m = -1\.0 kg: out of the range the FMU declares for "
        r"'delta_m': allowed >= 0",
        _files(d={"delta_m": ("Real", "-1")}),
        absent=["{tmp}/out"],
    ),
    Case(
        "ambiguous",
        [*RUN, "--parameters", "{tmp}/d.ssv"],
        2,
        r"the instances 'controller', 'plant' all declare every parameter of the set; give "
        r"the one it is for: --parameters INSTANCE=",
        _files(d={"Gamma_max": ("Real", "40")}),
        absent=["{tmp}/out"],
    ),
    Case(
        "contradicting-sets",
        [*RUN, "--parameters", "{tmp}/a.ssv", "--parameters", "{tmp}/b.ssv"],
        2,
        r"a\.ssv and --parameters .*b\.ssv: both give plant\.delta_m \(0\.5, 0\.7\)",
        _files(a={"delta_m": ("Real", "0.5")}, b={"delta_m": ("Real", "0.7")}),
        absent=["{tmp}/out"],
    ),
    Case(
        "unknown-instance",
        ["check", "--parameters", "robot={tmp}/a.ssv"],
        2,
        r"--parameters robot=.*a\.ssv: unknown instance 'robot' \(instances: trajectory, "
        r"controller, plant\)",
        _files(a={"delta_m": ("Real", "0.5")}),
    ),
    Case(
        "not-a-parameter-set",
        ["check", "--parameters", "{tmp}/a.ssv"],
        2,
        r"--parameters .*a\.ssv: the root element is <html>; allowed: an SSP 1\.0 parameter set",
        lambda tmp: (tmp / "a.ssv").write_text("<html/>") and None,
    ),
    Case(
        "fifo",
        [*RUN, "--parameters", "{tmp}/d.ssv"],
        2,
        r"--parameters .*d\.ssv: is a FIFO; allowed: a regular file",
        lambda tmp: os.mkfifo(tmp / "d.ssv"),
        absent=["{tmp}/out"],
        timeout=60,
    ),
    Case(
        "missing-file",
        ["check", "--parameters", "{tmp}/none.ssv"],
        2,
        r"--parameters .*none\.ssv: No such file or directory",
    ),
]


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_refusals(tmp_path, case):
    check(case, tmp_path)


def test_check_shows_the_sets_in_use(tmp_path):
    write_ssv(tmp_path / "d.ssv", {"delta_m": ("Real", "0.816"), "k_t": ("Real", "3880.0")})
    p = cosim("check", "--parameters", f"plant={tmp_path}/d.ssv", "--set", "plant.k_t=4000")
    assert p.returncode == 0, p.stderr
    assert f"plant <- --parameters {tmp_path}/d.ssv: 2 values, 1 differ from the FMU's" in p.stdout
    assert "delta_m = 0.816 (FMU start 0.0)" in p.stdout
    assert "delta_m: replaces fmus.plant.parameters.delta_m = 0.0" in p.stdout
    assert "k_t: not applied, the command line (4000.0) is stronger" in p.stdout
    p = cosim("check", "--json", "--parameters", f"{tmp_path}/d.ssv")
    (d,) = json.loads(p.stdout)["parameter_sets"]
    assert d["instance"] == "plant" and d["values"] == 2
    assert d["changed"] == {"delta_m": ["0.0", 0.816]}


def test_run_says_what_replaced_what(tmp_path):
    write_ssv(tmp_path / "d.ssv", {"delta_m": ("Real", "0.816")})
    p = cosim(
        *[a.replace("{tmp}", str(tmp_path)) for a in RUN], "--parameters", "d.ssv", cwd=tmp_path
    )
    assert p.returncode == 0, p.stderr
    assert "cosim: note: --parameters d.ssv: plant.delta_m = 0.816 replaces the scenario's 0.0" in (
        p.stderr
    )


def test_export_ssp_takes_parameter_sets(tmp_path):
    write_ssv(tmp_path / "d.ssv", {"delta_m": ("Real", "0.816")})
    p = cosim("export-ssp", "--parameter-set", "d.ssv", "-O", "x.ssp", "-q", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    with zipfile.ZipFile(tmp_path / "x.ssp") as z:
        assert b'name="delta_m"' in z.read("resources/parameter-sets/plant/d.ssv")
    p = cosim("check", "--json", str(tmp_path / "x.ssp"))
    assert p.returncode == 0, p.stderr


def _study(tmp: Path) -> Path:
    from tests.hostile.corpus import PAPER

    path = tmp / "study.toml"
    path.write_text(
        f'[study]\nscenario = "{PAPER}"\nname = "sets"\nisolation = "worker"\n'
        f'[base]\n"simulation.duration" = 0.02\n[grid]\n"options.eps" = [1e-4, 2e-4]\n'
    )
    return path


def test_sweep_applies_the_sets_to_every_run(tmp_path):
    import pandas as pd

    study = _study(tmp_path)
    write_ssv(tmp_path / "payload.ssv", {"delta_m": ("Real", "0.816")})
    common = ["sweep", str(study), "--serial", "-q", "--no-plots"]
    p = cosim(*common, "--output-dir", tmp_path / "plain")
    assert p.returncode == 0, p.stderr
    p = cosim(
        *common, "--output-dir", tmp_path / "payload", "--parameters", tmp_path / "payload.ssv"
    )
    assert p.returncode == 0, p.stderr
    plain = pd.read_csv(tmp_path / "plain" / "sweep.csv").sort_values("options.eps")
    payload = pd.read_csv(tmp_path / "payload" / "sweep.csv").sort_values("options.eps")
    assert (payload["status"] == "ok").all()
    assert not (plain["ISV"].to_numpy() == payload["ISV"].to_numpy()).any()


def test_sweep_refuses_a_bad_set_before_any_run(tmp_path):
    study = _study(tmp_path)
    write_ssv(tmp_path / "bad.ssv", {"k_t": ("Real", "-1")})
    p = cosim(
        "sweep", study, "--serial", "-q", "--output-dir", tmp_path / "out",
        "--parameters", tmp_path / "bad.ssv",
    )  # fmt: skip
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert "--parameters" in p.stderr and "plant.k_t = -1.0" in p.stderr
    assert "nothing was run" in p.stderr
    assert not (tmp_path / "out").exists()


def test_sweep_checks_the_sets_in_every_variant(tmp_path):
    from tests.hostile.corpus import PAPER

    study = tmp_path / "variants.toml"
    study.write_text(
        f'[study]\nscenario = "{PAPER}"\nname = "v"\n[base]\n"simulation.duration" = 0.01\n'
        f'[grid]\n"options.controller" = ["pdc", "ctc"]\n'
    )
    write_ssv(tmp_path / "pdc.ssv", {"design": ("Integer", "1")})  # the PDC FMU's own
    p = cosim(
        "sweep", study, "--serial", "-q", "--output-dir", tmp_path / "out",
        "--parameters", f"controller={tmp_path}/pdc.ssv",
    )  # fmt: skip
    assert p.returncode == 2, p.stderr
    assert "options.controller = 'ctc'" in p.stderr
    assert "controller.design: 'controller' (BiglideCtcController.fmu) has no variable" in p.stderr
    assert not (tmp_path / "out").exists()
