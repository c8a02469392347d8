"""The Monte Carlo figure of the robustness report (``studies/robustness_report.py``): the
variants' names never overlap, a bar of zero is seen and its count written, each variant has
its colour of the report's other figures, and the value axes say their units (read from the
PNG's text chunk ``Axes``). On a synthetic table: no run is made."""

from __future__ import annotations

import importlib.util
import itertools
import json
from pathlib import Path

import pandas as pd
from matplotlib.colors import to_hex
from PIL import Image

REPO = Path(__file__).resolve().parents[1]


def _report():
    spec = importlib.util.spec_from_file_location(
        "robustness_report", REPO / "studies" / "robustness_report.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _table(rr, lost: dict[str, int], n: int = 20) -> pd.DataFrame:
    rows = []
    for v in rr.ORDER:
        for i in range(n):
            bad = i < lost.get(v, 0)
            rows.append(
                {
                    "variant": v,
                    "status": "diverged" if bad and i % 2 else "ok",
                    "max_radial_error": 5e-3 if bad else 1e-4 * (1 + i),
                    "lost": bad,
                }
            )
    return pd.DataFrame(rows)


LOST = {"CTC": 0, "PDC min_gain": 3, "PDC feasibility": 0, "PDC matched": 7}


def test_variant_names_do_not_overlap_and_zero_bars_are_written():
    rr = _report()
    fig, out = rr.mc_draw(_table(rr, LOST))
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    bx = fig.axes[1]
    # the variants' names, on whichever axis they are
    ticks = [
        t
        for t in [*bx.get_xticklabels(), *bx.get_yticklabels()]
        if t.get_text().replace("\n", " ") in rr.ORDER
    ]
    assert sorted(t.get_text().replace("\n", " ") for t in ticks) == sorted(rr.ORDER)
    boxes = [t.get_window_extent(renderer) for t in ticks]
    for a, b in itertools.combinations(boxes, 2):
        assert not a.overlaps(b), (a, b)
    texts = {t.get_text() for t in bx.texts}
    for v in rr.ORDER:
        k = LOST.get(v, 0)
        assert f"{k} / 20 ({100 * k / 20:.1f} %)" in texts
        assert out[v]["lost"] == k
    # a zero bar: its marker is inside the axes, not on or past the frame
    assert bx.get_xlim()[0] < 0.0


def test_each_variant_has_its_colour_in_both_panels():
    rr = _report()
    fig, _ = rr.mc_draw(_table(rr, LOST))
    ax, bx = fig.axes[:2]
    lines = {ln.get_label(): to_hex(ln.get_color()) for ln in ax.get_lines()}
    for v in rr.ORDER:
        assert lines[v] == to_hex(rr.COLORS[v])
    bars = sorted(bx.patches, key=lambda p: -p.get_y())  # top to bottom: the report's order
    assert [to_hex(p.get_edgecolor()) for p in bars] == [to_hex(rr.COLORS[v]) for v in rr.ORDER]


def test_the_value_axes_have_units_in_the_png(tmp_path):
    rr = _report()
    rr.mc_figure(_table(rr, LOST), tmp_path)
    axes = json.loads(Image.open(tmp_path / "robustness_mc.png").text["Axes"])
    cdf, bars = axes[0], axes[1]
    assert cdf["x"].startswith("max radial error [mm]")
    assert cdf["y"] == "fraction of runs [-]"
    assert bars["x"].startswith("P(path lost) [%]")
    assert bars["y"] == "controller variant"
