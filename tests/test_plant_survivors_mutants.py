"""The augmented plant's statements the first mutation run left unstated (docs/mutation.md):
how a step reports a failure of its integration (time, cause, state), the chattering limit's
message, the times a step hands its sub-steps, the friction's boundaries (static friction holds
up to and including Gamma_fs, a break-away goes the way the net force points, a slipping actuator
at exactly zero velocity is not an event), and where the workspace refusals take their time and
state from."""

import math

import pytest

from biglide import plant as pl
from biglide.kinematics import inverse_kinematics
from biglide.parameters import NOMINAL
from biglide.plant import AugmentedPlant, StepRejected, WorkspaceError

X0, Y0 = 0.11, 0.05


def _plant(**changes):
    return AugmentedPlant(NOMINAL.with_(**changes) if changes else NOMINAL, X0, Y0)


def _still(p):
    """A state at the plant's rest positions with unloaded springs and nothing moving: the net
    force on a stuck actuator is then the applied force itself, exactly."""
    q1, q2 = p.q1, p.q2
    return (q1, q2, 0.0, 0.0, q1, q2, 0.0, 0.0)


@pytest.mark.parametrize(
    "failure, cause",
    [
        (OverflowError("math range error"), "integration failed (math range error)"),
        (
            ZeroDivisionError("float division by zero"),
            "integration failed (float division by zero)",
        ),
        ("nan", "integration produced a non-finite state"),
    ],
)
def test_a_failed_integration_is_rejected_at_its_time_with_the_state(monkeypatch, failure, cause):
    """The refusal says when (the start of the sub-step that failed), why, and the plant's state
    (unchanged)."""
    p = _plant()
    p.step(0.002, 1.0, -1.0)
    before = p.get_state()
    summary = p.summary()
    real = p._substep

    def substep(t, h, s, m1, m2, W, E, Ga1, Ga2):
        if failure == "nan":  # positions stay in the workspace, a velocity does not
            s, m1, m2, W, E = real(t, h, s, m1, m2, W, E, Ga1, Ga2)
            return (s[0], s[1], math.nan) + tuple(s[3:]), m1, m2, W, E
        raise failure

    monkeypatch.setattr(p, "_substep", substep)
    with pytest.raises(StepRejected) as err:
        p.step(0.001, 1.0, -1.0)
    t = 0.002 if failure != "nan" else 0.002 + 0.001
    assert (err.value.time, err.value.cause, err.value.state) == (pytest.approx(t), cause, summary)
    assert p.get_state() == before


def test_all_finite_refuses_any_nan_or_infinity():
    assert pl._all_finite((0.0, 1.0, -2.5))
    for bad in (math.nan, math.inf, -math.inf):
        assert not pl._all_finite((0.0, bad, 1.0))


def test_a_step_hands_each_substep_its_start_time(monkeypatch):
    p = _plant()
    p.step(0.0035, 0.0, 0.0)
    seen = []
    real = p._substep

    def substep(t, *rest):
        seen.append(t)
        return real(t, *rest)

    monkeypatch.setattr(p, "_substep", substep)
    t0 = p.t
    p.step(0.0025, 0.0, 0.0)  # three sub-steps of 0.0025/3 s
    hs = 0.0025 / 3
    assert seen == [pytest.approx(t0 + i * hs, abs=1e-15) for i in range(3)]


def test_chattering_is_refused_with_time_limit_and_state(monkeypatch):
    """More than MAX_EVENTS_PER_SUBSTEP events in one sub-step: a StepRejected at the sub-step's
    start naming the limit and the sub-step's length."""
    p = _plant()
    monkeypatch.setattr(p, "_triggered", lambda *a: True)
    with pytest.raises(StepRejected) as err:
        p._substep(0.125, 0.001, p._s, 0, 0, 0.0, 0.0, 0.0, 0.0)
    assert err.value.time == 0.125
    assert err.value.cause == (
        f"more than {pl.MAX_EVENTS_PER_SUBSTEP} friction events in one sub-step of 0.001 s "
        "(chattering)"
    )
    assert err.value.state == p.summary()


def test_friction_below_one_newton_is_friction():
    """Gamma_fs = 0.5 N: a stuck actuator under a net force of 0.4 N stays stuck."""
    p = _plant(Gamma_fs=0.5, Gamma_fc=0.3)
    assert p.friction
    s = _still(p)
    assert p._modes_at(s, 0, 0, 0.4, -0.4) == (0, 0)


@pytest.mark.parametrize(
    "Ga, modes",
    [
        ((0.5, -0.5), (0, 0)),  # exactly the static level: held
        ((0.8, -0.8), (1, -1)),  # above it, under 1 N: the way the force points
        ((-0.8, 0.8), (-1, 1)),
    ],
)
def test_breakaway_boundary_and_direction(Ga, modes):
    p = _plant(Gamma_fs=0.5, Gamma_fc=0.3)
    s = _still(p)
    assert p._modes_at(s, 0, 0, *Ga) == modes
    assert p._triggered(s, 0, 0, *Ga) == (modes != (0, 0))
    assert p._triggered(s, 0, 0, Ga[0], 0.0) == (modes[0] != 0)
    assert p._triggered(s, 0, 0, 0.0, Ga[1]) == (modes[1] != 0)


@pytest.mark.parametrize("m", [1, -1])
def test_slipping_at_exactly_zero_velocity_is_no_event(m):
    """Only a velocity against the mode is an event: exactly 0.0 is not (nor does it divide)."""
    p = _plant()
    s = _still(p)
    assert p._triggered(s, m, m, 0.0, 0.0) is False
    s1 = s[:6] + (0.0, 1e-3 * m)
    assert p._triggered(s1, m, m, 0.0, 0.0) is False
    s2 = s[:6] + (1e-3 * m, 0.0)
    assert p._triggered(s2, m, m, 0.0, 0.0) is False


def test_reversal_under_a_force_above_static_friction_slips_the_other_way():
    """A slipping actuator whose velocity crosses zero under a net force above Gamma_fs keeps
    slipping, now the way the force points (Karnopp), instead of sticking."""
    p = _plant(Gamma_fs=0.5, Gamma_fc=0.3)
    s = _still(p)
    s = s[:6] + (1e-5, 0.0)
    s1, m1, m2, _, _ = p._substep(0.0, 1e-3, s, 1, 0, 0.0, 0.0, -20.0, 0.0)
    assert m1 == -1 and s1[6] < 0.0


def test_reversal_under_a_small_force_above_static_friction_goes_its_way():
    """The same under a net force of 0.8 N (above Gamma_fs = 0.5 N, below 1 N)."""
    p = _plant(Gamma_fs=0.5, Gamma_fc=0.3)
    s = _still(p)
    s = s[:6] + (-1e-7, 0.0)
    _, m1, _, _, _ = p._substep(0.0, 1e-4, s, -1, 0, 0.0, 0.0, 0.8 + 0.0, 0.0)
    assert m1 == 1


def test_construction_refusal_is_at_time_zero():
    with pytest.raises(WorkspaceError) as err:
        AugmentedPlant(NOMINAL, 0.11, 0.0685)
    assert err.value.time == 0.0


def test_workspace_refusals_while_moving_name_the_moving_state():
    """A singularity reached while moving, and a step leaving the stroke: the state in the
    refusal is the moving one (velocities and actuators), not 'at rest'."""
    p = _plant()
    q = inverse_kinematics(NOMINAL.a, 0.11, 0.0685)
    s = (q[0], q[1], 0.1, -0.1, q[0], q[1], 0.1, -0.1)
    with pytest.raises(WorkspaceError) as err:
        p._check_position(0.5, q[0], q[1], s)
    assert err.value.state == pl._summary(s, *q)
    assert "dq=(0.1, -0.1) m/s" in err.value.state
    (lo1, hi1), _ = p.stroke
    st = list(p.get_state())
    st[1], st[3], st[5], st[7] = hi1 - 1e-5, 2.0, hi1 - 1e-5, 2.0
    p.set_state(st)
    with pytest.raises(WorkspaceError) as err:
        p.step(0.001, 0.0, 0.0)
    assert "dq=(" in err.value.state and "at rest" not in err.value.state


def test_linearisation_is_taken_under_the_holding_force():
    """Against an independent linearisation (central differences of the right-hand side with one
    step for every state, under the holding force of the dynamics): the same eigenvalues to 1e-7
    of the largest; a wrong input force degrades the differences by its rounding."""
    import numpy as np

    from biglide.dynamics import holding_forces

    p = NOMINAL.with_(Gamma_fs=0.0, Gamma_fc=0.0)
    plant = AugmentedPlant(p, X0, Y0)
    s0 = np.array(plant._s)
    G = holding_forces(plant.body, s0[0], s0[1])
    J = np.zeros((8, 8))
    for i in range(8):
        d = np.zeros(8)
        d[i] = 1e-6
        fp = np.array(plant._rhs(tuple(s0 + d), 1, 1, *G)[0])
        fm = np.array(plant._rhs(tuple(s0 - d), 1, 1, *G)[0])
        J[:, i] = (fp - fm) / 2e-6
    ref = np.linalg.eigvals(J)
    ref = ref[np.argsort(np.abs(ref))]
    ev = pl.linearised_eigenvalues(NOMINAL, X0, Y0)
    assert np.max(np.abs(ev - ref)) < 1e-7 * np.max(np.abs(ref))


def _refusal(**changes):
    with pytest.raises(ValueError) as err:
        AugmentedPlant(NOMINAL.with_(**changes), X0, Y0)
    return str(err.value)


def _number(msg, before, after):
    return float(msg.split(before, 1)[1].split(after, 1)[0])


def test_preload_refusal_numbers_and_its_allowed_bound():
    """k_t too soft: the message's deflection is |Gt| / k_t, its bound the k_t whose deflection
    is the stroke; just above the bound the plant is built, just below it is refused."""
    from biglide.dynamics import holding_forces, linkage_body

    p = NOMINAL.with_(k_t=2.0)
    q1, q2 = inverse_kinematics(p.a, X0, Y0)
    Gt = holding_forces(linkage_body(p), q1, q2)[0]
    lo, hi = _plant().stroke[0]
    msg = _refusal(k_t=2.0)
    assert f"holding force {Gt:.6g} N at the start is {abs(Gt) / 2.0:.6g} m" in msg
    bound = _number(msg, "allowed: k_t >= ", " N/m here")
    assert bound == pytest.approx(abs(Gt) / (hi - lo), rel=1e-5)
    assert "at the start is" in _refusal(k_t=0.98 * bound)
    AugmentedPlant(NOMINAL.with_(k_t=1.02 * bound), X0, Y0)


@pytest.mark.parametrize("b_t", [17.48, 1e7])
def test_fast_mode_refusal_names_the_k_t_bound_it_means(b_t):
    """k_t too stiff: the k_t the hint allows with this b_t is built (just under it), and one just
    over it is refused."""
    msg = _refusal(k_t=1e18, b_t=b_t)
    bound = _number(msg, "with this b_t, k_t <= ", " N/m)")
    AugmentedPlant(NOMINAL.with_(k_t=0.999 * bound, b_t=b_t), X0, Y0)
    assert "(with this b_t, k_t <= " in _refusal(k_t=1.001 * bound, b_t=b_t)


def test_fast_mode_refusal_names_the_b_t_bound_it_means():
    """b_t alone too large (1e9 N.s/m): the hint's bound on b_t, just under it built."""
    msg = _refusal(b_t=1e9)
    bound = _number(msg, "b_t alone exceeds it: b_t < ", " N.s/m)")
    AugmentedPlant(NOMINAL.with_(k_t=20.0, b_t=0.999 * bound), X0, Y0)
    assert "omega_max" in _refusal(k_t=20.0, b_t=1.001 * bound)
