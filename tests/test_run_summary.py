"""The run's one-line summary (``biglide.metrics.summary_line``, printed by ``cosim run`` and
kept as metrics.json's ``summary``): the headline metrics in the units a reader expects, and
the paper's Table 1 entry beside them exactly when the run is one of the table's cells."""

from __future__ import annotations

from pathlib import Path

import pytest

from biglide.metrics import summary_line
from biglide.paper import TABLE1, table1_cell
from cosim import scenario as sc

REPO = Path(__file__).resolve().parents[1]
M = {"IAE": 37.26e-6, "ISV": 9.788, "max_radial_error": 0.288e-3}


def _paper(**options):
    s = sc.load(REPO / "scenarios" / "paper.toml")
    for k, v in options.items():
        s = sc.apply_option(s, k, v)
    return s


def test_the_paper_scenario_gets_its_table1_cell():
    line = summary_line(M, _paper())
    assert line == (
        "IAE 37.26 um*s, ISV 9.788 N^2*s, max radial error 0.288 mm; the paper's Table 1 "
        "(TS, 0 kg): IAE 0.4287 (read as um*s), ISV 50.05 (docs/reproduction.md)"
    )


@pytest.mark.parametrize("controller, name", [("pdc", "TS"), ("ctc", "CTC")])
@pytest.mark.parametrize("i, payload", list(enumerate(TABLE1["delta_m"])))
def test_every_cell(controller, name, i, payload):
    line = summary_line(M, _paper(controller=controller, payload=payload))
    assert f"({name}, {payload:g} kg): IAE {TABLE1['IAE'][controller][i]:g} " in line
    assert f"ISV {TABLE1['ISV'][controller][i]:g} " in line


@pytest.mark.parametrize(
    "options", [{"payload": 0.5}, {"eps": 1e-3, "payload": 0.3}], ids=["payload", "eps-payload"]
)
def test_a_run_outside_the_table_has_no_paper_value(options):
    assert "paper" not in summary_line(M, _paper(**options))


def test_another_duration_is_not_a_cell():
    s = _paper()
    sc.set_times(s, None, 1.0)
    assert "paper" not in summary_line(M, s)
    assert table1_cell("pdc", 0.0, 1.0) is None and table1_cell("xyz", 0.0, 0.5) is None


def test_missing_metrics_say_so():
    assert summary_line({}, None) == "IAE n/a, ISV n/a, max radial error n/a"
