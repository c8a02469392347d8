"""Edges of the control laws' rules (statements mutation testing found unstated): the
anti-windup freeze starts at any positive push, however small; a saturation below 1 N and a
gain of zero are allowed; each CTC gain is refused under its own name."""

import json
import math
from pathlib import Path

import pytest

import biglide
from biglide.control import ControllerError, CtcController, CtcOutput, PdcController, PdcGains

GAINS = PdcGains.from_dict(
    json.loads((Path(biglide.__file__).parent / "data" / "pdc_gains.json").read_text())["designs"][
        0
    ]
)
NAMES = ("Kp[1]", "Kd[1]", "Ki[1]", "Kp[2]", "Kd[2]", "Ki[2]")


@pytest.mark.parametrize("axis", [1, 2])
@pytest.mark.parametrize("push", [1e-3, 0.5, 1.0])
def test_a_small_push_into_saturation_freezes_the_integrators(axis, push):
    """dG * Gamma = push > 0 on a saturated axis: no integration, on both controllers."""
    G = 0.5  # a saturation below 1 N, allowed
    dG = push / G
    pdc = PdcController(GAINS, Gamma_max=G)
    st = pdc.compute(0.07, 0.148, 0.0, 0.0, 0.0702, 0.1475, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    kw = {f"saturated{axis}": True, f"Gamma{axis}": G, f"dG{axis}": dG}
    pdc.commit(0.01, st._replace(**kw))
    assert (pdc.xi1, pdc.xi2) == (st.xi1, st.xi2)
    ctc = CtcController(10.0, Gamma_max=G)
    out = CtcOutput(0.0, 0.0, False, False, 0.5, -0.25, 0.0, 0.0)._replace(**kw)
    ctc.commit(0.01, out)
    assert ctc.get_state() == (0.01, 0.0, 0.0)


@pytest.mark.parametrize("Gm", [0.25, 1.0])
def test_saturations_at_or_below_one_newton_are_allowed(Gm):
    assert PdcController(GAINS, Gamma_max=Gm).Gamma_max == Gm
    assert CtcController(10.0, Gamma_max=Gm).Gamma_max == Gm


@pytest.mark.parametrize("i", range(6))
@pytest.mark.parametrize("bad", [-1.0, math.nan])
def test_each_ctc_gain_is_refused_by_its_own_name(i, bad):
    gains = [1.0] * 6
    gains[i] = bad
    with pytest.raises(ControllerError) as err:
        CtcController(10.0, gains=gains)
    assert str(err.value) == f"CTC gain {NAMES[i]}={bad!r}: allowed: finite and >= 0"


@pytest.mark.parametrize("i", range(6))
def test_a_ctc_gain_below_one_is_allowed(i):
    gains = [2.0] * 6
    gains[i] = 0.5
    c = CtcController(10.0, gains=gains)
    assert (c.Kp, c.Kd, c.Ki, c.Kp2, c.Kd2, c.Ki2) == tuple(gains)
