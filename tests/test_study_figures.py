"""A study's figures and summary table say what they show: every axis has words and a unit
(from the options' help, the master's settings, the hooks' declared units), a log axis asked
for over values with a zero shows them (symmetric log, and says so), one case has one colour in
every figure, and summary.md / summary.html head each column with its unit. On synthetic
tables (no run is made); the figures' axes are read from their PNG text chunk ``Axes``."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pandas as pd
import pytest
from PIL import Image

from cosim.sweep.analysis import make_plots
from cosim.sweep.study import load_study
from cosim.sweep.summary import write_summary

REPO = Path(__file__).resolve().parents[1]
METRICS = ["IAE", "IAE_tracking", "ISV", "max_radial_error"]
UNIT = re.compile(r"\[[^\]]+\]")


def _study(tmp_path: Path, grid: str, plots: str = "") -> object:
    scenario = json.dumps((REPO / "scenarios" / "paper.toml").as_posix())
    text = f'[study]\nscenario = {scenario}\nname = "t"\n[grid]\n{grid}\n{plots}'
    path = tmp_path / "study.toml"
    path.write_text(text)
    return load_study(path, validate=False)


def _table(study, values: dict) -> pd.DataFrame:
    rows = []
    for i, r in enumerate(study.runs):
        row = {"run_id": r.id, "status": "ok", **r.overrides}
        for j, m in enumerate(METRICS):
            row[m] = (1 + i) * 10.0 ** -(j + 3)
        rows.append(row)
    return pd.DataFrame(rows)


def _axes(path: Path) -> list[dict]:
    return json.loads(Image.open(path).text["Axes"])


def test_every_axis_has_words_and_a_unit(tmp_path):
    st = _study(
        tmp_path,
        '"options.eps" = [1e-5, 1e-4, 1e-3, 1e-2]\n"options.controller" = ["pdc", "ctc"]',
    )
    paths = make_plots(_table(st, {}), st, tmp_path / "plots")
    assert paths
    for p in paths:
        for ax in _axes(p):
            assert ax["x"].startswith("epsilon_t [s]"), ax
            assert UNIT.search(ax["y"]) and "unit unknown" not in ax["y"], ax
            assert ax["xscale"] == "log"
    ylabels = {ax["y"] for p in paths for ax in _axes(p)}
    assert {"IAE [m*s]", "ISV [N^2*s]", "max_radial_error [m]"} <= ylabels


def test_a_log_axis_over_a_zero_shows_it_and_says_so(tmp_path):
    st = _study(tmp_path, '"options.payload" = [0.0, 0.816, 1.632]', "[plots]\nlogx = true\n")
    (p,) = make_plots(_table(st, {}), st, tmp_path / "plots")
    for ax in _axes(p):
        assert ax["xscale"] == "symlog"
        assert ax["x"] == "payload added to the end effector [kg] (symmetric log: 0 shown)"


def test_one_case_has_one_colour_in_every_figure(tmp_path):
    st = _study(
        tmp_path,
        '"options.eps" = [1e-4, 1e-3]\n"fmus.controller.step" = [1e-3, 2e-3]\n'
        '"options.controller" = ["pdc", "ctc"]',
        '[plots]\nlines = ["options.controller"]\n',
    )
    paths = make_plots(_table(st, {}), st, tmp_path / "plots")
    assert len(paths) >= 4  # two x keys, each faceted by the other
    colours: dict[str, set] = {}
    for p in paths:
        for ax in _axes(p):
            for label, colour in ax["lines"]:
                colours.setdefault(label, set()).add(colour)
    assert set(colours) == {"controller=pdc", "controller=ctc"}
    assert all(len(c) == 1 for c in colours.values()), colours
    assert colours["controller=pdc"] != colours["controller=ctc"]
    steps = [ax["x"] for p in paths for ax in _axes(p) if "step" in ax["x"]]
    assert steps and all(x == "controller communication step [s]" for x in steps)


def test_the_summary_heads_each_column_with_its_unit(tmp_path):
    st = _study(
        tmp_path,
        '"options.payload" = [0.0, 1.632]\n"simulation.algorithm" = ["gauss-seidel", "jacobi"]',
    )
    df = _table(st, {})
    md, page = write_summary(df, st, tmp_path, METRICS)
    lines = md.read_text().splitlines()
    head = [c.strip() for c in lines[2].strip("|").split("|")]
    assert head == [
        "payload added to the end effector [kg]",
        "simulation.algorithm",
        "status",
        "IAE [m*s]",
        "IAE_tracking [m*s]",
        "ISV [N^2*s]",
        "max_radial_error [m]",
    ]
    body = [ln for ln in lines[4:] if ln.startswith("|")]
    assert len(body) == len(df) == 4
    assert "1.632 | jacobi | ok" in md.read_text()
    assert page.read_text().count("<tr>") == 1 + len(df)


@pytest.mark.parametrize(
    "key, label",
    [
        ("options.eps", "epsilon_t [s]"),
        ("simulation.duration", "duration [s]"),
        ("fmus.plant.step", "plant communication step [s]"),
        ("nonesuch.key", "nonesuch.key [unit unknown]"),
    ],
)
def test_key_labels(tmp_path, key, label):
    from cosim.sweep.labels import axis_labels

    st = _study(tmp_path, '"options.payload" = [0.0, 1.0]')
    assert axis_labels(st, [key], [])[key] == label
