"""The multi-rate schedule against a direct reading of its definition (docs/master.md): which
instances are due at each base step, which are read because a record point falls at or inside
the step they start, which base steps are record points, and how many rows a run records
(found lacking by mutation testing, docs/mutation.md)."""

from __future__ import annotations

import itertools
import math
from types import SimpleNamespace

import pytest

from cosim.algorithm.schedule import schedule


def scenario(multiples, order, n_steps, record_multiple, base=0.1):
    return SimpleNamespace(
        n_steps=n_steps,
        record_multiple=record_multiple,
        steps_multiple=lambda n: multiples[n],
        effective_order=list(order),
        base_step=base,
    )


@pytest.mark.parametrize(
    "ma, mb, R, N, recorded",
    [
        (ma, mb, R, N, recorded)
        for ma, mb, R in itertools.product((1, 2, 3), (1, 2), (1, 2, 3))
        for N in (0, 1, 5, 6, 13)
        for recorded in ((), (0,), (0, 1))
    ],
)
def test_schedule_follows_its_definition(ma, mb, R, N, recorded):
    index = {"a": 0, "b": 1}
    s = scenario({"a": ma, "b": mb}, ["b", "a"], N, R)
    sc = schedule(s, index, recorded)
    M = [ma, mb]
    P = min(math.lcm(ma, mb, R), N) if N > 0 else 1
    assert (sc.n_steps, sc.base_step, sc.multiples, sc.record_multiple) == (N, 0.1, M, R)
    assert sc.steps == [m * 0.1 for m in M]
    assert sc.order == [1, 0] and sc.period == P and len(sc.phases) == P
    for n in range(max(N, 1)):
        due, reads, record = sc.phases[n % P]
        assert due == tuple(i for i in (1, 0) if n % M[i] == 0), n
        # a record point r with n <= r < n + M[i]: the step i starts holds its outputs there
        want = tuple(
            i for i in due if i in recorded and any(r % R == 0 for r in range(n, n + M[i]))
        )
        assert reads == want, n
        assert record is (n % R == 0), n
    rows = len(set(range(0, N + 1, R)) | {N})  # the record points and the stop time
    assert sc.n_rows == rows
