"""The stored results the docs quote (docs/results/) are those their source runs give now.

A few quick runs, each exactly a cell of what ``scripts/docs_results.py regenerate`` reruns,
made again through the command line and compared with the stored row: the paper's run (its
results.csv byte for byte) and the one that diverges, two cells of ``studies/eps.toml`` (one that completes, one that
diverges), one row of ``cosim table1`` and the comparison with libcosim of
docs/using-the-fmus.md (``regenerate --importers``). A change of the model, the FMUs or the master that
moves a number the docs quote fails here until the docs are regenerated.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
from pathlib import Path

import pytest

from tests.hostile.corpus import cosim, ensure_paper_fmus

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("docs_results", ROOT / "scripts" / "docs_results.py")
docs_results = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(docs_results)


@pytest.fixture(scope="module", autouse=True)
def _fmus():
    ensure_paper_fmus()


def _run(tmp_path: Path, *args) -> dict:
    out = tmp_path / "run"
    p = cosim("run", *args, "--no-plots", "--output-dir", out)
    assert p.returncode in (0, 1), p.stderr
    return json.loads((out / "metrics.json").read_text()) | {"_dir": out}


def _same(a: float, b: float) -> bool:
    """Equal to the last digits a CSV or JSON round trip keeps."""
    return abs(a - b) <= 1e-12 * max(abs(a), abs(b), 1e-30)


@pytest.mark.parametrize("name", ["paper", "payload_20", "pdc_paper_mode_0.816"])
def test_a_paper_run_is_the_stored_one(tmp_path, name):
    """The paper's run (results.csv byte for byte) and the run that diverges (its status,
    time and message)."""
    stored = docs_results.load_json("paper_runs.json")[name]
    m = _run(tmp_path, *stored["args"])
    digest = hashlib.sha256((m["_dir"] / "results.csv").read_bytes()).hexdigest()
    assert digest == stored["results_sha256"]
    assert (m["status"], m["stop_time"], m["message"]) == (
        stored["status"],
        stored["stop_time"],
        stored["message"],
    )
    for k in docs_results.RUN_METRICS:
        assert _same(m[k], stored[k]), (k, m[k], stored[k])


@pytest.mark.parametrize(
    ("controller", "payload", "eps"),
    [("pdc", 0.816, 1e-3), ("ctc", 1.632, 5e-3)],
    ids=["pdc-0.816kg-1ms", "ctc-1.632kg-5ms-diverges"],
)
def test_a_cell_of_the_eps_study_is_the_stored_row(tmp_path, controller, payload, eps):
    rows = docs_results.load_csv("eps.csv")
    (row,) = [
        r
        for r in rows
        if r["options.controller"] == controller
        and r["options.payload"] == payload
        and r["options.eps"] == eps
        and r["controller.m"] == ""
    ]
    m = _run(tmp_path, "--controller", controller, "--payload", payload, "--eps", eps)
    assert m["status"] == row["status"]
    assert _same(m["stop_time"], row["stop_time"])
    for k in ("IAE", "IAE_tracking", "ISV", "max_radial_error"):
        assert _same(m[k], row[k]), (k, m[k], row[k])


def test_a_row_of_table1_is_the_stored_one(tmp_path):
    (row,) = [
        r
        for r in docs_results.load_json("table1.json")["rows"]
        if r["controller"] == "ctc" and r["delta_m"] == 0.816
    ]
    out = tmp_path / "t1"
    p = cosim("table1", "--no-plots", "--controllers", "ctc", "--payloads", "0.816",
              "--output-dir", out, "-q")  # fmt: skip
    assert p.returncode == 0, p.stderr
    (new,) = json.loads((out / "table1.json").read_text())["rows"]
    for k in docs_results.TABLE1_KEYS:
        v = new[k]
        assert _same(v, row[k]) if isinstance(v, float) else v == row[k], (k, v, row[k])


def test_the_libcosim_comparison_is_the_stored_one(tmp_path):
    """One comparison of docs/using-the-fmus.md's importers table made again (the paper's
    scenario exported, run by ``cosim run --master jacobi`` and by libcosim)."""
    stored = docs_results.load_json("importers_compare.json")["cases"]["libcosim"]
    if stored["status"] != "compared":
        pytest.skip(f"libcosim was not run for the stored table: {stored['reason']}")
    why = docs_results.importer_unavailable("libcosim")
    if why:
        pytest.skip(f"libcosim cannot run here: {why}")
    assert docs_results.compare_importer("libcosim", tmp_path) == stored
