"""The names of Cython's pure-Python mode that the model uses, for an interpreter without Cython.

The model's C types live in the ``.pxd`` files beside its modules (Cython's augmenting
declarations), so that a build with Cython compiles the same source to C arithmetic
(docs/performance.md, "Compiled models"); ``cosim build`` ships those extension modules inside
the FMUs. What stays in the ``.py`` files is ``cython.compiled`` (to pick C's libm functions)
and the ``@cython.locals`` of a plain Python class's methods, which a ``.pxd`` cannot declare.
Where Cython is not installed (a bare libpython running an FMU, or the master in a minimal
environment) ``import cython`` fails and the modules import this instead: every declaration is
a no-op and the source runs as the plain Python it is.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

__all__ = [
    "compiled",
    "double",
    "int",
    "bint",
    "Py_ssize_t",
    "declare",
    "locals",
    "cclass",
    "cfunc",
    "ccall",
    "inline",
    "final",
]

#: False here; True inside a compiled module (Cython substitutes its own constant).
compiled = False


class double(float):
    """Cython's C double; ``cython.double[:]`` (a typed memoryview of doubles) is this too."""

    def __class_getitem__(cls, _item: Any) -> type:
        return cls


int = int  # noqa: A001,PLW0127 - Cython's C int; a Python int here
bint = bool
Py_ssize_t = int


def declare(_type: Any = None, value: Any = None, **_options: Any) -> Any:
    """``x = cython.declare(cython.double, visibility="public")`` in a class body: a C field of
    the extension type; here a class attribute holding ``value`` (the instance sets its own)."""
    return value


def locals(**_types: Any) -> Callable:  # noqa: A001 - Cython's name
    """``@cython.locals(x=cython.double, ...)``: C types of local variables; no-op here."""
    return _identity


def _identity(f: Callable) -> Callable:
    return f


cclass = cfunc = ccall = inline = final = _identity
