"""Parameters: the rules of Table IA's additions that mutation testing found unstated
(docs/mutation.md): the tolerance of m_i = m_a + m_Li, the list of known names in a refusal,
and how a controller's model splits its slider masses."""

import pytest

from biglide.parameters import NOMINAL, PARAMETER_NAMES, Parameters, controller_model


def test_slider_mass_tolerance_is_relative_above_one_kilogram():
    """|m_i - (m_a + m_Li)| may reach 1e-9 max(1 kg, m_i): an absolute 1e-9 kg for the
    paper's 0.8 kg sliders, relative for heavier ones."""
    base = dict(m_a=0.7, m_L1=0.104, m_L2=0.094, m2=0.794)
    Parameters(m1=0.804 + 0.8e-9, **base)
    with pytest.raises(ValueError, match=r"^parameter m1=.* must equal m_a \+ m_L1") as e:
        Parameters(m1=0.804 + 1.5e-9, **base)
    assert f"= 0.7 + 0.104 = {0.7 + 0.104!r} kg (Appendix 2" in str(e.value)
    heavy = dict(m_a=3.0, m_L1=1.0, m_L2=1.0, m2=4.0)
    Parameters(m1=4.0 + 3e-9, **heavy)  # within 1e-9 * 4 kg
    with pytest.raises(ValueError, match="must equal m_a"):
        Parameters(m1=4.0 + 5e-9, **heavy)


def test_an_unknown_name_lists_the_known_ones():
    """The refusal names the unknown parameter and lists every known one."""
    with pytest.raises(ValueError) as e:
        NOMINAL.with_(mass=1.0)
    assert str(e.value) == f"unknown parameter(s) ['mass']; known: {', '.join(PARAMETER_NAMES)}"


def test_controller_model_splits_each_slider_mass_at_the_actuator():
    """A controller's m_i keeps m_a and moves m_Li = m_i - m_a, for either slider alone."""
    p = controller_model({"m1": 0.9})
    assert (p.m1, p.m_L1, p.m2, p.m_L2) == (0.9, pytest.approx(0.2), 0.794, 0.094)
    p = controller_model({"m2": 1.0})
    assert (p.m2, p.m_L2, p.m1, p.m_L1) == (1.0, pytest.approx(0.3), 0.804, 0.104)
    assert p.delta_m == 0.0  # the nominal model: no payload


def test_controller_model_uses_the_given_base_and_an_explicit_split():
    """``base`` is the model changed (its m_a too); an m_Li given with m_i is kept."""
    base = NOMINAL.with_(m_a=0.5, m1=0.604, m2=0.594, delta_m=0.4)
    p = controller_model({"m1": 0.8}, base)
    assert (p.m_a, p.m_L1, p.delta_m) == (0.5, pytest.approx(0.3), 0.4)
    p = controller_model({"m1": 0.9, "m_L1": 0.2})
    assert (p.m1, p.m_L1) == (0.9, 0.2)
    p = controller_model({"m1": 1.0, "m_a": 0.8, "m2": 0.9})
    assert (p.m_L1, p.m_L2) == (pytest.approx(0.2), pytest.approx(0.1))
