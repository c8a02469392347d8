"""The master on tiny FMUs with answers computed by hand: algorithms, multi-rate hold,
connection delays (measured and reported), types, initialization, faults, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

import cosim
from cosim import scenario

BASE = 1e-3


def two_lags(
    write_scenario,
    algorithm: str,
    order: str = '["a", "b"]',
    step_a: float = BASE,
    step_b: float = BASE,
    n: int = 10,
):
    """a.u <- b.x and b.u <- a.x: two coupled first-order systems."""
    return write_scenario(f"""
[simulation]
stop_time = {n * BASE!r}
base_step = {BASE!r}
algorithm = "{algorithm}"
order = {order}
[fmus.a]
path = "{{CosimTestLag}}"
step = {step_a!r}
parameters = {{ a = 2.0, b = 1.5, x0 = 1.0 }}
[fmus.b]
path = "{{CosimTestLag}}"
step = {step_b!r}
parameters = {{ a = 0.5, b = -3.0, x0 = -0.25 }}
[[connections]]
from = "b.x"
to = "a.u"
[[connections]]
from = "a.x"
to = "b.u"
[record]
variables = ["a.x", "b.x", "a.u", "b.u"]
""")


def lag_step(x, u, a, b, h):
    """Exactly the FMU's arithmetic."""
    phi = math.exp(-a * h)
    return phi * x + (1.0 - phi) * (b / a) * u


PA = (2.0, 1.5)
PB = (0.5, -3.0)


@pytest.mark.rule("master-transfers")
def test_gauss_seidel_equals_hand_sequence(write_scenario):
    r = cosim.run(scenario.load(two_lags(write_scenario, "gauss-seidel")))
    assert r.status == "ok", r.message
    xa, xb = [1.0], [-0.25]
    for _ in range(10):
        xa.append(lag_step(xa[-1], xb[-1], *PA, BASE))  # a first: sees b at t_n
        xb.append(lag_step(xb[-1], xa[-1], *PB, BASE))  # b second: sees a at t_n+1
    assert r["a.x"].tolist() == xa
    assert r["b.x"].tolist() == xb
    assert r.time.tolist() == [round(k * BASE, 12) for k in range(11)]


def test_gauss_seidel_order_reversed(write_scenario):
    r = cosim.run(scenario.load(two_lags(write_scenario, "gauss-seidel", order='["b", "a"]')))
    xa, xb = [1.0], [-0.25]
    for _ in range(10):
        xb.append(lag_step(xb[-1], xa[-1], *PB, BASE))
        xa.append(lag_step(xa[-1], xb[-1], *PA, BASE))
    assert r["a.x"].tolist() == xa
    assert r["b.x"].tolist() == xb


@pytest.mark.rule("master-transfers")
def test_jacobi_equals_hand_sequence(write_scenario):
    r = cosim.run(scenario.load(two_lags(write_scenario, "jacobi")))
    assert r.status == "ok", r.message
    xa, xb = [1.0], [-0.25]
    for _ in range(10):
        xa_new = lag_step(xa[-1], xb[-1], *PA, BASE)
        xb_new = lag_step(xb[-1], xa[-1], *PB, BASE)
        xa.append(xa_new)
        xb.append(xb_new)
    assert r["a.x"].tolist() == xa
    assert r["b.x"].tolist() == xb
    # Jacobi does not depend on the order
    r2 = cosim.run(scenario.load(two_lags(write_scenario, "jacobi", order='["b", "a"]')))
    assert r2["a.x"].tolist() == xa


@pytest.mark.rule("master-initial-propagation")
def test_initial_inputs_are_sources_initial_outputs(write_scenario):
    r = cosim.run(scenario.load(two_lags(write_scenario, "jacobi", n=1)))
    # the first row is read before any step: inputs as propagated during initialization
    assert r["a.u"][0] == -0.25
    assert r["b.u"][0] == 1.0


@pytest.mark.rule("master-transfers")
def test_multirate_jacobi_zero_order_hold(write_scenario):
    # a every base step, b every 3 base steps: a holds b.x between b's steps, b sees a.x at
    # its own communication points only
    r = cosim.run(scenario.load(two_lags(write_scenario, "jacobi", step_b=3 * BASE, n=12)))
    assert r.status == "ok", r.message
    xa, xb = [1.0], [-0.25]
    xb_now = held = -0.25
    for n in range(12):
        if n % 3 == 0:
            held = xb_now  # b's output at its last communication point <= t_n
            xb_now = lag_step(xb_now, xa[-1], *PB, 3 * BASE)
        xa.append(lag_step(xa[-1], held, *PA, BASE))
        # recorded value of b at t_{n+1}: held from its last communication point
        xb.append(xb_now if (n + 1) % 3 == 0 else xb[-1])
    assert r["a.x"].tolist() == xa
    assert r["b.x"].tolist() == xb
    # the recorded slow output is constant between its communication points
    assert np.all(np.diff(r["b.x"])[[0, 1, 3, 4, 6, 7]] == 0)


@pytest.mark.rule("master-transfers")
def test_multirate_gauss_seidel_slow_first(write_scenario):
    # b (slow, 2 base steps) first: a sees b's output at the end of b's current step
    r = cosim.run(
        scenario.load(
            two_lags(write_scenario, "gauss-seidel", order='["b", "a"]', step_b=2 * BASE, n=6)
        )
    )
    xa, xb_rec = [1.0], [-0.25]
    xb_now = -0.25
    for n in range(6):
        if n % 2 == 0:
            xb_now = lag_step(xb_now, xa[-1], *PB, 2 * BASE)
        xa.append(lag_step(xa[-1], xb_now, *PA, BASE))
        xb_rec.append(xb_now if (n + 1) % 2 == 0 else xb_rec[-1])
    assert r["a.x"].tolist() == xa
    assert r["b.x"].tolist() == xb_rec


# --------------------------------------------------------------------------------------
# delays: measured with a clock (outputs its time) feeding a probe (lag = t_end - u)


def clock_probe(write_scenario, algorithm, m_clock, m_probe, clock_first, n=24):
    order = '["clock", "probe"]' if clock_first else '["probe", "clock"]'
    return scenario.load(
        write_scenario(f"""
[simulation]
stop_time = {n * BASE!r}
base_step = {BASE!r}
algorithm = "{algorithm}"
order = {order}
[fmus.clock]
path = "{{CosimTestClock}}"
step = {m_clock * BASE!r}
[fmus.probe]
path = "{{CosimTestProbe}}"
step = {m_probe * BASE!r}
[[connections]]
from = "clock.t"
to = "probe.u"
[record]
variables = ["probe.lag", "probe.steps", "clock.t"]
""")
    )


def measured_lags(result, m_probe) -> list[int]:
    """The lag of each probe step, in base steps (row k is read at t = k * BASE)."""
    lags = result["probe.lag"]
    steps = result["probe.steps"]
    out = []
    for k in range(m_probe, len(lags), m_probe):
        assert steps[k] == k // m_probe
        out.append(round(lags[k] / BASE))
    return out


CASES = [
    # algorithm, m_clock, m_probe, clock first, expected lag per probe step (base steps)
    ("gauss-seidel", 1, 1, True, [0]),  # earlier -> later: immediate
    ("gauss-seidel", 1, 1, False, [1]),  # later -> earlier: one step late
    ("jacobi", 1, 1, True, [1]),
    ("jacobi", 1, 1, False, [1]),
    ("gauss-seidel", 3, 3, False, [3]),  # one (3-base-step) macro step late
    ("jacobi", 2, 2, True, [2]),
    ("jacobi", 3, 1, True, [1, 2, 3]),  # slow source: held, ageing
    ("jacobi", 1, 3, True, [3]),  # fast source, slow target
    ("gauss-seidel", 1, 3, True, [2]),  # source at t+1 for a target step ending at t+3
    ("gauss-seidel", 3, 1, True, [-2, -1, 0]),  # slow source ahead of a fast target
    ("gauss-seidel", 3, 1, False, [1, -1, 0]),
    ("gauss-seidel", 2, 3, False, [3, 2]),
]


@pytest.mark.parametrize("algorithm, m_clock, m_probe, clock_first, expected", CASES)
@pytest.mark.rule("master-delays")
def test_connection_delay_measured_equals_reported(
    write_scenario, algorithm, m_clock, m_probe, clock_first, expected
):
    s = clock_probe(write_scenario, algorithm, m_clock, m_probe, clock_first)
    (delay,) = cosim.connection_delays(s)
    r = cosim.run(s)
    assert r.status == "ok", r.message
    measured = measured_lags(r, m_probe)
    period = len(expected)
    assert measured == (expected * 100)[: len(measured)]
    assert list(delay.pattern) == (expected * 100)[: len(delay.pattern)]
    assert len(delay.pattern) % period == 0
    assert delay.min_steps == min(measured) and delay.max_steps == max(measured)
    assert delay.min_s == pytest.approx(min(expected) * BASE)
    assert delay.max_s == pytest.approx(max(expected) * BASE)


@pytest.mark.rule("master-delays")
def test_feedback_delay_is_the_communication_step(write_scenario):
    """The epsilon_t case: a later-in-order source feeding back to an earlier target is one
    communication step late, for every step."""
    for m in (1, 2, 5):
        s = clock_probe(write_scenario, "gauss-seidel", m, m, clock_first=False, n=10 * m)
        (d,) = cosim.connection_delays(s)
        assert d.constant and d.min_s == pytest.approx(m * BASE) == s.step_of("probe")
        assert set(measured_lags(cosim.run(s), m)) == {m}


@pytest.mark.rule("master-time-grid")
def test_record_interval_and_final_point(write_scenario):
    s = clock_probe(write_scenario, "jacobi", 1, 1, True, n=10)
    s.record_interval = 4 * BASE
    r = cosim.run(s)
    assert r.time.tolist() == [0.0, 0.004, 0.008, 0.01]  # the stop time is always recorded
    assert r["clock.t"].tolist() == pytest.approx([0.0, 0.004, 0.008, 0.01], abs=1e-15)


def test_integer_and_boolean_connections(write_scenario):
    s = scenario.load(
        write_scenario("""
[simulation]
stop_time = 0.005
base_step = 0.001
algorithm = "jacobi"
[fmus.src]
path = "{CosimTestCounter}"
inputs = { n = 7, b = true }
[fmus.dst]
path = "{CosimTestCounter}"
[[connections]]
from = "src.count"
to = "dst.n"
[[connections]]
from = "src.odd"
to = "dst.b"
[record]
variables = ["src.count", "src.odd", "dst.n_seen", "dst.b_seen", "src.n_seen"]
""")
    )
    r = cosim.run(s)
    assert r.status == "ok", r.message
    assert r["src.count"].tolist() == [0, 1, 2, 3, 4, 5]
    assert r["src.odd"].tolist() == [0, 1, 0, 1, 0, 1]
    assert r["dst.n_seen"].tolist() == [0, 0, 1, 2, 3, 4]  # Jacobi: one step late
    assert r["dst.b_seen"].tolist() == [0, 0, 1, 0, 1, 0]
    assert r["src.n_seen"].tolist() == [0, 7, 7, 7, 7, 7]  # a constant input


def test_parameters_are_applied(write_scenario):
    s = scenario.load(two_lags(write_scenario, "jacobi", n=2))
    scenario.apply_set(s, "a.x0=3")
    r = cosim.run(s)
    assert r["a.x"][0] == 3.0


def test_all_outputs_recorded(write_scenario):
    s = scenario.load(
        write_scenario("""
[simulation]
stop_time = 0.002
base_step = 0.001
[fmus.clock]
path = "{CosimTestClock}"
[record]
variables = "all outputs"
""")
    )
    r = cosim.run(s)
    assert r.names == ["clock.t", "clock.k"]


# --------------------------------------------------------------------------------------
# faults


def faulty(write_scenario, mode: int, fail_at: float = 0.005, extra: str = ""):
    return scenario.load(
        write_scenario(f"""
[simulation]
stop_time = 0.01
base_step = 0.001
{extra}
[fmus.clock]
path = "{{CosimTestClock}}"
[fmus.f]
path = "{{CosimTestFaulty}}"
parameters = {{ fail_at = {fail_at!r}, mode = {mode} }}
[fmus.probe]
path = "{{CosimTestProbe}}"
[[connections]]
from = "f.y"
to = "probe.u"
[record]
variables = ["clock.t", "f.y", "probe.u_seen"]
""")
    )


@pytest.mark.rule("master-fault-discard")
def test_discard_stops_the_run_with_partial_results(write_scenario):
    r = cosim.run(faulty(write_scenario, mode=0))
    assert r.status == "diverged"
    assert r.failed_instance == "f"
    assert r.stop_time == pytest.approx(0.005)
    assert r.steps == 5
    assert r.time[-1] == pytest.approx(0.005)
    assert r["clock.t"].tolist() == pytest.approx([0, 0.001, 0.002, 0.003, 0.004, 0.005])
    assert "Discard" in r.message and "deliberate failure" in r.message
    assert any("deliberate failure" in m.message for m in r.messages["f"])


@pytest.mark.rule("master-fault-nan")
def test_nan_output_diverges_at_the_connection(write_scenario):
    # Gauss-Seidel: f steps from 0.003 to NaN, the probe (later) picks it up at once
    r = cosim.run(faulty(write_scenario, mode=1, fail_at=0.003))
    assert r.status == "diverged"
    assert r.failed_instance == "f"
    assert "f.y" in r.message and "probe.u" in r.message
    assert r.stop_time == pytest.approx(0.003)
    assert r.time[-1] == pytest.approx(0.003) and math.isfinite(r["f.y"][-1])


@pytest.mark.rule("master-fault-nan")
def test_nan_output_diverges_when_recorded(write_scenario):
    # Jacobi: the NaN is first read when recording at t = 0.004; that row is kept
    r = cosim.run(faulty(write_scenario, mode=1, fail_at=0.003, extra='algorithm = "jacobi"'))
    assert r.status == "diverged" and r.failed_instance == "f"
    assert "f.y" in r.message
    assert r.stop_time == pytest.approx(0.004)
    assert math.isnan(r["f.y"][-1]) and r.time[-1] == pytest.approx(0.004)


@pytest.mark.rule("master-fault-stop-condition")
def test_stop_condition_hook(write_scenario):
    def stop(t, values):
        return "clock ran too far" if values["clock.t"] > 0.0025 else None

    r = cosim.run(faulty(write_scenario, mode=0, fail_at=1.0), stop_condition=stop)
    assert r.status == "diverged"
    assert "clock ran too far" in r.message
    assert r.time[-1] == pytest.approx(0.003) and r.failed_instance is None


@pytest.mark.rule("master-fault-stop-condition")
def test_stop_condition_from_the_scenario(write_scenario, tmp_path):
    (tmp_path / "stops.py").write_text("def late(t, values):\n    return t >= 0.007\n")
    s = faulty(write_scenario, mode=0, fail_at=1.0, extra='stop_condition = "stops.py:late"')
    r = cosim.run(s)
    assert r.status == "diverged" and r.stop_time == pytest.approx(0.007)


def test_progress_callback(write_scenario):
    seen = []
    cosim.run(
        faulty(write_scenario, mode=0, fail_at=1.0),
        progress=lambda t, t0, t1: seen.append((t, t0, t1)),
        progress_every=5,
    )
    assert [t for t, _, _ in seen] == pytest.approx([0.0, 0.005, 0.01])


def test_determinism(write_scenario):
    s = scenario.load(two_lags(write_scenario, "gauss-seidel", step_b=2 * BASE))
    r1, r2 = cosim.run(s), cosim.run(s.copy())
    assert r1.values.tobytes() == r2.values.tobytes()
    assert r1.time.tobytes() == r2.time.tobytes()


from hypothesis import (  # noqa: E402
    HealthCheck,
    given,
    settings,
    strategies as st,  # noqa: E402
)


@settings(
    max_examples=25,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(
    algorithm=st.sampled_from(["gauss-seidel", "jacobi"]),
    m_clock=st.integers(1, 4),
    m_probe=st.integers(1, 4),
    clock_first=st.booleans(),
)
@pytest.mark.rule("master-delays")
def test_delays_measured_equal_reported_for_any_steps(
    write_scenario, algorithm, m_clock, m_probe, clock_first
):
    s = clock_probe(write_scenario, algorithm, m_clock, m_probe, clock_first, n=24)
    (delay,) = cosim.connection_delays(s)
    measured = measured_lags(cosim.run(s), m_probe)
    n_full = 24 // m_probe  # probe steps that are not truncated at the stop time
    period = len(delay.pattern)
    assert measured[:n_full] == (list(delay.pattern) * 24)[:n_full]
    assert min(measured[:n_full]) == delay.min_steps
    assert max(measured[:n_full]) == delay.max_steps
    assert period >= 1


@pytest.mark.rule("master-time-grid")
def test_last_step_truncated_at_a_stop_time_off_the_step_grid(write_scenario):
    """Stop time 10 base steps, b every 3: b steps at 0, 3, 6 and 9, the last one truncated to
    one base step so that every instance ends exactly at the stop time."""
    r = cosim.run(scenario.load(two_lags(write_scenario, "jacobi", step_b=3 * BASE, n=10)))
    assert r.status == "ok", r.message
    xa, xb = [1.0], [-0.25]
    xb_now = held = -0.25
    for n in range(10):
        if n % 3 == 0:
            held = xb_now
            xb_now = lag_step(xb_now, xa[-1], *PB, min(3, 10 - n) * BASE)
        xa.append(lag_step(xa[-1], held, *PA, BASE))
        xb.append(xb_now if (n + 1) % 3 == 0 or n == 9 else xb[-1])
    assert r["a.x"].tolist() == xa
    assert r["b.x"].tolist() == xb
    # measured with a clock: its time after the last step is the stop time, not 12 base steps
    c = cosim.run(clock_probe(write_scenario, "gauss-seidel", 3, 1, True, n=10))
    assert c.status == "ok", c.message
    assert c["clock.t"][-1] == pytest.approx(10 * BASE, abs=1e-15)
