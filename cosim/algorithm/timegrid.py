"""The master's time grid: every time is ``start + n * base_step``."""

from __future__ import annotations

import math
from collections.abc import Iterable

__all__ = ["clean_time", "lcm"]


def clean_time(t: float) -> float:
    """t0 + n*h rounded to 15 significant digits: 0.30000000000000004 -> 0.3."""
    return float(f"{t:.15g}")


def lcm(values: Iterable[int]) -> int:
    """Least common multiple of positive integers (the period of a multi-rate schedule)."""
    out = 1
    for v in values:
        out = out * v // math.gcd(out, v)
    return out
