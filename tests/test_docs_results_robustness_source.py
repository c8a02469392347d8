"""The robustness page's stored results (docs/results/robustness_cells.csv) are those the
studies give now: a few cells of ``studies/robustness_grid.toml`` and one sample of
``studies/robustness_mc.toml`` (the study's seed), each rerun through ``cosim sweep`` as a
study of that cell alone and compared with the stored row. A change of the model, the FMUs or
the master that moves a number docs/robustness.md quotes fails here until the page is
regenerated (``scripts/docs_results.py regenerate --robustness``).
"""

from __future__ import annotations

import csv
import importlib.util
import json
import tomllib
from pathlib import Path

import pytest

from tests.hostile.corpus import cosim, ensure_paper_fmus

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("docs_results", ROOT / "scripts" / "docs_results.py")
docs_results = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(docs_results)

#: the values compared, besides the status
COMPARED = ("stop_time", "IAE", "IAE_tracking", "ISV", "max_radial_error")


@pytest.fixture(scope="module", autouse=True)
def _fmus():
    ensure_paper_fmus()


def _value(v) -> str:
    """A TOML value (the studies hold numbers, strings, lists and inline tables)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {_value(x)}" for k, x in v.items()) + "}"


def _toml(study: dict) -> str:
    out = []
    for name, table in study.items():
        for t in table if isinstance(table, list) else [table]:
            out.append(f"[[{name}]]" if isinstance(table, list) else f"[{name}]")
            out += [f"{json.dumps(k)} = {_value(v)}" for k, v in t.items()]
    return "\n".join(out) + "\n"


def _one_cell(tmp_path: Path, study: str, case: str, grid=None, samples=None) -> dict:
    """Run the study ``study`` reduced to one case and one cell (or one sample); its row."""
    d = tomllib.loads((ROOT / "studies" / f"{study}.toml").read_text(encoding="utf-8"))
    d["study"]["scenario"] = str(ROOT / "scenarios" / "paper.toml")
    d["cases"] = [c for c in d["cases"] if c["case"] == case]
    d.pop("plots", None)
    if grid is not None:
        d["grid"] = {k: [v] for k, v in grid.items()}
    if samples is not None:
        d["random"]["samples"] = samples
    path = tmp_path / f"{study}.toml"
    path.write_text(_toml(d), encoding="utf-8")
    out = tmp_path / "out"
    p = cosim("sweep", path, "--serial", "--no-plots", "-q", "--output-dir", out)
    assert p.returncode == 0, p.stderr
    with (out / "sweep.csv").open(encoding="utf-8", newline="") as f:
        (row,) = list(csv.DictReader(f))
    return {k: docs_results._number(v) for k, v in row.items()}


def _same(a: float, b: float) -> bool:
    """Equal to the last digits a CSV round trip keeps."""
    return abs(a - b) <= 1e-12 * max(abs(a), abs(b), 1e-30)


def _compare(new: dict, stored: dict) -> None:
    assert new["run_id"] == stored["run_id"], (new["run_id"], stored["run_id"])
    assert new["status"] == stored["status"]
    for k in COMPARED:
        assert _same(new[k], stored[k]), (k, new[k], stored[k])


@pytest.mark.parametrize(("case", "omega", "payload"), docs_results.ROBUSTNESS_CHECK_CELLS)
def test_a_cell_of_the_grid_is_the_stored_row(tmp_path, case, omega, payload):
    (stored,) = [
        r
        for r in docs_results.load_csv("robustness_cells.csv")
        if r["study"] == "grid"
        and (r["case"], r["controller.omega"], r["options.payload"]) == (case, omega, payload)
    ]
    grid = {"controller.omega": omega, "options.payload": payload}
    _compare(_one_cell(tmp_path, "robustness_grid", case, grid=grid), stored)


def test_the_first_sample_of_the_monte_carlo_is_the_stored_row(tmp_path):
    """The study's seed, one sample: the first of its 500 plants (the samples are drawn in
    order), with the CTC."""
    rows = [r for r in docs_results.load_csv("robustness_cells.csv") if r["study"] == "mc"]
    (stored,) = [r for r in rows if r["case"] == "ctc"]
    _compare(_one_cell(tmp_path, "robustness_mc", "ctc", samples=1), stored)
