"""Parameter sets without FMUs: reading SSV files, the ``[INSTANCE=]FILE`` argument, the scenario
keys, the precedence and the refusals of the merge (over stand-in model variables), and the
sweep's design cache (cosim.scenario.parametersets, cosim.sweep.designs)."""

from __future__ import annotations

import os
from pathlib import Path
from types import SimpleNamespace

import pytest

from cosim import scenario
from cosim.scenario import ScenarioError, parametersets as psets
from cosim.scenario.validate import _checked_value, _is_settable
from cosim.sweep import designs


@pytest.fixture(autouse=True)
def _only_this_modules_providers(monkeypatch):
    """Each test starts with no design provider registered: the registry is the process's,
    and an in-process ``cosim sweep`` of an earlier test registers the robot's."""
    from cosim.sweep import designs as _designs

    monkeypatch.setattr(_designs, "_REGISTERED", {})
    _designs.clear()
    yield
    _designs.clear()


SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"


def write_ssv(path: Path, params: dict, name: str = "set") -> Path:
    """An SSV file of ``{name: (element, text)}``."""
    rows = "".join(
        f'<ssv:Parameter name="{n}"><ssv:{kind} value="{text}"/></ssv:Parameter>'
        for n, (kind, text) in params.items()
    )
    path.write_text(
        f'<?xml version="1.0" encoding="UTF-8"?><ssv:ParameterSet xmlns:ssv="{SSV_NS}" '
        f'version="1.0" name="{name}"><ssv:Parameters>{rows}</ssv:Parameters>'
        f"</ssv:ParameterSet>"
    )
    return path


# -- reading ---------------------------------------------------------------------------------


def test_reads_typed_values_in_file_order(tmp_path):
    f = write_ssv(
        tmp_path / "d.ssv",
        {"K[1,1,1]": ("Real", "-2.5e3"), "n": ("Integer", "3"), "on": ("Boolean", "true")},
        name="pdc",
    )
    ps = psets.read_parameter_set(f, "--parameters")
    assert ps.values == {"K[1,1,1]": -2500.0, "n": 3, "on": True}
    assert list(ps.values) == ["K[1,1,1]", "n", "on"]
    assert ps.types == {"K[1,1,1]": "Real", "n": "Integer", "on": "Boolean"}
    assert ps.name == "pdc" and ps.instance is None


@pytest.mark.parametrize(
    "text, pattern",
    [
        ("<a/>", r"root element is <a>; allowed: an SSP 1.0 parameter set"),
        ("<ssv:ParameterSet", r"not an SSP parameter file \(XML"),
        (
            f'<ssv:ParameterSet xmlns:ssv="{SSV_NS}"><ssv:Parameters/></ssv:ParameterSet>',
            r"no ssv:Parameter in it",
        ),
        (
            f'<ssv:ParameterSet xmlns:ssv="{SSV_NS}"><ssv:Parameters>'
            f'<ssv:Parameter name="a"><ssv:Real value="1"/></ssv:Parameter>'
            f'<ssv:Parameter name="a"><ssv:Real value="2"/></ssv:Parameter>'
            f"</ssv:Parameters></ssv:ParameterSet>",
            r"parameter a given twice",
        ),
        (
            f'<ssv:ParameterSet xmlns:ssv="{SSV_NS}"><ssv:Parameters>'
            f'<ssv:Parameter name="a"><ssv:Real value="1_0"/></ssv:Parameter>'
            f"</ssv:Parameters></ssv:ParameterSet>",
            r"parameter a: '1_0' is not a number",
        ),
    ],
)
def test_bad_files_are_refused_naming_the_file(tmp_path, text, pattern):
    f = tmp_path / "bad.ssv"
    f.write_text(text)
    with pytest.raises(ScenarioError, match=pattern) as e:
        psets.read_parameter_set(f, "--parameters")
    assert "--parameters" in str(e.value) and "bad.ssv" in str(e.value)


def test_a_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "d.ssv"
    os.mkfifo(fifo)
    with pytest.raises(ScenarioError, match=r"is a FIFO; allowed: a regular file"):
        psets.read_parameter_set(fifo, "--parameters")


def test_a_file_over_the_size_limit_is_refused(tmp_path, monkeypatch):
    f = write_ssv(tmp_path / "d.ssv", {"a": ("Real", "1")})
    monkeypatch.setattr(psets, "MAX_SSV_BYTES", 100)
    with pytest.raises(ScenarioError, match=r"allowed: a parameter file of at most 100 bytes"):
        psets.read_parameter_set(f, "--parameters")


@pytest.mark.parametrize(
    "text, instance, name",
    [
        ("d.ssv", None, "d.ssv"),
        ("controller=d.ssv", "controller", "d.ssv"),
        ("./a=b.ssv", None, "a=b.ssv"),
        ("dir/x.ssv", None, "x.ssv"),
    ],
)
def test_the_instance_argument(text, instance, name):
    inst, path = psets.parse_parameters_argument(text)
    assert inst == instance and path.name == name


def test_an_empty_file_name_is_refused():
    with pytest.raises(ScenarioError, match=r"--parameters 'controller=': no file"):
        psets.parse_parameters_argument("controller=")


# -- the scenario keys -----------------------------------------------------------------------


def _scenario_dict(**fmu) -> dict:
    return {
        "simulation": {"stop_time": 1.0, "base_step": 0.1},
        "fmus": {"a": {"path": "A.fmu", **fmu}},
    }


def test_scenario_key_a_path_or_a_list_relative_to_the_scenario(tmp_path):
    write_ssv(tmp_path / "one.ssv", {"x": ("Real", "1")})
    write_ssv(tmp_path / "two.ssv", {"y": ("Real", "2")})
    s = scenario.from_dict(_scenario_dict(parameters="one.ssv"), base_dir=tmp_path)
    assert [(p.path, p.instance, p.level) for p in s.parameter_sets] == [
        (tmp_path / "one.ssv", "a", psets.SCENARIO_LEVEL)
    ]
    assert s.fmus["a"].parameters == {}
    s = scenario.from_dict(
        _scenario_dict(parameters={"z": 3.0}, parameter_sets=["one.ssv", "two.ssv"]),
        base_dir=tmp_path,
    )
    assert [p.path.name for p in s.parameter_sets] == ["one.ssv", "two.ssv"]
    assert s.fmus["a"].parameters == {"z": 3.0}


@pytest.mark.parametrize(
    "fmu, pattern",
    [
        ({"parameters": "missing.ssv"}, r"fmus\.a\.parameters .*missing\.ssv: No such file"),
        ({"parameters": []}, r"fmus\.a\.parameters: an empty list"),
        ({"parameters": [1]}, r"fmus\.a\.parameters\[0\]: 1: expected the path of a parameter"),
        ({"parameter_sets": 2}, r"fmus\.a\.parameter_sets: 2 is a integer; expected a parameter"),
        ({"parameters": 2}, r"fmus\.a\.parameters: 2 is a integer; expected a table of values"),
    ],
)
def test_scenario_key_refusals(tmp_path, fmu, pattern):
    with pytest.raises(ScenarioError, match=pattern):
        scenario.from_dict(_scenario_dict(**fmu), base_dir=tmp_path)


# -- the merge over stand-in variables --------------------------------------------------------


def var(name, type="Real", causality="parameter", start="0.0", min=None, max=None):
    return SimpleNamespace(
        name=name,
        type=type,
        causality=causality,
        variability="fixed",
        start=start,
        initial=None,
        min=min,
        max=max,
        unit=None,
        declaredType=None,
    )


VARIABLES = {
    "plant": {"m": var("m", min="0"), "k": var("k"), "y": var("y", causality="output", start=None)},
    "ctrl": {"K[1,1]": var("K[1,1]"), "k": var("k"), "n": var("n", type="Integer", start="1")},
}


def _scenario(tmp_path, **plant) -> scenario.Scenario:
    data = {
        "simulation": {"stop_time": 1.0, "base_step": 0.1},
        "fmus": {"plant": {"path": "P.fmu", **plant}, "ctrl": {"path": "C.fmu"}},
    }
    return scenario.from_dict(data, base_dir=tmp_path)


def _set(tmp_path, name, params, instance=None, level=psets.COMMAND_LINE_LEVEL):
    f = write_ssv(tmp_path / name, {k: ("Real", repr(v)) for k, v in params.items()})
    return psets.read_parameter_set(f, "--parameters", instance, level)


def _apply(s):
    psets.apply_sets(s, VARIABLES, _checked_value, _is_settable)


def test_the_instance_is_the_one_declaring_every_name(tmp_path):
    s = _scenario(tmp_path)
    s.parameter_sets.append(_set(tmp_path, "d.ssv", {"K[1,1]": 2.0, "k": 1.0}))
    _apply(s)
    assert s.parameter_sets[0].instance == "ctrl"
    assert s.fmus["ctrl"].parameters == {"K[1,1]": 2.0, "k": 1.0}


@pytest.mark.parametrize(
    "params, instance, pattern",
    [
        ({"k": 1.0}, None, r"the instances 'plant', 'ctrl' all declare every parameter"),
        ({"m": 1.0, "K[1,1]": 1.0}, None, r"no instance declares every parameter of the set"),
        ({"zz": 1.0}, None, r"no instance declares any parameter of the set \(zz\)"),
        ({"mm": 1.0}, "plant", r"plant\.mm: 'plant' \(P\.fmu\) has no variable 'mm'; did you"),
        ({"m": -1.0}, "plant", r"plant\.m = -1\.0: out of the range the FMU declares .* >= 0"),
        ({"y": 1.0}, "plant", r"plant\.y = 1\.0: 'y' cannot be given by a parameter set"),
        ({"n": 1.5}, "ctrl", r"ctrl\.n = 1\.5: float given, but 'n' is of type Integer"),
    ],
)
def test_refusals_name_the_file_the_parameter_and_what_is_allowed(
    tmp_path, params, instance, pattern
):
    s = _scenario(tmp_path)
    s.parameter_sets.append(_set(tmp_path, "d.ssv", params, instance))
    with pytest.raises(ScenarioError, match=pattern) as e:
        _apply(s)
    assert "--parameters" in str(e.value) and "d.ssv" in str(e.value)


def test_precedence_scenario_set_table_command_line_set_then_edits(tmp_path):
    s = _scenario(tmp_path, parameters={"m": 1.0})
    s.parameter_sets += [
        _set(tmp_path, "file.ssv", {"m": 2.0, "k": 2.0}, "plant", psets.SCENARIO_LEVEL),
        _set(tmp_path, "cli.ssv", {"k": 3.0}, "plant"),
    ]
    _apply(s)
    # the table beats its own file's set; the command line's set beats the file's
    assert s.fmus["plant"].parameters == {"m": 1.0, "k": 3.0}
    file_set, cli_set = s.parameter_sets
    assert file_set.replaced == {
        "m": "fmus.plant.parameters (1.0)",
        "k": f"--parameters {tmp_path / 'cli.ssv'} (3.0)",
    }
    # a command-line set over the table; an edit (--set) over every set
    s = _scenario(tmp_path, parameters={"m": 1.0})
    scenario.set_value(s, "plant", "k", 9.0)
    s.parameter_sets.append(_set(tmp_path, "cli.ssv", {"m": 4.0, "k": 5.0}, "plant"))
    _apply(s)
    assert s.fmus["plant"].parameters == {"m": 4.0, "k": 9.0}
    assert s.parameter_sets[0].replaces == {"m": 1.0}
    assert s.parameter_sets[0].replaced == {"k": "the command line (9.0)"}


def test_sets_of_one_level_that_disagree_are_refused(tmp_path):
    s = _scenario(tmp_path)
    s.parameter_sets += [
        _set(tmp_path, "a.ssv", {"m": 1.0}, "plant"),
        _set(tmp_path, "b.ssv", {"m": 2.0}, "plant"),
    ]
    with pytest.raises(
        ScenarioError, match=r"a\.ssv and .*b\.ssv: both give plant\.m \(1\.0, 2\.0\)"
    ):
        _apply(s)
    s = _scenario(tmp_path)
    s.parameter_sets += [
        _set(tmp_path, "a.ssv", {"m": 1.0}, "plant"),
        _set(tmp_path, "b.ssv", {"m": 1.0}, "plant"),
    ]
    _apply(s)  # the same value twice: no contradiction
    assert s.fmus["plant"].parameters == {"m": 1.0}


def test_applying_twice_gives_the_same_parameters(tmp_path):
    s = _scenario(tmp_path, parameters={"m": 1.0})
    s.parameter_sets.append(_set(tmp_path, "cli.ssv", {"m": 4.0}, "plant"))
    _apply(s)
    first = dict(s.fmus["plant"].parameters)
    _apply(s.copy())
    _apply(s)
    assert s.fmus["plant"].parameters == first == {"m": 4.0}


def test_describe_lists_values_that_differ_from_the_start_values(tmp_path):
    s = _scenario(tmp_path)
    s.parameter_sets.append(_set(tmp_path, "d.ssv", {"K[1,1]": 0.0, "k": 2.0}, "ctrl"))
    _apply(s)
    (d,) = psets.describe_sets(s)
    assert d["instance"] == "ctrl" and d["values"] == 2
    assert d["changed"] == {"k": ["0.0", 2.0]}


# -- the sweep's design cache ----------------------------------------------------------------


def test_a_design_is_computed_once_per_specification_failures_too():
    fn = "tests.design_fakes:gamma_for_omega"
    designs.clear()
    for _ in range(3):
        assert designs.design(fn, {"omega": 65.0}) == ("omega=65", {"Gamma_max": 65.0 / 200})
    assert designs.design(fn, {"omega": 45.0})[1] == {"Gamma_max": 45.0 / 200}
    for _ in range(2):
        with pytest.raises(RuntimeError, match=r"ValueError: no design satisfies the LMIs"):
            designs.design(fn, {"omega": 40.0})
    assert designs.COMPUTED[fn] == 3


def test_designed_instances_are_those_a_key_names_an_input_of():
    p = designs.DesignProvider("fake", "Model", ("omega",), "tests.design_fakes:gamma_for_omega")
    designs.register(p)
    try:
        found = designs.designed_instances(
            [("set", "controller", "omega"), ("set", "plant", "delta_m"), ("option", "eps")]
        )
        assert list(found) == ["controller"]
        assert found["controller"][0]["function"] == p.function
        assert designs.designed_instances([("set", "controller", "Gamma_max")]) == {}
    finally:
        designs.unregister("fake")


# -- the robot's provider ----------------------------------------------------------------------


def test_the_robot_provider_gives_no_values_for_an_embedded_design():
    from cosim.app import robot

    assert robot.pdc_design({"omega": 50.0}) == ("embedded omega=50 min_gain", {})
    assert robot.pdc_design({"omega": 100.0, "design": 2})[1] == {}  # stored as infeasible
    assert robot.pdc_design({"omega": 60.0, "u_max": 40.0})[1] == {}  # the default budget


def test_the_robot_provider_designs_other_specifications(monkeypatch):
    from biglide import pdc_design as pd
    from cosim.app import robot

    asked = []

    def design_parameters(spec, plant):
        asked.append((spec, plant))
        return {"omega": spec.omega, "gains_source": 1}

    monkeypatch.setattr(pd, "design_parameters", design_parameters, raising=False)
    label, values = robot.pdc_design({"omega": 65.0, "design": 1, "decay_ratio": 0.4})
    assert values == {"omega": 65.0, "gains_source": 1}
    ((spec, plant),) = asked
    assert (spec.omega, spec.objective, spec.decay_ratio, plant) == (65.0, "feasibility", 0.4, None)
    assert label == "omega=65 feasibility decay_ratio=0.4"


def test_a_computed_design_is_for_the_runs_controller_model(monkeypatch):
    from biglide import pdc_design as pd
    from cosim.app import robot

    asked = []

    def design_parameters(spec, plant):
        asked.append((spec, plant))
        return {"gains_source": 1}

    monkeypatch.setattr(pd, "design_parameters", design_parameters, raising=False)
    label, _ = robot.pdc_design({"omega": 65.0, "a": 0.0735, "m": 0.05})
    ((spec, plant),) = asked
    assert spec.omega == 65.0 and plant == {"a": 0.0735, "m": 0.05}
    assert label == "omega=65 min_gain plant a=0.0735,m=0.05"
    # an embedded design stays the nominal plant's, whatever the run's controller model
    assert robot.pdc_design({"omega": 50.0, "m": 0.85})[1] == {}
    assert len(asked) == 1


def test_the_plant_parameters_do_not_make_an_instance_designed():
    from cosim.sweep import designs

    provider = designs.DesignProvider(
        name="t", model="M", inputs=("omega",), function="x:y", plant=("a",)
    )
    designs.register(provider)
    try:
        assert designs.designed_instances([("set", "controller", "a")]) == {}
        (entry,) = designs.designed_instances([("set", "controller", "omega")])["controller"]
        assert entry["plant"] == ["a"]
    finally:
        designs.unregister("t")
