"""The control laws' statements that mutation testing found unstated (docs/mutation.md): the
PDC law (eqs. 26-30) and the CTC law against a numpy evaluation of their formulas with gains
whose every entry differs, the anti-windup rule of ``commit``, the state round trip, the
premise bounds as leg forces, the refusal messages of the constructors and of a command that
overflows, and the in-process closed loop's Gauss-Seidel order and metrics."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

import biglide
from biglide import control
from biglide.control import (
    ControllerError,
    CtcController,
    CtcOutput,
    PdcController,
    PdcGains,
    PdcOutput,
    closed_loop,
    ctc_gains,
)
from biglide.dynamics import holding_forces, internal_forces, inverse_dynamics, nominal_body
from biglide.parameters import NOMINAL
from biglide.ts_model import memberships

GAINS_JSON = Path(biglide.__file__).parent / "data" / "pdc_gains.json"


def _random_gains(seed=1, lo=(-1245.0, -1251.0), hi=(1467.0, 1472.0)):
    """Four rules of 2x6 gains, every entry distinct (an index swap changes the command); the
    integral block L = F[:, 4:6] kept well conditioned (the bumpless start solves with it)."""
    rng = np.random.default_rng(seed)
    F = rng.uniform(50.0, 400.0, size=(4, 2, 6))
    F[:, 0, 4] += 3000.0
    F[:, 1, 5] += 3500.0
    rules = tuple(tuple(tuple(float(v) for v in row) for row in Fi) for Fi in F)
    return PdcGains(20.0, lo[0], hi[0], lo[1], hi[1], rules)


# (q1, q2, dq1, dq2, q1_ref, q2_ref, dq1_ref, dq2_ref, ddq1_ref, ddq2_ref, G1_prev, G2_prev)
STATES = [
    (0.07, 0.148, 0.1, -0.2, 0.0702, 0.1475, 0.12, -0.19, 0.3, -0.4, 3.0, -2.0),
    (0.065, 0.15, -0.3, 0.25, 0.066, 0.151, -0.28, 0.2, -1.5, 2.0, -4.0, 6.0),
    # large previous forces: the premises leave their bounds (violation, clamped memberships)
    (0.072, 0.145, 0.05, 0.05, 0.0721, 0.1449, 0.05, 0.06, 0.0, 0.1, 400.0, -450.0),
]


def _pdc_reference(ctrl, s, xi, started):
    """The PDC command from the formulas, in numpy: premises (eq. 17), memberships (eq. 25),
    Fbar(h) = sum h_i Fbar_i, u = ff - Fbar xbar, a bumpless xi when not started."""
    q1, q2, dq1, dq2, r1, r2, dr1, dr2, ar1, ar2, g1, g2 = s
    body = nominal_body(ctrl.params)
    l1, l2 = internal_forces(body, q1, q2, dq1, dq2, g1, g2)
    g = ctrl.gains
    *h, viol = memberships(l1, l2, g.lo1, g.hi1, g.lo2, g.hi2)
    Fb = sum(hi * np.array(Fi) for hi, Fi in zip(h, g.F))
    if ctrl.mode == "tracking":
        x = np.array([q1 - r1, q2 - r2, dq1 - dr1, dq2 - dr2])
        ff = np.array(inverse_dynamics(body, r1, r2, dr1, dr2, ar1, ar2))
    else:
        x = np.array([q1, q2, dq1, dq2])
        ff = np.zeros(2)
    Fx, L = Fb[:, :4], Fb[:, 4:]
    if not started:
        xi = np.linalg.solve(L, -(np.array(holding_forces(body, q1, q2)) + Fx @ x))
    xi = np.asarray(xi, dtype=float)
    u = ff - Fx @ x - L @ xi
    e = np.array([r1 - q1, r2 - q2])
    return dict(u=u, lam=(ctrl.a * l1, ctrl.a * l2), h=h, viol=viol, xi=xi, e=e, dG=-L @ e)


def _check_pdc(out, ref, Gm):
    sat = np.clip(ref["u"], -Gm, Gm)
    assert (out.Gamma1, out.Gamma2) == pytest.approx(tuple(sat), rel=1e-9, abs=1e-9)
    assert (out.saturated1, out.saturated2) == tuple(bool(abs(u) > Gm) for u in ref["u"])
    assert (out.lambda1_hat, out.lambda2_hat) == pytest.approx(ref["lam"], rel=1e-12)
    assert (out.h1, out.h2, out.h3, out.h4) == pytest.approx(tuple(ref["h"]), rel=1e-12)
    assert out.premise_violation == ref["viol"]
    assert (out.xi1, out.xi2) == pytest.approx(tuple(ref["xi"]), rel=1e-9, abs=1e-15)
    assert (out.e1, out.e2) == pytest.approx(tuple(ref["e"]), rel=1e-12, abs=1e-18)
    assert (out.dG1, out.dG2) == pytest.approx(tuple(ref["dG"]), rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("mode", ["tracking", "paper"])
@pytest.mark.parametrize("s", STATES)
@pytest.mark.parametrize("Gm", [1e6, 20.0])
def test_pdc_law_is_the_formula_with_every_gain_in_its_place(mode, s, Gm):
    """Started (the integral state as set) and, in the paper's mode, the bumpless start."""
    ctrl = PdcController(_random_gains(), mode=mode, Gamma_max=Gm)
    ctrl.set_state((0.0, 2e-4, -3e-4, True, 0))
    _check_pdc(ctrl.compute(*s), _pdc_reference(ctrl, s, (2e-4, -3e-4), True), Gm)
    if mode == "paper":
        ctrl.reset()
        assert ctrl.started is False
        out = ctrl.compute(*s)
        _check_pdc(out, _pdc_reference(ctrl, s, None, False), Gm)
        if Gm > 1e3 and not _pdc_reference(ctrl, s, None, False)["viol"]:
            # bumpless: the command equals the holding force at the measured configuration
            G0 = holding_forces(nominal_body(ctrl.params), *s[:2])
            assert (out.Gamma1, out.Gamma2) == pytest.approx(G0, rel=1e-9, abs=1e-9)


def test_pdc_uses_the_nominal_model_of_its_parameters():
    """A payload in the parameters is not the controller's knowledge; the leg length is."""
    p = NOMINAL.with_(delta_m=0.8, a=0.075)
    ctrl = PdcController(_random_gains(), params=p)
    assert ctrl.params == p.nominal()
    assert ctrl.a == 0.075
    s = (0.07, 0.148, 0.1, -0.2, 0.0702, 0.1475, 0.12, -0.19, 0.3, -0.4, 3.0, -2.0)
    _check_pdc(ctrl.compute(*s), _pdc_reference(ctrl, s, (0.0, 0.0), True), ctrl.Gamma_max)


def test_pdc_defaults():
    """Tracking mode, the parameters' saturation, state zero, started (tracking needs no
    bumpless start); the paper's mode starts not started."""
    g = _random_gains()
    ctrl = PdcController(g)
    assert ctrl.mode == "tracking" and ctrl.params == NOMINAL.nominal()
    assert ctrl.Gamma_max == NOMINAL.Gamma_max == 50.0
    assert ctrl.get_state() == (0.0, 0.0, 0.0, True, 0)
    assert PdcController(g, mode="paper").get_state() == (0.0, 0.0, 0.0, False, 0)
    assert PdcController(g, Gamma_max=7).Gamma_max == 7.0


def test_pdc_state_round_trip_and_types():
    ctrl = PdcController(_random_gains(), mode="paper")
    ctrl.set_state((1, 2, 3, 1, 5.0))
    st = ctrl.get_state()
    assert st == (1.0, 2.0, 3.0, True, 5)
    assert [type(v) for v in st] == [float, float, float, bool, int]
    assert (ctrl.t, ctrl.xi1, ctrl.xi2, ctrl.started, ctrl.violations) == st
    ctrl.set_state((0.5, -1.0, 0.25, 0, 0))
    assert ctrl.get_state() == (0.5, -1.0, 0.25, False, 0)
    ctrl.reset()
    assert ctrl.get_state() == (0.0, 0.0, 0.0, False, 0)


def test_pdc_premise_bounds_are_leg_forces():
    g = _random_gains(lo=(-100.0, -200.0), hi=(300.0, 500.0))
    assert PdcController(g).premise_bounds() == pytest.approx(
        (-100.0 * 0.07, 300.0 * 0.07, -200.0 * 0.07, 500.0 * 0.07), rel=1e-15
    )


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(mode="Paper"), "PDC mode='Paper': allowed: tracking, paper"),
        (dict(Gamma_max=0.0), "Gamma_max=0.0 N: allowed: > 0 and finite"),
        (dict(Gamma_max=-1.0), "Gamma_max=-1.0 N: allowed: > 0 and finite"),
        (dict(Gamma_max=math.inf), "Gamma_max=inf N: allowed: > 0 and finite"),
        (dict(Gamma_max=math.nan), "Gamma_max=nan N: allowed: > 0 and finite"),
    ],
)
def test_pdc_refusals(kwargs, message):
    with pytest.raises(ControllerError) as err:
        PdcController(_random_gains(), **kwargs)
    assert str(err.value) == message


@pytest.mark.parametrize("lo, hi", [((5.0, -1.0), (5.0, 1.0)), ((-1.0, 5.0), (1.0, 5.0))])
def test_pdc_refuses_premise_bounds_not_increasing(lo, hi):
    """lo == hi on either premise (an empty sector) is refused."""
    with pytest.raises(ControllerError) as err:
        PdcController(_random_gains(lo=lo, hi=hi))
    assert str(err.value) == "PDC gains: premise bounds must satisfy lo < hi"
    PdcController(_random_gains(lo=lo, hi=(hi[0] + 1, hi[1] + 1)))


def _out(**kw):
    base = dict(
        Gamma1=10.0,
        Gamma2=-10.0,
        lambda1_hat=0.0,
        lambda2_hat=0.0,
        h1=0.25,
        h2=0.25,
        h3=0.25,
        h4=0.25,
        premise_violation=False,
        saturated1=False,
        saturated2=False,
        xi1=1e-3,
        xi2=-2e-3,
        e1=0.5,
        e2=-0.25,
        dG1=1.0,
        dG2=1.0,
    )
    base.update(kw)
    return PdcOutput(**base)


# (saturated1, dG1, saturated2, dG2, frozen): Gamma1 = +10, Gamma2 = -10
WINDUP = [
    (False, 1.0, False, 1.0, False),
    (True, 1.0, False, 1.0, True),  # axis 1 saturated, integration pushes it further
    (True, -1.0, False, 1.0, False),  # saturated but integration pulls it back
    (False, 1.0, True, -1.0, True),  # axis 2 (negative command) pushed further
    (False, 1.0, True, 1.0, False),
    (True, 0.0, True, 0.0, False),  # no push at all
]


@pytest.mark.parametrize("s1, d1, s2, d2, frozen", WINDUP)
def test_pdc_commit_conditional_integration(s1, d1, s2, d2, frozen):
    """Explicit Euler from the step-start xi with e = q_ref - q, frozen on both axes when a
    saturated axis' integration pushes its command further; violations counted; t advanced."""
    ctrl = PdcController(_random_gains(), mode="paper")
    ctrl.set_state((1.0, 9.0, 9.0, False, 2))
    out = _out(saturated1=s1, dG1=d1, saturated2=s2, dG2=d2, premise_violation=True)
    ctrl.commit(0.01, out)
    k = 0.0 if frozen else 0.01
    assert ctrl.xi1 == pytest.approx(1e-3 + k * 0.5, abs=1e-15)
    assert ctrl.xi2 == pytest.approx(-2e-3 - k * 0.25, abs=1e-15)
    assert ctrl.started is True and ctrl.violations == 3
    assert ctrl.t == pytest.approx(1.01, rel=1e-15)
    ctrl.commit(0.01, out._replace(premise_violation=False))
    assert ctrl.violations == 3


def test_pdc_gains_from_dict_reads_the_json():
    d = json.loads(GAINS_JSON.read_text())["designs"][0]
    g = PdcGains.from_dict(d)
    lb = d["lambda_bounds"]
    assert (g.omega, g.lo1, g.hi1, g.lo2, g.hi2) == (
        d["omega"],
        lb["lo1"],
        lb["hi1"],
        lb["lo2"],
        lb["hi2"],
    )
    assert np.array(g.F).tolist() == [rule["F"] for rule in d["rules"]]
    assert all(type(v) is float for Fi in g.F for row in Fi for v in row)
    ints = dict(d, omega=20, lambda_bounds=dict(lo1=-1, hi1=2, lo2=-3, hi2=4))
    assert [type(v) for v in PdcGains.from_dict(ints)[:5]] == [float] * 5


@pytest.mark.parametrize("cut", ["rules", "rows", "cols"])
def test_pdc_gains_from_dict_refuses_a_wrong_shape(cut):
    d = json.loads(GAINS_JSON.read_text())["designs"][0]
    rules = [dict(r) for r in d["rules"]]
    if cut == "rules":
        rules = rules[:3]
    elif cut == "rows":
        rules[2]["F"] = rules[2]["F"][:1]
    else:
        rules[3]["F"] = [rules[3]["F"][0], rules[3]["F"][1][:5]]
    with pytest.raises(ControllerError) as err:
        PdcGains.from_dict(dict(d, rules=rules))
    assert str(err.value) == "PDC gains: expected 4 rules of 2x6 gains"


def _model(body):
    return ", ".join(
        f"{n}={getattr(body, n)!r}" for n in ("a", "m1", "m2", "ms1", "ms2", "J1", "J2")
    )


def test_pdc_refuses_a_command_that_overflows_naming_everything():
    ctrl = PdcController(_random_gains())
    s = (0.07, 0.148, 1e155, -0.2, 0.0702, 0.1475, 0.12, -0.19, 0.3, -0.4, 3.0, -2.0)
    with pytest.raises(ControllerError) as err:
        ctrl.compute(*s)
    msg = str(err.value)
    inputs = ", ".join(f"{n}={v!r}" for n, v in zip(control._PDC_NAMES, s))
    assert msg.startswith("PDC law: the command is not finite (")
    assert f") at the finite inputs {inputs}, with the nominal model {_model(ctrl.body)}: " in msg
    assert msg.endswith(
        "inputs or parameters beyond what the law's arithmetic can hold (allowed: values of "
        "a robot's scale, for which the command is finite)"
    )
    got = msg.split("(", 1)[1].split(") at the finite", 1)[0]
    # only the non-finite results are named, each with its value
    for part in got.split(", "):
        name, value = part.rsplit("=", 1)
        assert name in (
            "Gamma1 (unsaturated)",
            "Gamma2 (unsaturated)",
            "lambda1_hat",
            "lambda2_hat",
        )
        assert not math.isfinite(float(value))
    assert "lambda1_hat=" in got


def test_ctc_refuses_a_command_that_overflows_naming_everything():
    ctrl = CtcController(20.0)
    s = (0.07, 0.148, 0.1, 1e160, 0.0702, 0.1475, 0.12, -0.19, 0.3, -0.4)
    with pytest.raises(ControllerError) as err:
        ctrl.compute(*s)
    msg = str(err.value)
    inputs = ", ".join(f"{n}={v!r}" for n, v in zip(control._NAMES, s))
    assert msg.startswith("CTC law: the command is not finite (Gamma")
    assert f") at the finite inputs {inputs}, with the nominal model {_model(ctrl.body)}: " in msg
    got = msg.split("(", 1)[1].split(") at the finite", 1)[0]
    for part in got.split(", "):
        name, value = part.rsplit("=", 1)
        assert name in ("Gamma1 (unsaturated)", "Gamma2 (unsaturated)")
        assert not math.isfinite(float(value))


@pytest.mark.parametrize("i", range(12))
@pytest.mark.parametrize("bad", [math.nan, math.inf, True, "1"])
def test_pdc_refuses_a_non_finite_input_by_name(i, bad):
    s = list(STATES[0])
    s[i] = bad
    with pytest.raises(ControllerError) as err:
        PdcController(_random_gains()).compute(*s)
    assert str(err.value) == f"input {control._PDC_NAMES[i]}={bad!r}: must be a finite real number"


def test_check_inputs_accepts_ints_and_finite_floats():
    control._check_inputs((1, 2.0, -3), ("a", "b", "c"))
    control._check_inputs((1.0, 2.0), ("a", "b"))


def test_sat_is_symmetric_and_closed():
    assert [control._sat(v, 2.0) for v in (-3.0, -2.0, -1.0, 0.0, 2.0, 2.5)] == [
        -2.0,
        -2.0,
        -1.0,
        0.0,
        2.0,
        2.0,
    ]


# -- CTC -----------------------------------------------------------------------------------


def test_ctc_gains_place_a_triple_pole():
    Kp, Kd, Ki = ctc_gains(7.0)
    assert np.poly([-7.0] * 3).tolist() == pytest.approx([1.0, Kd, Kp, Ki], rel=1e-14)
    assert ctc_gains(5e102)[2] == 5e102**3


@pytest.mark.parametrize(
    "omega, message",
    [
        (0.0, "omega=0.0 rad/s: allowed: > 0 and finite"),
        (-2.0, "omega=-2.0 rad/s: allowed: > 0 and finite"),
        (math.inf, "omega=inf rad/s: allowed: > 0 and finite"),
        (math.nan, "omega=nan rad/s: allowed: > 0 and finite"),
        (
            1e103,
            "omega=1e+103 rad/s: the PID gains overflow (Ki = omega^3 = inf); allowed: "
            "0 < omega <= 5e102 rad/s",
        ),
    ],
)
def test_ctc_gains_refusals(omega, message):
    with pytest.raises(ControllerError) as err:
        ctc_gains(omega)
    assert str(err.value) == message


GAINS6 = (400.0, 30.0, 2000.0, 900.0, 45.0, 5000.0)


def _ctc_reference(ctrl, s, z, K):
    q1, q2, dq1, dq2, r1, r2, dr1, dr2, ar1, ar2 = s
    Kp1, Kd1, Ki1, Kp2, Kd2, Ki2 = K
    e = np.array([r1 - q1, r2 - q2])
    v = np.array(
        [
            ar1 + Kd1 * (dr1 - dq1) + Kp1 * e[0] + Ki1 * z[0],
            ar2 + Kd2 * (dr2 - dq2) + Kp2 * e[1] + Ki2 * z[1],
        ]
    )
    body = nominal_body(ctrl.params)
    u = np.array(inverse_dynamics(body, q1, q2, dq1, dq2, *v))
    # the integrator's share of dGamma/dt: M(q) Ki e (inverse dynamics is affine in v)
    m = np.array(inverse_dynamics(body, q1, q2, dq1, dq2, v[0] + Ki1 * e[0], v[1] + Ki2 * e[1]))
    return u, e, m - u


@pytest.mark.parametrize("gains", [None, GAINS6])
@pytest.mark.parametrize("s", [st[:10] for st in STATES])
@pytest.mark.parametrize("Gm", [1e6, 5.0])
def test_ctc_law_is_the_formula_per_axis(gains, s, Gm):
    ctrl = CtcController(12.0, Gamma_max=Gm, gains=gains)
    K = gains or ctc_gains(12.0) * 2
    ctrl.set_state((0.0, 3e-4, -5e-4))
    u, e, dG = _ctc_reference(ctrl, s, (3e-4, -5e-4), K)
    out = ctrl.compute(*s)
    assert (out.Gamma1, out.Gamma2) == pytest.approx(tuple(np.clip(u, -Gm, Gm)), rel=1e-12)
    assert (out.saturated1, out.saturated2) == tuple(bool(abs(x) > Gm) for x in u)
    assert (out.e1, out.e2) == pytest.approx(tuple(e), rel=1e-12)
    assert (out.dG1, out.dG2) == pytest.approx(tuple(dG), rel=1e-7, abs=1e-9)


def test_ctc_defaults_and_axis_gains():
    c = CtcController(10)
    assert c.omega == 10.0 and type(c.omega) is float
    assert (c.Kp, c.Kd, c.Ki) == (300.0, 30.0, 1000.0) == (c.Kp2, c.Kd2, c.Ki2)
    assert c.Gamma_max == 50.0 and c.params == NOMINAL.nominal()
    assert c.get_state() == (0.0, 0.0, 0.0)
    c = CtcController(10, gains=[1, 2, 3, 4, 5, 0])
    assert (c.Kp, c.Kd, c.Ki, c.Kp2, c.Kd2, c.Ki2) == (1.0, 2.0, 3.0, 4.0, 5.0, 0.0)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (
            dict(gains=(1.0,) * 5),
            "CTC gains: expected 6 values ('Kp[1]', 'Kd[1]', 'Ki[1]', 'Kp[2]', 'Kd[2]', "
            "'Ki[2]'), got 5",
        ),
        (
            dict(gains=(1.0, 1.0, 1.0, 1.0, -0.5, 1.0)),
            "CTC gain Kd[2]=-0.5: allowed: finite and >= 0",
        ),
        (dict(gains=(math.nan,) + (1.0,) * 5), "CTC gain Kp[1]=nan: allowed: finite and >= 0"),
        (dict(gains=(1.0,) * 5 + (math.inf,)), "CTC gain Ki[2]=inf: allowed: finite and >= 0"),
        (dict(Gamma_max=0.0), "Gamma_max=0.0 N: allowed: > 0 and finite"),
        (dict(Gamma_max=math.inf), "Gamma_max=inf N: allowed: > 0 and finite"),
        (dict(Gamma_max=-3), "Gamma_max=-3 N: allowed: > 0 and finite"),
    ],
)
def test_ctc_refusals(kwargs, message):
    with pytest.raises(ControllerError) as err:
        CtcController(10.0, **kwargs)
    assert str(err.value) == message


def test_ctc_state_round_trip():
    c = CtcController(10.0)
    c.set_state((1, 2, 3))
    assert c.get_state() == (1.0, 2.0, 3.0)
    assert [type(v) for v in c.get_state()] == [float] * 3
    c.reset()
    assert c.get_state() == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("s1, d1, s2, d2, frozen", WINDUP)
def test_ctc_commit_conditional_integration(s1, d1, s2, d2, frozen):
    c = CtcController(10.0)
    c.set_state((2.0, 1e-3, -2e-3))
    out = CtcOutput(10.0, -10.0, s1, s2, 0.5, -0.25, d1, d2)
    c.commit(0.01, out)
    k = 0.0 if frozen else 0.01
    assert c.get_state() == pytest.approx((2.01, 1e-3 + k * 0.5, -2e-3 - k * 0.25), abs=1e-15)


def test_commands_on_vectors_equal_the_scalar_law():
    s = STATES[1]
    p = PdcController(_random_gains())
    cmd = p.command(s[0:2], s[2:4], s[4:6], s[6:8], s[8:10], s[10:12])
    out = p.compute(*s)
    assert cmd.output == out
    assert cmd.Gamma.tolist() == [out.Gamma1, out.Gamma2]
    assert cmd.lambda_hat.tolist() == [out.lambda1_hat, out.lambda2_hat]
    assert cmd.h.tolist() == [out.h1, out.h2, out.h3, out.h4]
    c = CtcController(10.0)
    cc = c.command(s[0:2], s[2:4], s[4:6], s[6:8], s[8:10])
    assert cc.output == c.compute(*s[:10])
    assert cc.Gamma.tolist() == [cc.output.Gamma1, cc.output.Gamma2]


@pytest.mark.parametrize(
    "k, name, unit", [(0, "q", "m"), (2, "q_ref", "m"), (5, "Gamma_prev", "N")]
)
def test_commands_name_a_wrong_vector(k, name, unit):
    args = [(0.07, 0.148), (0.0, 0.0), (0.07, 0.148), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)]
    args[k] = (1.0, 2.0, 3.0)
    with pytest.raises(ValueError) as err:
        PdcController(_random_gains()).command(*args)
    assert str(err.value) == f"{name}: expected shape (2,) [{unit}], got (3,)"


def _manual_loop(ctrl, h, n):
    """The documented Gauss-Seidel order, written out: trajectory(t) -> controller (plant
    outputs at t, Gamma_prev = the plant's applied force) -> plant.step -> commit."""
    from biglide.plant import AugmentedPlant
    from biglide.trajectory import CircleTrajectory

    tr = CircleTrajectory(a=NOMINAL.a)
    p0 = tr.evaluate(0.0)
    plant = AugmentedPlant(NOMINAL, p0.x_ref, p0.y_ref)
    is_pdc = isinstance(ctrl, PdcController)
    err, g1, g2, hs = [], [], [], []
    for k in range(n + 1):
        r = tr.evaluate(k * h)
        err.append(math.hypot(plant.x - tr.xc, plant.y - tr.yc) - tr.radius)
        args = (plant.q1, plant.q2, plant.dq1, plant.dq2) + (
            r.q1_ref,
            r.q2_ref,
            r.dq1_ref,
            r.dq2_ref,
            r.ddq1_ref,
            r.ddq2_ref,
        )
        if is_pdc:
            out = ctrl.compute(*args, plant.Gamma1_applied, plant.Gamma2_applied)
            hs.append((out.h1, out.h2, out.h3, out.h4))
        else:
            out = ctrl.compute(*args)
        g1.append(out.Gamma1)
        g2.append(out.Gamma2)
        if k < n:
            plant.step(h, out.Gamma1, out.Gamma2)
            ctrl.commit(h, out)
    return err, g1, g2, hs


@pytest.mark.parametrize(
    "make",
    [
        lambda: CtcController(20.0),
        lambda: PdcController(PdcGains.from_dict(json.loads(GAINS_JSON.read_text())["designs"][0])),
    ],
)
def test_closed_loop_order_and_metrics(make):
    h, n = 2e-3, 12
    res = closed_loop(make(), h=h, t_end=n * h)
    err, g1, g2, hs = _manual_loop(make(), h, n)
    assert res.t == [k * h for k in range(n + 1)]
    assert res.radial_error == err and res.Gamma1 == g1 and res.Gamma2 == g2
    assert res.memberships == hs
    assert res.max_radial_error == max(abs(e) for e in err)
    assert res.IAE == pytest.approx(sum(abs(e) * h for e in err[:-1]), rel=1e-12)
    assert res.ISV == pytest.approx(
        sum((a * a + b * b) * h for a, b in zip(g1[:-1], g2[:-1])), rel=1e-12
    )
    assert res.ISV > 0 and res.max_radial_error > 0


def test_closed_loop_counts_the_pdc_premise_violations():
    """A premise bound far inside the robot's range: every committed step violates it."""
    d = json.loads(GAINS_JSON.read_text())["designs"][0]
    g = PdcGains.from_dict(d)._replace(lo1=-1e-3, hi1=1e-3)
    ctrl = PdcController(g)
    res = closed_loop(ctrl, h=2e-3, t_end=10 * 2e-3)
    assert res.premise_violations == ctrl.violations == 10
    assert closed_loop(CtcController(20.0), h=2e-3, t_end=0.004).premise_violations == 0
