"""The numbers the docs quote from runs and studies are the stored results' (docs/results/).

Every generated region of the pages (``<!-- generated: NAME (COMMAND) -->`` ...
``<!-- end generated: NAME -->``) must equal what ``scripts/docs_results.py render`` writes from
the stored files; a region edited by hand, or a stored file changed without rendering, fails.
The stored files' agreement with a rerun is tests/test_docs_results_source.py's.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("docs_results", ROOT / "scripts" / "docs_results.py")
docs_results = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(docs_results)


def test_every_generated_region_equals_its_rendering_from_the_stored_files():
    stale = docs_results.stale()
    assert not stale, (
        "generated regions differ from docs/results/ (run: python scripts/docs_results.py "
        "render; never edit a region by hand):\n" + "\n".join(stale)
    )


def test_every_renderer_has_its_region_and_every_region_a_renderer():
    used = {}
    for page in docs_results.PAGES:
        for name, _ in docs_results.regions((ROOT / page).read_text(encoding="utf-8")):
            used.setdefault(name, []).append(page)
    assert set(used) == set(docs_results.RENDERERS), (set(used), set(docs_results.RENDERERS))
    assert all(len(p) == 1 for p in used.values()), used


def _copy(tmp_path: Path) -> tuple[Path, Path]:
    """A copy of the pages and the stored results under ``tmp_path``."""
    for page in docs_results.PAGES:
        (tmp_path / page).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(ROOT / page, tmp_path / page)
    results = tmp_path / "results"
    shutil.copytree(docs_results.RESULTS, results)
    return tmp_path, results


def test_a_stored_number_changed_makes_its_region_stale(tmp_path):
    root, results = _copy(tmp_path)
    assert docs_results.stale(root, results) == []
    t1 = json.loads((results / "table1.json").read_text())
    t1["rows"][4]["IAE"] *= 2  # the CTC at 0.816 kg
    (results / "table1.json").write_text(json.dumps(t1))
    assert docs_results.stale(root, results) == ["docs/reproduction.md: table1"]
    # rendering brings the page back to the stored files
    assert docs_results.render_all(root, results) == ["docs/reproduction.md"]
    assert docs_results.stale(root, results) == []
    assert "| CTC | 0.816 | 424 | 58.23 | 856.6 |" in (root / "docs/reproduction.md").read_text()


def test_a_region_edited_by_hand_is_stale(tmp_path):
    root, results = _copy(tmp_path)
    page = root / "docs" / "sensitivity.md"
    text = page.read_text()
    assert "| 5 ms |" in text
    page.write_text(text.replace("594.2 x", "1332.6", 1))
    assert docs_results.stale(root, results) == ["docs/sensitivity.md: eps-iae"]


def test_the_stale_statements_hold_the_stored_results():
    """What the pages once said by hand and no longer held, now from the stored runs."""
    eps = {(docs_results.eps_label(r), r["options.eps"]): r for r in docs_results.load_csv(
        "eps.csv")}  # fmt: skip
    # the CTC at 1.632 kg diverges at 4 and 5 ms; the PDC completes everywhere
    assert eps[("CTC 1.632", 5e-3)]["status"] == "diverged"
    assert all(r["status"] == "ok" for k, r in eps.items() if k[0].startswith("PDC"))
    text = (ROOT / "docs" / "sensitivity.md").read_text(encoding="utf-8")
    assert "| 5 ms | 37.4 | 216.2 | 176.5 | 299.4 | 166.2 | 28.6 | 791.9 | 594.2 x |" in text


def test_an_unknown_region_is_refused():
    text = "<!-- generated: nothing-such (x) -->\nold\n<!-- end generated: nothing-such -->\n"
    with pytest.raises(KeyError, match="nothing-such"):
        docs_results.render_page(text)


def test_regenerate_refuses_a_work_folder_that_holds_files(tmp_path, capsys):
    (tmp_path / "keep.txt").write_text("mine")
    assert docs_results.main(["regenerate", "--work", str(tmp_path)]) == 2
    assert "not an empty folder" in capsys.readouterr().err
    assert (tmp_path / "keep.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.txt"]


def test_check_exits_1_naming_the_stale_region(tmp_path, monkeypatch, capsys):
    root, results = _copy(tmp_path)
    monkeypatch.setattr(docs_results, "stale", lambda: ["docs/master.md: real-time"])
    assert docs_results.main(["check"]) == 1
    assert "docs/master.md: real-time" in capsys.readouterr().err


def _bench_copy(tmp_path: Path, monkeypatch) -> Path:
    """A copy of the benchmarks' records, which the ``bench-*`` regions then read."""
    records = tmp_path / "records"
    shutil.copytree(docs_results.BENCHMARK_RESULTS, records)
    monkeypatch.setattr(docs_results, "BENCHMARK_RESULTS", records)
    return records


def test_a_benchmark_region_shows_every_figure_of_the_newest_record(tmp_path, monkeypatch):
    records = _bench_copy(tmp_path, monkeypatch)
    newest = max(records.glob("sweep-*.json"))
    rec = json.loads(newest.read_text())
    body = dict(docs_results.regions((ROOT / "docs" / "sweep.md").read_text()))["bench-sweep"]
    assert f"`benchmarks/results/{newest.name}`" in body
    rows = [
        ln for ln in body.splitlines() if ln.startswith("| ") and ln != "| figure | value | unit |"
    ]
    assert len(rows) == len(rec["figures"])
    label = "parallel efficiency, 2 workers vs 1: T1 / (2 T2)"
    assert f"| {label} | {rec['figures'][label][0]:.3g} |  |" in body


def test_a_newer_benchmark_record_makes_its_region_stale(tmp_path, monkeypatch):
    root, results = _copy(tmp_path)
    records = _bench_copy(tmp_path, monkeypatch)
    assert docs_results.stale(root, results) == []
    rec = json.loads(max(records.glob("sweep_scale-*.json")).read_text())
    rec["figures"]["one-step runs, 2 workers, batched tasks (default)"][0] = 1234.5
    (records / "sweep_scale-29991231T000000Z.json").write_text(json.dumps(rec))
    assert docs_results.stale(root, results) == ["docs/sweep.md: bench-sweep-scale"]
    assert docs_results.render_all(root, results) == ["docs/sweep.md"]
    text = (root / "docs" / "sweep.md").read_text()
    assert "| one-step runs, 2 workers, batched tasks (default) | 1.23e+03 | runs/s |" in text
    assert "`benchmarks/results/sweep_scale-29991231T000000Z.json`" in text


def test_a_benchmark_without_a_record_is_named(tmp_path, monkeypatch):
    records = _bench_copy(tmp_path, monkeypatch)
    for p in records.glob("sweep-*.json"):
        p.unlink()
    with pytest.raises(KeyError, match="benchmark 'sweep': no record sweep-"):
        docs_results.render_bench_sweep()


def test_the_readme_says_what_the_stored_table1_says(tmp_path):
    root, results = _copy(tmp_path)
    text = docs_results.render_readme_reproduction(results)
    assert "our PDC's IAE is 87-217x the paper's TS" in text
    assert (
        "at 0 kg our CTC is better than our PDC (IAE 22.5 against 37.3 um*s), the opposite" in text
    )
    # a CTC worse than the PDC at 0 kg would be the paper's order, and the README would say so
    t1 = json.loads((results / "table1.json").read_text())
    ctc0 = next(r for r in t1["rows"] if r["controller"] == "ctc" and r["delta_m"] == 0)
    ctc0["IAE"] = 50e-6
    (results / "table1.json").write_text(json.dumps(t1))
    text = docs_results.render_readme_reproduction(results)
    assert "our CTC is worse than our PDC (IAE 50.0 against 37.3 um*s), as in the paper." in text
    assert "README.md: readme-reproduction" in docs_results.stale(root, results)


def test_regenerate_runs_refuses_the_paper_run_and_unknown_names(tmp_path, capsys):
    work = tmp_path / "work"
    assert docs_results.main(["regenerate", "--work", str(work), "--runs", "paper", "nope"]) == 2
    err = capsys.readouterr().err
    assert "--runs paper nope: not a run of RUNS; allowed: preview_off" in err
    assert not work.exists()  # refused before anything is written


def test_regenerate_runs_replaces_only_the_runs_named(tmp_path, monkeypatch):
    root, results = _copy(tmp_path)
    before = docs_results.load_json("paper_runs.json", results)
    made = []
    monkeypatch.setattr(docs_results, "_cosim", lambda args, log, code=0: made.append(args))
    monkeypatch.setattr(docs_results, "run_summary", lambda d, args: {"args": args, "new": 1})
    docs_results.regenerate_runs(["pdc_paper_mode"], tmp_path, results)
    after = docs_results.load_json("paper_runs.json", results)
    assert [a[:3] for a in made] == [["run", "--set", "controller.mode=1"]]
    assert after["pdc_paper_mode"] == {"args": ["--set", "controller.mode=1"], "new": 1}
    assert {k: v for k, v in after.items() if k != "pdc_paper_mode"} == {
        k: v for k, v in before.items() if k != "pdc_paper_mode"
    }


@pytest.mark.parametrize(
    ("omega", "delta_m", "controller"),
    [(50.0, 0.816, "CTC"), (50.0, 1.632, "PDC paper"), (70.0, 1.632, "CTC")],
    ids=["ctc-50-0.816kg-saturates", "pdc-paper-50-1.632kg", "ctc-70-1.632kg-fails"],
)
def test_an_inprocess_closed_loop_is_the_stored_one(omega, delta_m, controller):
    """docs/results/controllers.json against a recomputation (in-process, no FMU)."""
    stored = {(r["omega"], r["delta_m"], r["controller"]): r
              for r in docs_results.load_json("controllers.json")["rows"]}  # fmt: skip
    assert (
        docs_results.inprocess_row(omega, delta_m, controller)
        == stored[(omega, delta_m, controller)]
    )


def test_the_controllers_tables_say_what_is_stored(tmp_path):
    root, results = _copy(tmp_path)
    text = docs_results.render_controllers_default(results)
    assert "| 0.816 | CTC | 7.260 | 0.5128 | 547.50 | - | 50.0 (saturates) |" in text
    assert "| 70 | 1.632 | fails (t = 0.373 s) | 5.576 / 666.1 |" in (
        docs_results.render_controllers_sweep(results)
    )
    data = docs_results.load_json("controllers.json", results)
    row = next(r for r in data["rows"] if (r["omega"], r["delta_m"], r["controller"]) == (
        50.0, 0.0, "PDC tracking"))  # fmt: skip
    row["premise_violations"] = 3
    (results / "controllers.json").write_text(json.dumps(data))
    assert docs_results.stale(root, results) == ["docs/controllers.md: controllers-default"]


def test_the_objectives_table_shows_the_three_designs(tmp_path):
    root, results = _copy(tmp_path)
    text = docs_results.render_controllers_objectives(results)
    assert "| 50 | 0.816 | 7.260 / 547.5 | 0.906 / 33.7 | 5.782 / 285.1 | 7.022 / 514.5 |" in text
    assert text.count("\n") == 1 + 3 * 3


class _Result:
    """What an importer returns (``cosim.ssp.importers.ImporterResult``'s shape)."""

    def __init__(self, time, values: dict):
        self.importer, self.time, self._values = "fake", time, values

    def __getitem__(self, name):
        return self._values[name]


def _signals(time, shift: float = 0.0) -> dict:
    import numpy as np

    names = [n for group, _ in docs_results.IMPORTER_SIGNALS.values() for n in group]
    return {n: np.sin(time * (k + 1)) + shift for k, n in enumerate(names)}


def test_importer_differences_are_the_largest_per_group_at_the_common_points():
    import numpy as np

    time = np.arange(11) * 0.1
    ours = _signals(time)
    theirs = _signals(time)
    theirs["plant.q2"] = theirs["plant.q2"] + np.where(time > 0.45, 3e-9, 1e-12)
    theirs["controller.Gamma1"] = theirs["controller.Gamma1"] + 0.25
    theirs["plant.dq1"][0] = np.nan  # fmpy's missing initial values are left out
    d = docs_results.importer_differences(time, ours, _Result(time, theirs))
    assert d["points"] == 11
    assert d["positions"] == [pytest.approx(3e-9, rel=1e-6), "m"]
    assert d["velocities"] == [0.0, "m/s"]
    assert d["commands"] == [pytest.approx(0.25), "N"]


def test_importer_differences_refuse_time_points_unlike_ours():
    import numpy as np

    time = np.arange(11) * 0.1
    shifted = time + 0.05
    with pytest.raises(docs_results.RegenerationError, match="time points unlike ours"):
        docs_results.importer_differences(time, _signals(time), _Result(shifted, _signals(shifted)))


def test_the_importers_table_says_what_is_stored(tmp_path):
    root, results = _copy(tmp_path)
    data = docs_results.load_json("importers_compare.json", results)
    c = data["cases"]["libcosim"]
    assert c["status"] == "compared" and c["positions"][1] == "m"
    text = docs_results.render_importers_compare(results)
    assert f"| {docs_results._diff(c['positions'])} |" in text
    c["positions"][0] = 1e-3
    (results / "importers_compare.json").write_text(json.dumps(data))
    assert docs_results.stale(root, results) == ["docs/using-the-fmus.md: importers-compare"]
    assert "| 0.001 m |" in docs_results.render_importers_compare(results)


def test_an_importer_not_run_is_said_so_with_the_test_that_checks_it(tmp_path):
    root, results = _copy(tmp_path)
    data = docs_results.load_json("importers_compare.json", results)
    data["cases"]["omsimulator_1ms"] = {**data["cases"]["omsimulator_1ms"], "status": "not run",
                                        "reason": "OMSimulator not found"}  # fmt: skip
    (results / "importers_compare.json").write_text(json.dumps(data))
    text = docs_results.render_importers_compare(results)
    assert "| OMSimulator (command line) | 1 ms, loop solved |" in text
    assert "not run (below)" in text and "OMSimulator not found" in text
    assert "tests/test_ssp_omsimulator_ecos.py checks OMSimulator" in text


def test_regenerate_importers_is_given_alone(tmp_path, capsys):
    assert docs_results.main(["regenerate", "--importers", "--inprocess",
                              "--work", str(tmp_path / "w")]) == 2  # fmt: skip
    assert "--importers: give it alone" in capsys.readouterr().err


@pytest.mark.parametrize(("omega", "rigid", "delta_m"), [(50.0, False, 0.816), (30.0, True, 1.632)])
def test_a_stored_margin_is_a_recomputation(omega, rigid, delta_m):
    """docs/results/margins.json against ``biglide.stability`` (in-process, no FMU)."""
    sys.path.insert(0, str(ROOT))
    from biglide.parameters import Parameters
    from biglide.stability import closed_loop_margin

    stored = {(r["omega"], r["rigid"], r["delta_m"]): r["alpha"]
              for r in docs_results.load_json("margins.json")["rows"]}  # fmt: skip
    params = Parameters().with_(delta_m=delta_m)
    assert stored[(omega, rigid, delta_m)] == [
        closed_loop_margin(c, omega, d, params, rigid=rigid)["alpha"]
        for c, d in docs_results.MARGIN_CONTROLLERS
    ]


def test_the_margins_table_says_what_is_stored(tmp_path):
    root, results = _copy(tmp_path)
    text = docs_results.render_controllers_margins(results)
    assert text.count("\n| ") == len(docs_results.MARGIN_OMEGAS)
    data = docs_results.load_json("margins.json", results)
    data["rows"][0]["alpha"][0] = 99.0
    (results / "margins.json").write_text(json.dumps(data))
    assert docs_results.stale(root, results) == ["docs/controllers.md: controllers-margins"]
    assert "| 20 | 99.0 / " in docs_results.render_controllers_margins(results)
