"""docs/interface.md states the interface, and cannot drift from it.

* its generated variable tables equal those rendered from the FMUs this session builds from the
  sources (names, value references, causalities, variabilities, types, units, starts);
* the generator (``python -m cosim.app.interface_doc``) keeps an indexed family one row, names a
  changed value reference, and ``--check`` fails on a stale table;
* a run of the paper's scenario writes exactly the metrics.json keys documented (none
  undocumented; every one documented as written on every run or on the paper's scenarios is
  there), the documented results columns, and a units.json for those columns;
* every command of ``cosim --help`` and every exit status is documented; no document refers
  to an interface file outside the repository.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from types import SimpleNamespace

import pytest

from cosim.app import interface_doc
from cosim.app.exit_status import ExitStatus
from tests.hostile.corpus import cosim, ensure_paper_fmus

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "interface.md"


def _section(text: str, heading: str) -> str:
    """The text under a Markdown heading, up to the next heading of any level."""
    m = re.search(rf"^#+ {re.escape(heading)}\n(.*?)(?=^#+ |\Z)", text, re.M | re.S)
    assert m, f"docs/interface.md has no section {heading!r}"
    return m.group(1)


def _table_rows(section: str) -> list[list[str]]:
    rows = []
    for line in section.splitlines():
        if line.startswith("| ") and not line.startswith("|---"):
            rows.append([c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]])
    return rows[1:]  # without the header


def _documented_metrics() -> dict[str, str]:
    """``{key: written}`` of the metrics.json table (a cell may name several keys)."""
    out = {}
    for cells in _table_rows(_section(DOC.read_text(), "metrics.json")):
        for key in re.findall(r"`([^`]+)`", cells[0]):
            out[key] = cells[2]
    return out


# -- the FMUs ------------------------------------------------------------------------------


def test_generated_tables_equal_the_built_fmus(project_fmus):
    text = DOC.read_text()
    blocks = {fmu for fmu, _, _ in interface_doc.generated_blocks(text)}
    assert blocks == {f"{m}.fmu" for m in project_fmus}, "one generated table per FMU"
    fmu_dir = next(iter(project_fmus.values())).parent
    rendered = interface_doc.render(text, fmu_dir)
    assert rendered == text, (
        "docs/interface.md differs from the built FMUs: run `python -m cosim.app.interface_doc` "
        "after `cosim build`"
    )


def test_the_tables_state_what_the_contract_names(project_fmus):
    """A few names other tools rely on, with their causality and unit, read from the tables."""
    text = DOC.read_text()
    rows = {}
    for fmu, first, stop in interface_doc.generated_blocks(text):
        for cells in _table_rows("\n".join(text.splitlines()[first:stop])):
            rows[(fmu[:-4], cells[0].strip("`"))] = cells
    assert rows[("BiglidePlant", "Gamma1")][2:6] == ["input", "continuous", "Real", "N"]
    assert rows[("BiglidePlant", "delta_m")][2] == "parameter"
    assert rows[("BiglidePlant", "delta_m")][5] == "kg"
    assert rows[("BiglidePdcController", "Gamma1_prev")][2] == "input"
    assert rows[("BiglideTrajectory", "q1_ref")][2] == "output"


def _var(name, vr, unit="", start=None, description="d", causality="parameter"):
    return SimpleNamespace(
        name=name,
        valueReference=vr,
        causality=causality,
        variability="fixed",
        type="Real",
        unit=unit,
        declaredType=None,
        start=start,
        description=description,
    )


def test_an_indexed_family_is_one_row():
    units = ("N/m", "N.s/m", "N/m.s")
    variables = [_var("omega", 0, "rad/s", "50.0")]
    variables += [
        _var(f"K[{i},{r},{c}]", 1 + (i - 1) * 6 + (r - 1) * 3 + (c - 1), units[c - 1], str(i))
        for i in (1, 2)
        for r in (1, 2)
        for c in (1, 2, 3)
    ]
    variables += [_var("P[1,1]", 13, "1", "0.5"), _var("P[2,2]", 15, "1", "0.5")]
    rows = interface_doc.rows_of(SimpleNamespace(modelVariables=variables))
    assert [r.name for r in rows] == ["omega", "K[i,j,k]", "P[i,j]"]
    k = rows[1]
    assert k.vr == "1..12"
    assert k.unit == "by k: N/m, N.s/m, N/m.s"
    assert k.start == "by i: 1, 2"
    assert k.description.startswith(
        "i = 1..2, j = 1..2, k = 1..3 (12 variables, every combination)"
    )
    p = rows[2]
    assert p.vr.startswith("13, 15") and p.unit == "1" and "every combination" not in p.description


def test_a_changed_value_reference_is_named(tmp_path, project_fmus):
    text = DOC.read_text()
    stale = re.sub(r"^(\| `delta_m` \| )\d+( \|)", r"\g<1>999\2", text, count=1, flags=re.M)
    assert stale != text
    assert interface_doc.renumbered(stale, text) == [
        f"BiglidePlant.fmu: delta_m: value reference 999 -> {_plant_vr(project_fmus, 'delta_m')}"
    ]
    doc = tmp_path / "interface.md"
    doc.write_text(stale)
    fmu_dir = str(next(iter(project_fmus.values())).parent)
    assert interface_doc.main(["--doc", str(doc), "--fmus", fmu_dir, "--check"]) == 1
    assert doc.read_text() == stale  # --check writes nothing
    assert interface_doc.main(["--doc", str(doc), "--fmus", fmu_dir]) == 0
    assert doc.read_text() == text
    assert interface_doc.main(["--doc", str(doc), "--fmus", str(tmp_path), "--check"]) == 2


def _plant_vr(project_fmus, name: str) -> int:
    from fmpy import read_model_description

    md = read_model_description(str(project_fmus["BiglidePlant"]))
    return next(v.valueReference for v in md.modelVariables if v.name == name)


# -- the command line's outputs ------------------------------------------------------------


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory) -> Path:
    ensure_paper_fmus()
    out = tmp_path_factory.mktemp("paper_run")
    p = cosim("run", "-d", "0.02", "--no-plots", "-q", "--output-dir", out)
    assert p.returncode == 0, p.stderr[-3000:]
    return out


def test_metrics_keys_are_the_documented_ones(paper_run):
    metrics = json.loads((paper_run / "metrics.json").read_text())
    documented = _documented_metrics()
    undocumented = sorted(set(metrics) - set(documented))
    assert not undocumented, f"metrics.json keys missing from docs/interface.md: {undocumented}"
    always = {k for k, w in documented.items() if w in ("every run", "the paper's scenarios")}
    missing = sorted(always - set(metrics))
    assert not missing, f"documented as always written, absent from metrics.json: {missing}"
    for key, unit in metrics["units"].items():  # the units the table states agree
        assert key in documented, key
        assert unit


def test_results_columns_and_units_are_the_documented_ones(paper_run):
    text = DOC.read_text()
    m = re.search(r"<!-- results columns of scenarios/paper.toml -->\s*```\s*(\S+)\s*```", text)
    assert m, "docs/interface.md: no documented results columns"
    header = (paper_run / "results.csv").read_text().splitlines()[0]
    assert header == m.group(1)
    units = json.loads((paper_run / "units.json").read_text())
    assert list(units) == header.split(",")
    assert units["time"] == "s" and units["plant.x"] == "m" and units["plant.Gamma1_applied"] == "N"


def test_every_command_and_exit_status_is_documented():
    p = cosim("--help")
    assert p.returncode == 0
    names = re.findall(r"^    ([a-z][\w-]+)", p.stdout, re.M)
    assert {"run", "build", "export-ssp", "sweep"} <= set(names)
    table = _section(DOC.read_text(), "Command line `cosim`")
    documented = set(re.findall(r"^\| `cosim ([a-z][\w-]+)", table, re.M))
    assert set(names) <= documented, f"commands not in docs/interface.md: {set(names) - documented}"
    statuses = _section(DOC.read_text(), "Exit statuses")
    listed = {int(n) for cells in _table_rows(statuses) for n in re.findall(r"\d+", cells[0])}
    assert {int(s) for s in ExitStatus} == listed


def test_no_document_refers_to_an_interface_file_outside_the_repository():
    files = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
    offenders = [str(f.relative_to(REPO)) for f in files if "INTERFACE.md" in f.read_text()]
    assert not offenders, f"refer to docs/interface.md instead: {offenders}"
