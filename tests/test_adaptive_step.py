"""The adaptive macro step (cosim/algorithm/adaptive.py, ``[coupling] step_control``).

Two first-order lags of the rollback test's toy FMU (x' = -a x + b u, exact for a held input)
in a feedback loop are the linear ODE x' = A x; the only error of the co-simulation is the
coupling's (zero-order hold), and the exact solution is expm(A t) x0. Step doubling controls
the local error of each step; the tests check the global error against what that guarantees,
that a tighter tolerance gives smaller errors and more steps, that the kept result is the
two half steps', the refusals, and the paper's scenario at a loose tolerance.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

import cosim
from cosim import scenario as sc
from cosim.observer import stream
from tests.test_rollback import stiff_fmu  # noqa: F401 - fixture

REPO = Path(__file__).resolve().parents[1]

#: a: x_a' = -5 x_a + 5 x_b, b: x_b' = -2 x_b - 2 x_a (a damped oscillation), x0 = (1, 0)
A = np.array([[-5.0, 5.0], [-2.0, -2.0]])


def exact(times) -> np.ndarray:
    return np.array([expm(A * t) @ np.array([1.0, 0.0]) for t in times])


def scenario(
    fmu: Path,
    coupling: str = "",
    base: float = 0.01,
    record_interval: float = 0.1,
    stop: float = 2.0,
    params=("a = 5.0, b = 5.0, x0 = 1.0", "a = 2.0, b = -2.0"),
    step_b: str = "",
    algorithm: str = "gauss-seidel",
) -> sc.Scenario:
    text = f'''
[simulation]
stop_time = {stop}
base_step = {base}
record_interval = {record_interval}
algorithm = "{algorithm}"
[fmus.a]
path = "{fmu.as_posix()}"
parameters = {{ {params[0]} }}
[fmus.b]
path = "{fmu.as_posix()}"
parameters = {{ {params[1]} }}
{step_b}
[[connections]]
from = "a.x"
to = "b.u"
[[connections]]
from = "b.x"
to = "a.u"
[record]
variables = ["a.x", "b.x"]
[coupling]
{coupling}
'''
    s = sc.from_dict(tomllib.loads(text), fmu.parent, "adaptive.toml")
    sc.validate(s)
    return s


def adaptive(tol: float, extra: str = "") -> str:
    return f'step_control = "adaptive"\nrtol = {tol}\natol = {tol}\nmax_step = 0.1\n{extra}'


def global_error(r) -> float:
    return float(np.abs(r.values - exact(r.time)).max())


def test_global_error_within_the_sum_of_the_local_tolerances(stiff_fmu):  # noqa: F811
    tol = 1e-4
    r = cosim.run(scenario(stiff_fmu, adaptive(tol)))
    assert r.ok, r.message
    m = r.metrics()["adaptive_step"]
    # each accepted step's estimate is within atol + rtol*|y| <= 2 tol (|y| <= 1); the system
    # is contractive, so the global error is at most the sum of the local ones
    err = global_error(r)
    assert err <= m["accepted_steps"] * 2 * tol
    assert err < 0.01  # and well below the coupling's own scale (|y| ~ 1)
    # the step followed the error: not one fixed value, never above max_step
    assert m["min_step"] < 0.5 * m["max_step"] and m["max_step"] <= 0.1 * (1 + 1e-12)
    assert m["mean_step"] == pytest.approx(2.0 / m["accepted_steps"])


@pytest.mark.rule("master-adaptive-rows")
def test_rows_stay_on_the_record_grid_and_the_stop_time_is_exact(stiff_fmu):  # noqa: F811
    r = cosim.run(scenario(stiff_fmu, adaptive(1e-4)))
    ref = cosim.run(scenario(stiff_fmu))
    assert np.array_equal(r.time, ref.time)
    assert r.time[-1] == 2.0 and r.stop_time == 2.0


def test_a_tighter_tolerance_gives_a_smaller_error_and_more_steps(stiff_fmu):  # noqa: F811
    loose = cosim.run(scenario(stiff_fmu, adaptive(1e-4)))
    tight = cosim.run(scenario(stiff_fmu, adaptive(1e-5)))
    assert loose.ok and tight.ok
    # first-order coupling, local error control: the global error goes like sqrt(tol)
    assert global_error(tight) < global_error(loose) / 2
    n_loose = loose.metrics()["adaptive_step"]["accepted_steps"]
    n_tight = tight.metrics()["adaptive_step"]["accepted_steps"]
    assert n_tight > 2 * n_loose


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.rule("master-adaptive-rows")
def test_the_kept_result_is_the_two_half_steps(stiff_fmu, algorithm):  # noqa: F811
    # a tolerance every step meets at max_step = base step: each step of 0.01 s is two of 0.005
    loose = 'step_control = "adaptive"\nrtol = 0.5\natol = 1.0'
    r = cosim.run(scenario(stiff_fmu, loose, record_interval=0.01, algorithm=algorithm))
    ref = cosim.run(scenario(stiff_fmu, base=0.005, record_interval=0.01, algorithm=algorithm))
    full = cosim.run(scenario(stiff_fmu, record_interval=0.01, algorithm=algorithm))
    assert r.ok and r.metrics()["adaptive_step"]["rejected_steps"] == 0
    assert np.array_equal(r.time, ref.time)
    np.testing.assert_allclose(r.values, ref.values, rtol=1e-12, atol=1e-15)
    assert not np.allclose(r.values, full.values, rtol=1e-6)


def test_fixed_step_control_changes_nothing(stiff_fmu):  # noqa: F811
    ref = cosim.run(scenario(stiff_fmu))
    r = cosim.run(scenario(stiff_fmu, 'step_control = "fixed"\nrtol = 1e-9\nmax_step = 0.5'))
    assert np.array_equal(r.values, ref.values) and r.steps == ref.steps == 200
    assert "adaptive_step" not in r.metrics()


def test_streamed_rows_equal_the_kept_ones(stiff_fmu, tmp_path):  # noqa: F811
    s = scenario(stiff_fmu, adaptive(1e-4))
    kept = cosim.run(s)
    r = cosim.run(s, sinks=stream.make_sinks(tmp_path, s.record, "csv"))
    assert r.ok
    stream.load_rows(r, tmp_path, "csv")
    assert np.array_equal(r.time, kept.time) and np.array_equal(r.values, kept.values)


@pytest.mark.rule("master-adaptive-min-step")
def test_tolerance_not_met_at_the_minimum_step_stops_the_run(stiff_fmu):  # noqa: F811
    # x' = A x with eigenvalues +-sqrt(2): the solution grows, and with an absolute tolerance
    # only, the step needed shrinks until min_step cannot meet it
    params = ("a = -1.0, b = 1.0, x0 = 1.0", "a = 1.0, b = 1.0")
    s = scenario(
        stiff_fmu,
        'step_control = "adaptive"\nrtol = 0\natol = 1e-6\nmin_step = 0.001\nmax_step = 0.05',
        params=params,
    )
    r = cosim.run(s)
    assert r.status == "diverged"
    assert "adaptive step: tolerance not met at t = " in r.message
    assert "minimum step 0.001 s (coupling.min_step)" in r.message
    assert "a.x = " in r.message or "b.x = " in r.message
    assert "has the error estimate |y_H - y_H/2| = " in r.message
    assert "times atol + rtol*|y| = 1e-06 (rtol 0, atol 1e-06)" in r.message
    assert r.failed_instance in ("a", "b")
    assert 0.5 < r.stop_time < 1.5
    # the rows up to the last record point before it are kept
    assert len(r.time) >= 2 and r.time[-1] <= r.stop_time
    assert r.time[-1] > r.stop_time - 0.1 - 1e-12


def test_discarded_trial_steps_are_retried_smaller(stiff_fmu):  # noqa: F811
    params = ("a = 5.0, b = 5.0, x0 = 1.0, h_max = 0.004", "a = 2.0, b = -2.0, h_max = 0.004")
    r = cosim.run(scenario(stiff_fmu, adaptive(1e-3, 'on_discard = "retry"'), params=params))
    assert r.ok, r.message
    m = r.metrics()["adaptive_step"]
    assert m["rejected_steps"] > 0 and m["max_step"] <= 0.004
    stopped = cosim.run(scenario(stiff_fmu, adaptive(1e-3), params=params))
    assert stopped.status == "diverged" and "Discard" in stopped.message


# -- refusals, before any FMU is loaded -------------------------------------------------------


@pytest.mark.parametrize(
    "coupling, message",
    [
        (
            'step_control = "adaptve"',
            "coupling.step_control: 'adaptve' is not allowed (allowed: fixed, adaptive)",
        ),
        ('step_control = "adaptive"\nrtol = -0.1', "coupling.rtol: -0.1: must be in [0, 1)"),
        ('step_control = "adaptive"\nrtol = 1.5', "coupling.rtol: 1.5: must be in [0, 1)"),
        ('step_control = "adaptive"\natol = -1e-6', "coupling.atol: -1e-06: must be >= 0"),
        ('step_control = "adaptive"\nrtol = 0\natol = 0', "coupling.atol: 0 with rtol = 0"),
        ('step_control = "adaptive"\nmax_step = 0', "coupling.max_step: 0.0: must be a positive"),
        (
            'step_control = "adaptive"\nmax_step = 1e-4\nmin_step = 1e-3',
            "coupling.max_step: 0.0001 is below coupling.min_step = 0.001",
        ),
        ('step_control = "adaptive"\nrtol = "1e-3"', "coupling.rtol: '1e-3' is a string"),
    ],
)
@pytest.mark.rule("master-adaptive-refused")
def test_bad_values_are_refused_naming_the_field(stiff_fmu, coupling, message):  # noqa: F811
    with pytest.raises(sc.ScenarioError) as e:
        scenario(stiff_fmu, coupling)
    assert message in str(e.value)


@pytest.mark.parametrize(
    "coupling, step_b, message",
    [
        (
            'step_control = "adaptive"',
            "step = 0.02",
            "needs every instance to step at the base step (single-rate); these do not: b",
        ),
        (
            'step_control = "adaptive"\nalgebraic_loops = "iterate"',
            "",
            'cannot be combined with algebraic_loops = "iterate" or waveform = true',
        ),
        (
            'step_control = "adaptive"\nerror_outputs = ["a.x", "a.u"]',
            "",
            "coupling.error_outputs[1]: 'a.u' is not a Real output",
        ),
    ],
)
@pytest.mark.rule("master-adaptive-refused")
def test_unsupported_set_ups_are_refused(stiff_fmu, coupling, step_b, message):  # noqa: F811
    s = scenario(stiff_fmu, coupling, step_b=step_b)
    with pytest.raises(sc.ScenarioError) as e:
        cosim.run(s)
    assert message in str(e.value)


@pytest.mark.rule("master-adaptive-refused")
def test_waveform_and_real_time_are_refused(stiff_fmu):  # noqa: F811
    s = scenario(stiff_fmu, 'step_control = "adaptive"\nwaveform = true', algorithm="jacobi")
    with pytest.raises(sc.ScenarioError, match="cannot be combined"):
        cosim.run(s)
    with pytest.raises(sc.ScenarioError, match="cannot be paced"):
        cosim.run(scenario(stiff_fmu, adaptive(1e-3)), real_time=1.0)


@pytest.mark.rule("master-adaptive-refused")
def test_fmus_that_cannot_get_and_set_state_are_refused(test_fmus):
    text = f'''
[simulation]
stop_time = 0.1
base_step = 0.01
[fmus.a]
path = "{test_fmus["CosimTestLag"].as_posix()}"
[fmus.a.inputs]
u = 1.0
[record]
variables = ["a.x"]
[coupling]
step_control = "adaptive"
'''
    s = sc.from_dict(tomllib.loads(text), Path("."), "lag.toml")
    sc.validate(s)
    if getattr(s._models["a"].coSimulation, "canGetAndSetFMUstate", False):
        pytest.skip("pythonfmu's FmuBuilder declared canGetAndSetFMUstate")
    with pytest.raises(sc.ScenarioError, match="cannot get and set their state"):
        cosim.run(s)


def test_cli_step_control(stiff_fmu, tmp_path):  # noqa: F811
    path = tmp_path / "loop.toml"
    path.write_text(_scenario_text(stiff_fmu))
    out = tmp_path / "out"
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "cosim",
            "run",
            str(path),
            "--step-control",
            "adaptive",
            "--output-dir",
            str(out),
            "--no-plots",
            "-q",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=REPO,
    )
    assert p.returncode == 0, p.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "ok" and m["adaptive_step"]["accepted_steps"] == m["steps"]
    assert m["adaptive_step"]["rtol"] == 1e-4  # the default
    p = subprocess.run(
        [sys.executable, "-m", "cosim", "check", str(path), "--step-control", "adaptiv"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=REPO,
    )
    assert p.returncode == 2 and "adaptiv" in p.stderr


def _scenario_text(fmu: Path) -> str:
    return f'''
[simulation]
stop_time = 2.0
base_step = 0.01
record_interval = 0.1
[fmus.a]
path = "{fmu.as_posix()}"
parameters = {{ a = 5.0, b = 5.0, x0 = 1.0 }}
[fmus.b]
path = "{fmu.as_posix()}"
parameters = {{ a = 2.0, b = -2.0 }}
[[connections]]
from = "a.x"
to = "b.u"
[[connections]]
from = "b.x"
to = "a.u"
[record]
variables = ["a.x", "b.x"]
'''


# -- the paper's scenario ---------------------------------------------------------------------


def test_the_paper_scenario_runs_adaptive(project_fmus):  # noqa: F811
    import biglide.metrics as bm

    fmu_dir = Path(next(iter(project_fmus.values()))).parent
    text = (
        (REPO / "scenarios" / "paper.toml").read_text().replace("../build/fmus", fmu_dir.as_posix())
    )

    def load(coupling: dict | None) -> sc.Scenario:
        data = tomllib.loads(text)
        data["simulation"]["record_interval"] = 1e-3
        if coupling:
            data["coupling"] = coupling
        s = sc.from_dict(data, REPO / "scenarios", "paper.toml")
        sc.validate(s)
        return s

    fixed_s = load(None)
    fixed = cosim.run(fixed_s)
    # the plant's states estimated; steps up to 1 ms (ten base steps)
    s = load(
        {
            "step_control": "adaptive",
            "rtol": 1e-3,
            "atol": 1e-5,
            "max_step": 1e-3,
            "error_outputs": ["plant.q1", "plant.q2", "plant.dq1", "plant.dq2"],
        }
    )
    r = cosim.run(s)
    assert fixed.ok and r.ok, r.message
    assert r.stop_time == 0.5 and np.array_equal(r.time, fixed.time)
    m = r.metrics()["adaptive_step"]
    assert m["min_step"] < 0.5 * m["max_step"]  # the step varies
    assert m["max_step"] > 1e-4  # above the base step
    mf, ma = bm.hook(fixed, scenario=fixed_s), bm.hook(r, scenario=s)
    for key in ("IAE", "ISV", "max_radial_error"):
        assert ma[key] == pytest.approx(mf[key], rel=0.05), key


@pytest.mark.rule("master-adaptive-estimated")
def test_fed_through_outputs_are_not_estimated_by_default(project_fmus):  # noqa: F811
    """The default estimate leaves out the outputs that depend directly on an input (their
    step-doubling difference is the coupling's): on the paper's scenario the controller's
    outputs and the plant's applied forces; with the rest the step does not collapse."""
    from cosim.algorithm.adaptive import estimated_outputs

    fmu_dir = Path(next(iter(project_fmus.values()))).parent
    data = tomllib.loads(
        (REPO / "scenarios" / "paper.toml").read_text().replace("../build/fmus", fmu_dir.as_posix())
    )
    data["simulation"]["stop_time"] = 0.05
    data["coupling"] = {"step_control": "adaptive"}
    s = sc.from_dict(data, REPO / "scenarios", "paper.toml")
    sc.validate(s)
    est = estimated_outputs(s)
    assert "plant.q1" in est and "plant.lambda1" in est and "trajectory.x_ref" in est
    assert not [n for n in est if n.startswith("controller.")]
    assert "plant.Gamma1_applied" not in est
    r = cosim.run(s)
    assert r.ok, r.message
    m = r.metrics()["adaptive_step"]
    assert m["mean_step"] > 0.5e-4, m  # with the fed-through outputs: 6e-6 s
