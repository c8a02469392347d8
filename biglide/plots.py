"""Figures of a Biglide run, like the paper's Figs. 3-8 (``[postprocess] plots``).

Writes into the output directory: ``trajectory.png`` (end effector against the reference
circle), ``radial_error.png``, ``velocities.png`` (dx, dy and their references), ``forces.png``
(Gamma1, Gamma2, the saturation +-Gamma_max drawn), ``internal_forces.png`` (the plant's leg
forces and, for the PDC, the controller's lambda_hat). Lengths in mm and forces in N, as in the
paper's figures. Every title names the run (controller, payload, epsilon_t: :func:`run_label`);
every PNG carries its axes' labels in a text chunk ``Axes`` (JSON: per axis ``x``, ``y``,
``title``, ``suptitle`` and the ``lines``' labels), so that a test or a tool reads what a figure shows without looking at it.

``cosim run`` draws them in a plotting process (:mod:`cosim.observer.plotting`): :func:`preload`
imports matplotlib there while the run goes on, and ``part=(k, n)`` draws the k-th of n
shares of the figures, so that two processes draw them side by side.
"""

from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

from .metrics import _circle_of
from .parameters import NOMINAL

__all__ = ["hook", "preload", "run_label"]

#: the controller FMUs' names and the figures' short names for them
_CONTROLLERS = {"BiglidePdcController": "PDC", "BiglideCtcController": "CTC"}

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


def _si(value: float, unit: str) -> str:
    """``value`` in an engineering format: 1e-4 s as "100 us", 0.0 kg as "0 kg"."""
    for factor, prefix in ((1.0, ""), (1e-3, "m"), (1e-6, "u")):
        if value == 0 or abs(value) >= factor:
            return f"{value / factor:g} {prefix}{unit}"
    return f"{value:g} {unit}"


def run_label(scenario) -> str:
    """The run a figure shows, in a few words: controller, payload, epsilon_t.

    Parameters
    ----------
    scenario : cosim.scenario.Scenario or None
        The run's scenario (its ``fmus``: the ``controller`` instance's FMU name, the
        ``plant``'s ``delta_m`` [kg]; and the controller's communication step [s]).

    Returns
    -------
    str
        For example ``"PDC, payload 0 kg, eps 100 us"``; the parts that the scenario does not
        have are left out (``""`` without a scenario).
    """
    fmus = getattr(scenario, "fmus", None) or {}
    parts = []
    controller = fmus.get("controller")
    if controller is not None:
        stem = Path(str(controller.path)).stem
        parts.append(_CONTROLLERS.get(stem, stem))
    plant = fmus.get("plant")
    if plant is not None:
        parts.append("payload " + _si(float(plant.parameters.get("delta_m", 0.0)), "kg"))
    if controller is not None and hasattr(scenario, "step_of"):
        parts.append("eps " + _si(float(scenario.step_of("controller")), "s"))
    return ", ".join(parts)


def _gamma_max(scenario) -> float:
    """The command saturation [N] the controller runs with (its ``Gamma_max``)."""
    fmus = getattr(scenario, "fmus", None) or {}
    controller = fmus.get("controller")
    if controller is not None and "Gamma_max" in controller.parameters:
        return float(controller.parameters["Gamma_max"])
    return float(NOMINAL.Gamma_max)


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

    scen = scenario if scenario is not None else getattr(result, "scenario", None)
    xc, yc, R = _circle_of(scen)
    run = run_label(scen)
    description = scen.description if scen is not None and scen.description else ""
    written = []

    def save(fig, name):
        # margins fixed at creation (no tight_layout); zlib level 1: the five PNGs in 50
        # instead of 82 ms, 1.1x larger
        axes = [
            {
                "x": ax.get_xlabel(),
                "y": ax.get_ylabel(),
                "title": ax.get_title(),
                "suptitle": fig.get_suptitle(),
                "lines": [ln.get_label() for ln in ax.get_lines()],
            }
            for ax in fig.axes
        ]
        fig.savefig(
            out / name,
            dpi=110,
            metadata={"Axes": json.dumps(axes)},
            pil_kwargs={"compress_level": 1},
        )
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
        # the description wrapped, the run on a line of its own
        head = "\n".join(filter(None, (textwrap.fill(description, 48), run))) or "trajectory"
        ax.set_title(head, fontsize=9, y=1.0)
        save(fig, "trajectory.png")
    if x is not None and y is not None and "radial_error.png" in wanted:
        fig = _figure((6, 3.2))
        fig.subplots_adjust(left=0.13, right=0.97, bottom=0.16, top=0.9)
        ax = fig.add_subplot()
        eps = 1e3 * (np.hypot(np.asarray(x) - xc, np.asarray(y) - yc) - R)
        ax.plot(t, eps)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("radial error [mm]")
        ax.set_title(f"radial error from the circle: {run}" if run else "radial error", y=1.0)
        ax.grid(True)
        save(fig, "radial_error.png")

    # (file, (left axis' series, its title), (right axis'), y label, scale); a series is
    # (column, legend label)
    panels = [
        (
            "velocities.png",
            ([("plant.dx", "dx"), ("trajectory.dx_ref", "dx_ref")], "x velocity"),
            ([("plant.dy", "dy"), ("trajectory.dy_ref", "dy_ref")], "y velocity"),
            "velocity [mm/s]",
            1e3,
        ),
        (
            "forces.png",
            (
                [("controller.Gamma1", "command Gamma1"), ("plant.Gamma1_applied", "applied")],
                "actuator 1 force",
            ),
            (
                [("controller.Gamma2", "command Gamma2"), ("plant.Gamma2_applied", "applied")],
                "actuator 2 force",
            ),
            "force [N]",
            1.0,
        ),
        (
            "internal_forces.png",
            (
                [("plant.lambda1", "plant"), ("controller.lambda1_hat", "lambda_hat")],
                "leg 1 internal force",
            ),
            (
                [("plant.lambda2", "plant"), ("controller.lambda2_hat", "lambda_hat")],
                "leg 2 internal force",
            ),
            "leg force [N]",
            1.0,
        ),
    ]
    for fname, left, right, ylabel, scale in panels:
        if fname not in wanted or not any(c in names for c, _ in left[0] + right[0]):
            continue
        fig = _figure((9, 3.4))
        fig.subplots_adjust(left=0.08, right=0.98, bottom=0.15, top=0.84, wspace=0.28)
        if run:
            fig.suptitle(run, fontsize=9, y=0.99)
        axes = fig.subplots(1, 2)
        for ax, (series, head) in ((axes[0], left), (axes[1], right)):
            _draw_series(ax, t, [(col(c), label) for c, label in series], scale)
            if fname == "forces.png":
                g = _gamma_max(scen)
                ax.axhline(g, color="k", ls=":", lw=0.8, label=f"saturation +-{g:g} N")
                ax.axhline(-g, color="k", ls=":", lw=0.8)
            ax.set_xlabel("t [s]")
            ax.set_ylabel(ylabel)
            ax.grid(True)
            ax.legend(fontsize=8)
            ax.set_title(head, y=1.0)
        save(fig, fname)
    return {"figures": written}


def _draw_series(ax, t, series, scale):
    """Plot each (values, label) of ``series`` (values None: absent); a series equal to the
    first one at every sample (the applied force of a plant that did not saturate it) is not
    drawn over it but named in the first one's legend entry."""
    import numpy as np

    present = [(np.asarray(v), label) for v, label in series if v is not None]
    if not present:
        return
    first, label = present[0]
    rest = [(v, lab) for v, lab in present[1:] if not np.array_equal(v, first)]
    same = [lab for v, lab in present[1:] if np.array_equal(v, first)]
    ax.plot(t, scale * first, lw=1, label=label + "".join(f" (= {e})" for e in same))
    for v, lab in rest:
        ax.plot(t, scale * v, lw=1, label=lab)


hook.preload = preload  # type: ignore[attr-defined]  # what cosim.observer.plotting calls in the plotting process during the run
