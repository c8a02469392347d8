"""The refusal of waveform iteration lists every instance at fault, comma-separated (found
lacking by mutation testing, docs/mutation.md)."""

from __future__ import annotations

import pytest

from cosim.algorithm.waveform import check_waveform
from cosim.scenario import ScenarioError
from tests.test_waveform_mutants import waveform_scenario


def test_every_instance_at_fault_is_named():
    with pytest.raises(ScenarioError) as e:
        check_waveform(waveform_scenario(can_save=(False, False)))
    assert str(e.value).endswith("(canGetAndSetFMUstate): a (a.fmu), b (b.fmu)")
    with pytest.raises(ScenarioError) as e:
        check_waveform(waveform_scenario(multiples=(2, 3)))
    assert str(e.value).endswith("step at the base step; these do not: a, b")
