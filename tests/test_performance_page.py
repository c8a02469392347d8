"""docs/performance.md holds no figure typed by hand: its generated regions (the targets and
the current figures) equal a rendering of the benchmark records they name
(``benchmarks/report.py``), those records are the newest of each benchmark, every target and
every figure shown names a figure its record has; and the page stays a page (under 250 lines,
no dated entry, no path of one machine). The history of earlier measurements is a JSON file of
records."""

from __future__ import annotations

import json
import re
from pathlib import Path

from benchmarks import report
from benchmarks.run import BENCHMARKS

REPO = Path(__file__).resolve().parents[1]
PAGE = REPO / "docs" / "performance.md"
DATE = re.compile(
    r"\b20\d\d-\d\d-\d\d\b|\b\d{1,2}:\d\d(-\d{1,2}:\d\d)? UTC\b|\b(today|yesterday|this morning)\b",
    re.IGNORECASE,
)
MACHINE_PATH = re.compile(r"(?<![\w.])/(work|tmp|home|root|Users|mnt|var)/")


def _stale(text: str) -> list[str]:
    """The generated regions of ``text`` that differ from a rendering of the records they
    name (all of them when the text names none)."""
    records = report.named_records(text)
    if not records:
        return list(report.REGIONS)
    rendered = report.render(records, list(BENCHMARKS))
    found = report.regions(text)
    return [name for name in report.REGIONS if found.get(name) != rendered[name]]


def test_the_generated_regions_equal_a_rendering_of_their_records():
    text = PAGE.read_text(encoding="utf-8")
    assert set(report.regions(text)) == set(report.REGIONS)
    assert report.named_records(text), "the figures region names no record"
    assert _stale(text) == [], f"regenerate: {report.RENDER}"


def test_a_figure_edited_by_hand_is_found():
    text = PAGE.read_text(encoding="utf-8")
    body = report.regions(text)["benchmark-figures"]
    rows = [ln.split(" | ") for ln in body.splitlines() if ln.startswith("| ")]
    cells = next(c for c in rows if len(c) == 4 and re.fullmatch(r"[0-9.]+", c[2]))
    row = " | ".join(cells)
    edited = " | ".join([*cells[:2], cells[2] + "1", cells[3]])
    assert _stale(text.replace(row, edited)) == ["benchmark-figures"]


def test_the_page_shows_the_newest_record_of_each_benchmark():
    named = report.named_records(PAGE.read_text(encoding="utf-8"))
    assert named == report.latest_records(), f"regenerate: {report.RENDER}"


def test_targets_and_shown_figures_name_figures_of_the_records():
    for path in report.latest_records().values():
        rec = json.loads(path.read_text(encoding="utf-8"))
        assert rec["benchmark"] in BENCHMARKS, path.name
        assert {"date", "commit", "machine", "command", "quick", "figures"} <= set(rec)
        figures = rec["figures"]
        for t in report.TARGETS:
            if t.bench == rec["benchmark"]:
                assert t.figure in figures, (path.name, t.figure)
                assert isinstance(figures[t.figure][0], (int, float)), (path.name, t.figure)
        for label in report.SHOWN.get(rec["benchmark"], ()):
            assert label in figures, (path.name, label)
    assert {t.bench for t in report.TARGETS} <= set(BENCHMARKS)
    assert set(report.SHOWN) <= set(BENCHMARKS)


def test_the_page_is_short_undated_and_names_no_machine_path():
    lines = PAGE.read_text(encoding="utf-8").splitlines()
    assert len(lines) < 250, len(lines)
    dated = [(i + 1, ln) for i, ln in enumerate(lines) if DATE.search(ln)]
    assert dated == []
    paths = [(i + 1, ln) for i, ln in enumerate(lines) if MACHINE_PATH.search(ln)]
    assert paths == []


def test_the_date_and_path_checks_see_what_they_look_for():
    assert DATE.search("Measured 2026-12-24 18:57 UTC by the benchmark")
    assert DATE.search("at 03:15 UTC, load 0.81") and DATE.search("as measured today")
    assert not DATE.search("record `benchmarks/results/cli-20261225T001500Z.json`")
    assert MACHINE_PATH.search("OLD=/tmp/b17293e/build") and not MACHINE_PATH.search("out/tmp/")


def test_the_history_is_records_of_figures():
    doc = json.loads((REPO / "benchmarks" / "results" / "history.json").read_text())
    assert doc["records"]
    for r in doc["records"]:
        assert set(r) == {"benchmark", "figure", "value", "unit", "date", "commit", "notes"}, r
        assert r["benchmark"] in BENCHMARKS, r
        assert re.fullmatch(r"20\d\d-\d\d-\d\d(T\d\d:\d\dZ)?", r["date"]), r
        assert isinstance(r["value"], (int, float, str)) and r["figure"], r


def test_a_target_is_met_or_not_by_its_bound(tmp_path):
    t = next(t for t in report.TARGETS if t.op == ">=")
    rows = {}
    for value in (t.bound * 2, t.bound / 2):
        path = tmp_path / f"{t.bench}-2026010{len(rows)}T000000Z.json"
        rec = {"benchmark": t.bench, "quick": False, "load": [0.5, 3.25], "machine": "m"}
        path.write_text(json.dumps({**rec, "command": "c", "figures": {t.figure: [value, ""]}}))
        table = report.render_targets({t.bench: path}, list(BENCHMARKS))
        rows[value] = next(ln for ln in table.splitlines() if ln.startswith(f"| {t.text} |"))
    assert rows[t.bound * 2].endswith(" (load 3.2) | met |"), rows
    assert rows[t.bound / 2].endswith(" (load 3.2) | **not met** |"), rows
    others = report.render_targets({}, list(BENCHMARKS)).splitlines()[2:]
    assert len(others) == len(report.TARGETS)
    assert all(ln.endswith("| not measured |  |") for ln in others)
