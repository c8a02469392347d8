"""The test tiers (tests/plugins/tiers.py): every test has exactly one tier marker, every test
module has a tier, and the fast tier holds no test that needs an FMU or a subprocess."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.plugins.tiers import MODULE_TIERS, TIERS, collected_tiers

TESTS = Path(__file__).resolve().parent

#: fixtures that build or load FMUs: a test asking for one is not a unit test (nor is one
#: asking for any fixture named ``*_fmu`` or ``*_fmus``, as the modules' own FMU fixtures are)
FMU_FIXTURES = {
    "project_fmus",
    "plant_fmu",
    "native_fmus",
    "native_plant_fmu",
    "any_plant_fmu",
    "test_fmus",
    "write_scenario",
}


def fmu_fixtures(fixtures) -> list[str]:
    return sorted(
        f for f in fixtures if f in FMU_FIXTURES or f.endswith("_fmu") or f.endswith("_fmus")
    )


def test_every_collected_test_has_exactly_one_tier(request):
    # every test of this session, those deselected by -m or -k included
    seen = collected_tiers(request.config)
    assert request.node.nodeid in seen
    bad = {nodeid: tiers for nodeid, (tiers, _) in seen.items() if len(tiers) != 1}
    assert not bad, bad
    assert {t for tiers, _ in seen.values() for t in tiers} <= set(TIERS)


def test_no_fast_test_asks_for_an_fmu_fixture(request):
    seen = collected_tiers(request.config)
    bad = {
        nodeid: fmu_fixtures(fixtures)
        for nodeid, (tiers, fixtures) in seen.items()
        if tiers == ("fast",) and fmu_fixtures(fixtures)
    }
    assert not bad, bad


def test_every_test_module_is_in_the_table_and_the_table_names_only_modules():
    modules = {
        p.relative_to(TESTS).as_posix()
        for p in TESTS.rglob("test_*.py")
        if "fmus_src" not in p.parts and "fault_cases" not in p.parts
    }
    assert sorted(modules - set(MODULE_TIERS)) == []
    assert sorted(set(MODULE_TIERS) - modules) == []
    assert set(MODULE_TIERS.values()) <= set(TIERS)


def test_every_tier_is_a_registered_marker(request):
    registered = {line.split(":")[0].strip() for line in request.config.getini("markers")}
    assert set(TIERS) <= registered


FAST_MODULES = sorted(m for m, t in MODULE_TIERS.items() if t == "fast" and m != "test_tiers.py")


@pytest.mark.parametrize("module", FAST_MODULES)
def test_fast_modules_start_no_subprocess(module):
    text = (TESTS / module).read_text()
    for word in ("import subprocess", "run_isolated", "ensure_paper_fmus"):
        assert word not in text, word
