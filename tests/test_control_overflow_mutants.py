"""The PDC law's overflow message names an infinite premise with its value, and the input
check refuses inputs that are all non-finite (statements mutation testing found unstated)."""

import math

import pytest

from biglide.control import ControllerError, PdcController, PdcGains

GAINS = PdcGains(20.0, -1.0, 1.0, -1.0, 1.0, tuple(((1.0,) * 6, (2.0,) * 6) for _ in range(4)))
S = [0.07, 0.148, 0.1, -0.2, 0.0702, 0.1475, 0.12, -0.19, 0.3, -0.4, 3.0, -2.0]


@pytest.mark.parametrize("i, named", [(10, "lambda2_hat=inf"), (11, "lambda1_hat=-inf")])
def test_an_infinite_premise_is_named_with_its_value(i, named):
    """A previous force of 1.7e308 N overflows one leg's force to an infinity (the other to
    NaN): the message gives a * lambda, infinite."""
    s = list(S)
    s[i] = 1.7e308
    with pytest.raises(ControllerError) as err:
        PdcController(GAINS).compute(*s)
    assert named in str(err.value).split(") at the finite inputs")[0]


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_inputs_all_non_finite_are_refused(bad):
    with pytest.raises(ControllerError) as err:
        PdcController(GAINS).compute(*([bad] * 12))
    assert str(err.value) == f"input q1={bad!r}: must be a finite real number"
