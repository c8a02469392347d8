"""The data paths between instances, as preallocated ctypes arrays.

Each target has one contiguous input buffer per variable kind (Real, Integer, Boolean),
written by one ``fmi2Set*`` call; each (source, target, kind) group of connections is one
``fmi2Get*`` call that reads straight into its slice of that buffer. No value is copied in
Python: a transfer is one get and one set per group.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable
from ctypes import c_size_t, c_uint
from typing import Any, NamedTuple

from ..fmi.instance import CTYPE, GET, KIND, SET, Instance
from ..fmi.status import DIVERGED, FMI2_WARNING, Stop, failure

__all__ = ["Transfer", "InputSet", "Connections", "read", "put", "check_finite", "feedthrough"]


class Transfer(NamedTuple):
    """Read ``n`` outputs of instance ``source`` into ``view`` (a slice of a target's input
    buffer) with ``get(component, vrs, n, view)`` (untyped ctypes: ``n`` a c_size_t)."""

    get: Callable
    component: Any
    vrs: Any
    n: Any
    view: Any
    source: int


class InputSet(NamedTuple):
    """Set ``n`` inputs of one instance from ``buffer`` with ``set(component, vrs, n,
    buffer)`` (untyped ctypes: ``n`` a c_size_t); a Real buffer is checked for NaN/inf first
    through ``check``, a memoryview of it as doubles (None for other kinds: summing a
    memoryview is ten times cheaper than summing the ctypes array); ``position``: this set's
    position in the target's list (to name the connection that carries a bad value)."""

    set: Callable
    component: Any
    vrs: Any
    n: Any
    buffer: Any
    check: Any
    position: int


def read(ops: list[Transfer]) -> None:
    """Do the transfers ``ops``: each reads its source's outputs into its slice of a target's
    input buffer (one ``fmi2Get*`` call). Raises :class:`Stop` if a source fails."""
    for get, comp, vrs, k, view, si in ops:
        st = get(comp, vrs, k, view)
        if st > FMI2_WARNING:
            raise failure(st, si, "getting outputs")


def check_finite(sets: list[InputSet], i: int, nonfinite_input: Callable) -> None:
    """Stop the run as diverged if a Real input buffer of instance ``i`` holds a NaN or inf
    (``nonfinite_input(i, j)`` names the connection)."""
    for _put, _comp, _vrs, _k, _buf, check, j in sets:
        if check is not None:
            x = sum(check)
            if x - x:  # NaN or inf (cheaper than a test per element)
                src, what = nonfinite_input(i, j)
                raise Stop(DIVERGED, src, f"non-finite value: {what}")


def put(sets: list[InputSet], i: int, nonfinite_input: Callable | None = None) -> None:
    """Set instance ``i``'s inputs from their buffers (one ``fmi2Set*`` call each), checked
    for NaN/inf first when ``nonfinite_input`` is given. Raises :class:`Stop`."""
    for set_, comp, vrs, k, buf, check, j in sets:
        if check is not None and nonfinite_input is not None:
            x = sum(check)
            if x - x:  # NaN or inf (cheaper than a test per element)
                src, what = nonfinite_input(i, j)
                raise Stop(DIVERGED, src, f"non-finite value: {what}")
        st = set_(comp, vrs, k, buf)
        if st > FMI2_WARNING:
            raise failure(st, i, "setting inputs")


class Connections:
    """Per instance index: ``inputs[t]`` (its :class:`InputSet` s), ``into[t]`` (the transfers
    that fill them) and ``out_of[s]`` (the transfers that read instance s)."""

    def __init__(self, s, insts: list[Instance]):
        self.insts = insts
        self.idx = {inst.name: inst.index for inst in insts}
        n_inst = len(insts)
        self.inputs: list[list[InputSet]] = [[] for _ in range(n_inst)]
        self.into: list[list[Transfer]] = [[] for _ in range(n_inst)]
        self.out_of: list[list[Transfer]] = [[] for _ in range(n_inst)]
        self.conns: list[list[list]] = [[] for _ in range(n_inst)]
        """conns[t][j]: the scenario connections behind inputs[t][j], in buffer order"""
        self.sources_of: list[set[int]] = [set() for _ in range(n_inst)]
        by_target: dict[tuple[int, str], list] = {}
        for conn in s.connections:
            t = self.idx[conn.target]
            kind = KIND[insts[t].variables[conn.target_var].type]
            by_target.setdefault((t, kind), []).append(conn)
            self.sources_of[t].add(self.idx[conn.source])
        for (t, kind), conns in by_target.items():
            self._add_buffer(t, kind, conns)

    def _add_buffer(self, t: int, kind: str, conns: list) -> None:
        idx, insts = self.idx, self.insts
        # group by source, in a deterministic order (first appearance)
        src_order: list[int] = []
        for conn in conns:
            if idx[conn.source] not in src_order:
                src_order.append(idx[conn.source])
        ordered = [c for si in src_order for c in conns if idx[c.source] == si]
        ctype = CTYPE[kind]
        n = len(ordered)
        buf = (ctype * n)()
        target = insts[t]
        dst_vrs = (c_uint * n)(*[target.variables[c.target_var].valueReference for c in ordered])
        check = memoryview(buf).cast("B").cast("d") if kind == "Real" else None
        self.inputs[t].append(
            InputSet(
                target.raw_untyped(SET[kind]),
                target.component,
                dst_vrs,
                c_size_t(n),
                buf,
                check,
                len(self.inputs[t]),
            )
        )
        self.conns[t].append(ordered)
        offset = 0
        for si in src_order:
            group = [c for c in ordered if idx[c.source] == si]
            k = len(group)
            src = insts[si]
            view = (ctype * k).from_buffer(buf, offset * ctypes.sizeof(ctype))
            vrs = (c_uint * k)(*[src.variables[c.source_var].valueReference for c in group])
            op = Transfer(src.raw_untyped(GET[kind]), src.component, vrs, c_size_t(k), view, si)
            self.into[t].append(op)
            self.out_of[si].append(op)
            offset += k

    # -- initialization: outputs -> inputs in dependency order ------------------------
    def init_order(self, order: list[int]) -> list[int]:
        """Targets in dependency order (Kahn); a cycle is broken by the configured order."""
        remaining = list(order)
        done: set[int] = set()
        out = []
        while remaining:
            ready = [i for i in remaining if self.sources_of[i] - {i} <= done]
            pick = ready[0] if ready else remaining[0]
            out.append(pick)
            done.add(pick)
            remaining.remove(pick)
        return out

    def propagate_initial(self, order: list[int]) -> None:
        """Pass the initial outputs to the inputs (in initialization mode): once in dependency
        order, or, with a cycle, until nothing changes (at most n + 2 sweeps)."""
        order = self.init_order(order)
        acyclic = True
        done: set[int] = set()
        for i in order:
            if not self.sources_of[i] - {i} <= done:
                acyclic = False
            done.add(i)
        sweeps = 1 if acyclic else len(order) + 2
        for _ in range(sweeps):
            changed = False
            for i in order:
                before = [list(op.buffer) for op in self.inputs[i]]
                try:
                    self.transfer_into(i)
                except Stop as stop:
                    raise self._upstream_of(stop) from None
                if before != [list(op.buffer) for op in self.inputs[i]]:
                    changed = True
            if not changed:
                break

    def transfer_into(self, i: int) -> None:
        """Read instance i's connected inputs from their sources and set them."""
        read(self.into[i])
        put(self.inputs[i], i)

    def _upstream_of(self, stop: Stop) -> Stop:
        """A source that could not give its initial outputs because its own inputs are not
        finite: the failure of the instance they came from instead (its messages say why, e.g.
        parameters it refused), with the source's as context."""
        si = stop.instance
        if si is None:
            return stop
        for j, op in enumerate(self.inputs[si]):
            if not all(math.isfinite(x) for x in op.buffer):
                src, text = self.nonfinite_input(si, j)
                if src != si:
                    return Stop(
                        stop.status,
                        src,
                        f"its initial output {text} is not finite, "
                        f"so {self.insts[si].name} could not give its outputs "
                        f"({stop.message})",
                        stop.fmi_status,
                    )
        return stop

    def nonfinite_input(self, i: int, j: int) -> tuple[int, str]:
        """Which connection into instance i (buffer j) carries a NaN/inf: (source, text)."""
        buf = self.inputs[i][j].buffer
        for pos, conn in enumerate(self.conns[i][j]):
            if not math.isfinite(buf[pos]):
                return self.idx[
                    conn.source
                ], f"{conn.source_name} = {buf[pos]!r} (into {conn.target_name})"
        return i, "non-finite input"


def feedthrough(md) -> dict[str, list[str]]:
    """output -> the inputs it depends on directly (FMI 2.0: no attribute = every input)."""
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    out: dict[str, list[str]] = {}
    for u in md.outputs:
        deps = (
            inputs
            if u.dependencies is None
            else [d.name for d in u.dependencies if d.causality == "input"]
        )
        out[u.variable.name] = list(deps)
    return out
