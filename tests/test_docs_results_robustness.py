"""docs/robustness.md's numbers come from its stored files (docs/results/robustness.json and
robustness_cells.csv), and the page's readings of them hold.

The regions' equality with their rendering is tests/test_docs_results.py's (the page is one of
``scripts/docs_results.py``'s PAGES); here: a stored number changed makes the region that
quotes it stale, the stored files are small summaries, not the sweeps' tables, and the
statements the page's prose makes about the stored numbers hold them.
"""

from __future__ import annotations

import csv
import json

# the script loaded once, and the copy of its pages and stored files, as the region tests do
from tests.test_docs_results import ROOT, _copy, docs_results

PAGE = "docs/robustness.md"


def test_a_stored_summary_number_changed_makes_its_region_stale(tmp_path):
    root, results = _copy(tmp_path)
    assert docs_results.stale(root, results) == []
    s = json.loads((results / "robustness.json").read_text())
    s["mc"]["CTC"]["p_lost"] /= 2
    (results / "robustness.json").write_text(json.dumps(s))
    # the answer's table and the Monte Carlo's quote it
    assert docs_results.stale(root, results) == [
        f"{PAGE}: robustness-answer",
        f"{PAGE}: robustness-mc",
    ]
    assert docs_results.render_all(root, results) == [PAGE]
    assert docs_results.stale(root, results) == []


def test_a_stored_cell_changed_makes_the_k_t_table_stale(tmp_path):
    root, results = _copy(tmp_path)
    path = results / "robustness_cells.csv"
    with path.open(encoding="utf-8", newline="") as f:
        rows = list(csv.DictReader(f))
    (row,) = [
        r
        for r in rows
        if r["study"] == "kt"
        and r["case"] == "ctc"
        and float(r["options.payload"]) == 1.632
        and float(r["plant.k_t"]) == 1e7
        and float(r["options.eps"]) == 1e-3
    ]
    row["max_radial_error"] = str(2 * float(row["max_radial_error"]))
    with path.open("w", encoding="utf-8", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    assert f"{PAGE}: robustness-kt" in docs_results.stale(root, results)


def test_the_stored_files_are_summaries_not_the_sweeps_tables():
    for name in ("robustness.json", "robustness_cells.csv"):
        assert (docs_results.RESULTS / name).stat().st_size < 64_000, name
    rows = docs_results.load_csv("robustness_cells.csv")
    counts = {s: sum(r["study"] == s for r in rows) for s in ("grid", "kt", "mc", "preview")}
    s = docs_results.load_json("robustness.json")
    # every k_t and preview run is a cell of a table; of the grid and the Monte Carlo only a few
    assert counts["kt"] == s["kt_runs"]["runs"] and counts["preview"] == s["preview_runs"]["runs"]
    assert counts["grid"] < s["grid_runs"]["runs"] / 10 and counts["mc"] == 6


def test_the_pages_readings_hold_the_stored_results():
    """What the prose says of the numbers (outside the generated regions) holds them."""
    s = docs_results.load_json("robustness.json")
    mc, grid = s["mc"], s["grid"]["variants"]
    text = (ROOT / PAGE).read_text(encoding="utf-8")
    # the min-gain and the payload-aware PDC never lose the path on the perturbed plants
    assert "never loses the path in the Monte Carlo" in text
    assert mc["PDC min_gain"]["lost"] == 0 and mc["PDC payload-aware"]["lost"] == 0
    # the matched PDC behaves like the CTC: its Monte Carlo interval overlaps the CTC's, its
    # median IAE ratio within 5 %
    assert "behaves like the CTC everywhere" in text
    lo, hi = mc["PDC matched"]["p_lost_95"]
    assert lo <= mc["CTC"]["p_lost_95"][1] and mc["CTC"]["p_lost_95"][0] <= hi
    assert abs(grid["PDC matched"]["iae_ratio_to_ctc"]["median"] - 1) < 0.05
    # knowing the payload halves (or better) the CTC's IAE for the PDC, and hurts the CTC
    assert "halves the CTC's IAE" in text
    assert grid["PDC payload-aware"]["iae_ratio_to_ctc"]["median"] <= 0.6
    assert mc["CTC payload-aware"]["p_lost"] > mc["CTC"]["p_lost"]
    assert grid["CTC payload-aware"]["lost"] > grid["CTC"]["lost"]


def test_the_grid_and_k_t_readings_hold_the_stored_results():
    s = docs_results.load_json("robustness.json")
    start = s["grid_lost_region_omega"]
    grid = s["grid"]["variants"]
    # the min-gain and the payload-aware PDC's lost regions start one step above the others'
    assert start["PDC min_gain"] == start["PDC payload-aware"] == start["CTC"] + 10
    assert start["PDC feasibility"] == start["PDC matched"] == start["CTC"]
    # below them: the nominal-model PDCs lose only the heaviest payloads at 20-30 rad/s, the
    # CTC nothing at omega <= 40, the payload-aware CTC at 30 and 40
    for v in ("PDC min_gain", "PDC feasibility", "PDC matched"):
        low = [c for c in grid[v]["lost_cells"] if c[0] < start[v]]
        assert low and all(w <= 30 and p >= 1.9 for w, p in low), (v, low)
    assert not [c for c in grid["CTC"]["lost_cells"] if c[0] <= 40]
    assert {w for w, _ in grid["CTC payload-aware"]["lost_cells"] if w <= 40} == {30.0, 40.0}
    # k_t >= 1e4 N/m: the CTC tracks every payload, better than every PDC but the aware one
    kt = [r for r in docs_results.load_csv("robustness_cells.csv") if r["study"] == "kt"
          and r["plant.k_t"] >= 1e4 and r["options.eps"] == 1e-3
          and r["coupling.algebraic_loops"] != "iterate"]  # fmt: skip
    by = {(r["variant"], r["options.payload"], r["plant.k_t"]): r for r in kt}
    for (v, p, k), r in by.items():
        ctc = by[("CTC", p, k)]["max_radial_error"]
        assert by[("CTC", p, k)]["lost"] == "False"
        if v in ("PDC min_gain", "PDC feasibility", "PDC matched") and p > 0:
            assert r["max_radial_error"] > ctc, (v, p, k)
        if v == "PDC payload-aware" and p > 0:
            assert r["max_radial_error"] < ctc, (v, p, k)


def test_the_eps_readings_hold_the_stored_results():
    rows = [r for r in docs_results.load_csv("robustness_cells.csv") if r["study"] == "kt"]
    by = {(r["variant"], r["options.payload"], r["plant.k_t"], docs_results._kt_label(r)): r
          for r in rows}  # fmt: skip
    # eps = 0 and 0.1 ms: a few per cent at most, more than 1 % only where the path is lost
    for (v, p, k, e), r in by.items():
        if e == "0":
            d = abs(r["max_radial_error"] / by[(v, p, k, "0.1 ms")]["max_radial_error"] - 1)
            assert d < 0.05, (v, p, k, d)
            assert d < 0.01 or r["lost"] == "True", (v, p, k, d)
    # the CTC at 1.632 kg, nominal k_t: twice as far off at 0.1 ms and 0 as at 1 ms, lost at all
    ctc = {e: by[("CTC", 1.632, 3880.0, e)] for e in ("0", "0.1 ms", "1 ms")}
    assert all(r["lost"] == "True" for r in ctc.values())
    for e in ("0", "0.1 ms"):
        assert ctc[e]["max_radial_error"] > 1.8 * ctc["1 ms"]["max_radial_error"]


def test_the_preview_readings_hold_the_stored_results():
    rows = [r for r in docs_results.load_csv("robustness_cells.csv") if r["study"] == "preview"]
    by = {(r["options.controller"], r["options.eps"], r["options.payload"],
           r["options.preview"]): r for r in rows}  # fmt: skip

    def change(c: str, p: str) -> float:
        return by[(c, 1e-3, 0.0, p)]["IAE_tracking"] / by[(c, 1e-4, 0.0, p)]["IAE_tracking"] - 1

    for c in ("pdc", "ctc"):
        # most of the tracking IAE's change between the steps is the preview's
        assert abs(change(c, "on")) > 4 * abs(change(c, "off")), c
        for e in (1e-3, 1e-4):
            on, off = by[(c, e, 0.0, "on")]["IAE"], by[(c, e, 0.0, "off")]["IAE"]
            assert abs(on / off - 1) < 0.005, (c, e)  # the radial IAE unchanged at 0 kg
            for m in (0.816, 1.632):
                on, off = (by[(c, e, m, p)]["max_radial_error"] for p in ("on", "off"))
                assert abs(on / off - 1) < 0.05, (c, e, m)


def test_the_monte_carlo_readings_hold_the_stored_results():
    s = docs_results.load_json("robustness.json")
    mc, by_payload = s["mc"], s["mc_payload"]
    # only the payload-aware CTC leaves the workspace
    assert [v for v, o in mc.items() if o["diverged"]] == ["CTC payload-aware"]
    # a variant that loses the path: only above a few tenths of a kg, most heavy plants lost
    for v, o in by_payload.items():
        if mc[v]["lost"]:
            assert o["lightest_lost_kg"] >= 0.2, v
            assert o["heavy_kept"] < 0.3 * o["heavy"], v
