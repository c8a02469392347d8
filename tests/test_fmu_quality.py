"""FMU quality, for every FMU of the catalogue (fmus.CATALOGUE) that is built:

* fmpy's validation (schema + the model-structure rules it checks) reports zero problems;
* every variable has a description; every Real variable has a unit declared in
  ``<UnitDefinitions>`` (FMI 2.0 has no unit on Integer and Boolean variables);
* ``<ModelStructure>`` lists every output with explicit ``dependencies`` naming only inputs,
  the ones of the catalogue; and they are the true ones: perturbing an input without a step
  changes only outputs that declare it, and every Real output changes with each input it
  declares (checked through FMI, at a plausible operating point, before and after a step);
* outputs read after a step are those of the new state (not cached on the inputs only);
* ``cosim inspect`` shows the units, descriptions and dependencies.
"""

from __future__ import annotations

import json
import math

import pytest

import fmus as catalogue
from tests.conftest_fmus import FmuRun

#: operating point of the inputs (SI): the workspace centre, small forces
OPERATING_POINT = {
    "Gamma1": 0.8,
    "Gamma2": -0.8,
    "q1": 0.0725,
    "q2": 0.1465,
    "dq1": 0.01,
    "dq2": -0.01,
    "q1_ref": 0.072,
    "q2_ref": 0.147,
    "dq1_ref": 0.0,
    "dq2_ref": 0.0,
    "ddq1_ref": 0.0,
    "ddq2_ref": 0.0,
    "Gamma1_prev": 0.5,
    "Gamma2_prev": -0.5,
}
PERTURBATIONS = (1e-4, -3e-4, 2e-3)
NAMES = [e.model_name for e in catalogue.CATALOGUE if e.available()]


def _model(project_fmus, name):  # noqa: F811
    from fmpy import read_model_description

    return read_model_description(str(project_fmus[name]))


def test_catalogue_is_built(project_fmus):  # noqa: F811
    available = [e.model_name for e in catalogue.CATALOGUE if e.available()]
    assert sorted(project_fmus) == sorted(available) and available


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.rule("fmus-valid")
def test_fmpy_validation_reports_no_problem(project_fmus, name):  # noqa: F811
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(project_fmus[name])) == []


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.rule("fmus-units")
def test_descriptions_and_units(project_fmus, name):  # noqa: F811
    md = _model(project_fmus, name)
    if True:
        assert md.description, f"{name}: no model description"
        defined = {u.name for u in md.unitDefinitions}
        for v in md.modelVariables:
            assert v.description and v.description.strip(), f"{name}.{v.name}: no description"
            if v.type == "Real":
                assert v.unit, f"{name}.{v.name}: Real without a unit"
                assert v.unit in defined, f"{name}.{v.name}: unit {v.unit!r} not in UnitDefinitions"


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.rule("fmus-output-dependencies")
def test_model_structure_lists_every_output_with_explicit_dependencies(project_fmus, name):  # noqa: F811
    md = _model(project_fmus, name)
    if True:
        outputs = [v for v in md.modelVariables if v.causality == "output"]
        listed = {u.variable.name: u for u in md.outputs}
        assert set(listed) == {v.name for v in outputs}, name
        declared = catalogue.entry(name).output_dependencies
        for out_name, u in listed.items():
            assert u.dependencies is not None, f"{name}.{out_name}: dependencies not declared"
            deps = {d.name for d in u.dependencies}
            assert all(d.causality == "input" for d in u.dependencies), (name, out_name)
            assert deps == set(declared.get(out_name, ())), (name, out_name, deps)


def _io(md):
    inputs = [v.name for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
    outputs = [
        v.name
        for v in md.modelVariables
        if v.causality == "output" and v.type in ("Real", "Integer")
    ]
    return inputs, outputs


def _same(a, b) -> bool:
    return a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))


def _dependencies_seen(fmu, md, step_first: bool) -> dict[str, set[str]]:
    """output -> the inputs whose perturbation (no step in between) changes it."""
    inputs, outputs = _io(md)
    seen = {o: set() for o in outputs}
    with FmuRun(fmu, instance_name="quality") as r:
        point = {n: OPERATING_POINT.get(n, 0.0) for n in inputs}
        assert r.initialize() == 0
        r.set(**point)
        if step_first:
            assert r.step(1e-3) <= 1, r.messages()
        if inputs:  # a perturbation and back: outputs recomputed (see the next test)
            r.set(**{inputs[0]: point[inputs[0]] + 1e-3})
            r.get(*outputs)
            r.set(**{inputs[0]: point[inputs[0]]})
        base = r.get(*outputs)
        for name in inputs:
            # and 0: an input not connected yet (a controller's position input then leaves the
            # rails and the outputs are the safe ones, which must be declared as well)
            for value in [point[name] + dx for dx in PERTURBATIONS] + [0.0]:
                r.set(**{name: value})
                for o, a, b in zip(outputs, base, r.get(*outputs)):
                    if not _same(a, b):
                        seen[o].add(name)
            r.set(**{name: point[name]})
        assert not r.messages("error"), r.messages("error")
    return seen


@pytest.mark.parametrize("step_first", [False, True], ids=["initial", "after-a-step"])
@pytest.mark.parametrize("name", NAMES)
@pytest.mark.rule("fmus-output-dependencies")
def test_declared_dependencies_are_the_true_ones(project_fmus, name, step_first):  # noqa: F811
    md = _model(project_fmus, name)
    declared = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    real = {v.name for v in md.modelVariables if v.type == "Real"}
    seen = _dependencies_seen(project_fmus[name], md, step_first)
    # an undeclared dependency is always wrong (an importer may then read the output before
    # setting the input); a declared one that no perturbation shows is wrong for Real outputs
    # (Integer flags are thresholds: small perturbations need not cross them)
    wrong = {
        o: {
            "declared": sorted(declared[o]),
            "seen": sorted(deps),
            "undeclared": sorted(deps - declared[o]),
            "spurious": sorted(declared[o] - deps) if o in real else [],
        }
        for o, deps in seen.items()
        if deps - declared[o] or (o in real and declared[o] - deps)
    }
    assert not wrong, (
        f"{name}: ModelStructure dependencies differ from the FMU's behaviour:\n"
        + json.dumps(wrong, indent=1)
    )


@pytest.mark.parametrize("name", NAMES)
def test_outputs_are_current_after_a_step(project_fmus, name):  # noqa: F811
    """After fmi2DoStep, with the inputs unchanged, the outputs read are those of the new
    state: the same as after the inputs are touched and restored (an output cached on the
    inputs only would be one step stale)."""
    md = _model(project_fmus, name)
    inputs, outputs = _io(md)
    with FmuRun(project_fmus[name], instance_name="current") as r:
        point = {n: OPERATING_POINT.get(n, 0.0) for n in inputs}
        assert r.initialize() == 0
        r.set(**point)
        stale = {}
        for _ in range(3):
            assert r.step(1e-3) <= 1, r.messages()
            after_step = r.get(*outputs)
            for n in inputs:
                r.set(**{n: point[n] + 1e-3})
                r.get(*outputs)
                r.set(**{n: point[n]})
            recomputed = r.get(*outputs)
            stale.update(
                {o: (a, b) for o, a, b in zip(outputs, after_step, recomputed) if not _same(a, b)}
            )
    assert not stale, f"{name}: outputs read after a step are stale (read, recomputed): {stale}"


@pytest.mark.parametrize("name", NAMES)
def test_cosim_inspect_shows_units_descriptions_and_dependencies(project_fmus, name, capsys):  # noqa: F811
    from cosim.app import cli

    md = _model(project_fmus, name)
    if True:
        assert cli.main(["inspect", str(project_fmus[name]), "--json"]) == 0
        info = json.loads(capsys.readouterr().out)
        shown = {v["name"]: v for v in info["variables"]}
        for v in md.modelVariables:
            assert shown[v.name]["description"] == v.description
            assert shown[v.name]["unit"] == (v.unit or None)
        deps = {o["output"]: o["depends_on"] for o in info["outputDependencies"]}
        assert deps == {u.variable.name: [d.name for d in u.dependencies] for u in md.outputs}
        assert cli.main(["inspect", str(project_fmus[name])]) == 0
        text = capsys.readouterr().out
        assert "Output dependencies (ModelStructure)" in text
        for v in md.modelVariables:
            if v.type == "Real" and v.causality in ("input", "output"):
                line = next(
                    line for line in text.splitlines() if line.strip().startswith(v.name + " ")
                )
                assert f" {v.unit} " in line and v.description[:20] in line, line
