"""Parameters: Table IA values and validation errors that name field, value and range."""

import math

import pytest

from biglide.parameters import NOMINAL, PARAMETER_SPECS, Parameters


def test_table_ia_values_and_derived_masses():
    p = Parameters()
    assert (p.a, p.m, p.m1, p.m2) == (0.07, 0.034, 0.804, 0.794)
    assert (p.ms1, p.ms2, p.J1, p.J2) == (0.0045, 0.0043, 2.643e-4, 2.539e-4)
    assert (p.m_a, p.m_L1, p.m_L2, p.k_t, p.b_t) == (0.7, 0.104, 0.094, 3.88e3, 17.48)
    assert (p.Gamma_fs, p.Gamma_fc, p.v_s, p.Gamma_max, p.delta_m) == (1.5, 1.0, 0.1, 50.0, 0.0)
    # the paper's 100 % payload is the robot's global mass
    assert math.isclose(p.total_mass, 1.632, rel_tol=1e-12)
    assert math.isclose(p.m1, p.m_a + p.m_L1) and math.isclose(p.m2, p.m_a + p.m_L2)


def test_every_parameter_has_unit_and_description():
    names = [s.name for s in PARAMETER_SPECS]
    assert len(names) == len(set(names)) == len(NOMINAL.as_dict())
    for s in PARAMETER_SPECS:
        assert s.unit and s.description


@pytest.mark.parametrize(
    "field,value,fragment",
    [
        ("a", -0.07, "allowed range is > 0"),
        ("m", 0.0, "allowed range is > 0"),
        ("m_a", -1.0, "allowed range is > 0"),
        ("J1", -1e-4, "allowed range is >= 0"),
        ("k_t", -5.0, "allowed range is > 0"),
        ("b_t", -0.1, "allowed range is >= 0"),
        ("Gamma_fs", -1.0, "allowed range is >= 0"),
        ("v_s", 0.0, "allowed range is > 0"),
        ("delta_m", -0.1, "allowed range is >= 0"),
        ("Gamma_max", 0.0, "allowed range is > 0"),
        ("g", float("nan"), "must be finite"),
        ("b1", "2", "must be a real number"),
    ],
)
def test_bad_values_name_field_value_and_range(field, value, fragment):
    with pytest.raises(ValueError) as exc:
        Parameters(**{field: value})
    msg = str(exc.value)
    assert field in msg and repr(value) in msg and fragment in msg


def test_coulomb_above_static_friction_is_refused():
    with pytest.raises(
        ValueError, match=r"Gamma_fc=1.6 N: allowed range is 0 <= Gamma_fc <= Gamma_fs=1.5"
    ):
        Parameters(Gamma_fc=1.6)


def test_inconsistent_slider_mass_is_refused():
    with pytest.raises(ValueError, match=r"m1=0.9 kg: must equal m_a \+ m_L1"):
        Parameters(m1=0.9)
    # changing the split consistently is fine
    p = Parameters(m_a=0.6, m1=0.704, m2=0.694)
    assert p.m_L1 == 0.104


def test_with_rejects_unknown_names_and_validates():
    with pytest.raises(ValueError, match="unknown parameter"):
        NOMINAL.with_(k_tt=1.0)
    with pytest.raises(ValueError, match="k_t"):
        NOMINAL.with_(k_t=-1.0)
    assert NOMINAL.with_(delta_m=0.816).delta_m == 0.816
    assert NOMINAL.with_(delta_m=0.816).nominal().delta_m == 0.0
