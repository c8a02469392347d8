"""The closed loop's metrics on a run with a real error, its default plant at the
trajectory's first point, the anti-windup freeze of one axis alone, and slow poles (edges
mutation testing found unstated)."""

import pytest

from biglide.control import (
    CtcController,
    CtcOutput,
    PdcController,
    PdcGains,
    PdcOutput,
    closed_loop,
    ctc_gains,
)
from biglide.parameters import NOMINAL
from biglide.plant import AugmentedPlant
from biglide.trajectory import CircleTrajectory

H = 1e-3


def test_closed_loop_metrics_on_a_displaced_start():
    """The plant starts 1 mm off the circle: IAE and ISV are the rectangle rule over the
    communication points before the last, the maximum is over all of them."""
    tr = CircleTrajectory(a=NOMINAL.a)
    p0 = tr.evaluate(0.0)
    plant = AugmentedPlant(NOMINAL, p0.x_ref - 1e-3, p0.y_ref)
    res = closed_loop(CtcController(20.0), trajectory=tr, h=H, t_end=20 * H, plant=plant)
    err = res.radial_error
    assert abs(err[0]) > 5e-4
    assert res.IAE == pytest.approx(sum(abs(e) * H for e in err[:-1]), rel=1e-12)
    isv = sum((a * a + b * b) * H for a, b in zip(res.Gamma1[:-1], res.Gamma2[:-1]))
    assert res.ISV == pytest.approx(isv, rel=1e-12)
    assert res.max_radial_error == max(abs(e) for e in err)


def test_closed_loop_default_plant_rests_at_the_trajectory_start():
    """With an approach from the centre, the first point is the centre: radial error -radius."""
    tr = CircleTrajectory(radius=0.0002, period=0.012, t_approach=0.01)
    res = closed_loop(CtcController(20.0), trajectory=tr, h=H, t_end=2 * H)
    assert res.radial_error[0] == pytest.approx(-0.0002, rel=1e-9)


def _pdc_out(**kw):
    base = dict.fromkeys(PdcOutput._fields, 0.0)
    base.update(premise_violation=False, saturated1=False, saturated2=False, e1=0.5, e2=-0.25)
    base.update(kw)
    return PdcOutput(**base)


GAINS = PdcGains(20.0, -1.0, 1.0, -1.0, 1.0, tuple(((1.0,) * 6, (2.0,) * 6) for _ in range(4)))


@pytest.mark.parametrize("axis", [1, 2])
@pytest.mark.parametrize("push", [1e-3, 0.5, 1.0])
def test_one_axis_pushed_into_saturation_freezes_both_integrators(axis, push):
    """The other axis unsaturated: the small positive push alone freezes the integration."""
    kw = {f"saturated{axis}": True, f"Gamma{axis}": 0.5, f"dG{axis}": push / 0.5}
    pdc = PdcController(GAINS)
    pdc.commit(0.01, _pdc_out(**kw))
    assert (pdc.xi1, pdc.xi2) == (0.0, 0.0)
    pdc.commit(0.01, _pdc_out())
    assert (pdc.xi1, pdc.xi2) == pytest.approx((0.005, -0.0025), rel=1e-15)
    ctc = CtcController(10.0)
    ctc.commit(0.01, CtcOutput(0.0, 0.0, False, False, 0.5, -0.25, 0.0, 0.0)._replace(**kw))
    assert ctc.get_state() == (0.01, 0.0, 0.0)


def test_slow_poles_are_allowed():
    assert ctc_gains(0.5) == (0.75, 1.5, 0.125)
    assert ctc_gains(1.0) == (3.0, 3.0, 1.0)
