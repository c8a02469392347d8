"""Every figure the docs show has its units on both axes.

Read from the figures' PNG text chunk ``Axes`` (each axis's labels, written by the plotting
code: :func:`cosim.sweep.analysis.axes_metadata`, :mod:`biglide.plots`): every figure stored in
``docs/figures/`` must carry it, and the robustness report's drawing functions are checked on
a synthetic table too (so that a change of the report fails here without rerunning its
studies). The per-run figures and the studies' figures have their own tests
(tests/test_run_figures.py, tests/test_study_figures.py).
"""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import pandas as pd
import pytest
from PIL import Image

REPO = Path(__file__).resolve().parents[1]
FIGURES = REPO / "docs" / "figures"

#: a unit in brackets at the end of a label: [m], [um s], [1/s], [-] (a ratio or a fraction)
UNIT = re.compile(r"\[[^\]]+\]")
#: axes whose ticks are names, not numbers: no unit to state
CATEGORIES = {"controller variant"}


def _label_problems(axes: list[dict], where: str) -> list[str]:
    bad = []
    for i, ax in enumerate(axes):
        labels = [ax["x"], ax["y"]]
        if ax.get("colorbar"):
            # one scale: the labelled one
            labels = [lab for lab in labels if lab] or [""]
        for lab in labels:
            if lab in CATEGORIES:
                continue
            if not UNIT.search(lab):
                bad.append(f"{where}, axes {i} ({ax.get('title') or 'untitled'}): label {lab!r}")
    return bad


def _chunk(path: Path) -> list[dict] | None:
    text = Image.open(path).text
    return json.loads(text["Axes"]) if "Axes" in text else None


def test_every_stored_figure_states_its_units():
    pngs = sorted(FIGURES.rglob("*.png"))
    assert pngs, "docs/figures holds no figure"
    problems = []
    for p in pngs:
        axes = _chunk(p)
        rel = p.relative_to(REPO).as_posix()
        if axes is None:
            problems.append(f"{rel}: no 'Axes' text chunk (save it with axes_metadata)")
            continue
        problems += _label_problems(axes, rel)
    assert not problems, "\n".join(problems)


def _report():
    spec = importlib.util.spec_from_file_location(
        "robustness_report_units", REPO / "studies" / "robustness_report.py"
    )
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _grid_table(rr) -> pd.DataFrame:
    rows = []
    for k, v in enumerate(rr.ORDER[:4]):
        for omega in (40.0, 50.0, 60.0):
            for payload in (0.0, 0.816, 1.632):
                rows.append(
                    {
                        "variant": v,
                        "controller.omega": omega,
                        "options.payload": payload,
                        "max_radial_error": 1e-4 * (1 + k + payload),
                        "IAE": 1e-5 * (1 + k) * (1 + payload),
                        "lost": payload > 1.0 and k == 0,
                        "usable": True,
                        "stability_margin": 1.0 - payload,
                    }
                )
    return pd.DataFrame(rows)


def _kt_table(rr) -> pd.DataFrame:
    rows = []
    for v in rr.ORDER[:2]:
        for kt in (1e3, 1e4, 1e5):
            for payload in (0.0, 0.816):
                for loops, eps in (("delay", 1e-3), ("iterate", 1e-3)):
                    rows.append(
                        {
                            "variant": v,
                            "plant.k_t": kt,
                            "options.payload": payload,
                            "options.eps": eps,
                            "coupling.algebraic_loops": loops,
                            "IAE": 1e-5 * (1 + payload) * (1e5 / kt) ** 0.1,
                        }
                    )
    return pd.DataFrame(rows)


def _mc_table(rr) -> pd.DataFrame:
    rows = [
        {
            "variant": v,
            "status": "ok",
            "max_radial_error": 1e-4 * (1 + i),
            "lost": False,
        }
        for v in rr.ORDER
        for i in range(10)
    ]
    return pd.DataFrame(rows)


@pytest.mark.parametrize(
    "draw, table, files",
    [
        ("grid_figures", _grid_table, ("robustness_grid.png", "robustness_ratio.png")),
        ("kt_figure", _kt_table, ("robustness_kt.png",)),
        ("mc_figure", _mc_table, ("robustness_mc.png",)),
    ],
)
def test_the_robustness_reports_figures_state_their_units(tmp_path, draw, table, files):
    rr = _report()
    getattr(rr, draw)(table(rr), tmp_path)
    for name in files:
        axes = _chunk(tmp_path / name)
        assert axes is not None, f"{name}: no 'Axes' text chunk"
        plotted = [a for a in axes if not a.get("colorbar")]
        assert plotted, f"{name}: no axes"
        assert not _label_problems(axes, name), _label_problems(axes, name)


def test_a_label_without_a_unit_is_reported():
    # the checker itself: a label with no bracketed unit, and a colour bar without one
    axes = [
        {"x": "omega [rad/s]", "y": "payload", "title": "t"},
        {"x": "", "y": "log2(IAE ratio)", "colorbar": True, "title": ""},
        {"x": "P(path lost) [%]", "y": "controller variant", "title": "bars"},
    ]
    bad = _label_problems(axes, "f.png")
    assert bad == [
        "f.png, axes 0 (t): label 'payload'",
        "f.png, axes 1 (untitled): label 'log2(IAE ratio)'",
    ]
