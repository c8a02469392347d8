"""The fixed-step algorithms: Gauss-Seidel and Jacobi, multi-rate with zero-order hold.

Both step the instances that are due at a base step in the configured order; they differ
only in *when* an instance's inputs are read from their sources:

* Gauss-Seidel: just before the instance steps, so a source that stepped earlier in the same
  base step passes its new outputs (no delay along the order, one step against it);
* Jacobi: for every due instance before any of them steps, so every connection carries the
  outputs of the previous communication point (one step of delay everywhere).

An algorithm is therefore two tables of :class:`~cosim.algorithm.connections.Transfer` s,
``before_all[i]`` (read when i is due, before anything steps) and ``before_step[i]`` (read
just before i steps), and one stepping function, :func:`stepper`, shared by both. The delays
this implies are computed by :mod:`cosim.algorithm.delays` from the same rule.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

from ..fmi.status import FMI2_WARNING, step_failure
from .connections import Connections, Transfer, put, read
from .schedule import Schedule

__all__ = ["Algorithm", "gauss_seidel", "jacobi", "ALGORITHMS", "stepper"]


class Algorithm(NamedTuple):
    name: str
    before_all: list[list[Transfer]]
    """before_all[i]: read when i is due, before any due instance steps"""
    before_step: list[list[Transfer]]
    """before_step[i]: read just before i steps"""


def gauss_seidel(conns: Connections) -> Algorithm:
    return Algorithm("gauss-seidel", [[] for _ in conns.into], conns.into)


def jacobi(conns: Connections) -> Algorithm:
    # the outputs of every due source, read before anything steps: each target then sees its
    # sources' values of the communication point, whatever the order
    return Algorithm("jacobi", conns.out_of, [[] for _ in conns.out_of])


ALGORITHMS: dict[str, Callable[[Connections], Algorithm]] = {
    "gauss-seidel": gauss_seidel,
    "jacobi": jacobi,
}


def stepper(
    algorithm: Algorithm, schedule: Schedule, conns: Connections
) -> Callable[[int, float, tuple[int, ...]], None]:
    """``step(n, t, due)``: one base step from ``t = t0 + n * base_step`` for the instances
    ``due`` (transfers, input checks, ``fmi2DoStep``). Raises :class:`Stop`.

    A closure over preallocated tables, so that the hot loop reads locals only."""
    before_all, before_step = algorithm.before_all, algorithm.before_step
    inputs = conns.inputs
    comps = [inst.component for inst in conns.insts]
    dostep = [inst.raw("fmi2DoStep") for inst in conns.insts]
    N, M, H, base = schedule.n_steps, schedule.multiples, schedule.steps, schedule.base_step
    nonfinite_input = conns.nonfinite_input

    # skip the table an algorithm leaves empty (one test per step instead of a loop per
    # due instance)
    any_before_all = any(before_all)
    any_before_step = any(before_step)

    def step(n: int, t: float, due: tuple[int, ...]) -> None:
        if any_before_all:
            for i in due:
                if before_all[i]:
                    read(before_all[i])
        for i in due:
            if any_before_step and before_step[i]:
                read(before_step[i])
            if inputs[i]:
                put(inputs[i], i, nonfinite_input)
            # the last step is cut at the stop time when it is not a multiple of H[i]
            h = H[i] if n + M[i] <= N else (N - n) * base
            st = dostep[i](comps[i], t, h, 1)
            if st > FMI2_WARNING:
                raise step_failure(st, i, t, h)

    return step
