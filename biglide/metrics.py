"""Tracking metrics of a Biglide run (the paper's Table 1 criteria and the ones it lacks).

Post-processing hook for ``cosim run`` (``[postprocess] hooks = ["biglide.metrics:hook"]``): it
reads the recorded columns ``plant.x``, ``plant.y``, ``trajectory.x_ref``, ``trajectory.y_ref``
and ``plant.Gamma1_applied``/``Gamma2_applied`` (or ``controller.Gamma1``/``Gamma2``) from the
run's result and returns the metrics that go into ``metrics.json``.

* ``IAE`` [m s]: the paper's J_IAE, the integral of |radial error|, the radial error being the
  distance of the end effector from the reference circle: ``|X - X_c| - R``.
* ``IAE_tracking`` [m s]: the integral of |X - X_ref|; the radial error hides a lag along the
  circle, this does not.
* ``ISV`` [N^2 s]: the paper's J_ISV, the integral of Gamma1^2 + Gamma2^2 (the commanded forces
  when recorded, as the paper's "control"; else the applied ones).
* ``max_radial_error``, ``max_tracking_error`` [m].

Integrals by the trapezoidal rule over the recorded samples.
"""

from __future__ import annotations

import math

from .trajectory import DEFAULT_CENTRE, DEFAULT_RADIUS

__all__ = ["circle_metrics", "hook", "left_workspace", "DEFAULT_RADIUS", "DIVERGENCE_MARGIN"]

# DEFAULT_RADIUS [m]: the trajectory's default radius (biglide.trajectory), re-exported.


#: A run has diverged when a slider comes this close to the end of the plant's rails [m]; the
#: plant itself fails (fmi2Error) at the end of the rails.
DIVERGENCE_MARGIN = 0.001


def left_workspace(time, values):
    """``[simulation] stop_condition`` of the paper's scenarios: the robot is lost.

    Stops the run as "diverged" (with this message) when a slider comes within
    :data:`DIVERGENCE_MARGIN` of the end of the plant's rails (the workspace box widened by
    ``biglide.plant.STROKE_MARGIN``), before the plant reports leaving them as an error.
    Needs ``plant.q1`` and ``plant.q2`` recorded.
    """
    from .kinematics import WORKSPACE_Q1, WORKSPACE_Q2
    from .plant import STROKE_MARGIN

    m = STROKE_MARGIN - DIVERGENCE_MARGIN
    for name, (lo, hi) in (("plant.q1", WORKSPACE_Q1), ("plant.q2", WORKSPACE_Q2)):
        q = values[name]
        if not (lo - m <= q <= hi + m):
            return (f"diverged: {name} = {q:.6g} m at t = {time:.6g} s is outside "
                    f"[{lo - m:.4f}, {hi + m:.4f}] m (the workspace box widened by {m * 1e3:g} mm): "
                    f"the robot is lost")
    return None


def _left_workspace_failure(message: str) -> str | None:
    """A plant step that left the rails (the plant's WorkspaceError, an fmi2Error) is the
    event :func:`left_workspace` stops: the same status, "diverged"."""
    return "diverged" if "WorkspaceError" in message else None


left_workspace.failure_status = _left_workspace_failure


def _trapz(t, f) -> float:
    return float(sum(0.5 * (t[i + 1] - t[i]) * (f[i + 1] + f[i]) for i in range(len(t) - 1)))


def circle_metrics(t, x, y, x_ref, y_ref, G1, G2, xc: float, yc: float, radius: float) -> dict:
    """Metrics of one run from sampled signals (sequences of equal length, SI units)."""
    n = len(t)
    if n == 0:
        return {"IAE": 0.0, "IAE_tracking": 0.0, "ISV": 0.0, "max_radial_error": 0.0,
                "max_tracking_error": 0.0}
    radial = [abs(math.hypot(x[i] - xc, y[i] - yc) - radius) for i in range(n)]
    track = [math.hypot(x[i] - x_ref[i], y[i] - y_ref[i]) for i in range(n)]
    power = [G1[i] * G1[i] + G2[i] * G2[i] for i in range(n)]
    return {
        "IAE": _trapz(t, radial),
        "IAE_tracking": _trapz(t, track),
        "ISV": _trapz(t, power),
        "max_radial_error": max(radial),
        "max_tracking_error": max(track),
    }


def _circle_of(scenario):
    xc, yc = DEFAULT_CENTRE  # the trajectory FMU's defaults
    radius = DEFAULT_RADIUS
    cfg = getattr(scenario, "fmus", {}).get("trajectory") if scenario is not None else None
    if cfg is not None:
        xc = float(cfg.parameters.get("xc", xc))
        yc = float(cfg.parameters.get("yc", yc))
        radius = float(cfg.parameters.get("radius", radius))
    return xc, yc, radius


def hook(result, output_dir=None, scenario=None, **_):
    """``cosim run`` post-processing hook: the metrics above, merged into metrics.json."""
    names = set(result.names)

    def col(*candidates):
        for c in candidates:
            if c in names:
                return [float(v) for v in result[c]]
        raise KeyError(f"none of the columns {candidates} was recorded; add them to [record]")

    t = [float(v) for v in result.time]
    x, y = col("plant.x"), col("plant.y")
    x_ref, y_ref = col("trajectory.x_ref"), col("trajectory.y_ref")
    G1 = col("controller.Gamma1", "plant.Gamma1_applied")
    G2 = col("controller.Gamma2", "plant.Gamma2_applied")
    xc, yc, radius = _circle_of(scenario if scenario is not None else result.scenario)
    m = circle_metrics(t, x, y, x_ref, y_ref, G1, G2, xc, yc, radius)
    m["circle"] = {"xc": xc, "yc": yc, "radius": radius}
    m["units"] = {"IAE": "m*s", "IAE_tracking": "m*s", "ISV": "N^2*s", "max_radial_error": "m",
                  "max_tracking_error": "m"}
    return m
