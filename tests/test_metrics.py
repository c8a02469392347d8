"""Tracking metrics against analytic values."""

import math
from pathlib import Path

import pytest

from biglide.metrics import circle_metrics


def circle(n, T, xc, yc, R, lag=0.0, dr=0.0):
    t = [T * i / (n - 1) for i in range(n)]
    ang = [2 * math.pi * ti / T for ti in t]
    xr = [xc + R * math.cos(a) for a in ang]
    yr = [yc + R * math.sin(a) for a in ang]
    x = [xc + (R + dr) * math.cos(a - lag) for a in ang]
    y = [yc + (R + dr) * math.sin(a - lag) for a in ang]
    return t, x, y, xr, yr


def test_radial_offset_and_lag():
    T, R = 0.5, 0.007
    t, x, y, xr, yr = circle(2001, T, 0.1, 0.06, R, dr=1e-4)
    G = [3.0] * len(t)
    m = circle_metrics(t, x, y, xr, yr, G, [-4.0] * len(t), 0.1, 0.06, R)
    assert m["IAE"] == pytest.approx(1e-4 * T, rel=1e-9)
    assert m["max_radial_error"] == pytest.approx(1e-4, rel=1e-9)
    assert m["IAE_tracking"] == pytest.approx(1e-4 * T, rel=1e-9)
    assert m["ISV"] == pytest.approx(25.0 * T, rel=1e-12)
    # a pure lag along the circle: no radial error, but a tracking error 2 R sin(lag / 2)
    t, x, y, xr, yr = circle(2001, T, 0.1, 0.06, R, lag=0.1)
    m = circle_metrics(t, x, y, xr, yr, G, G, 0.1, 0.06, R)
    assert m["IAE"] < 1e-15
    assert m["IAE_tracking"] == pytest.approx(2 * R * math.sin(0.05) * T, rel=1e-9)


def test_iae_of_a_path_that_crosses_the_circle():
    """Radial error A sin(6 pi t / T): the path crosses the circle six times. The IAE integrates
    its absolute value, 2 A T / pi; without the absolute value the integral would be 0."""
    T, R, A, n = 0.5, 0.007, 2e-4, 6001
    t = [T * i / (n - 1) for i in range(n)]
    ang = [2 * math.pi * ti / T for ti in t]
    r = [R + A * math.sin(3 * a) for a in ang]
    x = [0.1 + ri * math.cos(a) for ri, a in zip(r, ang)]
    y = [0.06 + ri * math.sin(a) for ri, a in zip(r, ang)]
    G = [0.0] * n
    m = circle_metrics(t, x, y, x, y, G, G, 0.1, 0.06, R)
    assert m["IAE"] == pytest.approx(2 * A * T / math.pi, rel=1e-6)
    assert m["max_radial_error"] == pytest.approx(A, rel=1e-9)
    assert m["IAE_tracking"] == 0.0


def test_stability_margin_of_a_scenario_is_the_linearised_closed_loop():
    """The metric reads the plant and the controller (kind, omega, design, its own model) from
    the scenario and equals biglide.stability.closed_loop_margin on the same inputs."""
    from biglide.metrics import stability_margin
    from biglide.parameters import NOMINAL
    from biglide.stability import closed_loop_margin
    from cosim.scenario import load

    root = Path(__file__).resolve().parents[1] / "scenarios"
    centre = (0.1095, 0.05910795208768444)
    s = load(root / "paper.toml")
    s.fmus["plant"].parameters.update(delta_m=0.816, k_t=5000.0)
    s.fmus["controller"].parameters.update(design=1, m=0.85, omega=40.0)
    want = closed_loop_margin(
        "pdc",
        40.0,
        design="feasibility",
        params=NOMINAL.with_(delta_m=0.816, k_t=5000.0),
        model=NOMINAL.nominal().with_(m=0.85),
        centre=centre,
    )["alpha"]
    assert stability_margin(s, centre) == want
    c = load(root / "paper_ctc.toml")
    assert stability_margin(c, centre) == closed_loop_margin("ctc", 50.0, centre=centre)["alpha"]
    # no design at 100 rad/s, and a scenario without the pair: no margin
    s.fmus["controller"].parameters.update(omega=100.0)
    assert stability_margin(s, centre) is None
    del c.fmus["plant"]
    assert stability_margin(c, centre) is None
