"""Issue 16's robustness studies: the reference preview option, the per-run metrics
``inside_workspace`` / ``workspace_excursion`` / ``membership_spread``, the sweep's relative
samples, expressions and case labels, and the robustness studies (each validates; the smoke
versions run on a local Dask cluster)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from biglide import metrics as bm
from biglide.kinematics import WORKSPACE_Q1, WORKSPACE_Q2
from cosim import scenario as sc
from cosim.sweep import study as st

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "scenarios" / "paper.toml"
STUDIES = REPO / "studies"
OFF_ORDER = ["controller", "plant", "trajectory"]
REF_INPUTS = ("q1_ref", "q2_ref", "dq1_ref", "dq2_ref", "ddq1_ref", "ddq2_ref")


def _scenario(controller="pdc", preview=None, duration=0.02, eps=1e-3, extra_record=()):
    s = sc.load(PAPER)
    if controller != "pdc":
        s = sc.apply_option(s, "controller", controller)
    if preview is not None:
        s = sc.apply_option(s, "preview", preview)
    s = sc.apply_option(s, "eps", eps)
    sc.set_times(s, None, duration)
    s.record = list(s.record) + [r for r in extra_record if r not in s.record]
    from cosim.scenario.prepare import build_missing

    build_missing(s)
    sc.validate(s)
    return s


def _run(s):
    import cosim

    r = cosim.run(s)
    assert r.status == "ok", r.message
    return r


# --------------------------------------------------------------------------------------
# 1. the reference preview


@pytest.mark.parametrize("controller", ["pdc", "ctc"])
def test_preview_off_gives_the_reference_at_t_and_on_at_t_plus_h(controller):
    """A row at t_n holds the controller's inputs as set for its step over [t_(n-1), t_n]:
    with preview on they are the trajectory's outputs at t_n (the step's end: a one-step
    preview), with preview off at t_(n-1) (the step's own start time t)."""
    from biglide.trajectory import CircleTrajectory

    rec = [f"controller.{v}" for v in REF_INPUTS] + [f"trajectory.{v}" for v in REF_INPUTS]
    on = _run(_scenario(controller, "on", extra_record=rec))
    off = _run(_scenario(controller, "off", extra_record=rec))
    p = _scenario(controller).fmus["trajectory"].parameters
    traj = CircleTrajectory(xc=p["xc"], yc=p["yc"], radius=p["radius"], period=p["period"])
    for v in REF_INPUTS:
        u_on, y_on = on[f"controller.{v}"], on[f"trajectory.{v}"]
        u_off, y_off = off[f"controller.{v}"], off[f"trajectory.{v}"]
        assert np.array_equal(y_on, y_off)  # the trajectory itself is the same
        assert np.array_equal(u_on[1:], y_on[1:])  # step [t, t+h] sees ref(t + h)
        assert np.array_equal(u_off[1:], y_off[:-1])  # step [t, t+h] sees ref(t)
        assert not np.array_equal(u_on[1:], u_off[1:])
        assert u_on[0] == u_off[0] == y_on[0]  # initialization: ref(0) for both
    # and against the reference computed here, at the step's start time
    t = off.time
    for n in (1, 5, len(t) - 1):
        point = traj.evaluate(float(t[n - 1]))
        assert off["controller.q1_ref"][n] == pytest.approx(point.q1_ref, abs=1e-12)
        point = traj.evaluate(float(t[n]))
        assert on["controller.q1_ref"][n] == pytest.approx(point.q1_ref, abs=1e-12)


@pytest.mark.parametrize("controller", ["pdc", "ctc"])
def test_preview_on_is_bit_identical_to_the_scenario_as_it_was(controller):
    base = _run(_scenario(controller, None, duration=0.05))
    on = _run(_scenario(controller, "on", duration=0.05))
    assert base.names == on.names
    assert np.array_equal(base.time, on.time)
    assert np.array_equal(base.values, on.values)
    s_on = _scenario(controller, "on")
    assert s_on.order == ["trajectory", "controller", "plant"]
    assert _scenario(controller, "off").order == OFF_ORDER


def test_preview_with_the_controller_variant_in_any_order():
    """The preview edits the scenario, the controller replaces it by a file: the file variant
    is applied first whatever the order the keys or options are given in."""
    from cosim.app import cli

    base = sc.load(PAPER)
    for overrides in (
        {"options.preview": "off", "options.controller": "ctc"},
        {"options.controller": "ctc", "options.preview": "off"},
    ):
        s = st.apply_overrides(base, overrides)
        assert s.order == OFF_ORDER
        assert s.fmus["controller"].path.name == "BiglideCtcController.fmu"
    parser = cli.build_parser()
    for argv in (
        ["run", str(PAPER), "--preview", "off", "--controller", "ctc", "--no-build"],
        ["run", str(PAPER), "-o", "preview=off", "-o", "controller=ctc", "--no-build"],
    ):
        s = cli.prepare(parser.parse_args(argv))
        assert s.order == OFF_ORDER
        assert s.fmus["controller"].path.name == "BiglideCtcController.fmu"
    with pytest.raises(sc.ScenarioError, match=r"'maybe' is not a choice .*choices: on, off"):
        sc.apply_option(base, "preview", "maybe")
    with pytest.raises(sc.ScenarioError, match="the same option given twice"):
        cli.prepare(
            parser.parse_args(
                ["run", str(PAPER), "--preview", "off", "-o", "preview=on", "--no-build"]
            )
        )


# --------------------------------------------------------------------------------------
# 2. metrics


def test_workspace_metrics_on_hand_made_signals():
    lo1, hi1 = WORKSPACE_Q1
    lo2, hi2 = WORKSPACE_Q2
    q1 = [lo1, 0.07, hi1]
    q2 = [lo2, 0.15, hi2]
    assert bm.workspace_metrics(q1, q2, True) == {
        "inside_workspace": True,
        "workspace_excursion": 0.0,
    }
    assert bm.workspace_metrics(q1, q2, False)["inside_workspace"] is False
    m = bm.workspace_metrics(q1, [lo2, hi2 + 0.002, 0.15], True)
    assert m["inside_workspace"] is False
    assert m["workspace_excursion"] == pytest.approx(0.002, abs=1e-15)
    m = bm.workspace_metrics([lo1 - 0.003, 0.07], [0.15, hi2 + 0.001], True)
    assert m["workspace_excursion"] == pytest.approx(0.003, abs=1e-15)


def test_membership_spread_on_hand_made_signals():
    h = [[0.25, 0.5, 0.25], [0.25, 0.25, 0.25], [0.25, 0.1, 0.25], [0.25, 0.15, 0.25]]
    assert bm.membership_spread(h) == pytest.approx(0.25)
    assert bm.membership_spread([[0.3] * 4] * 4) == 0.0
    assert bm.membership_spread([[0.0, 1.0]] * 4) == 1.0
    assert bm.membership_spread([]) is None


class _Result:
    def __init__(self, cols, status="ok", stop_time=0.002):
        self._cols = {k: np.asarray(v, float) for k, v in cols.items()}
        self.names = list(cols)
        self.time = np.array([0.0, 0.001, 0.002])
        self.status = status
        self.stop_time = stop_time
        self.scenario = None

    def __getitem__(self, k):
        return self._cols[k]


def _cols(h=True, q2_peak=0.15):
    xc, yc, r = 0.1095, 0.05910795208768444, 0.007
    c = {
        "plant.x": [xc + r, xc + r + 0.001, xc + r],
        "plant.y": [yc, yc, yc],
        "trajectory.x_ref": [xc + r] * 3,
        "trajectory.y_ref": [yc] * 3,
        "controller.Gamma1": [1.0, 2.0, 1.0],
        "controller.Gamma2": [0.0, 0.0, 0.0],
        "plant.q1": [0.07, 0.07, 0.07],
        "plant.q2": [0.15, q2_peak, 0.15],
    }
    if h:
        c.update(
            {
                "controller.h1": [0.4, 0.6, 0.5],
                "controller.h2": [0.2, 0.2, 0.2],
                "controller.h3": [0.2, 0.1, 0.2],
                "controller.h4": [0.2, 0.1, 0.1],
            }
        )
    return c


def test_hook_adds_the_new_metrics_and_keeps_the_others():
    scen = SimpleNamespace(stop_time=0.002, fmus={})
    m = bm.hook(_Result(_cols()), scenario=scen)
    assert m["inside_workspace"] is True and m["workspace_excursion"] == 0.0
    assert m["membership_spread"] == pytest.approx(0.2)
    # the existing metrics: as before (circle_metrics), hand-computed
    assert m["IAE"] == pytest.approx(0.5 * 0.001 * 0.001 * 2)  # radial error 0, 1 mm, 0
    assert m["ISV"] == pytest.approx(0.001 * (0.5 * (1 + 4) + 0.5 * (4 + 1)))
    assert m["max_radial_error"] == pytest.approx(0.001)
    assert m["units"]["inside_workspace"] == "bool" and m["units"]["membership_spread"] == "1"
    assert m["units"]["workspace_excursion"] == "m"
    ctc = bm.hook(_Result(_cols(h=False)), scenario=scen)
    assert ctc["membership_spread"] is None
    assert {k: ctc[k] for k in ("IAE", "ISV", "IAE_tracking")} == {
        k: m[k] for k in ("IAE", "ISV", "IAE_tracking")
    }
    # a run stopped early (diverged) is not inside, nor one that left the box
    assert bm.hook(_Result(_cols(), "diverged", 0.001), scenario=scen)["inside_workspace"] is False
    out = bm.hook(_Result(_cols(q2_peak=WORKSPACE_Q2[1] + 0.004)), scenario=scen)
    assert out["inside_workspace"] is False
    assert out["workspace_excursion"] == pytest.approx(0.004)


def test_a_lost_robot_is_not_inside_the_workspace():
    """A real run: 20 kg of payload, the robot sinks and the stop condition ends it."""
    import cosim

    s = _scenario("pdc", None, duration=0.2)
    sc.set_value(s, "plant", "delta_m", 20.0)
    r = cosim.run(s)
    assert r.status == "diverged"
    m = bm.hook(r, scenario=s)
    assert m["inside_workspace"] is False
    assert m["workspace_excursion"] > 0.008  # the stop condition's box: 9 mm wider
    s = _scenario("pdc", None, duration=0.05)
    nominal = bm.hook(_run(s), scenario=s)
    assert nominal["inside_workspace"] is True and 0 < nominal["membership_spread"] < 0.05


# --------------------------------------------------------------------------------------
# 3. relative samples, expressions, case labels


def _study(text: str, tmp_path: Path, validate: bool = False) -> st.Study:
    p = tmp_path / "s.toml"
    p.write_text(f'[study]\nscenario = "{PAPER.as_posix()}"\n' + text)
    return st.load_study(p, validate=validate)


def test_relative_uniform_samples_about_the_runs_own_value(tmp_path):
    s = _study(
        '[base]\n"simulation.duration" = 0.01\n'
        '[[cases]]\n"options.controller" = "pdc"\n'
        '[[cases]]\n"options.controller" = "ctc"\n'
        "[random]\nsamples = 200\nseed = 3\n"
        'parameters = { "plant.k_t" = { relative_uniform = 0.3 }, '
        '"controller.omega" = { relative_uniform = 0.1 } }\n',
        tmp_path,
    )
    assert len(s.runs) == 400
    kt = np.array([r.overrides["plant.k_t"] for r in s.runs])
    om = np.array([r.overrides["controller.omega"] for r in s.runs])
    # nominal: the plant FMU's default 3.88e3 N/m; the scenario's omega = 50 rad/s
    assert kt.min() >= 3.88e3 * 0.7 and kt.max() <= 3.88e3 * 1.3
    assert kt.min() < 3.88e3 * 0.75 and kt.max() > 3.88e3 * 1.25
    assert om.min() >= 45 and om.max() <= 55 and abs(om.mean() - 50) < 0.5
    # the same samples for every case (paired), reproducible from the seed
    pdc = [r.overrides["plant.k_t"] for r in s.runs if r.overrides["options.controller"] == "pdc"]
    ctc = [r.overrides["plant.k_t"] for r in s.runs if r.overrides["options.controller"] == "ctc"]
    assert pdc == ctc and len(set(pdc)) == 200
    again = _study((tmp_path / "s.toml").read_text().split("\n", 2)[2], tmp_path)
    assert [r.id for r in again.runs] == [r.id for r in s.runs]
    # the nominal is the run's own value: here the payload its case sets (options.payload
    # sets plant.delta_m; the sample, a parameter value, is applied after it)
    s2 = _study(
        '[[cases]]\n"options.payload" = 0.5\n[[cases]]\n"options.payload" = 1.0\n'
        "[random]\nsamples = 50\nseed = 1\n"
        'parameters = { "plant.delta_m" = { relative_uniform = 0.1 } }\n',
        tmp_path,
    )
    for r in s2.runs:
        nominal = r.overrides["options.payload"]
        assert abs(r.overrides["plant.delta_m"] / nominal - 1) <= 0.1
    m = st.apply_overrides(sc.load(PAPER), s2.runs[0].overrides)
    assert m.fmus["plant"].parameters["delta_m"] == s2.runs[0].overrides["plant.delta_m"]


def test_expressions_follow_the_runs_values(tmp_path):
    s = _study(
        '[base]\n"plant.m1" = { expr = "plant.m_a + plant.m_L1" }\n'
        '"plant.m2" = { expr = "plant.m_a + plant.m_L2" }\n'
        '[grid]\n"options.payload" = [0.0, 0.5]\n'
        '[[cases]]\ncase = "plain"\n"options.controller" = "pdc"\n'
        '[[cases]]\ncase = "aware"\n"options.controller" = "pdc"\n'
        '"controller.m" = { expr = "0.034 + options.payload" }\n'
        "[random]\nsamples = 5\nseed = 2\n"
        'parameters = { "plant.m_a" = { relative_uniform = 0.1 }, '
        '"plant.m_L1" = { relative_uniform = 0.1 } }\n',
        tmp_path,
        validate=True,
    )
    assert len(s.runs) == 20
    for r in s.runs:
        o = r.overrides
        assert o["plant.m1"] == pytest.approx(o["plant.m_a"] + o["plant.m_L1"], abs=1e-11)
        assert o["plant.m2"] == pytest.approx(o["plant.m_a"] + 0.094, abs=1e-11)  # m_L2 nominal
        if o["case"] == "aware":
            assert o["controller.m"] == pytest.approx(0.034 + o["options.payload"], abs=1e-12)
        else:
            assert "controller.m" not in o
        from biglide.parameters import NOMINAL

        NOMINAL.with_(
            m_a=o["plant.m_a"], m_L1=o["plant.m_L1"], m1=o["plant.m1"], m2=o["plant.m2"]
        )  # the plant's consistency check passes
    assert set(s.derived) == {"plant.m1", "plant.m2", "controller.m"}
    assert set(s.sampled) == {"plant.m_a", "plant.m_L1"}
    # the label is no scenario edit
    a = st.apply_overrides(sc.load(PAPER), {"case": "x", "options.payload": 0.2})
    assert a.fmus["plant"].parameters["delta_m"] == 0.2


@pytest.mark.parametrize(
    "text, expected",
    [
        (
            '[random]\nsamples = 2\nparameters = { "plant.k_t" = { relative_uniform = 1.5 } }\n',
            r"random.parameters.'plant.k_t': relative_uniform = 1.5: expected a number r with "
            r"0 < r < 1",
        ),
        (
            '[random]\nsamples = 2\nparameters = { "plant.k_t" = { relative_uniform = [0.1] } }\n',
            r"relative_uniform = \[0.1\]: expected a number r with 0 < r < 1",
        ),
        (
            '[random]\nsamples = 2\nparameters = { "plant.k_t" = { relative_unifrom = 0.1 } }\n',
            r"unknown distribution 'relative_unifrom'; did you mean 'relative_uniform'\? \(allowed: "
            r"uniform, .*relative_uniform\)",
        ),
        (
            '[random]\nsamples = 2\nparameters = { "plant.delta_m" = { relative_uniform = 0.1 } }\n',
            r"the nominal value of plant.delta_m is 0.*give uniform = \[lo, hi\] instead",
        ),
        (
            '[random]\nsamples = 2\nparameters = { "plant.nope" = { relative_uniform = 0.1 } }\n',
            r"'plant' \(BiglidePlant.fmu\) has no variable 'nope'",
        ),
        (
            '[base]\n"plant.m1" = { expr = "plant.m_a +" }\n[grid]\n"plant.k_t" = [1e4]\n',
            r"base.'plant.m1': expr = 'plant.m_a \+': not an expression",
        ),
        (
            '[base]\n"plant.m1" = { expr = "__import__(\'os\')" }\n[grid]\n"plant.k_t" = [1e4]\n',
            r"allowed functions: abs, min, max",
        ),
        (
            '[base]\n"plant.m1" = { expr = "plant.m_a.real * 2" }\n[grid]\n"plant.k_t" = [1e4]\n',
            r"unknown instance|has no variable 'm_a.real'",
        ),
        (
            '[base]\n"plant.m1" = { expr = "options.paylod + 1" }\n[grid]\n"plant.k_t" = [1e4]\n',
            r"no \[options.paylod\]; did you mean 'payload'\? \(options: controller, payload, eps, "
            r"preview\)",
        ),
        (
            '[base]\n"plant.m1" = { expr = "plant.m1 * 2" }\n[grid]\n"plant.k_t" = [1e4]\n',
            r"the key 'plant.m1' refers to itself",
        ),
        (
            '[base]\n"plant.m1" = { expr = "plant.m2 + 0.01" }\n"plant.m2" = { expr = "plant.m_a" }\n'
            '[grid]\n"plant.k_t" = [1e4]\n',
            r"'plant.m2' is an expression too",
        ),
        (
            '[base]\n"plant.m1" = { value = 1 }\n[grid]\n"plant.k_t" = [1e4]\n',
            r"a table value must be \{expr = \"...\"\}",
        ),
        (
            '[base]\n"plant.m1" = { expr = "plant.m_a / (plant.m_L1 - plant.m_L1)" }\n'
            '[grid]\n"plant.k_t" = [1e4]\n',
            r"cannot be computed with plant.m_a = 0.7",
        ),
        (
            '[base]\ncase = "x"\n[grid]\n"plant.k_t" = [1e4]\n',
            r"'case' is a case's label; give it in \[\[cases\]\]",
        ),
        ('[[cases]]\ncase = 3\n"plant.k_t" = 1e4\n', r"3: a case's label is a non-empty string"),
    ],
)
def test_bad_relative_samples_and_expressions_are_refused(tmp_path, text, expected):
    with pytest.raises(st.StudyError, match=expected):
        _study(text, tmp_path)


# --------------------------------------------------------------------------------------
# 4. the studies


def test_the_robustness_studies_have_the_planned_runs():
    grid = st.load_study(STUDIES / "robustness_grid.toml")
    assert len(grid.runs) == 6 * 9 * 21  # variants x omega x payload
    assert {r.overrides["controller.omega"] for r in grid.runs} == {
        float(w) for w in range(20, 101, 10)
    }
    pay = sorted({r.overrides["options.payload"] for r in grid.runs})
    assert len(pay) == 21 and pay[0] == 0.0 and pay[-1] == 2.0
    assert all(
        r.overrides["options.eps"] == 1e-3 and r.overrides["options.preview"] == "off"
        for r in grid.runs
    )
    for case in ("pdc_min_gain_payload_aware", "ctc_payload_aware"):
        aware = [r for r in grid.runs if r.overrides["case"] == case]
        assert len(aware) == 189 and all(
            r.overrides["controller.m"] == pytest.approx(0.034 + r.overrides["options.payload"])
            for r in aware
        )
    designs = {r.overrides["case"]: r.overrides.get("controller.design") for r in grid.runs}
    assert designs["pdc_feasibility"] == 1 and designs["pdc_matched"] == 2
    assert designs["pdc_min_gain"] is None  # the default design, 0

    kt = st.load_study(STUDIES / "robustness_kt.toml")
    assert len(kt.runs) == 3 * 5 * 5 * 3  # eps x variants x k_t x payload
    assert {r.overrides["plant.k_t"] for r in kt.runs} == {1.94e3, 3.88e3, 1e4, 1e5, 1e7}
    for r in kt.runs:  # the damping at the nominal damping ratio (the rigid limit)
        assert r.overrides["plant.b_t"] == pytest.approx(
            17.48 * (r.overrides["plant.k_t"] / 3880.0) ** 0.5
        )
    eps = {
        (
            r.overrides["case"],
            r.overrides["options.eps"],
            r.overrides.get("coupling.algebraic_loops", "delay"),
        )
        for r in kt.runs
    }
    assert eps == {
        (c, e, loop)
        for c in (
            "ctc",
            "pdc_min_gain",
            "pdc_min_gain_payload_aware",
            "pdc_feasibility",
            "pdc_matched",
        )
        for e, loop in ((1e-3, "delay"), (1e-4, "delay"), (1e-4, "iterate"))
    }
    assert all(r.overrides["options.preview"] == "off" for r in kt.runs)

    mc = st.load_study(STUDIES / "robustness_mc.toml")
    by_case: dict[str, list] = {}
    for r in mc.runs:
        by_case.setdefault(r.overrides["case"], []).append(r.overrides)
    assert set(by_case) == {
        "ctc",
        "ctc_payload_aware",
        "pdc_min_gain",
        "pdc_min_gain_payload_aware",
        "pdc_feasibility",
        "pdc_matched",
    }
    keys = list(mc.sampled)
    samples = {c: [tuple(o[k] for k in keys) for o in rows] for c, rows in by_case.items()}
    assert all(len(v) >= 500 for v in samples.values())
    assert all(v == samples["ctc"] for v in samples.values())  # the same plants for each
    from biglide.parameters import NOMINAL, Parameters

    for o in by_case["ctc"]:
        plant = {k.split(".", 1)[1]: v for k, v in o.items() if k.startswith("plant.")}
        p = NOMINAL.with_(**plant)  # every sampled plant is a valid one
        assert isinstance(p, Parameters)
        for name, rel in (
            ("m", 0.1),
            ("m_a", 0.1),
            ("m_L1", 0.1),
            ("J1", 0.1),
            ("ms2", 0.1),
            ("b1", 0.5),
            ("Gamma_fc", 0.5),
            ("k_t", 0.3),
        ):
            nominal = getattr(NOMINAL, name)
            assert abs(getattr(p, name) / nominal - 1) <= rel + 1e-9
        assert p.Gamma_fs == pytest.approx(1.5 * p.Gamma_fc)
        assert p.a == NOMINAL.a and 0 <= o["options.payload"] <= 1.632
    # the controllers keep their nominal model: only omega and the aware PDC's m are set
    for c, rows in by_case.items():
        ctrl = {k for o in rows for k in o if k.startswith("controller.")}
        want = (
            {"controller.omega"}
            | ({"controller.m"} if c.endswith("aware") else set())
            | ({"controller.design"} if c in ("pdc_feasibility", "pdc_matched") else set())
        )
        assert ctrl == want, c


@pytest.mark.parametrize(
    "name", ["robustness_grid_smoke", "robustness_kt_smoke", "robustness_mc_smoke"]
)
def test_the_smoke_studies_validate_through_the_cli(name, tmp_path, capsys):
    from cosim.app import sweep as sweep_cli

    assert (
        sweep_cli.main(
            [str(STUDIES / f"{name}.toml"), "--dry-run", "--output-dir", str(tmp_path / "o")]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert f"{name}.toml: valid; " in out
    assert not (tmp_path / "o").exists()  # nothing written


def _smoke(name: str, tmp_path: Path, ctc_at_0kg: bool = True):
    import pandas as pd

    from cosim import sweep as sw
    from cosim.app import sweep as sweep_cli

    out = tmp_path / name
    assert sweep_cli.main([str(STUDIES / f"{name}.toml"), "--output-dir", str(out), "-q"]) == 0
    df = pd.read_parquet(out / sw.SWEEP_PARQUET)
    assert set(df["status"]) == {"ok"}
    for m in (
        "IAE",
        "IAE_tracking",
        "ISV",
        "max_radial_error",
        "max_tracking_error",
        "workspace_excursion",
    ):
        assert np.isfinite(df[m].astype(float)).all(), m
    assert df["inside_workspace"].astype(bool).all()
    pdc = df["options.controller"] == "pdc"
    assert ((df.loc[pdc, "membership_spread"] > 0) & (df.loc[pdc, "membership_spread"] <= 1)).all()
    assert df.loc[~pdc, "membership_spread"].isna().all()
    if ctc_at_0kg:
        ctc0 = df[(df["options.controller"] == "ctc") & (df["options.payload"] == 0)]
        assert len(ctc0) and (ctc0["max_tracking_error"] < 1e-3).all()  # the CTC tracks
    return df


def test_robustness_grid_smoke_runs(tmp_path):
    df = _smoke("robustness_grid_smoke", tmp_path)
    assert len(df) == 12
    aware = df[df["case"] == "pdc_min_gain_payload_aware"]
    assert np.allclose(aware["controller.m"], 0.034 + aware["options.payload"])
    # knowing the payload helps the PDC at 1.6 kg
    plain = df[df["case"] == "pdc_min_gain"].set_index(["controller.omega", "options.payload"])
    aw = aware.set_index(["controller.omega", "options.payload"])
    assert aw.loc[(50.0, 1.6), "IAE_tracking"] < plain.loc[(50.0, 1.6), "IAE_tracking"]


def test_robustness_kt_smoke_runs(tmp_path):
    df = _smoke("robustness_kt_smoke", tmp_path)
    assert len(df) == 16
    assert (df["coupling"] == df["coupling.algebraic_loops"]).all()
    # the PDC's loop solved (eps = 0) is another run than the loop delayed by one step
    pdc = df[df["options.controller"] == "pdc"].set_index(
        ["coupling.algebraic_loops", "plant.k_t", "options.payload"]
    )["ISV"]
    assert not np.array_equal(pdc["delay"].sort_index().values, pdc["iterate"].sort_index().values)
    # the CTC has no loop: iterating changes nothing
    ctc = df[df["options.controller"] == "ctc"].set_index(
        ["coupling.algebraic_loops", "plant.k_t", "options.payload"]
    )["IAE"]
    assert np.array_equal(ctc["delay"].sort_index().values, ctc["iterate"].sort_index().values)


def test_robustness_mc_smoke_runs(tmp_path):
    df = _smoke("robustness_mc_smoke", tmp_path, ctc_at_0kg=False)  # random payloads
    assert len(df) == 12
    assert np.allclose(df["plant.m1"], df["plant.m_a"] + df["plant.m_L1"], atol=1e-11)
    assert np.allclose(df["plant.Gamma_fs"], 1.5 * df["plant.Gamma_fc"])
    assert df.groupby("case")["plant.k_t"].apply(tuple).nunique() == 1  # paired samples
    # every perturbed plant, every controller: on the path (within 2 mm of the reference)
    assert (df["max_tracking_error"] < 2e-3).all()
