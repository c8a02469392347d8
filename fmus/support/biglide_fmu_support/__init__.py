"""Shared adapter code for the project's FMUs (pythonfmu slaves run by the native binary).

This package is bundled into the ``resources/`` of every FMU built by :mod:`cosim.build.fmubuild`
under the name ``biglide_fmu_support`` (a name unique to this project: pythonfmu caches helper
modules process-wide by name, so a generic name could collide with another vendor's FMU loaded
in the same process). It holds NO mutable module state: everything mutable lives on the
adapter instances, so FMUs of several kinds loaded in one process share it safely.

Usage (one FMU script = one table + a few hooks)::

    from biglide_fmu_support import FmuAdapter, inp, out, par, FAULT_CODE

    class MyModel(FmuAdapter):
        VARIABLES = (inp("u", "N", "input force", 0.0),
                     out("y", "m", "position", get="_model.y"),
                     par("k", "N/m", "stiffness", 1.0),
                     FAULT_CODE)
        def _create_model(self): return Model(self.k)          # from the current parameters
        def _advance(self, t, h): self._model.step(h, self.u)   # one call into the model

See :class:`FmuAdapter` for the contract and docs/fmus.md for the binary that runs it.
"""

# Import every submodule now: a later FMU in the same interpreter must not need this package's
# folder (it belongs to the first FMU loaded, and the host may delete it).
from . import controller  # noqa: F401
from .adapter import (
    FAULT_CODE,
    FAULT_DISCARD,
    FAULT_ERROR,
    FAULT_INIT,
    FAULT_NONE,
    STATE_FORMAT,
    FaultCode,
    FmuAdapter,
    Var,
    inp,
    out,
    par,
)

__all__ = [
    "FAULT_CODE",
    "FAULT_DISCARD",
    "FAULT_ERROR",
    "FAULT_INIT",
    "FAULT_NONE",
    "STATE_FORMAT",
    "FaultCode",
    "FmuAdapter",
    "Var",
    "inp",
    "out",
    "par",
]
