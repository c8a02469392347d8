"""``cosim design pdc``: the output path and the options are checked before the LMI design;
a write failure after it is a clean message (exit 1) that leaves no temporary file."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from biglide import pdc_design


@pytest.fixture
def no_design(monkeypatch):
    """Any design (or regeneration of the embedded file) fails the test: the command must
    refuse before it."""

    def boom(*a, **k):
        raise AssertionError("designed before the input was checked")

    monkeypatch.setattr(pdc_design, "design_pdc", boom)
    monkeypatch.setattr(pdc_design, "build_embedded_gains", boom)


def run(capsys, *argv) -> tuple[int, str]:
    code = pdc_design.design_main([str(a) for a in argv])
    return code, capsys.readouterr().err


def test_output_under_a_regular_file(tmp_path, capsys, no_design):
    f = tmp_path / "afile"
    f.write_text("")
    code, err = run(capsys, "pdc", "--output", f / "x.json")
    assert code == 2, err
    assert "--output" in err and str(f / "x.json") in err and "is a file" in err
    assert "Traceback" not in err
    assert f.read_text() == ""


def test_output_an_existing_directory(tmp_path, capsys, no_design):
    d = tmp_path / "adir"
    d.mkdir()
    code, err = run(capsys, "pdc", "--output", d)
    assert code == 2, err
    assert "--output" in err and str(d) in err and "directory" in err
    assert list(tmp_path.iterdir()) == [d] and list(d.iterdir()) == []


def test_output_whose_report_would_be_itself(tmp_path, capsys, no_design):
    code, err = run(capsys, "pdc", "--output", tmp_path / "x.md")
    assert code == 2 and "--output" in err and ".md" in err
    assert list(tmp_path.iterdir()) == []


def test_report_path_an_existing_directory(tmp_path, capsys, no_design):
    (tmp_path / "x.md").mkdir()
    code, err = run(capsys, "pdc", "--output", tmp_path / "x.json")
    assert code == 2 and "--output" in err and "x.md" in err


def test_embedded_with_output_is_refused(tmp_path, capsys, no_design):
    code, err = run(capsys, "pdc", "--embedded", "--output", tmp_path / "x.json")
    assert code == 2 and "--embedded" in err and "--output" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "extra", [["--omega", "40"], ["--objective", "matched"], ["--u-max", "30"]]
)
def test_embedded_with_design_options_is_refused(capsys, no_design, extra):
    code, err = run(capsys, "pdc", "--embedded", *extra)
    assert code == 2 and "--embedded" in err and extra[0] in err


def test_fresh_without_embedded_is_refused(tmp_path, capsys, no_design):
    code, err = run(capsys, "pdc", "--fresh", "--output", tmp_path / "x.json")
    assert code == 2 and "--fresh" in err and "--embedded" in err


def test_duplicate_omega_is_refused(tmp_path, capsys, no_design):
    code, err = run(
        capsys, "pdc", "--omega", "50", "--omega", "50.0", "--output", tmp_path / "x.json"
    )
    assert code == 2, err
    assert "--omega" in err and "50" in err and "twice" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("bad", ["-3", "nan", "inf", "0"])
def test_every_omega_checked_before_the_first_design(tmp_path, capsys, no_design, bad):
    code, err = run(
        capsys, "pdc", "--omega", "40", f"--omega={bad}", "--output", tmp_path / "x.json"
    )
    assert code == 2, err
    assert "omega" in err and "Traceback" not in err


def test_write_failure_after_the_design(tmp_path, capsys, monkeypatch):
    """The output path becomes a directory while the design runs: exit 1, a message naming
    it, no x.json.tmp left behind."""
    out = tmp_path / "x.json"
    real = pdc_design.design_pdc

    def design_then_block(*a, **k):
        d = real(*a, **k)
        out.mkdir()
        return d

    monkeypatch.setattr(pdc_design, "design_pdc", design_then_block)
    code, err = run(capsys, "pdc", "--omega", "50", "--output", out)
    assert code == 1, err
    assert str(out) in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.json"]
    assert out.is_dir() and list(out.iterdir()) == []


def test_still_writes_the_design(tmp_path, capsys):
    out = tmp_path / "sub" / "d.json"
    code, err = run(capsys, "pdc", "--omega", "40", "--output", out)
    assert code == 0, err
    assert json.loads(out.read_text())["designs"][0]["omega"] == 40.0
    assert out.with_suffix(".md").exists()
    assert not Path(str(out) + ".tmp").exists()
