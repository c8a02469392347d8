"""The PDC design as FMU parameters and the certificate the PDC FMU checks (numpy, no solver).

The embedded designs' parameter values (``entry_parameters``) pass the certificate of Theorem 1
on the TS model of their own plant; tampered values (gains x 3, an asymmetric or indefinite
Lyapunov matrix, another plant) fail it with the condition, the rules and the margin named.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest

from biglide.parameters import MODEL_NAMES, NOMINAL, controller_model
from biglide.pdc_design import (
    CTC_GAIN_NAMES,
    GAIN_NAMES,
    LYAPUNOV_NAMES,
    CertificateError,
    PdcDesignSpec,
    check_parameters,
    ctc_design_parameters,
    embedded_entry,
    entry_parameters,
    gains_of_parameters,
    load_gains_file,
    lyapunov_name,
    spec_for_plant,
)
from cosim.ssp import NS
from cosim.ssp.write import ExportError, write_parameter_set


def _model(values: dict):
    return controller_model({n: values[n] for n in MODEL_NAMES})


def _default() -> dict:
    return entry_parameters(embedded_entry())


def test_every_embedded_design_passes_its_certificate():
    feasible = [d for d in load_gains_file()["designs"] if d.get("feasible", True)]
    assert len(feasible) >= 20  # 9 omegas x 3 objectives, less the infeasible ones
    for d in feasible:
        values = entry_parameters(d)
        assert check_parameters(values, _model(values)) == [], (d["omega"], d["objective"])


def test_entry_parameters_are_the_stored_design_bit_for_bit():
    d = embedded_entry(60.0, "matched")
    values = entry_parameters(d)
    assert values["gains_source"] == 1 and values["design"] == 2 and values["omega"] == 60.0
    assert gains_of_parameters(values).F == tuple(
        tuple(tuple(row) for row in rule["F"]) for rule in d["rules"]
    )
    assert values[lyapunov_name(6, 5)] == d["lmi"]["P_scaled"][5][4]
    assert set(GAIN_NAMES) | set(LYAPUNOV_NAMES) <= set(values)
    assert len(GAIN_NAMES) == 48 and GAIN_NAMES[0] == "K[1,1,1]" and GAIN_NAMES[-1] == "K[4,2,6]"


def test_gains_times_three_fail_naming_the_condition_rules_and_margin():
    values = _default()
    for k in GAIN_NAMES:
        values[k] *= 3
    violations = check_parameters(values, NOMINAL.nominal())
    assert violations, "tripled gains must not be certified"
    assert violations == sorted(violations, key=lambda v: v.margin)
    assert all(v.margin < 0 for v in violations)
    text = str(CertificateError(violations))
    worst = violations[0]
    assert worst.condition in text and f"{worst.margin:.4g}" in text
    assert "rule" in text
    # the saturation conditions fail too (the feedback on the ellipsoid is three times larger)
    assert any(v.condition.startswith("sat[") for v in violations)


def test_an_asymmetric_or_indefinite_lyapunov_matrix_is_refused():
    values = _default()
    values[lyapunov_name(1, 2)] += 0.5
    assert [v.condition for v in check_parameters(values, NOMINAL.nominal())][:1] == ["P = P^T"]
    values = _default()
    for r in range(1, 7):
        for c in range(1, 7):
            values[lyapunov_name(r, c)] = -values[lyapunov_name(r, c)]
    assert any(v.condition == "P > 0" for v in check_parameters(values, NOMINAL.nominal()))


def test_the_certificate_depends_on_the_nominal_model():
    """The same gains, checked on a much heavier robot's TS model, are not certified."""
    values = _default()
    heavy = controller_model({"m": 0.034 * 60, "m1": 0.804 * 3, "m2": 0.794 * 3})
    assert check_parameters(values, heavy), "the default design must not certify a 3x heavier robot"


def test_bad_description_values_are_named():
    values = _default()
    values["e_max"] = 0.0
    with pytest.raises(ValueError, match=r"parameter e_max=0\.0"):
        check_parameters(values, NOMINAL.nominal())
    values = _default()
    values["decay_ratio"] = -1.0
    with pytest.raises(ValueError, match=r"parameter decay_ratio=-1\.0.*0: no such set"):
        check_parameters(values, NOMINAL.nominal())


def test_spec_for_plant_changes_the_model_and_refuses_unknown_names():
    spec = spec_for_plant(PdcDesignSpec(omega=65.0), {"a": 0.0735, "delta_m_max": 0.816})
    assert spec.params["a"] == 0.0735 and spec.delta_m_max == 0.816
    assert spec_for_plant(PdcDesignSpec(), {"m1": 0.9}).params["m_L1"] == pytest.approx(0.2)
    with pytest.raises(
        ValueError, match=r"plant\.k_t=1\.0: unknown plant parameter; allowed: plant\.a"
    ):
        spec_for_plant(PdcDesignSpec(), {"k_t": 1.0})
    with pytest.raises(ValueError, match=r"parameter a=-1\.0"):
        spec_for_plant(PdcDesignSpec(), {"a": -1.0})


def test_ctc_design_parameters():
    v = ctc_design_parameters(65.0, {"a": 0.0735})
    assert v["gains_source"] == 1 and v["omega"] == 65.0 and v["a"] == 0.0735
    assert [v[n] for n in CTC_GAIN_NAMES] == [3 * 65.0**2, 3 * 65.0, 65.0**3] * 2
    with pytest.raises(ValueError, match=r"plant\.delta_m_max"):
        ctc_design_parameters(65.0, {"delta_m_max": 1.0})


def test_write_parameter_set_round_trip(tmp_path):
    values = {**_default(), "flag": True}
    path = write_parameter_set(tmp_path / "d.ssv", "controller", values)
    root = ET.parse(path).getroot()
    assert root.tag == f"{{{NS['ssv']}}}ParameterSet" and root.get("name") == "controller"
    read = {}
    for p in root.iter(f"{{{NS['ssv']}}}Parameter"):
        (typed,) = list(p)
        read[p.get("name")] = (typed.tag.split("}")[1], typed.get("value"))
    assert read["gains_source"] == ("Integer", "1")
    assert read["flag"] == ("Boolean", "true")
    assert all(float(read[k][1]) == values[k] for k in GAIN_NAMES + LYAPUNOV_NAMES)
    assert not list(tmp_path.glob("*.tmp"))
    with pytest.raises(ExportError, match=r"controller\.x = nan"):
        write_parameter_set(tmp_path / "e.ssv", "controller", {"x": float("nan")})


def test_ctc_given_gains_per_axis():
    from biglide.control import ControllerError, CtcController, ctc_gains

    x = (0.072, 0.147, 0.01, -0.02, 0.0721, 0.1469, 0.0, 0.0, 0.1, -0.1)
    Kp, Kd, Ki = ctc_gains(50.0)
    same = CtcController(50.0, gains=(Kp, Kd, Ki, Kp, Kd, Ki)).compute(*x)
    assert same == CtcController(50.0).compute(*x)
    other = CtcController(50.0, gains=(Kp, Kd, Ki, 2 * Kp, Kd, Ki)).compute(*x)
    assert other.e1 == same.e1 and other.Gamma2 != same.Gamma2
    with pytest.raises(ControllerError, match=r"CTC gain Kd\[2\]=-1\.0: allowed: finite and >= 0"):
        CtcController(50.0, gains=(Kp, Kd, Ki, Kp, -1.0, Ki))
