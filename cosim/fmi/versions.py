"""The instance class for an FMU's FMI version (2.0: :class:`~cosim.fmi.instance.Instance`,
3.0: :class:`~cosim.fmi.instance3.Instance3`)."""

from __future__ import annotations

from .instance import Instance
from .instance3 import Instance3

__all__ = ["instance_class"]


def instance_class(md) -> type:
    """:class:`Instance` for an FMI 2.0 model description, :class:`Instance3` for FMI 3.0."""
    return Instance3 if str(md.fmiVersion).startswith("3.") else Instance
