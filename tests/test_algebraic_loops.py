"""Algebraic loops (cosim/algorithm/loops.py, [coupling], --coupling).

* a toy FMU ``y = k u + c`` (direct feedthrough declared, built here with the native binary),
  two instances in a loop ``a.y -> b.u``, ``b.y -> a.u`` with b the identity: the loop's
  solution is ``u = c / (1 - k)``. Gain < 1: iteration reaches it to 1e-12; gain > 1: the
  plain fixed point diverges and the run says so (status error, variables, residual,
  iterations), Newton converges; the state ``x' = y`` integrates the solved output;
* the loops found in the paper's scenarios; ``cosim check`` lists them; bad [coupling] input;
* the project's FMUs update their direct-feedthrough outputs when inputs are set after a step;
* the paper's PDC with ``--coupling iterate``: Gamma_prev is the force applied over the step.
"""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim import scenario as sc
from cosim.algorithm.loops import find_loops
from tests.conftest_fmus import FmuRun

REPO = Path(__file__).resolve().parents[1]

GAIN_SCRIPT = '''
"""Loop test FMU: y = k u + c (direct feedthrough), state x' = y."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class CosimTestGain(Fmi2Slave):
    description = "y = k u + c, x' = y"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 0.5
        self.c = 0.0
        self.u = 0.0
        self.x = 0.0
        for name in ("k", "c"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed, description=name))
        self.register_variable(Real("u", causality=Fmi2Causality.input, start=0.0,
                                    description="input"))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    getter=lambda: self.k * self.u + self.c,
                                    description="k u + c"))
        self.register_variable(Real("x", causality=Fmi2Causality.output,
                                    description="integral of y"))

    def do_step(self, current_time, step_size):
        self.x += step_size * (self.k * self.u + self.c)
        return True
'''


@pytest.fixture(scope="module")
def gain_fmu(tmp_path_factory) -> Path:
    from cosim.build.fmubuild import FmuSpec, build_fmu, native_toolchain

    if native_toolchain() is None:
        pytest.skip("no C compiler or Python headers")
    src = tmp_path_factory.mktemp("gain_src") / "cosimtest_gain.py"
    src.write_text(textwrap.dedent(GAIN_SCRIPT))
    return build_fmu(
        FmuSpec("CosimTestGain", src, binary="native", output_dependencies={"y": ("u",)}),
        tmp_path_factory.mktemp("gain_fmu"),
    )


def loop_scenario(
    fmu: Path,
    k: float,
    c: float = 1.0,
    coupling: str = "",
    n: int = 10,
    algorithm: str = "gauss-seidel",
) -> sc.Scenario:
    text = f'''
[simulation]
stop_time = {n * 0.01}
base_step = 0.01
algorithm = "{algorithm}"
order = ["a", "b"]
[fmus.a]
path = "{fmu.as_posix()}"
parameters = {{ k = {k}, c = {c} }}
[fmus.b]
path = "{fmu.as_posix()}"
parameters = {{ k = 1.0, c = 0.0 }}
[[connections]]
from = "a.y"
to = "b.u"
[[connections]]
from = "b.y"
to = "a.u"
[record]
variables = ["a.y", "a.u", "b.y", "a.x"]
{coupling}
'''
    import tomllib

    s = sc.from_dict(tomllib.loads(text), fmu.parent, "loop.toml")
    sc.validate(s)
    return s


@pytest.mark.rule("master-loops-found")
def test_loop_found_with_its_variables(gain_fmu):
    loops = find_loops(loop_scenario(gain_fmu, 0.5))
    assert len(loops) == 1
    lp = loops[0]
    assert lp.instances == ["a", "b"]
    assert sorted(lp.variables) == ["a.u", "b.u"]
    assert [c.target_name for c in lp.torn] == ["a.u"]  # b.y -> a.u is the feedback


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("k", [0.5, -0.9, 0.8])
def test_gain_below_one_converges_to_the_analytic_solution(gain_fmu, k, algorithm):
    s = loop_scenario(
        gain_fmu,
        k,
        coupling='[coupling]\nalgebraic_loops = "iterate"\ntolerance = 1e-14',
        algorithm=algorithm,
    )
    r = cosim.run(s)
    assert r.ok, r.message
    exact = 1.0 / (1.0 - k)
    # row 0 holds the initial propagation; from row 1 on, the values of the solved loop
    assert np.max(np.abs(r["a.y"][1:] - exact)) <= 1e-12
    assert np.max(np.abs(r["a.u"][1:] - exact)) <= 1e-12
    # the steps used the solved input: x(T) = T * exact
    assert abs(r["a.x"][-1] - r.stop_time * exact) <= 1e-12
    m = r.metrics()
    assert m["coupling"] == "iterate"
    assert m["loop_iterations"]["points"] == 10 and 1 <= m["loop_iterations"]["max"] <= 50


@pytest.mark.rule("master-loops-delay")
def test_delay_mode_does_not_solve_the_loop(gain_fmu):
    r = cosim.run(loop_scenario(gain_fmu, 0.5))
    assert r.ok
    assert abs(r["a.y"][-1] - 2.0) > 1e-6  # one step of delay per step: still on its way
    assert "loop_iterations" not in r.metrics() and r.metrics()["coupling"] == "delay"


@pytest.mark.rule("master-loops-not-converged")
def test_gain_above_one_fixed_point_diverges_and_is_reported(gain_fmu):
    s = loop_scenario(
        gain_fmu,
        2.0,
        coupling='[coupling]\nalgebraic_loops = "iterate"\n'
        'method = "fixed-point"\nacceleration = "none"',
    )
    r = cosim.run(s)
    assert r.status == "error"
    assert "algebraic loop [b.u, a.u] did not converge at t = 0.0" in r.message
    assert "residual" in r.message and "iterations" in r.message
    assert "diverges" in r.message or "cap" in r.message
    assert r.stop_time == 0.0


@pytest.mark.parametrize("method", ["newton", "auto"])
def test_gain_above_one_newton_converges(gain_fmu, method):
    s = loop_scenario(
        gain_fmu,
        2.0,
        coupling='[coupling]\nalgebraic_loops = "iterate"\n'
        f'method = "{method}"\nacceleration = "none"\n'
        "tolerance = 1e-14",
    )
    r = cosim.run(s)
    assert r.ok, r.message
    assert np.max(np.abs(r["a.y"][1:] - (-1.0))) <= 1e-12
    stats = r.metrics()["loop_iterations"]
    # auto: Newton at the first point; later points start at the solution already
    assert stats["newton_points"] == (10 if method == "newton" else 1)


def test_aitken_solves_a_linear_loop_whatever_its_gain(gain_fmu):
    s = loop_scenario(
        gain_fmu,
        3.0,
        coupling='[coupling]\nalgebraic_loops = "iterate"\n'
        'method = "fixed-point"\ntolerance = 1e-14',
    )
    r = cosim.run(s)
    assert r.ok, r.message
    assert np.max(np.abs(r["a.y"][1:] - (-0.5))) <= 1e-12


@pytest.mark.rule("master-loops-not-converged")
def test_iteration_cap_reported(gain_fmu):
    s = loop_scenario(
        gain_fmu,
        0.99,
        coupling='[coupling]\nalgebraic_loops = "iterate"\n'
        'method = "fixed-point"\nacceleration = "none"\n'
        "max_iterations = 5",
    )
    r = cosim.run(s)
    assert r.status == "error"
    assert "after 5 iterations" in r.message and "iteration cap" in r.message


@pytest.mark.rule("master-loops-refused")
def test_bad_coupling_input(gain_fmu):
    with pytest.raises(sc.ScenarioError, match="coupling.algebraic_loops: 'solve' is not allowed"):
        loop_scenario(gain_fmu, 0.5, coupling='[coupling]\nalgebraic_loops = "solve"')
    with pytest.raises(sc.ScenarioError, match="coupling.tolerance: -1.0: must be positive"):
        loop_scenario(gain_fmu, 0.5, coupling="[coupling]\ntolerance = -1")
    with pytest.raises(sc.ScenarioError, match="unknown key 'methd'"):
        loop_scenario(gain_fmu, 0.5, coupling='[coupling]\nmethd = "newton"')


@pytest.mark.rule("master-loops-refused")
def test_loop_instances_with_different_steps_refused(gain_fmu):
    s = loop_scenario(gain_fmu, 0.5, coupling='[coupling]\nalgebraic_loops = "iterate"')
    sc.set_step(s, "b", 0.02)
    with pytest.raises(sc.ScenarioError, match="different communication steps"):
        cosim.run(s)


# -- the paper's scenarios ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def paper(project_fmus):  # noqa: F811
    fmu_dir = Path(next(iter(project_fmus.values()))).parent.as_posix()

    def load(name="paper.toml") -> sc.Scenario:
        import tomllib

        text = (REPO / "scenarios" / name).read_text().replace("../build/fmus", fmu_dir)
        data = tomllib.loads(text)
        s = sc.from_dict(data, REPO / "scenarios", name)
        sc.validate(s)
        return s

    return load


@pytest.mark.rule("master-loops-found")
def test_paper_loop_is_the_lambda_loop(paper):
    loops = find_loops(paper())
    assert len(loops) == 1
    assert sorted(loops[0].variables) == [
        "controller.Gamma1_prev",
        "controller.Gamma2_prev",
        "plant.Gamma1",
        "plant.Gamma2",
    ]
    assert sorted(c.target_name for c in loops[0].torn) == [
        "controller.Gamma1_prev",
        "controller.Gamma2_prev",
    ]
    assert find_loops(paper("paper_ctc.toml")) == []  # the CTC has no Gamma_prev


def test_paper_iterate_gamma_prev_is_the_force_of_the_step(paper):
    s = paper()
    sc.set_times(s, duration=0.05)
    s.record += ["controller.Gamma1_prev", "controller.Gamma2_prev", "plant.Gamma1"]
    sc.validate(s)
    d = cosim.run(s)
    from cosim.scenario.coupling import set_coupling

    set_coupling(s, "iterate")
    r = cosim.run(s)
    assert r.ok and d.ok, r.message
    # a row holds the inputs as last set: the ones of the step that starts at the row before
    for res, gap in ((r, 1e-8), (d, None)):
        diff = np.abs(res["controller.Gamma1_prev"][1:] - res["plant.Gamma1_applied"][1:])
        if gap is None:
            assert diff.max() > 1e-6  # delay mode: one step old
        else:
            assert diff.max() <= gap
    st = r.metrics()["loop_iterations"]
    assert st["points"] == s.n_steps and st["mean"] <= 5


def test_cosim_check_lists_the_loops(capsys, project_fmus, tmp_path):  # noqa: F811
    from cosim.app.cli import main

    fmu_dir = Path(next(iter(project_fmus.values()))).parent.as_posix()
    text = (REPO / "scenarios" / "paper.toml").read_text().replace("../build/fmus", fmu_dir)
    path = tmp_path / "paper.toml"
    path.write_text(text)
    assert main(["check", str(path), "--coupling", "iterate", "--no-build"]) == 0
    out = capsys.readouterr().out
    assert "algebraic loops (1):" in out
    assert "controller.Gamma1_prev" in out and "iterate (auto" in out
    assert main(["check", str(path), "--json", "--no-build"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["coupling"]["algebraic_loops"] == "delay"
    assert info["algebraic_loops"][0]["treatment"].startswith("delay")


# -- the project's FMUs: direct feedthrough after a step -----------------------------------------
def test_plant_applied_force_follows_the_input_after_a_step(project_fmus):  # noqa: F811
    with FmuRun(project_fmus["BiglidePlant"], "plant") as p:
        assert p.initialize() == 0
        assert p.step(1e-3) == 0
        for g in (3.0, -7.5, 80.0):
            p.set(Gamma1=g, Gamma2=-g)
            a1, a2 = p.get("Gamma1_applied", "Gamma2_applied")
            assert a1 == min(g, 50.0) and a2 == max(-g, -50.0)


def test_pdc_outputs_follow_gamma_prev_after_a_step(project_fmus):  # noqa: F811
    names = ("Gamma1", "Gamma2", "lambda1_hat", "lambda2_hat", "h1")
    with FmuRun(project_fmus["BiglidePdcController"], "controller") as c:
        assert c.initialize() == 0
        assert c.step(1e-3) <= 1
        c.set(Gamma1_prev=1.0, Gamma2_prev=2.0)
        first = c.get(*names)
        c.set(Gamma1_prev=10.0, Gamma2_prev=-5.0)
        second = c.get(*names)
        assert first[2] != second[2] and first[3] != second[3]  # lambda_hat (eq. 17)
        c.set(Gamma1_prev=1.0, Gamma2_prev=2.0)
        assert c.get(*names) == first  # a function of the inputs now, not of the last step


def test_ctc_command_follows_its_inputs_after_a_step(project_fmus):  # noqa: F811
    with FmuRun(project_fmus["BiglideCtcController"], "controller") as c:
        assert c.initialize() == 0
        assert c.step(1e-3) <= 1
        q1, q2 = c.get("q1", "q2")
        c.set(q1=q1 + 1e-4)
        moved = c.get("Gamma1", "Gamma2")
        c.set(q1=q1)
        back = c.get("Gamma1", "Gamma2")
        c.set(q1=q1 + 1e-4)
        assert moved != back and c.get("Gamma1", "Gamma2") == moved
