"""The plant's linearised modes at the workspace centre (docs/model.md): checks the paper's
"lowest resonance about 29 rad/s" against its own parameters."""

import numpy as np
import pytest

from biglide.kinematics import workspace_centre
from biglide.parameters import Parameters
from biglide.plant import linearised_eigenvalues

P = Parameters()
X0 = workspace_centre(P.a)


def elastic(ev):
    return sorted({round(abs(e.imag), 1) for e in ev if abs(e.imag) > 50})


@pytest.mark.parametrize(
    "delta_m,free,clamped",
    [
        (0.0, [197.3, 277.4], [182.7, 267.2]),
        (0.816, [113.8, 151.4], [86.0, 131.3]),
        (1.632, [98.5, 123.8], [64.5, 97.9]),
    ],
)
def test_undamped_elastic_modes(delta_m, free, clamped):
    p = P.with_(delta_m=delta_m, b_t=0.0, b1=0.0, b2=0.0)
    assert elastic(linearised_eigenvalues(p, *X0)) == pytest.approx(free, abs=0.2)
    assert elastic(linearised_eigenvalues(p, *X0, clamped=True)) == pytest.approx(clamped, abs=0.2)


def test_lowest_mode_is_29_hz_not_29_rad_s():
    ev = linearised_eigenvalues(P.with_(b_t=0.0, b1=0.0, b2=0.0), *X0, clamped=True)
    lowest = min(abs(e.imag) for e in ev if abs(e.imag) > 1)
    assert lowest / (2 * np.pi) == pytest.approx(29.1, abs=0.1)
    assert lowest > 6 * 29


def test_open_loop_gravity_instability_and_damped_modes():
    ev = linearised_eigenvalues(P, *X0)
    real_unstable = [e.real for e in ev if abs(e.imag) < 1e-6 and e.real > 1e-3]
    assert real_unstable == pytest.approx([3.82], abs=0.05)
    assert all(e.real < 0 for e in ev if abs(e.imag) > 50)
