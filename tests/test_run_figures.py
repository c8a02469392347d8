"""The per-run figures (``biglide.plots``): what each one says, read from the PNG's ``Axes``
text chunk (labels, titles and line labels as drawn), on a synthetic result and the paper's
scenario file (no FMU runs: the figures depend only on the columns they are given)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from biglide import plots
from cosim import scenario as sc

REPO = Path(__file__).resolve().parents[1]
UNIT = r"\[[^\]]+\]$"


class _Result:
    """The part of a run's result the figures read: ``names``, ``time``, ``result[name]``."""

    def __init__(self, columns: dict, t):
        self.time = np.asarray(t)
        self._c = {k: np.asarray(v) for k, v in columns.items()}
        self.names = list(self._c)

    def __getitem__(self, name):
        return self._c[name]


def _result(saturate_applied: float | None = None):
    t = np.linspace(0.0, 0.5, 501)
    w = 2 * math.pi * 2
    g1 = 60 * np.sin(w * t)  # a command beyond +-50 N at its peaks
    cols = {
        "plant.x": 0.1 * np.cos(w * t),
        "plant.y": 0.5 + 0.1 * np.sin(w * t),
        "plant.dx": -0.1 * w * np.sin(w * t),
        "plant.dy": 0.1 * w * np.cos(w * t),
        "trajectory.dx_ref": -0.1 * w * np.sin(w * t),
        "trajectory.dy_ref": 0.1 * w * np.cos(w * t),
        "controller.Gamma1": g1,
        "controller.Gamma2": -g1,
        "plant.Gamma1_applied": g1 if saturate_applied is None else np.clip(g1, -50, 50),
        "plant.Gamma2_applied": -g1 if saturate_applied is None else np.clip(-g1, -50, 50),
        "plant.lambda1": 1 + 0.1 * np.sin(w * t),
        "plant.lambda2": 1 - 0.1 * np.sin(w * t),
        "controller.lambda1_hat": 1 + 0.11 * np.sin(w * t),
        "controller.lambda2_hat": 1 - 0.11 * np.sin(w * t),
    }
    return _Result(cols, t)


def _axes(path: Path) -> list[dict]:
    return json.loads(Image.open(path).text["Axes"])


def _paper(**options):
    s = sc.load(REPO / "scenarios" / "paper.toml")
    for name, value in options.items():
        s = sc.apply_option(s, name, value)
    return s


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    s = _paper(controller="ctc", payload=1.632, eps=1e-3)
    written = plots.hook(_result(), out, scenario=s)["figures"]
    return out, written


def test_every_figure_is_written(drawn):
    out, written = drawn
    assert written == list(plots.FIGURES)
    assert all((out / f).is_file() for f in written)


def test_every_axis_has_a_unit_on_both_axes(drawn):
    import re

    out, written = drawn
    for f in written:
        for ax in _axes(out / f):
            assert re.search(UNIT, ax["x"]) and re.search(UNIT, ax["y"]), (f, ax)


def test_every_figure_names_the_run(drawn):
    out, written = drawn
    label = "CTC, payload 1.632 kg, eps 1 ms"
    assert plots.run_label(_paper(controller="ctc", payload=1.632, eps=1e-3)) == label
    for f in written:
        heads = [ax["title"] + " " + ax["suptitle"] for ax in _axes(out / f)]
        assert any(label in h for h in heads), (f, heads)


def test_the_two_axes_are_named_x_y_actuators_and_legs(drawn):
    out, _ = drawn
    titles = {f: [ax["title"] for ax in _axes(out / f)] for f in plots.FIGURES[2:]}
    assert titles["velocities.png"] == ["x velocity", "y velocity"]
    assert titles["forces.png"] == ["actuator 1 force", "actuator 2 force"]
    assert titles["internal_forces.png"] == ["leg 1 internal force", "leg 2 internal force"]


def test_an_applied_force_equal_to_the_command_is_one_line_and_the_saturation_is_drawn(drawn):
    out, _ = drawn
    left = _axes(out / "forces.png")[0]["lines"]
    assert left[0] == "command Gamma1 (= applied)"
    assert "saturation +-50 N" in left and "applied" not in left


def test_an_applied_force_that_differs_is_its_own_line_and_gamma_max_is_the_scenarios(tmp_path):
    s = _paper()
    s.fmus["controller"].parameters["Gamma_max"] = 40.0
    plots.hook(_result(saturate_applied=50.0), tmp_path, scenario=s, part=(1, 2))
    left = _axes(tmp_path / "forces.png")[0]["lines"]
    assert left[:2] == ["command Gamma1", "applied"]
    assert "saturation +-40 N" in left


@pytest.mark.parametrize(
    "value, unit, text",
    [(1e-4, "s", "100 us"), (1e-3, "s", "1 ms"), (0.0, "kg", "0 kg"), (1.632, "kg", "1.632 kg")],
)
def test_engineering_format(value, unit, text):
    assert plots._si(value, unit) == text
