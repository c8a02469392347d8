"""The delay each connection gets from the algorithm, the order and the steps.

Computed from the same rule the stepping loop follows (:mod:`cosim.algorithm.fixed_step`),
with no FMU loaded; ``tests/test_master.py`` measures the delays with a clock FMU and checks
them against these, bit for bit. See docs/master.md ("Delays").
"""

from __future__ import annotations

from dataclasses import dataclass

from ..scenario import Connection, Scenario
from .timegrid import clean_time, lcm

__all__ = ["ConnectionDelay", "connection_delays", "schedule_summary"]


@dataclass
class ConnectionDelay:
    """The delay a connection gets from the algorithm and the steps.

    For a step of the target over ``[t, t + h_target]``, the input carries the source's output
    at time ``t_src``; the delay is ``(t + h_target) - t_src``: 0 means the value belongs to
    the end of the target's step (Gauss-Seidel, source first), ``h_target`` one step late.
    With multi-rate it can vary from step to step; ``pattern`` lists it over one period."""

    connection: Connection
    """the connection"""
    algorithm: str
    """the scenario's algorithm (``"gauss-seidel"`` or ``"jacobi"``)"""
    source_step: float
    """the source instance's communication step [s]"""
    target_step: float
    """the target instance's communication step [s]"""
    min_steps: int
    """in base steps"""
    max_steps: int
    """the largest delay, in base steps"""
    base_step: float
    """the scenario's base step [s]"""
    pattern: tuple[int, ...] = ()
    """the delay at each of the target's steps over one period, in base steps"""

    @property
    def min_s(self) -> float:
        return clean_time(self.min_steps * self.base_step)

    @property
    def max_s(self) -> float:
        return clean_time(self.max_steps * self.base_step)

    @property
    def constant(self) -> bool:
        return self.min_steps == self.max_steps

    def __str__(self) -> str:
        d = f"{self.min_s:g} s" if self.constant else f"{self.min_s:g} .. {self.max_s:g} s"
        return f"{self.connection}: delay {d}"

    def as_dict(self) -> dict:
        """The delay as JSON-ready data (``from``, ``to``, the delays in s and in base steps).

        Returns
        -------
        dict
        """
        return {
            "from": self.connection.source_name,
            "to": self.connection.target_name,
            "min_s": self.min_s,
            "max_s": self.max_s,
            "min_base_steps": self.min_steps,
            "max_base_steps": self.max_steps,
            "source_step": self.source_step,
            "target_step": self.target_step,
            "pattern_base_steps": list(self.pattern),
        }


def connection_delays(scenario: Scenario) -> list[ConnectionDelay]:
    """For each connection, the delay implied by the algorithm, the order and the steps.

    Computed from the same schedule the stepping loop follows (no FMU is loaded).

    Parameters
    ----------
    scenario : Scenario
        The scenario (its connections, steps, order and algorithm).

    Returns
    -------
    list of ConnectionDelay
        One per connection, in the scenario's order.
    """
    s = scenario
    order = s.effective_order
    pos = {n: k for k, n in enumerate(order)}
    m = {n: s.steps_multiple(n) for n in s.fmus}
    N = s.n_steps
    period = lcm(m.values())
    out = []
    for conn in s.connections:
        ms, md = m[conn.source], m[conn.target]
        horizon = min(N, 2 * period) if period <= 100_000 else min(N, 200_000)
        lags = []
        for n in range(0, horizon, md):
            if n + md > N:
                break  # a truncated last step
            k = (n // ms) * ms  # the source's last communication point <= n
            if s.algorithm == "jacobi":
                t_src = k
            elif k < n or pos[conn.source] < pos[conn.target]:
                t_src = min(k + ms, N)  # the source has already stepped from k
            else:
                t_src = k
            lags.append(n + md - t_src)
        if not lags:
            lags = [md]
        per = max(1, period // md)
        out.append(
            ConnectionDelay(
                conn,
                s.algorithm,
                s.step_of(conn.source),
                s.step_of(conn.target),
                min(lags),
                max(lags),
                s.base_step,
                tuple(lags[:per]),
            )
        )
    return out


def schedule_summary(scenario: Scenario) -> list[dict]:
    """One entry per instance: its step, its multiple of the base step, its place in order.

    Parameters
    ----------
    scenario : Scenario
        The scenario.

    Returns
    -------
    list of dict
        ``instance``, ``step`` [s], ``base_steps``, ``order``.
    """
    s = scenario
    return [
        {"instance": n, "step": s.step_of(n), "base_steps": s.steps_multiple(n), "order": k}
        for k, n in enumerate(s.effective_order)
    ]
