"""Step rejection with rollback (cosim/algorithm/rollback.py, ``[coupling] on_discard``).

A toy FMU (x' = -a x + b u, discretised exactly for a held input) returns fmi2Discard for any
step longer than its parameter ``h_max``; two of them in a feedback loop. With
``on_discard = "retry"`` the run finishes in halved steps and its rows equal those of a run
at that step; with the default, the run stops (diverged); an FMU that cannot get and set its
state is refused clearly.
"""

from __future__ import annotations

import textwrap
import tomllib
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim import scenario as sc

STIFF_SCRIPT = '''
"""Rollback test FMU: x' = -a x + b u; fmi2Discard for a step longer than h_max."""
import math
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class CosimTestStiff(Fmi2Slave):
    description = "first-order lag that rejects long steps"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a, self.b, self.h_max, self.x0 = 50.0, 50.0, 1.0, 0.0
        self.x, self.u = 0.0, 0.0
        for n in ("a", "b", "h_max", "x0"):
            self.register_variable(Real(n, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed, description=n))
        self.register_variable(Real("u", causality=Fmi2Causality.input, start=0.0,
                                    description="input"))
        self.register_variable(Real("x", causality=Fmi2Causality.output, description="state"))

    def exit_initialization_mode(self):
        self.x = self.x0
        return True

    def do_step(self, current_time, step_size):
        if step_size > self.h_max * (1 + 1e-12):
            return 2  # fmi2Discard: the state is unchanged
        phi = math.exp(-self.a * step_size)
        self.x = phi * self.x + (1.0 - phi) * (self.b / self.a) * self.u
        return True

    def _get_fmu_state(self):
        return {"x": self.x, "u": self.u}

    def _set_fmu_state(self, state):
        self.x, self.u = state["x"], state["u"]
'''


@pytest.fixture(scope="module")
def stiff_fmu(tmp_path_factory) -> Path:
    from cosim.build.fmubuild import FmuSpec, build_fmu, native_toolchain

    if native_toolchain() is None:
        pytest.skip("no C compiler or Python headers")
    src = tmp_path_factory.mktemp("stiff_src") / "cosimtest_stiff.py"
    src.write_text(textwrap.dedent(STIFF_SCRIPT))
    return build_fmu(
        FmuSpec("CosimTestStiff", src, binary="native"), tmp_path_factory.mktemp("stiff_fmu")
    )


def scenario(
    fmu: Path,
    base: float,
    h_max: float = 1.0,
    coupling: str = "",
    record_interval: float = 0.01,
    algorithm: str = "gauss-seidel",
) -> sc.Scenario:
    text = f'''
[simulation]
stop_time = 0.2
base_step = {base}
record_interval = {record_interval}
algorithm = "{algorithm}"
[fmus.a]
path = "{fmu.as_posix()}"
parameters = {{ h_max = {h_max}, x0 = 1.0 }}
[fmus.b]
path = "{fmu.as_posix()}"
parameters = {{ h_max = {h_max}, a = 20.0, b = -20.0 }}
[[connections]]
from = "a.x"
to = "b.u"
[[connections]]
from = "b.x"
to = "a.u"
[record]
variables = ["a.x", "b.x"]
{coupling}
'''
    s = sc.from_dict(tomllib.loads(text), fmu.parent, "stiff.toml")
    sc.validate(s)
    return s


RETRY = '[coupling]\non_discard = "retry"'


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.rule("master-rollback")
def test_rejected_steps_are_halved_and_equal_a_run_at_that_step(stiff_fmu, algorithm):
    ref = cosim.run(scenario(stiff_fmu, 0.0025, algorithm=algorithm))
    assert ref.ok
    r = cosim.run(scenario(stiff_fmu, 0.01, h_max=0.004, coupling=RETRY, algorithm=algorithm))
    assert r.ok, r.message
    assert np.array_equal(r.time, ref.time)
    assert np.array_equal(r.values, ref.values)  # bit for bit: the same steps
    stats = r.metrics()["step_rejection"]
    # every base step of 0.01 s: 0.005 rejected, then 4 sub-steps of 0.0025 s
    assert stats["rejected_steps"] == 20 and stats["substeps"] == 80
    assert stats["min_step"] == 0.0025


@pytest.mark.rule("master-rollback")
def test_back_to_the_nominal_step(stiff_fmu):
    # h_max between the nominal and its half: one sub-step pair per base step, nothing smaller
    r = cosim.run(scenario(stiff_fmu, 0.01, h_max=0.006, coupling=RETRY))
    ref = cosim.run(scenario(stiff_fmu, 0.005))
    assert r.ok and np.array_equal(r.values, ref.values)
    assert r.metrics()["step_rejection"] == {
        "rejected_steps": 20,
        "substeps": 40,
        "min_step": 0.005,
    }


def test_no_rejection_needed_changes_nothing(stiff_fmu):
    r = cosim.run(scenario(stiff_fmu, 0.01, coupling=RETRY))
    ref = cosim.run(scenario(stiff_fmu, 0.01))
    assert np.array_equal(r.values, ref.values)
    assert r.metrics()["step_rejection"]["rejected_steps"] == 0


def test_without_retry_a_discard_stops_the_run(stiff_fmu):
    r = cosim.run(scenario(stiff_fmu, 0.01, h_max=0.004))
    assert r.status == "diverged" and "Discard" in r.message


@pytest.mark.rule("master-rollback")
def test_minimum_step_reached(stiff_fmu):
    r = cosim.run(scenario(stiff_fmu, 0.01, h_max=0.004, coupling=RETRY + "\nmin_step = 0.004"))
    assert r.status == "diverged"
    assert "down to the minimum step 0.004 s" in r.message


@pytest.mark.rule("master-rollback-refused")
def test_fmus_that_cannot_get_and_set_state_are_refused(test_fmus):
    text = f'''
[simulation]
stop_time = 0.1
base_step = 0.01
[fmus.a]
path = "{test_fmus["CosimTestLag"].as_posix()}"
[fmus.a.inputs]
u = 1.0
[coupling]
on_discard = "retry"
'''
    s = sc.from_dict(tomllib.loads(text), Path("."), "lag.toml")
    sc.validate(s)
    md = s._models["a"]
    if getattr(md.coSimulation, "canGetAndSetFMUstate", False):
        pytest.skip("pythonfmu's FmuBuilder declared canGetAndSetFMUstate")
    with pytest.raises(sc.ScenarioError, match="cannot get and set their state"):
        cosim.run(s)
