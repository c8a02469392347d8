"""Rules of docs/master.md that no other test stated, stated here without an FMU.

* what the master calls when it closes an instance after each kind of fault (the "Faults"
  table: fmi2Discard, fmi2Error, fmi2Fatal);
* a post-processing hook cannot overwrite the metrics only the master writes;
* the variant presets of one run: the file variants first, then the table ones, in whatever
  order they are given;
* step rejection (``on_discard = "retry"``) refused where a rollback cannot work.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from cosim import scenario
from cosim.algorithm.rollback import check_rollback
from cosim.fmi.instance import Instance
from cosim.fmi.status import FMI2_DISCARD, FMI2_ERROR, FMI2_FATAL
from cosim.observer.postprocess import call_hook
from cosim.scenario import ScenarioError
from cosim.scenario.prepare import _apply_variants


class _Fmu:
    """What :meth:`Instance.close` reaches of fmpy's FMU2Slave: ``freeInstance``."""

    def __init__(self, calls: list[str]):
        self.calls = calls

    def freeInstance(self):
        self.calls.append("fmi2FreeInstance")


def _closed_after(fmi_status: int | None) -> list[str]:
    """The FMI calls :meth:`Instance.close` makes on an initialized instance whose last call
    failed with ``fmi_status`` (None: none failed)."""
    calls: list[str] = []
    inst = Instance.__new__(Instance)
    inst.fmu = _Fmu(calls)
    inst.component = object()
    inst.state = "initialized"
    inst.note = lambda text, status=0: calls.append(f"note: {text}")

    def raw(name):
        def call(component):
            calls.append(name)
            return 0

        return call

    inst.raw = raw
    if fmi_status is not None:
        inst.mark_failed(fmi_status)
    inst.close()
    inst.close()  # a second close calls nothing: the instance is freed
    return calls


@pytest.mark.rule("master-fault-discard")
def test_after_a_discarded_step_the_instance_is_terminated_and_freed():
    assert _closed_after(FMI2_DISCARD) == ["fmi2Terminate", "fmi2FreeInstance"]
    assert _closed_after(None) == ["fmi2Terminate", "fmi2FreeInstance"]


@pytest.mark.rule("master-fault-error")
def test_after_an_error_the_instance_is_freed_without_terminate():
    assert _closed_after(FMI2_ERROR) == ["fmi2FreeInstance"]


@pytest.mark.rule("master-fault-fatal")
def test_after_a_fatal_the_instance_gets_no_call_at_all():
    assert _closed_after(FMI2_FATAL) == []
    # another instance of the same FMU returned fmi2Fatal: this one gets no call either
    calls: list[str] = []
    inst = Instance.__new__(Instance)
    inst.fmu, inst.component, inst.state = _Fmu(calls), object(), "initialized"
    inst.mark_unusable()
    inst.close()
    assert calls == []


@pytest.mark.rule("master-hook-metrics")
def test_a_hook_cannot_overwrite_the_masters_metrics():
    def hook(result, output_dir):
        return {"status": "ok", "stop_time": 9.0, "wall_time_s": 0.0, "steps": 1, "iae": 3.0}

    assert call_hook(hook, None, None) == {"iae": 3.0}
    assert call_hook(lambda result, output_dir: None, None, None) == {}


VARIANTS = """
[simulation]
stop_time = 0.01
base_step = {step}
[fmus.x]
path = "x.fmu"
[options.controller]
variants = {{ other = "other.toml" }}
[options.mode]
variants = {{ jac = {{ simulation = {{ algorithm = "jacobi" }} }} }}
"""


@pytest.mark.rule("master-variant-order")
@pytest.mark.parametrize(
    "controller, generic",
    [
        ("other", [("mode", "jac")]),
        (None, [("mode", "jac"), ("controller", "other")]),  # -o mode=jac -o controller=other
    ],
)
def test_file_variants_first_then_table_variants_whatever_the_order(tmp_path, controller, generic):
    (tmp_path / "main.toml").write_text(VARIANTS.format(step=1e-3))
    (tmp_path / "other.toml").write_text(VARIANTS.format(step=2e-3))
    s = _apply_variants(scenario.load(tmp_path / "main.toml"), controller, None, generic)
    # the file replaced the scenario (its base step), the table then edited it (Jacobi)
    assert (s.base_step, s.algorithm) == (2e-3, "jacobi")


def _retry_scenario(can_save=(True, True), multiples=(1, 1), iterate=False):
    """What :func:`cosim.algorithm.rollback.check_rollback` reads of a scenario: instances a
    and b, whether each FMU can save its state, their steps in base steps, the coupling."""
    names = ("a", "b")
    return SimpleNamespace(
        coupling=SimpleNamespace(on_discard="retry", iterate=iterate),
        fmus={n: SimpleNamespace(path=Path(f"{n}.fmu")) for n in names},
        _models={
            n: SimpleNamespace(coSimulation=SimpleNamespace(canGetAndSetFMUstate=c))
            for n, c in zip(names, can_save)
        },
        steps_multiple=dict(zip(names, multiples)).__getitem__,
    )


@pytest.mark.rule("master-rollback-refused")
@pytest.mark.parametrize(
    "edits, words",
    [
        (
            {"can_save": (True, False)},
            "cannot get and set their state (canGetAndSetFMUstate): b (b.fmu)",
        ),
        ({"multiples": (1, 2)}, "needs every instance to step at the base step; these do not: b"),
        ({"iterate": True}, 'cannot be combined with algebraic_loops = "iterate"'),
    ],
)
def test_retry_is_refused_where_a_rollback_cannot_work(edits, words):
    check_rollback(_retry_scenario())  # every FMU saves its state, one rate, no iteration
    with pytest.raises(ScenarioError) as err:
        check_rollback(_retry_scenario(**edits))
    assert words in str(err.value)
