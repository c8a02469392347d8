"""The vector API of the rigid dynamics (:func:`biglide.dynamics.mass_matrix`,
:func:`~biglide.dynamics.forward_dynamics`, :func:`~biglide.dynamics.joint_forces`): each
argument that is not a 2-vector is refused by its own name, unit and shape (a statement
mutation testing found unstated for each argument in turn)."""

import pytest

from biglide import dynamics as dyn
from biglide.dynamics import RigidBody

BODY = RigidBody(0.07, 0.80, 0.75, 0.0045, 0.0061, 2.6e-4, 3.1e-4, 0.05, 2.0, 0.7, 9.81)
GOOD = {"q": (0.07, 0.148), "dq": (0.1, -0.2), "Gamma": (1.0, 2.0), "ddq": (0.5, -0.5)}
UNITS = {"q": "m", "dq": "m/s", "Gamma": "N", "ddq": "m/s^2"}
CALLS = {
    "mass_matrix": (dyn.mass_matrix, ("q",)),
    "forward_dynamics": (dyn.forward_dynamics, ("q", "dq", "Gamma")),
    "joint_forces": (dyn.joint_forces, ("q", "dq", "ddq")),
}
CASES = [(f, arg) for f, (_, args) in CALLS.items() for arg in args]


@pytest.mark.parametrize("func, arg", CASES)
@pytest.mark.parametrize("bad, shape", [((1.0, 2.0, 3.0), "(3,)"), (1.0, "()")])
def test_each_argument_is_refused_by_its_name_unit_and_shape(func, arg, bad, shape):
    f, names = CALLS[func]
    args = [bad if n == arg else GOOD[n] for n in names]
    with pytest.raises(ValueError) as err:
        f(BODY, *args)
    assert str(err.value) == f"{arg}: expected shape (2,) [{UNITS[arg]}], got {shape}"


@pytest.mark.parametrize("func", list(CALLS))
def test_the_good_arguments_are_accepted(func):
    f, names = CALLS[func]
    f(BODY, *[GOOD[n] for n in names])
