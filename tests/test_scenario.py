"""Scenario validation: every bad input is refused before any work, with a message that
names the field, the value and what is allowed."""

from __future__ import annotations

import pytest

from cosim import scenario
from cosim.scenario import ScenarioError

GOOD = """
[simulation]
stop_time = 0.01
base_step = 0.001
algorithm = "gauss-seidel"
[fmus.clock]
path = "{CosimTestClock}"
[fmus.probe]
path = "{CosimTestProbe}"
step = 0.002
[[connections]]
from = "clock.t"
to = "probe.u"
[record]
variables = ["clock.t", "probe.lag"]
"""


def refused(write_scenario, text, *fragments, validate=True):
    path = write_scenario(text)
    with pytest.raises(ScenarioError) as info:
        s = scenario.load(path)
        if validate:
            scenario.validate(s)
    message = str(info.value)
    for fragment in fragments:
        assert fragment in message, message
    return message


def test_good_scenario_loads_and_validates(write_scenario):
    s = scenario.load(write_scenario(GOOD))
    models = scenario.validate(s)
    assert set(models) == {"clock", "probe"}
    assert s.effective_order == ["clock", "probe"]
    assert s.steps_multiple("probe") == 2 and s.n_steps == 10


def test_unknown_key_with_suggestion(write_scenario):
    refused(
        write_scenario,
        GOOD.replace("step = 0.002", "stpe = 0.002"),
        "fmus.probe.stpe",
        "unknown key 'stpe'",
        "did you mean 'step'?",
    )


def test_unknown_top_level_table(write_scenario):
    refused(write_scenario, GOOD + "\n[recrod]\nvariables = []\n", "did you mean 'record'?")


def test_wrong_type(write_scenario):
    refused(
        write_scenario,
        GOOD.replace("base_step = 0.001", 'base_step = "1ms"'),
        "simulation.base_step",
        "'1ms' is a string",
        "expected a positive number",
    )


def test_non_positive_step(write_scenario):
    refused(
        write_scenario,
        GOOD.replace("step = 0.002", "step = -0.002"),
        "fmus.probe.step",
        "-0.002",
        "must be a positive",
    )
    refused(
        write_scenario,
        GOOD.replace("base_step = 0.001", "base_step = 0.0"),
        "simulation.base_step",
        "must be a positive",
    )


def test_step_not_a_multiple_of_the_base_step(write_scenario):
    refused(
        write_scenario,
        GOOD.replace("step = 0.002", "step = 0.0025"),
        "fmus.probe.step",
        "0.0025",
        "not an integer multiple of base_step = 0.001",
    )


def test_step_multiple_within_tolerance(write_scenario):
    s = scenario.load(write_scenario(GOOD.replace("step = 0.002", "step = 0.0030000000000001")))
    assert s.steps_multiple("probe") == 3


def test_duration_not_a_multiple(write_scenario):
    refused(
        write_scenario,
        GOOD.replace("stop_time = 0.01", "stop_time = 0.0105"),
        "simulation.stop_time",
        "not an integer multiple of base_step",
    )


def test_bad_algorithm_suggests(write_scenario):
    refused(
        write_scenario,
        GOOD.replace('"gauss-seidel"', '"jacoby"'),
        "simulation.algorithm",
        "did you mean 'jacobi'?",
    )


def test_order_must_list_every_instance(write_scenario):
    text = GOOD.replace(
        'algorithm = "gauss-seidel"', 'algorithm = "gauss-seidel"\norder = ["clock", "prob"]'
    )
    refused(write_scenario, text, "simulation.order[1]", "did you mean 'probe'?", "missing: probe")


def test_unknown_variable_in_connection(write_scenario):
    refused(
        write_scenario,
        GOOD.replace('from = "clock.t"', 'from = "clock.tt"'),
        "connections[0].from",
        "has no variable 'tt'",
        "did you mean 't'?",
    )


def test_unknown_variable_in_parameters(write_scenario):
    text = GOOD.replace("step = 0.002", "step = 0.002\nparameters = { lagg = 1.0 }")
    refused(write_scenario, text, "fmus.probe.parameters.lagg", "did you mean 'lag'?")


def test_unknown_variable_in_record(write_scenario):
    refused(
        write_scenario,
        GOOD.replace('"probe.lag"', '"probe.lga"'),
        "record.variables[1]",
        "did you mean 'lag'?",
    )


def test_unknown_instance(write_scenario):
    refused(
        write_scenario,
        GOOD.replace('to = "probe.u"', 'to = "probes.u"'),
        "connections[0].to",
        "unknown instance 'probes'",
        "did you mean 'probe'?",
    )


def test_unconnected_input(write_scenario):
    text = GOOD.split("[[connections]]")[0] + '[record]\nvariables = ["clock.t"]\n'
    refused(write_scenario, text, "input probe.u is not connected", "[fmus.probe.inputs]")


def test_unconnected_input_given_a_constant_is_fine(write_scenario):
    text = GOOD.split("[[connections]]")[0] + "[fmus.probe.inputs]\nu = 0.5\n"
    scenario.validate(scenario.load(write_scenario(text)))


def test_input_connected_twice(write_scenario):
    text = GOOD + '[[connections]]\nfrom = "clock.t"\nto = "probe.u"\n'
    refused(write_scenario, text, "'probe.u' is already connected", validate=False)


def test_connection_must_go_from_output_to_input(write_scenario):
    text = GOOD.replace('from = "clock.t"', 'from = "probe.u"')
    refused(write_scenario, text, "probe.u is not an output")


def test_type_mismatch(write_scenario):
    text = GOOD.replace('from = "clock.t"', 'from = "clock.k"')
    refused(write_scenario, text, "type mismatch", "clock.k is Integer", "probe.u is Real")


def test_parameter_value_type(write_scenario):
    s = scenario.load(write_scenario(GOOD))
    s.fmus["probe"].inputs["u"] = "fast"
    s.connections.clear()
    with pytest.raises(ScenarioError, match="'fast': string given, but 'u' is of type Real"):
        scenario.validate(s)


def test_missing_fmu(write_scenario, tmp_path):
    text = GOOD.replace("{CosimTestProbe}", (tmp_path / "Nope.fmu").as_posix())
    refused(write_scenario, text, "fmus.probe.path", "FMU file not found", "Nope.fmu")


def test_corrupt_fmu(write_scenario, tmp_path):
    bad = tmp_path / "Corrupt.fmu"
    bad.write_bytes(b"this is not a zip file")
    text = GOOD.replace("{CosimTestProbe}", bad.as_posix())
    refused(write_scenario, text, "fmus.probe.path", "corrupt or not an FMU", "Corrupt.fmu")


def test_fmu_without_binary_for_this_platform(write_scenario, tmp_path, test_fmus):
    import zipfile

    src = test_fmus["CosimTestProbe"]
    dst = tmp_path / "NoBinary.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            if "linux64" not in item.filename:
                zout.writestr(item, zin.read(item.filename))
    text = GOOD.replace("{CosimTestProbe}", dst.as_posix())
    refused(write_scenario, text, "no binary for this platform")


def test_not_toml(write_scenario):
    refused(write_scenario, "[simulation\nstop_time = 1", "not valid TOML", validate=False)


@pytest.mark.rule("master-validation")
def test_several_problems_reported_together(write_scenario):
    text = GOOD.replace("step = 0.002", "step = -1.0").replace('"gauss-seidel"', '"gs"')
    message = refused(
        write_scenario, text, "fmus.probe.step", "simulation.algorithm", validate=False
    )
    assert message.count("\n") >= 2


def test_paths_are_relative_to_the_scenario(tmp_path, test_fmus):
    import shutil

    (tmp_path / "sub").mkdir()
    shutil.copy(test_fmus["CosimTestClock"], tmp_path / "Clock.fmu")
    p = tmp_path / "sub" / "s.toml"
    p.write_text(
        '[simulation]\nstop_time = 1.0\nbase_step = 0.5\n[fmus.c]\npath = "../Clock.fmu"\n'
    )
    s = scenario.load(p)
    assert s.fmus["c"].path.resolve() == (tmp_path / "Clock.fmu").resolve()
    scenario.validate(s)


# --------------------------------------------------------------------------------------
# overrides and options


def test_set_override_validated(write_scenario):
    text = GOOD.replace(
        "[fmus.probe]",
        '[fmus.lag]\npath = "{CosimTestLag}"\n[fmus.lag.inputs]\nu = 1.0\n[fmus.probe]',
    )
    s = scenario.load(write_scenario(text))
    scenario.apply_set(s, "lag.a=2.5")
    scenario.apply_set(s, "lag.u=3")  # a constant input is replaced
    scenario.validate(s)
    assert s.fmus["lag"].parameters["a"] == 2.5 and s.fmus["lag"].inputs["u"] == 3.0
    scenario.apply_set(s, "lag.aa=1")
    with pytest.raises(ScenarioError, match="did you mean 'a'"):
        scenario.validate(s)
    with pytest.raises(ScenarioError, match="unknown instance 'lg'"):
        scenario.apply_set(s, "lg.a=1")
    with pytest.raises(ScenarioError, match="expected instance.variable=value"):
        scenario.apply_set(s, "lag.a")


def test_set_cannot_touch_outputs(write_scenario):
    s = scenario.load(write_scenario(GOOD))
    scenario.apply_set(s, "probe.lag=1.0")
    with pytest.raises(ScenarioError, match="probe.lag cannot be set"):
        scenario.validate(s)


OPTIONS = (
    GOOD
    + """
[options.eps]
help = "communication step of the probe"
step = ["probe"]
[options.level]
set = ["lag.u"]
[options.variant]
variants = { jac = { simulation = { algorithm = "jacobi" } }, other = "other.toml" }
[fmus.lag]
path = "{CosimTestLag}"
[fmus.lag.inputs]
u = 0.0
"""
)


def test_step_option(write_scenario):
    s = scenario.load(write_scenario(OPTIONS))
    s = scenario.apply_option(s, "eps", 0.004)
    assert s.step_of("probe") == 0.004
    with pytest.raises(ScenarioError, match="(?s)--eps 0.0015.*not an integer multiple"):
        scenario.apply_option(s, "eps", 0.0015)


def test_set_option(write_scenario):
    s = scenario.apply_option(scenario.load(write_scenario(OPTIONS)), "level", 2.0)
    scenario.validate(s)
    assert s.fmus["lag"].inputs["u"] == 2.0


def test_variant_options(write_scenario):
    s = scenario.load(write_scenario(OPTIONS))
    assert scenario.apply_option(s, "variant", "jac").algorithm == "jacobi"
    write_scenario(
        GOOD.replace('"gauss-seidel"', '"jacobi"').replace("0.01", "0.02"), name="other.toml"
    )
    other = scenario.apply_option(s, "variant", "other")
    assert other.stop_time == 0.02
    with pytest.raises(ScenarioError, match="'jaco' is not a choice.*did you mean 'jac'"):
        scenario.apply_option(s, "variant", "jaco")


def test_undefined_option(write_scenario):
    s = scenario.load(write_scenario(OPTIONS))
    with pytest.raises(ScenarioError, match=r"does not define \[options.payload\]"):
        scenario.apply_option(s, "payload", 1.0)


def test_option_with_unknown_instance(write_scenario):
    refused(
        write_scenario,
        OPTIONS.replace('step = ["probe"]', 'step = ["prbe"]'),
        "options.eps.step[0]",
        "did you mean 'probe'?",
        validate=False,
    )


def test_times_override(write_scenario):
    s = scenario.load(write_scenario(GOOD))
    scenario.set_times(s, begin=1.0)
    assert (s.start_time, s.stop_time) == (1.0, 1.01)
    scenario.set_times(s, duration=0.005)
    assert s.stop_time == 1.005
    with pytest.raises(ScenarioError, match="--duration"):
        scenario.set_times(s, duration=-1.0)


def test_parse_value():
    assert scenario.parse_value("1e-3") == 1e-3
    assert scenario.parse_value("true") is True
    assert scenario.parse_value("7") == 7
    assert scenario.parse_value("pdc") == "pdc"
    assert scenario.parse_value('"x y"') == "x y"
