"""Progress callback of ``bench_instructions``: callgrind's instrumentation on from the first
base step to the end of the run (``$BIGLIDE_CG_MARKER``: the marker library,
``$BIGLIDE_CG_T_END``: the run's end [s]). The scenario's own stop condition stays."""

from __future__ import annotations

import ctypes
import os

_lib = ctypes.CDLL(os.environ["BIGLIDE_CG_MARKER"])
_T_END = float(os.environ["BIGLIDE_CG_T_END"])
_on = [False]


def hook(t, t0, t_end):
    if not _on[0]:
        _on[0] = True
        _lib.cg_start()
    elif t >= _T_END - 1e-9:
        _lib.cg_stop()
