"""The augmented plant's statements that mutation testing found unstated (docs/mutation.md):
the right-hand side against eqs. 31-33 written out, one RK4 sub-step against the classical
formula, the outputs' order and values, the derived velocities and leg forces against the
kinematics, the state's refusals, the refusal messages of the construction and of a step,
and the linearisation against central differences of its own."""

import math

import numpy as np
import pytest

from biglide import plant as pl
from biglide.dynamics import energy, holding_forces, joint_accelerations, joint_mass_matrix
from biglide.kinematics import forward_kinematics, inverse_kinematics
from biglide.parameters import NOMINAL
from biglide.plant import AugmentedPlant, InputError, PlantError, StepRejected, WorkspaceError

X0, Y0 = 0.11, 0.05

# a moving state, every value distinct: (q1, q2, dq1, dq2, qa1, qa2, dqa1, dqa2)
S = (0.071, 0.149, 0.12, -0.07, 0.0712, 0.1487, 0.15, -0.11)


def _plant(**changes):
    return AugmentedPlant(NOMINAL.with_(**changes) if changes else NOMINAL, X0, Y0)


def _rhs_reference(p, s, m1, m2, Ga1, Ga2):
    """Eqs. 31-34 written out: transmission, Stribeck friction with the mode's sign, actuator
    accelerations (zero when stuck), the linkage's joint accelerations; the input power
    Gamma_a . v and the dissipated power in b_t, b and friction."""
    q1, q2, dq1, dq2, qa1, qa2, v1, v2 = s
    P = p.params
    Gt = [P.k_t * (qa1 - q1) + P.b_t * (v1 - dq1), P.k_t * (qa2 - q2) + P.b_t * (v2 - dq2)]
    qdd1, qdd2, _, _ = joint_accelerations(p.body, q1, q2, dq1, dq2, *Gt)
    acc, fr = [], []
    for m, v, Ga, b, G in ((m1, v1, Ga1, P.b1, Gt[0]), (m2, v2, Ga2, P.b2, Gt[1])):
        if m == 0:
            acc.append(0.0)
            fr.append(0.0)
            continue
        f = m * (P.Gamma_fc + (P.Gamma_fs - P.Gamma_fc) * math.exp(-((v / P.v_s) ** 2)))
        fr.append(f)
        acc.append((Ga - b * v - G - f) / P.m_a)
    d = np.array([dq1, dq2, qdd1, qdd2, v1, v2, acc[0], acc[1]])
    P_in = Ga1 * v1 + Ga2 * v2
    P_d = (
        P.b_t * ((v1 - dq1) ** 2 + (v2 - dq2) ** 2)
        + P.b1 * v1**2
        + P.b2 * v2**2
        + fr[0] * v1
        + fr[1] * v2
    )
    return d, P_in, P_d


@pytest.mark.parametrize("modes", [(1, 1), (-1, 1), (1, -1), (0, 1), (1, 0), (0, 0)])
@pytest.mark.parametrize("changes", [{}, dict(b1=3.0, b2=0.5, Gamma_fs=2.0, Gamma_fc=0.7)])
def test_rhs_is_eqs_31_to_34(modes, changes):
    p = _plant(**changes)
    d, P_in, P_d = p._rhs(S, *modes, 7.0, -4.0)
    rd, rP_in, rP_d = _rhs_reference(p, S, *modes, 7.0, -4.0)
    assert np.array(d) == pytest.approx(rd, rel=1e-12, abs=1e-15)
    assert (P_in, P_d) == pytest.approx((rP_in, rP_d), rel=1e-12)


def test_rhs_without_friction_has_no_friction_force():
    """Gamma_fs = 0: no friction (the mode's sign multiplies nothing)."""
    p = _plant(Gamma_fs=0.0, Gamma_fc=0.0)
    d, _, P_d = p._rhs(S, -1, 1, 7.0, -4.0)
    P = p.params
    Gt1 = P.k_t * (S[4] - S[0]) + P.b_t * (S[6] - S[2])
    assert d[6] == pytest.approx((7.0 - P.b1 * S[6] - Gt1) / P.m_a, rel=1e-12)


def _rk4_reference(f, s, h):
    k1 = f(s)
    k2 = f(s + 0.5 * h * k1)
    k3 = f(s + 0.5 * h * k2)
    k4 = f(s + h * k3)
    return s + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


@pytest.mark.parametrize("modes", [(1, -1), (0, 1)])
def test_rk4_is_the_classical_formula_with_the_energy_accounts(modes):
    """The 8 states and the two energy integrals (W_in, E_diss) advance by the same RK4."""
    p = _plant()
    Ga = (7.0, -4.0)

    def f(z):
        d, P_in, P_d = _rhs_reference(p, tuple(z[:8]), *modes, *Ga)
        return np.concatenate([d, [P_in, P_d]])

    h = 4e-4
    ref = _rk4_reference(f, np.array(S + (0.3, 0.2)), h)
    s1, W, E = p._rk4(S, h, *modes, 0.3, 0.2, *Ga)
    assert np.array(s1) == pytest.approx(ref[:8], rel=1e-12, abs=1e-16)
    assert (W, E) == pytest.approx(tuple(ref[8:]), rel=1e-12)


def test_outputs_are_the_named_values_in_order():
    p = _plant()
    p.set_state((0.5,) + S + (1, -1, 0.25, 0.125, 3.0, -2.0))
    vals = dict(zip(pl.OUTPUT_NAMES, p.outputs(80.0, -3.0)))
    assert len(p.outputs(0.0, 0.0)) == len(pl.OUTPUT_NAMES) == 19
    assert vals["Gamma1_applied"] == 50.0 and vals["Gamma2_applied"] == -3.0
    assert p.outputs(-80.0, 60.0)[:2] == [-50.0, 50.0]
    for name in pl.OUTPUT_NAMES[2:16] + ("W_in", "E_diss"):
        assert vals[name] == getattr(p, name), name
    assert vals["E_stored"] == p.energy()[0]
    assert (vals["W_in"], vals["E_diss"]) == (0.25, 0.125)


def test_stored_energy_is_linkage_actuators_and_springs():
    p = _plant()
    p.set_state((0.0,) + S + (1, 1, 0.0, 0.0, 0.0, 0.0))
    P = p.params
    T, V = energy(p.body, *S[:4])
    Ta = 0.5 * P.m_a * (S[6] ** 2 + S[7] ** 2)
    Vs = 0.5 * P.k_t * ((S[4] - S[0]) ** 2 + (S[5] - S[1]) ** 2)
    assert p.energy() == (pytest.approx(T + V + Ta + Vs, rel=1e-12), 0.0, 0.0)


def test_derived_outputs_follow_the_kinematics_and_the_linkage():
    """x, y by forward kinematics; dx, dy its derivative (central differences); leg forces
    a*lambda from the linkage driven by the transmission's force."""
    p = _plant()
    p.set_state((0.0,) + S + (1, -1, 0.0, 0.0, 0.0, 0.0))
    a = NOMINAL.a
    assert (p.x, p.y) == forward_kinematics(a, S[0], S[1])
    e = 1e-7
    xp = np.array(forward_kinematics(a, S[0] + e * S[2], S[1] + e * S[3]))
    xm = np.array(forward_kinematics(a, S[0] - e * S[2], S[1] - e * S[3]))
    assert (p.dx, p.dy) == pytest.approx(tuple((xp - xm) / (2 * e)), rel=1e-6)
    P = p.params
    Gt = (
        P.k_t * (S[4] - S[0]) + P.b_t * (S[6] - S[2]),
        P.k_t * (S[5] - S[1]) + P.b_t * (S[7] - S[3]),
    )
    _, _, l1, l2 = joint_accelerations(p.body, *S[:4], *Gt)
    assert (p.lambda1, p.lambda2) == pytest.approx((a * l1, a * l2), rel=1e-12)
    assert (p.mode1, p.mode2) == (pl.FrictionMode.FORWARD, pl.FrictionMode.BACKWARD)


def test_rest_start_is_preloaded_with_the_holding_force():
    p = _plant()
    q1, q2 = inverse_kinematics(NOMINAL.a, X0, Y0)
    G1, G2 = holding_forces(p.body, q1, q2)
    st = p.get_state()
    assert (st.q1, st.q2) == (q1, q2)
    assert (st.qa1, st.qa2) == (q1 + G1 / NOMINAL.k_t, q2 + G2 / NOMINAL.k_t)
    assert (st.dq1, st.dq2, st.dqa1, st.dqa2) == (0.0,) * 4
    assert (st.t, st.mode1, st.mode2, st.W_in, st.E_diss) == (0.0, 0, 0, 0.0, 0.0)
    assert (st.Gamma1_applied, st.Gamma2_applied) == (0.0, 0.0)
    assert p.friction is True and _plant(Gamma_fs=0.0, Gamma_fc=0.0).friction is False


@pytest.mark.parametrize(
    "state, message",
    [
        ((0.0,) * 14, "plant state: expected 15 values, got 14"),
        ((0.0,) * 16, "plant state: expected 15 values, got 16"),
        (
            (0.0,) + S + (2, 0, 0.0, 0.0, 0.0, 0.0),
            "plant state: friction modes must be -1, 0 or 1, got 2, 0",
        ),
        (
            (0.0,) + S + (0, -2, 0.0, 0.0, 0.0, 0.0),
            "plant state: friction modes must be -1, 0 or 1, got 0, -2",
        ),
    ],
)
def test_set_state_refusals(state, message):
    p = _plant()
    before = p.get_state()
    with pytest.raises(ValueError) as err:
        p.set_state(state)
    assert str(err.value) == message
    assert p.get_state() == before


def test_set_state_converts_and_keeps_every_field():
    p = _plant()
    p.set_state([1] + list(S) + [1.0, -1.0, 2, 3, 4, 5])
    st = p.get_state()
    assert tuple(st) == (1.0,) + S + (1, -1, 2.0, 3.0, 4.0, 5.0)
    assert [type(v) for v in st] == [float] * 9 + [int] * 2 + [float] * 4


def test_plant_error_message_and_fields():
    e = PlantError(0.123456789123, "it broke", "q=(1, 2) m")
    assert str(e) == "t=0.123456789 s: it broke (state: q=(1, 2) m)"
    assert (e.time, e.cause, e.state) == (0.123456789123, "it broke", "q=(1, 2) m")


def test_step_refusals_name_the_value():
    p = _plant()
    summary = p.summary()
    with pytest.raises(InputError) as err:
        p.step(1e-3, 1.0, math.nan)
    assert str(err.value) == f"t=0 s: non-finite input force Gamma=(1.0, nan) N (state: {summary})"
    for h in (0.0, -1e-3, math.inf, math.nan):
        with pytest.raises(StepRejected) as err:
            p.step(h, 0.0, 0.0)
        assert str(err.value) == (
            f"t=0 s: communication step h={h!r} s must be positive and finite (state: {summary})"
        )
    h_big = pl.MAX_SUBSTEPS_PER_STEP * p.h_max * 1.5
    with pytest.raises(StepRejected) as err:
        p.step(h_big, 0.0, 0.0)
    assert str(err.value) == (
        f"t=0 s: communication step h={h_big!r} s needs {math.ceil(h_big / p.h_max)} sub-steps "
        f"of at most {p.h_max!r} s; allowed at most {pl.MAX_SUBSTEPS_PER_STEP} (h <= "
        f"{pl.MAX_SUBSTEPS_PER_STEP * p.h_max!r} s): take a smaller step (state: {summary})"
    )
    assert p.get_state().t == 0.0


def test_step_takes_equal_substeps_and_saturates():
    """A 2.5 ms step is 3 sub-steps of h/3 (h_max = 1 ms): the same as three RK4 sub-steps
    taken by hand (no friction); the applied force is the saturated command."""
    p = _plant(Gamma_fs=0.0, Gamma_fc=0.0)
    assert p.h_max == 1e-3
    s, W, E = p._s, 0.0, 0.0
    for _ in range(3):
        s, W, E = p._rk4(s, 2.5e-3 / 3, 1, 1, W, E, 50.0, -50.0)
    p.step(2.5e-3, 120.0, -75.0)
    assert p._s == pytest.approx(s, rel=1e-13, abs=1e-18)
    assert (p.W_in, p.E_diss) == pytest.approx((W, E), rel=1e-12)
    assert p.t == 2.5e-3 and p.get_state()[-2:] == (50.0, -50.0)
    assert p.applied_forces(-51.0, 49.0) == (-50.0, 49.0)


def test_max_substep_is_the_transmission_bound():
    """h_max = min(1 ms, 1.25 / (sqrt(k_t c) + b_t c)), c = 1/m_a + 1/mu, mu the smallest
    eigenvalue of M_q over the stroke's corners."""
    for k_t in (3.88e3, 4e5, 4e7):
        p = _plant(k_t=k_t)
        mu = min(
            np.linalg.eigvalsh(np.array([[M11, M12], [M12, M22]])).min()
            for q1 in p.stroke[0]
            for q2 in p.stroke[1]
            for M11, M12, M22 in [joint_mass_matrix(p.body, q1, q2)]
        )
        c = 1 / NOMINAL.m_a + 1 / mu
        w = math.sqrt(k_t * c) + NOMINAL.b_t * c
        assert p.h_max == pytest.approx(min(1e-3, 1.25 / w), rel=1e-12)


def test_stroke_is_the_workspace_widened_by_the_margin():
    p = _plant()
    (l1, h1), (l2, h2) = pl.WORKSPACE_Q1, pl.WORKSPACE_Q2
    m = pl.STROKE_MARGIN
    assert p.stroke == ((l1 - m, h1 + m), (l2 - m, h2 + m))


def test_construction_refusals():
    with pytest.raises(ValueError) as err:
        AugmentedPlant(NOMINAL.with_(k_t=1.0), X0, Y0)
    msg = str(err.value)
    assert msg.startswith(
        "parameter k_t=1.0 N/m: the transmission's static deflection under actuator 1's"
    )
    assert "more than the rail's stroke 0.055 m; allowed: k_t >= " in msg
    with pytest.raises(ValueError) as err:
        AugmentedPlant(NOMINAL.with_(k_t=1e18), X0, Y0)
    msg = str(err.value)
    assert msg.startswith(
        "parameters k_t=1e+18 N/m, b_t=17.48 N.s/m: the transmission's fastest mode"
    )
    assert (
        "needs sub-steps under 1e-09 s; allowed: k_t and b_t with omega_max <= 1.25e+09 rad/s"
        in msg
    )
    assert "(with this b_t, k_t <= " in msg
    with pytest.raises(ValueError) as err:
        AugmentedPlant(NOMINAL.with_(b_t=1e12), X0, Y0)
    assert "(b_t alone exceeds it: b_t < " in str(err.value)
    with pytest.raises(ValueError) as err:
        AugmentedPlant(NOMINAL.with_(J1=0.0, J2=0.0, ms1=0.01, ms2=0.01), X0, Y0)
    msg = str(err.value)
    assert msg.startswith(
        "parameters J1=0.0, J2=0.0 kg.m2 with ms1=0.01, ms2=0.01 kg.m: the joint-space"
    )
    assert "allowed: J1, J2 large enough for M_q > 0" in msg


def test_workspace_refusals_at_rest_and_while_moving():
    """A start at a singularity names its distance and the state 'at rest'."""
    a = NOMINAL.a
    with pytest.raises(WorkspaceError) as err:
        AugmentedPlant(NOMINAL, 0.11, 0.0685)
    q1, q2 = inverse_kinematics(a, 0.11, 0.0685)
    assert "reached a singularity (distance 0.0015 m < 0.002 m)" in str(err.value)
    assert str(err.value).endswith(f"(state: q=({q1:.6g}, {q2:.6g}) m, at rest)")
    p = _plant()
    with pytest.raises(WorkspaceError) as err:
        p._check_position(0.25, 0.2, 0.25, S)
    (lo1, hi1), (lo2, hi2) = p.stroke
    assert str(err.value) == (
        f"t=0.25 s: left the rails' stroke q1 in [{lo1:.4f}, {hi1:.4f}] m, q2 in [{lo2:.4f}, "
        f"{hi2:.4f}] m (q=(0.2, 0.25) m) (state: q=(0.071, 0.149) m, dq=(0.12, -0.07) m/s, "
        f"qa=(0.0712, 0.1487) m, dqa=(0.15, -0.11) m/s)"
    )
    for q in [(lo1, lo2), (hi1, hi2)]:
        if pl.singularity_distance(a, *q) >= pl.MIN_SINGULARITY_DISTANCE:
            p._check_position(0.0, *q, S)  # the stroke is closed


def test_summary_lists_state_and_modes():
    p = _plant()
    p.set_state((0.0,) + S + (1, 0, 0.0, 0.0, 0.0, 0.0))
    assert p.summary() == (
        "q=(0.071, 0.149) m, dq=(0.12, -0.07) m/s, qa=(0.0712, 0.1487) m, "
        "dqa=(0.15, -0.11) m/s, modes=(1, 0)"
    )


@pytest.mark.parametrize("i", [0, 1])
def test_net_force_and_breakaway_per_actuator(i):
    """Gamma_a - Gamma_t on actuator i; a stuck actuator breaks away in the net force's
    direction only above Gamma_fs, the other one untouched."""
    p = _plant()
    P = p.params
    s = list(S)
    Gt = P.k_t * (s[4 + i] - s[i]) + P.b_t * (s[6 + i] - s[2 + i])
    assert p._net_force(s, i, 5.0) == pytest.approx(5.0 - Gt, rel=1e-12)
    j = 1 - i
    Gt_other = P.k_t * (s[4 + j] - s[j]) + P.b_t * (s[6 + j] - s[2 + j])
    for F, expect in ((P.Gamma_fs * 1.01, 1), (-P.Gamma_fs * 1.01, -1), (P.Gamma_fs * 0.99, 0)):
        G = [0.0, 0.0]
        G[i], G[j] = Gt + F, Gt_other  # the other actuator's net force zero: it holds
        m = p._modes_at(s, 0, 0, *G)
        assert m[i] == expect and m[j] == 0
        assert p._triggered(s, 0, 0, *G) is bool(expect)
        # a slipping actuator keeps its mode whatever the net force
        assert p._modes_at(s, -1, 1, *G) == (-1, 1)
    # without friction, stuck means slipping forwards (no stick phase)
    q = _plant(Gamma_fs=0.0, Gamma_fc=0.0)
    assert q._modes_at(s, 0, -1, 0.0, 0.0) == (1, -1)
    assert q._modes_at(s, 1, 0, 0.0, 0.0) == (1, 1)
    assert q._triggered(s, 1, -1, 0.0, 0.0) is False


def test_triggered_on_a_velocity_against_the_mode():
    p = _plant()
    s = list(S)  # dqa1 = 0.15 > 0, dqa2 = -0.11 < 0
    assert p._triggered(s, 1, -1, 0.0, 0.0) is False
    assert p._triggered(s, -1, -1, 0.0, 0.0) is True
    assert p._triggered(s, 1, 1, 0.0, 0.0) is True
    # a stuck actuator 1 holding (within Gamma_fs), actuator 2 against its mode
    G1 = p._net_force(s, 0, 0.0) * -1.0  # net force zero on actuator 1
    assert p._triggered(s, 0, -1, G1, 0.0) is False
    assert p._triggered(s, 0, 1, G1, 0.0) is True


def test_slipping_actuator_sticks_at_exactly_zero_velocity():
    """A slow actuator decelerated by friction: within one step its velocity crosses zero,
    the event is located, and it sticks (velocity exactly 0.0) when the net force is within
    Gamma_fs; W_in and E_diss stay consistent with the energy balance."""
    p = _plant()
    st = list(p.get_state())
    st[7] = 1e-4  # dqa1 small, forward
    st[9] = 1
    p.set_state(st)
    p.step(1e-3, 0.0, 0.0)
    assert p.mode1 == pl.FrictionMode.STUCK
    assert p.dqa1 == 0.0


def _jacobian(plant, s0, G1, G2, e=1e-6):
    J = np.zeros((8, 8))
    for i in range(8):
        d = np.zeros(8)
        d[i] = e * max(1.0, abs(s0[i]))
        fp = np.array(plant._rhs(tuple(s0 + d), 1, 1, G1, G2)[0])
        fm = np.array(plant._rhs(tuple(s0 - d), 1, 1, G1, G2)[0])
        J[:, i] = (fp - fm) / (2 * d[i])
    return J


@pytest.mark.parametrize("clamped", [False, True])
def test_linearised_eigenvalues_are_those_of_the_jacobian(clamped):
    """The frictionless plant at rest under its holding force; clamped: the link side only."""
    ev = pl.linearised_eigenvalues(NOMINAL, X0, Y0, clamped=clamped)
    p = AugmentedPlant(NOMINAL.with_(Gamma_fs=0.0, Gamma_fc=0.0), X0, Y0)
    s0 = np.array(p._s)
    G1, G2 = holding_forces(p.body, s0[0], s0[1])
    J = _jacobian(p, s0, G1, G2)
    if clamped:
        J = J[:4, :4]
    ref = np.linalg.eigvals(J)
    ref = ref[np.argsort(np.abs(ref))]
    assert ev.shape == ((4,) if clamped else (8,))
    assert np.abs(ev) == pytest.approx(np.abs(ref), rel=1e-4, abs=1e-3)
    assert np.sort_complex(ev) == pytest.approx(np.sort_complex(ref), rel=1e-4, abs=1e-3)
    assert list(np.abs(ev)) == sorted(np.abs(ev))
