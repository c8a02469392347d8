"""The recorded mutation score and its survivors' list (docs/mutation.md).

The results file is written by ``scripts/mutation_report.py`` (run by
``bash scripts/mutation.sh``); these tests check that every survivor in it has a reason, that
the page shows what the script renders from it, and the script's arithmetic itself.
"""

from __future__ import annotations

import importlib.util
import json
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location(
    "mutation_report", ROOT / "scripts" / "mutation_report.py"
)
assert _spec is not None and _spec.loader is not None
report = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(report)

RESULTS = json.loads(report.RESULTS.read_text(encoding="utf-8"))
REASONS = report.reasons()


def test_every_survivor_has_a_reason():
    """A mutant the tests do not detect is listed with why it is equivalent (or left)."""
    missing = sorted(n for n in RESULTS["survivors"] if not REASONS.get(n, "").strip())
    assert missing == [], f"survivors without a reason in docs/mutation-survivors.toml: {missing}"


def test_no_reason_for_a_mutant_that_no_longer_survives():
    """The reasons file lists exactly the survivors: a killed mutant's entry goes."""
    stale = sorted(set(REASONS) - set(RESULTS["survivors"]))
    assert stale == [], f"docs/mutation-survivors.toml names mutants that do not survive: {stale}"


def test_the_page_is_the_rendered_results():
    """docs/mutation.md's tables are generated from the results file, never typed."""
    text = report.PAGE.read_text(encoding="utf-8")
    begin = text.index(report.BEGIN)
    end = text.index(report.END) + len(report.END)
    assert text[begin:end] == report.render(RESULTS, REASONS)


def test_the_recorded_score_is_at_least_90_percent():
    """The target of docs/mutation.md, over every module run, with the score recomputed from
    the recorded counts (no tests and survived count against it, timeouts for it)."""
    detected = tried = 0
    for module, e in RESULTS["modules"].items():
        c = e["counts"]
        assert e["detected"] == c.get("killed", 0) + c.get("timeout", 0), module
        assert e["tried"] == sum(n for v, n in c.items() if v != "not checked"), module
        assert e["complete"] == (e["tried"] == e["mutants"]), module
        if e["complete"]:  # a partial run is kept out of the total
            detected += e["detected"]
            tried += e["tried"]
    assert tried > 0
    assert RESULTS["all"]["detected"] == detected
    assert RESULTS["all"]["tried"] == tried
    assert detected / tried >= 0.90


def test_the_results_cover_only_the_configured_scope():
    """Every module with results is mutated by [tool.mutmut]; the modules of the scope not in
    the results are listed as not run; the excluded LMI design is outside the scope."""
    scope = report.scope()
    assert set(RESULTS["modules"]) <= set(scope)
    assert RESULTS["not_run"] == [m for m in scope if m not in RESULTS["modules"]]
    assert "biglide.kinematics" in scope and "cosim.algorithm.delays" in scope
    assert "biglide.pdc_design" not in scope and "biglide.lmi" not in scope
    for name, s in RESULTS["survivors"].items():
        assert RESULTS["modules"][report.module_of(name)]["complete"], name
        assert s["verdict"] not in report.DETECTED, name


def test_summarise_counts_uncovered_mutants_against_the_score():
    """3 killed, 1 timeout, 1 survived, 1 without tests: 4 of 6 detected."""
    verdicts = dict(
        zip("abcdef", ["killed", "killed", "killed", "timeout", "survived", "no tests"])
    )
    s = report.summarise(verdicts)
    assert (s["mutants"], s["tried"], s["detected"]) == (6, 6, 4)
    assert s["score"] == pytest.approx(4 / 6, abs=1e-4)
    assert s["complete"]
    s = report.summarise({"a": "killed", "b": "not checked"})
    assert (s["tried"], s["score"], s["complete"]) == (1, 1.0, False)
    assert report.summarise({"a": "not checked"})["score"] is None


def test_verdicts_follow_mutmuts_exit_codes():
    """mutmut's codes: 1 a failed test, 0 all passed, 33 no test, 36 a timeout, None not
    tried; a code mutmut does not name is suspicious (as in mutmut)."""
    assert [report.verdict(c) for c in (1, 0, 33, 36, None, 99)] == [
        "killed",
        "survived",
        "no tests",
        "timeout",
        "not checked",
        "suspicious",
    ]


def test_merge_replaces_the_modules_run_and_keeps_the_others():
    """A run over one module replaces that module's entry and survivors only."""
    old = {
        "tool": "mutmut",
        "modules": {
            "biglide.a": report.summarise({"biglide.a.f__mutmut_1": "survived"}) | {"run": "d0"},
            "biglide.b": report.summarise({"biglide.b.g__mutmut_1": "survived"}) | {"run": "d0"},
        },
        "survivors": {
            "biglide.a.f__mutmut_1": {"verdict": "survived", "diff": ""},
            "biglide.b.g__mutmut_1": {"verdict": "survived", "diff": ""},
        },
    }
    fresh = {
        "biglide.a": {"verdicts": {"biglide.a.f__mutmut_1": "killed"}},
        "biglide.c": {
            "verdicts": {
                "biglide.c.h__mutmut_1": "survived",
                "biglide.c.h__mutmut_2": "not checked",
            }
        },
    }
    merged = report.merge(old, fresh, "d1")
    # the partial run of biglide.c is shown, but neither in the total nor in the survivors
    assert merged["modules"]["biglide.c"]["complete"] is False
    assert merged["modules"]["biglide.a"]["score"] == 1.0
    assert merged["modules"]["biglide.a"]["run"] == "d1"
    assert merged["modules"]["biglide.b"]["run"] == "d0"
    assert list(merged["survivors"]) == ["biglide.b.g__mutmut_1"]
    assert (merged["all"]["tried"], merged["all"]["detected"]) == (2, 1)


def test_reasons_file_is_a_table_of_reasons():
    """Each entry of docs/mutation-survivors.toml is a table with a text ``reason``."""
    data = tomllib.loads(report.REASONS.read_text(encoding="utf-8"))
    for name, entry in data.items():
        assert set(entry) == {"reason"}, name
        assert isinstance(entry["reason"], str) and len(entry["reason"]) > 20, name


def test_an_unknown_module_is_refused_with_the_scope(capsys):
    """``scripts/mutation.sh NAME`` checks NAME first: exit 2, naming it and the modules that
    are mutated; a module of the scope passes."""
    assert report.main(["--check-module", "biglide.pdc_design"]) == 2
    err = capsys.readouterr().err
    assert "module 'biglide.pdc_design' is not mutated here" in err
    assert "biglide.kinematics" in err and "cosim.algorithm.delays" in err
    assert report.main(["--check-module", "biglide.kinematics"]) == 0
