"""Figures of a Biglide run, like the paper's Figs. 3-8 (``[postprocess] plots``).

Writes into the output directory: ``trajectory.png`` (end effector against the reference
circle), ``radial_error.png``, ``velocities.png`` (dx, dy and their references), ``forces.png``
(Gamma1, Gamma2), ``internal_forces.png`` (the plant's leg forces and, for the PDC, the
controller's lambda_hat). Lengths in mm and forces in N, as in the paper's figures.

``cosim run`` draws them in a plotting process (:mod:`cosim.observer.plotting`): :func:`preload`
imports matplotlib there while the run goes on, and ``part=(k, n)`` draws the k-th of n
shares of the figures, so that two processes draw them side by side.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

from .metrics import _circle_of

__all__ = ["hook", "preload"]

FIGURES = (
    "trajectory.png",
    "radial_error.png",
    "velocities.png",
    "forces.png",
    "internal_forces.png",
)
"""in the order drawn; ``part`` (k, 2) splits them 3 + 2 (the last two have two axes each,
like velocities: about the same work in each half)"""
_SHARES = {2: (FIGURES[:3], FIGURES[3:])}


def _figure(figsize):
    """A figure on an Agg canvas, without pyplot (no global figure manager, no GUI backend)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def preload() -> None:
    """Import what drawing needs (about 0.3 s: more than a short run)."""
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.figure  # noqa: F401


def _wanted(part) -> tuple[str, ...]:
    if part is None:
        return FIGURES
    k, n = part
    if not (isinstance(n, int) and n >= 1 and isinstance(k, int) and 0 <= k < n):
        raise ValueError(f"part={part!r}: allowed is (k, n) with integers n >= 1, 0 <= k < n")
    return (_SHARES.get(n) or tuple(FIGURES[i::n] for i in range(n)))[k]


def hook(result, output_dir, scenario=None, part=None, **_):
    """Write the figures (all, or ``part=(k, n)``: the k-th share of n) into ``output_dir``;
    ``{"figures": [file names written]}``.

    Parameters
    ----------
    result : cosim.RunResult
        The run's rows.
    output_dir : path
        Where the figures are written.
    scenario : cosim.Scenario, optional
        The run's scenario (the reference circle).
    part : tuple of int, optional
        ``(k, n)``: draw only the k-th of n shares of the figures.
    **_
        The other options of a hook, ignored.

    Returns
    -------
    dict
        ``{"figures": [file names]}``.
    """
    import numpy as np

    wanted = _wanted(part)

    out = Path(output_dir)
    names = set(result.names)
    t = result.time

    def col(name):
        return result[name] if name in names else None

    xc, yc, R = _circle_of(scenario if scenario is not None else result.scenario)
    title = f"{scenario.description if scenario is not None and scenario.description else ''}"
    written = []

    def save(fig, name):
        # margins fixed at creation (no tight_layout); zlib level 1: the five PNGs in 50
        # instead of 82 ms, 1.1x larger
        fig.savefig(out / name, dpi=110, pil_kwargs={"compress_level": 1})
        written.append(name)

    x, y = col("plant.x"), col("plant.y")
    if x is not None and y is not None and "trajectory.png" in wanted:
        fig = _figure((5, 5))
        fig.subplots_adjust(left=0.16, right=0.97, bottom=0.1, top=0.9)
        ax = fig.add_subplot()
        th = np.linspace(0.0, 2 * math.pi, 401)
        ax.plot(
            1e3 * (xc + R * np.cos(th)),
            1e3 * (yc + R * np.sin(th)),
            "k--",
            lw=1,
            label="reference circle",
        )
        ax.plot(1e3 * x, 1e3 * y, lw=1.2, label="end effector")
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_aspect("equal")
        ax.legend()
        # a fixed title position: matplotlib's automatic one measures every tick label again
        ax.set_title(textwrap.fill(title or "trajectory", 48), fontsize=9, y=1.0)
        save(fig, "trajectory.png")
    if x is not None and y is not None and "radial_error.png" in wanted:
        fig = _figure((6, 3.2))
        fig.subplots_adjust(left=0.13, right=0.97, bottom=0.16, top=0.95)
        ax = fig.add_subplot()
        eps = 1e3 * (np.hypot(np.asarray(x) - xc, np.asarray(y) - yc) - R)
        ax.plot(t, eps)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("radial error [mm]")
        ax.grid(True)
        save(fig, "radial_error.png")

    panels = [
        (
            "velocities.png",
            [("plant.dx", "dx"), ("trajectory.dx_ref", "dx_ref")],
            [("plant.dy", "dy"), ("trajectory.dy_ref", "dy_ref")],
            "velocity [mm/s]",
            1e3,
        ),
        (
            "forces.png",
            [("controller.Gamma1", "Gamma1"), ("plant.Gamma1_applied", "applied")],
            [("controller.Gamma2", "Gamma2"), ("plant.Gamma2_applied", "applied")],
            "force [N]",
            1.0,
        ),
        (
            "internal_forces.png",
            [("plant.lambda1", "plant"), ("controller.lambda1_hat", "lambda_hat")],
            [("plant.lambda2", "plant"), ("controller.lambda2_hat", "lambda_hat")],
            "leg force [N]",
            1.0,
        ),
    ]
    for fname, left, right, ylabel, scale in panels:
        if fname not in wanted or not any(c in names for c, _ in left + right):
            continue
        fig = _figure((9, 3.2))
        fig.subplots_adjust(left=0.08, right=0.98, bottom=0.16, top=0.9, wspace=0.28)
        axes = fig.subplots(1, 2)
        for ax, series, k in ((axes[0], left, 1), (axes[1], right, 2)):
            for c, label in series:
                v = col(c)
                if v is not None:
                    ax.plot(t, scale * v, lw=1, label=label)
            ax.set_xlabel("t [s]")
            ax.set_ylabel(ylabel)
            ax.grid(True)
            ax.legend(fontsize=8)
            ax.set_title(f"{fname.split('.')[0].replace('_', ' ')} {k}", y=1.0)
        save(fig, fname)
    return {"figures": written}


hook.preload = preload  # type: ignore[attr-defined]  # what cosim.observer.plotting calls in the plotting process during the run
