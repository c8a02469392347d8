"""The recorder: reads the recorded variables into preallocated buffers and copies them into
the result's rows at every record point; checks each row for NaN/inf and asks the stop
condition.

Reading and recording are apart because a slow instance is read when it *steps* (its outputs
are then held until its next step: zero-order hold), while a row is written at every record
point (:class:`~cosim.algorithm.schedule.Phase`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from ctypes import c_size_t, c_uint
from typing import Any, NamedTuple

import numpy as np

from ..algorithm.timegrid import clean_time
from ..fmi.instance import CTYPE, GET, KIND, Instance
from ..fmi.status import DIVERGED, ERROR, FMI2_WARNING, Stop, failure

__all__ = ["RecordRead", "Recorder", "RowView", "StopCondition"]

StopCondition = Callable[[float, Mapping[str, float]], Any]
"""``stop(time, values) -> falsy | True | "reason"``, called at every record point with the
recorded values; a truthy answer stops the run with status ``"diverged"``.

A stop condition may declare the box it tests: an attribute ``box``, ``{name: (lo, hi)}`` or
a callable returning that, promising a falsy answer whenever every named value lies in its
closed interval. The recorder then tests the box itself and calls the condition only for a
row outside it (or holding a NaN); with a box naming a variable that is not recorded, it is
called at every record point as without one."""


class RecordRead(NamedTuple):
    """Read ``n`` recorded variables of one instance into ``buffer`` (untyped ctypes: ``n`` a
    c_size_t)."""

    get: Callable
    component: Any
    vrs: Any
    n: Any
    buffer: Any


class RowView(Mapping):
    """Read-only mapping name -> value of the current record row (for stop conditions).

    Parameters
    ----------
    names : list of str
        The row's columns (``instance.variable``).
    """

    def __init__(self, names: list[str]):
        self._index = {n: k for k, n in enumerate(names)}
        self.row: np.ndarray = np.empty(0)  # set to the row asked about (none before)

    def __getitem__(self, name: str) -> float:
        return float(self.row[self._index[name]])

    def __iter__(self):
        return iter(self._index)

    def __len__(self) -> int:
        return len(self._index)


def _box_columns(stop_condition, names: list[str]) -> tuple | None:
    """The stop condition's declared box as ``((column, lo, hi), ...)``, or None (no box, or
    one naming a variable that is not recorded)."""
    box = getattr(stop_condition, "box", None)
    if box is None:
        return None
    if callable(box):
        box = box()
    index = {n: k for k, n in enumerate(names)}
    if not box or any(name not in index for name in box):
        return None
    return tuple((index[name], float(lo), float(hi)) for name, (lo, hi) in box.items())


def _inside(row, box: tuple) -> bool:
    """Every boxed value of ``row`` in its interval (False for a NaN)."""
    for k, lo, hi in box:
        if not lo <= row[k] <= hi:
            return False
    return True


class Recorder:
    """Records ``names`` (``instance.variable``); ``times`` and ``values`` (shape
    ``(n_rows, len(names))``) hold the rows, ``rows`` how many are written. :meth:`attach`
    to the instances once they are instantiated, :meth:`allocate` the rows, then
    :meth:`sample` and :meth:`record`.

    Parameters
    ----------
    names : list of str
        The recorded variables (``instance.variable``).
    stop_condition : callable, optional
        Asked about every row (:data:`StopCondition`).
    """

    def __init__(self, names: list[str], stop_condition: StopCondition | None = None):
        self.names = list(names)
        self.stop_condition = stop_condition
        self._row_view = RowView(self.names) if stop_condition is not None else None
        self._box = _box_columns(stop_condition, self.names)
        self.reads: list[list[RecordRead]] = []
        self.copies: list[tuple] = []
        """(view of a read buffer, its columns in the row: a slice or an index array)"""
        self.col_instance: list[int] = []
        self._buffers: list = []  # keeps the ctypes arrays alive as long as their numpy views
        self.times = np.zeros(0)
        self.values = np.zeros((0, len(self.names)))
        self.rows = 0

    def attach(self, insts: list[Instance]) -> None:
        """Preallocate one read per (instance, variable kind) of the recorded variables.

        Parameters
        ----------
        insts : list of Instance
            The run's instances, instantiated, in index order.
        """
        idx = {inst.name: inst.index for inst in insts}
        self.reads = [[] for _ in insts]
        by_inst: dict[tuple[int, str], list[tuple[int, str]]] = {}
        for col, full in enumerate(self.names):
            iname, _, var = full.partition(".")
            i = idx[iname]
            by_inst.setdefault((i, KIND[insts[i].variables[var].type]), []).append((col, var))
            self.col_instance.append(i)
        for (i, kind), cols in by_inst.items():
            inst = insts[i]
            k = len(cols)
            buf = (CTYPE[kind] * k)()
            vrs = (c_uint * k)(*[inst.variables[var].valueReference for _, var in cols])
            self.reads[i].append(
                RecordRead(inst.raw_untyped(GET[kind]), inst.component, vrs, c_size_t(k), buf)
            )
            col_idx = np.array([col for col, _ in cols], dtype=np.intp)
            # contiguous columns -> a slice (cheaper than fancy indexing)
            target: slice | np.ndarray
            if np.all(np.diff(col_idx) == 1):
                target = slice(int(col_idx[0]), int(col_idx[-1]) + 1)
            else:
                target = col_idx
            self.copies.append((np.ctypeslib.as_array(buf), target))
            self._buffers.append(buf)

    @property
    def recorded(self) -> list[int]:
        """Instances with recorded variables."""
        return [i for i, reads in enumerate(self.reads) if reads]

    def allocate(self, n_rows: int) -> None:
        """Room for ``n_rows`` rows; binds :attr:`sample` and :attr:`record` for this run.

        Parameters
        ----------
        n_rows : int
            Rows the run records.
        """
        self.times = np.full(n_rows, np.nan)
        self.values = np.full((n_rows, len(self.names)), np.nan)
        self.rows = 0
        # the closures replace the methods (not methods that call them): the loop calls them
        # at every base step
        self.sample, self.record = self._hot_path()  # type: ignore[method-assign]

    def sample(self, instances) -> None:
        """Read the recorded variables of ``instances`` into the buffers (replaced by a
        closure over this run's tables in :meth:`allocate`).

        Parameters
        ----------
        instances : iterable of int
            Indices of the instances to read.

        Raises
        ------
        Stop
            A read returned more than fmi2Warning.
        """
        self._hot_path()[0](instances)

    def record(self, t: float) -> None:
        """Write the next row at time t from the buffers; raises :class:`Stop` (the row kept)
        on a non-finite value or when the stop condition answers (replaced by a closure over
        this run's tables in :meth:`allocate`).

        Parameters
        ----------
        t : float
            The record point [s].

        Raises
        ------
        Stop
            A non-finite value, or the stop condition answered.
        """
        self._hot_path()[1](t)

    def _hot_path(self):
        """``(sample, record)`` as closures: the loop calls them at every base step, and
        closure variables are cheaper to read than attributes."""
        reads, copies, times, values = self.reads, self.copies, self.times, self.values
        stop_condition, box = self.stop_condition, self._box
        nonfinite_stop, check_row = self.nonfinite_stop, self.check_row

        def sample(instances) -> None:
            for i in instances:
                for get, comp, vrs, k, buf in reads[i]:
                    st = get(comp, vrs, k, buf)
                    if st > FMI2_WARNING:
                        raise failure(st, i, "reading recorded variables")

        def record(t: float) -> None:
            r = self.rows
            row = values[r]
            for view, target in copies:
                row[target] = view
            times[r] = clean_time(t)
            x = row.sum()
            if x - x:  # NaN or inf somewhere (one sum instead of a test per column)
                stop = nonfinite_stop(r)
                if stop is not None:  # (else only the sum overflowed)
                    raise stop
            if stop_condition is not None and not (box and _inside(row, box)):
                check_row(r)
            self.rows = r + 1

        return sample, record

    def nonfinite_stop(self, r: int) -> Stop | None:
        """The :class:`Stop` (the row kept) for row ``r``'s first NaN/inf, or None.

        Parameters
        ----------
        r : int
            The row.

        Returns
        -------
        Stop or None
        """
        row = self.values[r]
        for k in range(len(row)):
            if not math.isfinite(row[k]):
                return Stop(
                    DIVERGED,
                    self.col_instance[k],
                    f"non-finite value: {self.names[k]} = "
                    f"{float(row[k])!r} at t = {float(self.times[r])!r}",
                    keep_row=True,
                )
        return None

    def check_row(self, r: int) -> None:
        """Ask the stop condition about the written row ``r``; raises :class:`Stop` (the row
        kept) when it answers.

        Parameters
        ----------
        r : int
            The row, written.

        Raises
        ------
        Stop
            The stop condition answered, or raised.
        """
        view, condition = self._row_view, self.stop_condition
        # the loops call this only when there is a stop condition (and so a row view)
        assert view is not None and condition is not None
        view.row = self.values[r]
        try:
            answer = condition(self.times[r], view)
        except Exception as e:  # the hook's own fault: the run stops as an error, rows kept
            raise Stop(
                ERROR,
                None,
                f"the stop condition raised {type(e).__name__}: {e} at t = "
                f"{float(self.times[r])!r}",
                keep_row=True,
            ) from None
        if answer:
            reason = answer if isinstance(answer, str) else "stop condition met"
            raise Stop(DIVERGED, None, f"{reason} at t = {float(self.times[r])!r}", keep_row=True)

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        """``(time, values)`` of the rows written.

        Returns
        -------
        time : numpy.ndarray, shape (rows,)
            The record points [s].
        values : numpy.ndarray, shape (rows, len(names))
            The rows.
        """
        return self.times[: self.rows], self.values[: self.rows]
