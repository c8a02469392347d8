"""The controllers' vector API and the closed loop's defaults (statements mutation testing
found unstated): each argument of ``command`` that is not a 2-vector is refused by its own
name, unit and shape, for both controllers; ``closed_loop`` steps by 1 ms to the
trajectory's end unless told otherwise, and its plant is built from ``params``."""

import json
from pathlib import Path

import pytest

import biglide
from biglide.control import CtcController, PdcController, PdcGains, closed_loop
from biglide.parameters import NOMINAL
from biglide.plant import AugmentedPlant
from biglide.trajectory import CircleTrajectory

GAINS = json.loads((Path(biglide.__file__).parent / "data" / "pdc_gains.json").read_text())
UNITS = {
    "q": "m",
    "dq": "m/s",
    "q_ref": "m",
    "dq_ref": "m/s",
    "ddq_ref": "m/s^2",
    "Gamma_prev": "N",
}
GOOD = {
    "q": (0.07, 0.148),
    "dq": (0.0, 0.0),
    "q_ref": (0.07, 0.148),
    "dq_ref": (0.0, 0.0),
    "ddq_ref": (0.0, 0.0),
    "Gamma_prev": (0.0, 0.0),
}


def _pdc():
    return PdcController(PdcGains.from_dict(GAINS["designs"][0]))


CONTROLLERS = {"pdc": (_pdc, list(UNITS)), "ctc": (lambda: CtcController(20.0), list(UNITS)[:5])}
CASES = [(c, arg) for c, (_, args) in CONTROLLERS.items() for arg in args]


@pytest.mark.parametrize("ctrl, arg", CASES)
def test_command_refuses_each_argument_by_name_unit_and_shape(ctrl, arg):
    make, names = CONTROLLERS[ctrl]
    args = [(1.0, 2.0, 3.0) if n == arg else GOOD[n] for n in names]
    with pytest.raises(ValueError) as err:
        make().command(*args)
    assert str(err.value) == f"{arg}: expected shape (2,) [{UNITS[arg]}], got (3,)"


@pytest.mark.parametrize("ctrl", list(CONTROLLERS))
def test_command_passes_each_vector_in_its_place(ctrl):
    """Every argument distinct: the vector form equals the scalar law on the same numbers."""
    make, names = CONTROLLERS[ctrl]
    vals = {
        "q": (0.071, 0.149),
        "dq": (0.1, -0.2),
        "q_ref": (0.0705, 0.1495),
        "dq_ref": (0.12, -0.15),
        "ddq_ref": (0.3, -0.6),
        "Gamma_prev": (2.0, -5.0),
    }
    cmd = make().command(*[vals[n] for n in names])
    assert cmd.output == make().compute(*[v for n in names for v in vals[n]])


def _short():
    return CircleTrajectory(radius=0.0002, period=0.012)


def test_closed_loop_steps_by_a_millisecond_to_the_trajectory_end():
    tr = _short()
    res = closed_loop(CtcController(20.0), trajectory=tr)
    n = round(tr.t_end / 1e-3)
    assert n == 12
    assert res.t == [k * 1e-3 for k in range(n + 1)]


def test_closed_loop_builds_its_plant_from_params():
    """A payload in ``params`` is the plant's: the same as that plant passed explicitly, and
    not the nominal plant's result."""
    P = NOMINAL.with_(delta_m=0.8)
    tr = _short()
    p0 = tr.evaluate(0.0)
    got = closed_loop(CtcController(20.0), params=P, trajectory=tr)
    ref = closed_loop(
        CtcController(20.0), trajectory=tr, plant=AugmentedPlant(P, p0.x_ref, p0.y_ref)
    )
    nominal = closed_loop(CtcController(20.0), trajectory=tr)
    assert got.Gamma1 == ref.Gamma1 and got.radial_error == ref.radial_error
    assert got.Gamma1 != nominal.Gamma1
