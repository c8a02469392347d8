"""Augmented plant (Appendix 2): stick/slip, energy balance, stiff limit, initial state, errors."""

import math

import pytest

from biglide.dynamics import holding_forces, joint_accelerations, linkage_body, nominal_body
from biglide.kinematics import forward_kinematics, workspace_centre
from biglide.parameters import Parameters
from biglide.plant import AugmentedPlant, InputError, StepRejected, WorkspaceError

P = Parameters()
X0 = workspace_centre(P.a)


def hold(p=P):
    q1, q2 = 0.072, 0.147
    return holding_forces(linkage_body(p), q1, q2)


def test_initial_state_is_consistent_rest():
    pl = AugmentedPlant(P, *X0)
    assert (pl.q1, pl.q2) == pytest.approx((0.072, 0.147), abs=1e-15)
    assert (pl.dq1, pl.dq2, pl.dqa1, pl.dqa2) == (0.0, 0.0, 0.0, 0.0)
    assert (pl.mode1, pl.mode2) == (0, 0)  # stuck
    # springs carry the static load of the linkage
    Gt = (P.k_t * (pl.qa1 - pl.q1), P.k_t * (pl.qa2 - pl.q2))
    qdd1, qdd2, _, _ = joint_accelerations(pl.body, pl.q1, pl.q2, 0, 0, *Gt)
    assert abs(qdd1) < 1e-12 and abs(qdd2) < 1e-12
    assert (pl.x, pl.y) == pytest.approx(forward_kinematics(P.a, pl.q1, pl.q2), abs=1e-15)
    assert pl.lambda1 > 0 and pl.lambda2 > 0


def test_stick_below_breakaway_is_exactly_still():
    """Net actuator force within Gamma_fs: the actuator does not move at all (no creep)."""
    G = hold()
    pl = AugmentedPlant(P, *X0)
    qa0 = (pl.qa1, pl.qa2)
    for G1, G2 in ((0.0, 0.0), (G[0] + 1.4, G[1] - 1.4), (G[0] - 1.4, G[1] + 1.0)):
        for _ in range(200):
            pl.step(1e-3, G1, G2)
        assert (pl.qa1, pl.qa2) == qa0 and (pl.dqa1, pl.dqa2) == (0.0, 0.0)
        assert (pl.mode1, pl.mode2) == (0, 0)
        assert abs(pl.dq1) < 1e-9 and abs(pl.q1 - 0.072) < 1e-9


def test_breakaway_above_static_friction():
    G = hold()
    pl = AugmentedPlant(P, *X0)
    pl.step(1e-3, G[0] + 1.6, G[1])
    assert pl.mode1 == 1 and pl.dqa1 > 0 and pl.mode2 == 0 and pl.dqa2 == 0.0
    for _ in range(50):
        pl.step(1e-3, G[0] + 1.6, G[1])
    assert pl.qa1 > AugmentedPlant(P, *X0).qa1 + 1e-6


def test_friction_force_never_exceeds_static_level_and_sticks_again():
    """A pulse then rest: the actuators slip, stop, and stick with |Gamma - Gamma_t| <= Gamma_fs."""
    G = hold()
    pl = AugmentedPlant(P, *X0)
    stuck_seen, slip_seen = False, False
    for i in range(400):
        t = i * 1e-3
        u = 3.0 * math.sin(2 * math.pi * 4 * t) if t < 0.25 else 0.0
        pl.step(1e-3, G[0] + u, G[1] - u)
        for qa, dqa, q, dq, mode, Gi in (
            (pl.qa1, pl.dqa1, pl.q1, pl.dq1, pl.mode1, G[0] + u),
            (pl.qa2, pl.dqa2, pl.q2, pl.dq2, pl.mode2, G[1] - u),
        ):
            Gt = P.k_t * (qa - q) + P.b_t * (dqa - dq)
            if mode == 0:
                stuck_seen = True
                assert dqa == 0.0
                assert abs(Gi - Gt) <= P.Gamma_fs + 1e-9
            else:
                slip_seen = True
                Ff = P.Gamma_fc + (P.Gamma_fs - P.Gamma_fc) * math.exp(-((dqa / P.v_s) ** 2))
                assert Ff <= P.Gamma_fs
    assert stuck_seen and slip_seen
    assert (pl.mode1, pl.mode2) == (0, 0) and (pl.dqa1, pl.dqa2) == (0.0, 0.0)


def test_events_are_located_inside_the_step():
    """Stick/slip transitions are located inside a step: 10 ms and 0.1 ms steps agree."""
    G = hold()

    def run(h):
        pl = AugmentedPlant(P, *X0)
        n = round(0.3 / h)
        for i in range(n):
            t = i * h
            u = 2.5 if t < 0.1 else -2.5 if t < 0.2 else 0.0  # piecewise constant on 10 ms
            pl.step(h, G[0] + u, G[1] + 0.5 * u)
        return pl

    a, b = run(1e-2), run(1e-4)
    # 3e-9 m: the RK4 error of the 1 ms sub-steps the 10 ms run takes; an event not located
    # inside the step (taken at the step's end) would cost micrometres
    assert abs(a.q1 - b.q1) < 3e-9 and abs(a.qa2 - b.qa2) < 3e-9
    assert (a.mode1, a.mode2) == (b.mode1, b.mode2)


def pd(G, q1, q2, dq1, dq2, t):
    """A stabilising PD law around the centre plus a forcing (the open loop falls: gravity)."""
    return (
        G[0] + 400 * (0.072 - q1) - 20 * dq1 + 3 * math.sin(20 * t),
        G[1] + 400 * (0.147 - q2) - 20 * dq2 - 2 * math.sin(25 * t),
    )


def test_energy_balance_without_friction():
    p = P.with_(Gamma_fs=0.0, Gamma_fc=0.0)
    G = hold(p)
    pl = AugmentedPlant(p, *X0)
    E0 = pl.energy()[0]
    for i in range(500):
        pl.step(1e-3, *pd(G, pl.q1, pl.q2, pl.dq1, pl.dq2, i * 1e-3))
    E, W, D = pl.energy()
    assert W != 0.0 and D > 0.0
    assert abs(pl.q1 - 0.072) > 1e-4  # it moved
    assert abs((E - E0) - (W - D)) < 1e-9 * max(abs(W), abs(D), 1.0)


def rigid_final_state(p, G, n, h):
    body = nominal_body(p)
    s = (0.072, 0.147, 0.0, 0.0)
    for i in range(n):
        G1, G2 = pd(G, s[0], s[1], s[2], s[3], i * h)  # held over the step, as in the plant

        def f(s, G1=G1, G2=G2):  # the forces held over this step, bound now
            a1, a2, _, _ = joint_accelerations(body, s[0], s[1], s[2], s[3], G1, G2)
            return (s[2], s[3], a1, a2)

        k1 = f(s)
        k2 = f([x + h / 2 * k for x, k in zip(s, k1)])
        k3 = f([x + h / 2 * k for x, k in zip(s, k2)])
        k4 = f([x + h * k for x, k in zip(s, k3)])
        s = [x + h / 6 * (a + 2 * b + 2 * c + d) for x, a, b, c, d in zip(s, k1, k2, k3, k4)]
    return s


def test_stiff_transmission_converges_to_rigid_model():
    """Friction off, same viscous b: as k_t grows the elastic plant's closed-loop motion
    converges to the rigid model's (m_i = m_a + m_Li)."""
    base = P.with_(Gamma_fs=0.0, Gamma_fc=0.0)
    G = holding_forces(nominal_body(base), 0.072, 0.147)
    h, n = 1e-4, 2000
    ref = rigid_final_state(base, G, n, h)
    errors = []
    for k_t in (1e4, 1e5, 1e6):
        p = base.with_(k_t=k_t, b_t=2 * math.sqrt(k_t * 0.1))  # keep the mode well damped
        pl = AugmentedPlant(p, *X0)
        for i in range(n):
            pl.step(h, *pd(G, pl.q1, pl.q2, pl.dq1, pl.dq2, i * h))
        errors.append(max(abs(pl.q1 - ref[0]), abs(pl.q2 - ref[1])))
    assert abs(ref[0] - 0.072) > 1e-4
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 2e-6 and errors[2] < errors[0] / 20


def test_saturation_is_applied_and_reported():
    pl = AugmentedPlant(P, *X0)
    assert pl.applied_forces(80.0, -70.0) == (50.0, -50.0)
    assert pl.applied_forces(3.0, -4.0) == (3.0, -4.0)
    pl.step(1e-4, 80.0, -70.0)
    assert (pl.Gamma1_applied, pl.Gamma2_applied) == (50.0, -50.0)


def test_state_round_trip_replays_bit_identically():
    G = hold()
    pl = AugmentedPlant(P, *X0)
    for _ in range(50):
        pl.step(1e-3, G[0] + 2.0, G[1] - 1.8)
    saved = pl.get_state()

    def run():
        return [
            pl.step(1e-3, G[0] - 2.0 + 0.01 * i, G[1] + 2.0) or pl.get_state() for i in range(50)
        ]

    first = run()
    pl.set_state(saved)
    assert run() == first


@pytest.mark.parametrize("G", [(float("nan"), 0.0), (0.0, float("inf"))])
def test_non_finite_input_is_an_input_error_and_state_is_kept(G):
    pl = AugmentedPlant(P, *X0)
    before = pl.get_state()
    with pytest.raises(InputError, match="non-finite input force"):
        pl.step(1e-3, *G)
    assert pl.get_state() == before


def test_leaving_the_stroke_is_a_workspace_error_with_time_and_state():
    pl = AugmentedPlant(P, *X0)
    before = None
    with pytest.raises(WorkspaceError) as exc:
        for _ in range(2000):
            before = pl.get_state()
            pl.step(1e-3, -50.0, 50.0)
    e = exc.value
    assert "stroke" in e.cause and e.time > 0 and "q=(" in e.state
    assert pl.get_state() == before  # the failed step changed nothing


def test_bad_step_and_initial_position():
    pl = AugmentedPlant(P, *X0)
    with pytest.raises(StepRejected, match="must be positive"):
        pl.step(0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match=r"y must lie in \(0, a\)"):
        AugmentedPlant(P, 0.1, 0.08)
    with pytest.raises(WorkspaceError, match="stroke"):
        AugmentedPlant(P, 0.1, 0.069)


# -- pinned values: Stribeck curve, payload, integrator order ------------------------------------


@pytest.mark.parametrize("ratio", [0.5, 1.0, 2.0])
def test_stribeck_friction_while_slipping(ratio):
    """eq. 33 slipping forwards at v = ratio * v_s: Gamma_f = Gamma_fc + (Gamma_fs - Gamma_fc)
    exp(-(v/v_s)^2), e.g. Gamma_fc + (Gamma_fs - Gamma_fc)/e at v = v_s and the e^-4 at 2 v_s
    (a curve exp(-|v/v_s|) meets this one at v = v_s only)."""
    pl = AugmentedPlant(P, *X0)
    v = ratio * P.v_s
    q1, q2 = pl.q1, pl.q2
    # no transmission force (qa = q, same velocity), no applied force: m_a a = -b v - Gamma_f
    s = (q1, q2, v, 0.0, q1, q2, v, 0.0)
    (_, _, _, _, _, _, acc1, _), _, _ = pl._rhs(s, 1, 0, 0.0, 0.0)
    friction = -P.b1 * v - P.m_a * acc1
    expected = P.Gamma_fc + (P.Gamma_fs - P.Gamma_fc) * math.exp(-ratio * ratio)
    assert friction == pytest.approx(expected, rel=1e-12)
    # slipping backwards: the same magnitude, opposite sign
    s = (q1, q2, -v, 0.0, q1, q2, -v, 0.0)
    (_, _, _, _, _, _, acc1, _), _, _ = pl._rhs(s, -1, 0, 0.0, 0.0)
    assert P.b1 * v - P.m_a * acc1 == pytest.approx(-expected, rel=1e-12)


def test_payload_adds_its_weight_to_the_holding_force():
    """Virtual work: a payload dm at the end effector adds dm g dy/dq_i to the holding force of
    slider i, dy/dq1 = C/(2y) = -dy/dq2; the plant starts with its springs carrying it."""
    dm = 0.816
    p = P.with_(delta_m=dm)
    q1, q2 = 0.072, 0.147
    c = 0.5 * (q2 - q1)
    y = math.sqrt(P.a**2 - c**2)
    extra = dm * P.g * c / (2 * y)
    H0 = holding_forces(linkage_body(P), q1, q2)
    H1 = holding_forces(linkage_body(p), q1, q2)
    assert H1[0] - H0[0] == pytest.approx(extra, rel=1e-9)
    assert H1[1] - H0[1] == pytest.approx(-extra, rel=1e-9)
    pl0, pl1 = AugmentedPlant(P, *X0), AugmentedPlant(p, *X0)
    spring0 = (P.k_t * (pl0.qa1 - pl0.q1), P.k_t * (pl0.qa2 - pl0.q2))
    spring1 = (p.k_t * (pl1.qa1 - pl1.q1), p.k_t * (pl1.qa2 - pl1.q2))
    assert spring1[0] - spring0[0] == pytest.approx(extra, rel=1e-6)
    assert spring1[1] - spring0[1] == pytest.approx(-extra, rel=1e-6)
    # held by the payload-free force, the loaded robot sinks: y decreases, x stays (symmetric)
    G = holding_forces(linkage_body(P), pl1.q1, pl1.q2)
    pl1.step(0.01, *G)
    assert pl1.y < X0[1] - 1e-6


def test_integrator_is_fourth_order():
    """Friction off, forces held: the final state converges as h^4 in the sub-step (RK4)."""
    p = P.with_(Gamma_fs=0.0, Gamma_fc=0.0)
    G = [g + d for g, d in zip(hold(p), (3.0, -2.0))]

    def final(n):
        pl = AugmentedPlant(p, *X0)
        pl.h_max = 0.01 / n
        pl.step(0.01, *G)
        return (pl.q1, pl.q2, pl.qa1, pl.qa2, pl.dqa1, pl.dqa2)

    ref = final(1280)
    errors = [max(abs(u - v) for u, v in zip(final(n), ref)) for n in (10, 20, 40)]
    orders = [math.log2(errors[k] / errors[k + 1]) for k in range(2)]
    assert orders == pytest.approx([4.0, 4.0], abs=0.3), (errors, orders)


def test_state_is_named_and_modes_are_friction_modes():
    from biglide.plant import FrictionMode, PlantState

    pl = AugmentedPlant(P, *X0)
    G = hold()
    pl.step(0.02, G[0] + 4.0, G[1])  # actuator 1 breaks away forwards
    st = pl.get_state()
    assert isinstance(st, PlantState) and len(st) == 15
    assert (st.t, st.q1, st.dqa2, st.E_diss) == (pl.t, pl.q1, pl.dqa2, pl.E_diss)
    assert pl.mode1 is FrictionMode.FORWARD and pl.mode2 is FrictionMode.STUCK
    assert (st.mode1, st.mode2) == (1, 0) and type(st.mode1) is int  # JSON as before
