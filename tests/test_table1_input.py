"""``cosim table1``: bad input is refused before any work (exit 2, nothing created or changed).

Every row's scenario is built and checked as ``cosim run`` would check it before the first
run; a ``--set`` of what the table sets per row (the payload) is refused, not obeyed.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def scenario(tmp_path_factory, project_fmus):  # noqa: F811
    d = tmp_path_factory.mktemp("table1_input_scenarios")
    fmu_dir = Path(next(iter(project_fmus.values()))).parent.as_posix()
    for name in ("paper.toml", "paper_ctc.toml"):
        text = (REPO / "scenarios" / name).read_text().replace("../build/fmus", fmu_dir)
        (d / name).write_text(text)
    return d / "paper.toml"


def table1(capsys, *args) -> tuple[int, str]:
    from cosim.app.table1 import main

    code = main([str(a) for a in args])
    return code, capsys.readouterr().err


def listing(directory: Path) -> list[str]:
    return sorted(str(p.relative_to(directory)) for p in directory.rglob("*"))


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--set", "plant.delta_m=1"], ["--set", "plant.delta_m=1", "--payloads", "for each row"]),
        (["--set", " plant.delta_m = 2"], ["--set", "plant.delta_m", "--payloads"]),
        (["--eps", "3e-4"], ["--eps", "multiple"]),
        (["--payloads", "-1"], ["delta_m", "-1", ">= 0"]),
        (["--payloads", "0,-1"], ["delta_m", "-1", ">= 0"]),
        (["--payloads", "nan"], ["--payloads", "nan", "finite"]),
        (["--payloads", "inf"], ["--payloads", "inf", "finite"]),
        (["--payloads", ""], ["--payloads", "no payload", "allowed"]),
        (["--payloads", "0,0"], ["--payloads", "0 kg", "twice"]),
        (["--payloads", "0.816,0.8160000001"], ["--payloads", "twice"]),
        (["--controllers", "pdc,pdc"], ["--controllers", "pdc", "twice"]),
        (["-d", "0"], ["--duration", "positive"]),
        (["-d", "-1"], ["--duration", "positive"]),
        (["-d", "1e-5"], ["stop_time", "base_step"]),
        (["--set", "plant.delta_mm=1"], ["delta_mm", "delta_m"]),
        (["--set", "plant"], ["--set", "instance.variable=value"]),
    ],
)
def test_refused_before_anything_is_created(scenario, tmp_path, capsys, extra, words):
    out = tmp_path / "new" / "t1"
    code, err = table1(
        capsys,
        "--scenario",
        scenario,
        "--output-dir",
        out,
        "-d",
        "0.01",
        "--no-plots",
        "-q",
        *extra,
    )
    assert code == 2, err
    assert "Traceback" not in err
    for w in words:
        assert w in err, (w, err)
    assert not (tmp_path / "new").exists(), listing(tmp_path)


def test_refused_leaves_an_existing_directory_unchanged(scenario, tmp_path, capsys):
    out = tmp_path / "t1"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    before = listing(out)
    code, err = table1(
        capsys,
        "--scenario",
        scenario,
        "--output-dir",
        out,
        "-d",
        "0.01",
        "--no-plots",
        "-q",
        "--payloads",
        "0,0.816,-1",
    )
    assert code == 2, err
    assert listing(out) == before


def test_missing_scenario_creates_nothing(tmp_path, capsys):
    out = tmp_path / "t1"
    code, err = table1(capsys, "--scenario", tmp_path / "nope.toml", "--output-dir", out)
    assert code == 2 and "not found" in err
    assert not out.exists()


def test_output_dir_a_file_is_refused(scenario, tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("")
    code, err = table1(capsys, "--scenario", scenario, "--output-dir", f / "t1", "-d", "0.01")
    assert code == 2 and "--output-dir" in err and "Traceback" not in err


def test_other_sets_still_reach_every_run(scenario, tmp_path, capsys):
    """--set of a variable the table does not set per row is passed on (not refused)."""
    out = tmp_path / "t1"
    code, err = table1(
        capsys,
        "--scenario",
        scenario,
        "--output-dir",
        out,
        "-d",
        "0.002",
        "--no-plots",
        "-q",
        "--controllers",
        "pdc",
        "--payloads",
        "0.5",
        "--set",
        "plant.Gamma_max=45",
    )
    assert code == 0, err
    rows = json.loads((out / "table1.json").read_text())["rows"]
    assert [(r["controller"], r["delta_m"], r["status"]) for r in rows] == [("pdc", 0.5, "ok")]
    assert os.path.isdir(out / "pdc_0.5kg")
