"""Tracking metrics of a Biglide run (the paper's Table 1 criteria and the ones it lacks).

Post-processing hook for ``cosim run`` (``[postprocess] hooks = ["biglide.metrics:hook"]``): it
reads the recorded columns ``plant.x``, ``plant.y``, ``trajectory.x_ref``, ``trajectory.y_ref``
and ``plant.Gamma1_applied``/``Gamma2_applied`` (or ``controller.Gamma1``/``Gamma2``) from the
run's result and returns the metrics that go into ``metrics.json``.

* ``IAE`` [m s]: the paper's J_IAE, the integral of ``|radial error|``, the radial error being the
  distance of the end effector from the reference circle: ``|X - X_c| - R``.
* ``IAE_tracking`` [m s]: the integral of ``|X - X_ref|``; the radial error hides a lag along the
  circle, this does not.
* ``ISV`` [N^2 s]: the paper's J_ISV, the integral of Gamma1^2 + Gamma2^2 (the commanded forces
  when recorded, as the paper's "control"; else the applied ones).
* ``max_radial_error``, ``max_tracking_error`` [m].
* ``inside_workspace`` [bool]: the run stayed in the workspace: it reached the scenario's stop
  time (a run stopped by :func:`left_workspace`, status "diverged", or by any failure did not)
  **and** every recorded ``plant.q1``, ``plant.q2`` lies in the workspace box
  ``WORKSPACE_Q1 x WORKSPACE_Q2`` of :mod:`biglide.kinematics` (the box itself, not the rails'
  stroke: a run can end "ok" with ``inside_workspace`` false, having swung up to 9 mm past it).
  ``None`` when ``plant.q1``/``q2`` are not recorded.
* ``workspace_excursion`` [m]: the largest distance of a recorded ``q1`` or ``q2`` outside that
  box (0 inside it).
* ``membership_spread`` [1]: how much the Takagi-Sugeno scheduling does in the run: the largest,
  over the rules i = 1..4, of ``max_t h_i(t) - min_t h_i(t)``, the recorded membership grades
  ``controller.h1``..``h4`` (in [0, 1]: 0 means one fixed convex blend of the vertex gains,
  i.e. a linear controller, over the whole run; 1 means some rule went from fully off to fully
  on). ``None`` when the h_i are not recorded (the CTC has none).
* ``controller_model``, ``model_mismatch``: the robot as the controller models it, beside
  the plant's parameters (:func:`model_report`). A controller whose model differs from the
  plant (``--set controller.m1=0.9``: a robustness study) is a supported case: the metrics
  above come from the recorded plant whatever the controller believes.

Integrals by the trapezoidal rule over the recorded samples.
"""

from __future__ import annotations

import math

from .trajectory import DEFAULT_CENTRE, DEFAULT_RADIUS

__all__ = [
    "circle_metrics",
    "workspace_metrics",
    "membership_spread",
    "hook",
    "left_workspace",
    "model_report",
    "DEFAULT_RADIUS",
    "DIVERGENCE_MARGIN",
    "MEMBERSHIPS",
]

#: the recorded membership grades of the PDC's four rules (``membership_spread``)
MEMBERSHIPS = ("controller.h1", "controller.h2", "controller.h3", "controller.h4")

# DEFAULT_RADIUS [m]: the trajectory's default radius (biglide.trajectory), re-exported.


#: A run has diverged when a slider comes this close to the end of the plant's rails [m]; the
#: plant itself fails (fmi2Error) at the end of the rails.
DIVERGENCE_MARGIN = 0.001


def _workspace_box() -> dict[str, tuple[float, float]]:
    """``{plant.q1: (lo, hi), plant.q2: (lo, hi)}`` [m]: where :func:`left_workspace` is
    silent (the workspace box widened by ``STROKE_MARGIN - DIVERGENCE_MARGIN``)."""
    from .kinematics import WORKSPACE_Q1, WORKSPACE_Q2
    from .plant import STROKE_MARGIN

    m = STROKE_MARGIN - DIVERGENCE_MARGIN
    return {
        "plant.q1": (WORKSPACE_Q1[0] - m, WORKSPACE_Q1[1] + m),
        "plant.q2": (WORKSPACE_Q2[0] - m, WORKSPACE_Q2[1] + m),
    }


def left_workspace(time, values):
    """``[simulation] stop_condition`` of the paper's scenarios: the robot is lost.

    Stops the run as "diverged" (with this message) when a slider comes within
    :data:`DIVERGENCE_MARGIN` of the end of the plant's rails (the workspace box widened by
    ``biglide.plant.STROKE_MARGIN``), before the plant reports leaving them as an error.
    Needs ``plant.q1`` and ``plant.q2`` recorded.

    Parameters
    ----------
    time : float
        The row's time [s].
    values : Mapping[str, float]
        The row's recorded values by name (``plant.q1``, ``plant.q2`` [m]).

    Returns
    -------
    str or None
        The reason to stop, or None: the robot is inside.
    """
    from .plant import STROKE_MARGIN

    m = STROKE_MARGIN - DIVERGENCE_MARGIN
    for name, (lo, hi) in _workspace_box().items():
        q = values[name]
        if not (lo <= q <= hi):
            return (
                f"diverged: {name} = {q:.6g} m at t = {time:.6g} s is outside "
                f"[{lo:.4f}, {hi:.4f}] m (the workspace box widened by {m * 1e3:g} mm): "
                f"the robot is lost"
            )
    return None


def _left_workspace_failure(message: str) -> str | None:
    """A plant step that left the rails (the plant's WorkspaceError, an fmi2Error) is the
    event :func:`left_workspace` stops: the same status, "diverged"."""
    return "diverged" if "WorkspaceError" in message else None


# the hook protocol reads attributes of the functions (docs/master.md); a function's type has no
# such attributes, hence the type: ignore on each
left_workspace.failure_status = _left_workspace_failure  # type: ignore[attr-defined]
# the master tests this box itself and calls left_workspace only for a row outside it
# (cosim/observer/recorder.py): one call per record point was most of the recorder's cost
left_workspace.box = _workspace_box  # type: ignore[attr-defined]


def _trapz(t, f) -> float:
    return float(sum(0.5 * (t[i + 1] - t[i]) * (f[i + 1] + f[i]) for i in range(len(t) - 1)))


class _Running:
    """The trapezoidal integral, the largest and the smallest value of one signal, fed a
    chunk of samples at a time (sequences of floats). The sums and comparisons are those of
    the whole sequence in one go (``sum`` of the trapezoids in order; ``max``/``min`` keep
    the first of equal values and pass over a NaN the same way), so a run read in chunks has
    the same metrics, to the bit, as one held in memory."""

    __slots__ = ("integral", "hi", "lo", "_t", "_f")

    def __init__(self) -> None:
        self.integral = 0.0
        self.hi = self.lo = self._t = self._f = None

    def add(self, t, f) -> None:
        if not len(f):
            return
        total, pt, pf = self.integral, self._t, self._f
        hi, lo = (f[0], f[0]) if self.hi is None else (self.hi, self.lo)
        for ti, fi in zip(t, f):
            if pt is not None:
                total += 0.5 * (ti - pt) * (fi + pf)
            if fi > hi:
                hi = fi
            if fi < lo:
                lo = fi
            pt, pf = ti, fi
        self.integral, self.hi, self.lo, self._t, self._f = total, hi, lo, pt, pf


class _CircleMetrics:
    """:func:`circle_metrics` fed chunk by chunk (:meth:`add`), for runs read from a file."""

    def __init__(self, xc: float, yc: float, radius: float) -> None:
        self.xc, self.yc, self.radius = xc, yc, radius
        self.radial, self.track, self.power = _Running(), _Running(), _Running()
        self.n = 0

    def add(self, t, x, y, x_ref, y_ref, G1, G2) -> None:
        n = len(t)
        xc, yc, radius = self.xc, self.yc, self.radius
        hypot = math.hypot
        self.radial.add(t, [abs(hypot(x[i] - xc, y[i] - yc) - radius) for i in range(n)])
        self.track.add(t, [hypot(x[i] - x_ref[i], y[i] - y_ref[i]) for i in range(n)])
        self.power.add(t, [G1[i] * G1[i] + G2[i] * G2[i] for i in range(n)])
        self.n += n

    def result(self) -> dict:
        if self.n == 0:
            return {
                "IAE": 0.0,
                "IAE_tracking": 0.0,
                "ISV": 0.0,
                "max_radial_error": 0.0,
                "max_tracking_error": 0.0,
            }
        return {
            "IAE": float(self.radial.integral),
            "IAE_tracking": float(self.track.integral),
            "ISV": float(self.power.integral),
            "max_radial_error": self.radial.hi,
            "max_tracking_error": self.track.hi,
        }


def circle_metrics(t, x, y, x_ref, y_ref, G1, G2, xc: float, yc: float, radius: float) -> dict:
    """Metrics of one run from sampled signals (sequences of equal length, SI units).

    Parameters
    ----------
    t : sequence of float
        Sample times [s].
    x, y : sequence of float
        End-effector position X [m].
    x_ref, y_ref : sequence of float
        Reference X_ref [m].
    G1, G2 : sequence of float
        Applied forces Gamma [N].
    xc, yc : float
        Centre of the reference circle [m].
    radius : float
        Its radius [m].

    Returns
    -------
    dict
        ``IAE`` [m s] (radial error), ``ISV`` [N^2 s] and the error maxima [m].
    """
    acc = _CircleMetrics(xc, yc, radius)
    acc.add(t, x, y, x_ref, y_ref, G1, G2)
    return acc.result()


def _excursion(q, lo: float, hi: float, excursion: float = 0.0) -> float:
    """The largest of ``excursion`` and the distances [m] of the values ``q`` outside
    ``[lo, hi]``."""
    for v in q:
        excursion = max(excursion, lo - v, v - hi)
    return excursion


def workspace_metrics(q1, q2, reached_stop: bool, excursion: float | None = None) -> dict:
    """``inside_workspace`` and ``workspace_excursion`` [m] from the recorded joint positions
    (sequences) and whether the run reached its stop time (see the module docstring).
    ``excursion`` [m]: the excursion already found (a run read in chunks: ``q1``, ``q2`` then
    empty).

    Parameters
    ----------
    q1, q2 : sequence of float
        Recorded slider positions [m].
    reached_stop : bool
        The run reached its stop time.
    excursion : float, optional
        Excursion found so far [m].

    Returns
    -------
    dict
    """
    from .kinematics import WORKSPACE_Q1, WORKSPACE_Q2

    excursion = 0.0 if excursion is None else excursion
    for q, (lo, hi) in ((q1, WORKSPACE_Q1), (q2, WORKSPACE_Q2)):
        excursion = _excursion(q, lo, hi, excursion)
    return {
        "inside_workspace": bool(reached_stop and excursion <= 0.0),
        "workspace_excursion": excursion,
    }


def membership_spread(grades) -> float | None:
    """max over the rules of (max_t h_i - min_t h_i); ``grades``: one sequence per rule
    (``None`` if there are none, or no samples).

    Parameters
    ----------
    grades : sequence of sequence of float
        Membership grades h_i over time, one sequence per rule.

    Returns
    -------
    float or None
    """
    spreads = [max(h) - min(h) for h in grades if len(h)]
    return max(spreads) if spreads else None


def _reached_stop(result, scenario) -> bool:
    """The run ran to the scenario's stop time (not stopped early by a divergence or a
    failure)."""
    status = getattr(result, "status", "ok")
    stop = getattr(scenario, "stop_time", None)
    reached = getattr(result, "stop_time", None)
    if status != "ok":
        return False
    if stop is None or reached is None:
        return True
    return abs(float(reached) - float(stop)) <= 1e-9 * max(1.0, abs(float(stop)))


def _circle_of(scenario):
    xc, yc = DEFAULT_CENTRE  # the trajectory FMU's defaults
    radius = DEFAULT_RADIUS
    cfg = getattr(scenario, "fmus", {}).get("trajectory") if scenario is not None else None
    if cfg is not None:
        xc = float(cfg.parameters.get("xc", xc))
        yc = float(cfg.parameters.get("yc", yc))
        radius = float(cfg.parameters.get("radius", radius))
    return xc, yc, radius


def _chunks(result, columns: list[str]):
    """``(time, {column: values})`` of the run, as lists of floats: from
    ``result.chunks(columns)`` when it has it (a streamed run read from its file, a chunk at
    a time), else in one chunk from the arrays it holds."""
    chunks = getattr(result, "chunks", None)
    if callable(chunks):
        for t, cols in chunks(columns):
            yield list(map(float, t)), {c: list(map(float, cols[c])) for c in columns}
    else:
        yield [float(v) for v in result.time], {c: [float(v) for v in result[c]] for c in columns}


#: the unit of each metric :func:`hook` returns (also ``hook.units``: what a study's figures and
#: tables label them with)
UNITS = {
    "IAE": "m*s",
    "IAE_tracking": "m*s",
    "ISV": "N^2*s",
    "max_radial_error": "m",
    "max_tracking_error": "m",
    "inside_workspace": "bool",
    "workspace_excursion": "m",
    "membership_spread": "1",
    "stability_margin": "1/s",
}


def hook(result, output_dir=None, scenario=None, **_):
    """``cosim run`` post-processing hook: the metrics above, merged into metrics.json.

    One pass over the rows (a chunk at a time with a streamed run's ``result.chunks``), so
    that a run of any length is measured in bounded memory.

    Parameters
    ----------
    result : cosim.RunResult
        The run (its rows, or their chunks).
    output_dir : path, optional
        The run's output directory (not written to).
    scenario : cosim.Scenario, optional
        The run's scenario (the circle, the stop time, the parameters).
    **_
        The other options of a hook, ignored.

    Returns
    -------
    dict
        The metrics to merge into metrics.json.
    """
    from .kinematics import WORKSPACE_Q1, WORKSPACE_Q2

    names = set(result.names)

    def col(*candidates):
        for c in candidates:
            if c in names:
                return c
        raise KeyError(f"none of the columns {candidates} was recorded; add them to [record]")

    circle = [
        col("plant.x"),
        col("plant.y"),
        col("trajectory.x_ref"),
        col("trajectory.y_ref"),
        col("controller.Gamma1", "plant.Gamma1_applied"),
        col("controller.Gamma2", "plant.Gamma2_applied"),
    ]
    joints = ["plant.q1", "plant.q2"] if "plant.q1" in names and "plant.q2" in names else []
    grades = [h for h in MEMBERSHIPS if h in names]
    scen = scenario if scenario is not None else getattr(result, "scenario", None)
    xc, yc, radius = _circle_of(scen)
    acc = _CircleMetrics(xc, yc, radius)
    excursion = {q: 0.0 for q in joints}
    spread = {h: _Running() for h in grades}
    for t, c in _chunks(result, list(dict.fromkeys(circle + joints + grades))):
        acc.add(t, *[c[n] for n in circle])
        for q, (lo, hi) in zip(joints, (WORKSPACE_Q1, WORKSPACE_Q2)):
            excursion[q] = _excursion(c[q], lo, hi, excursion[q])
        for h in grades:
            spread[h].add(t, c[h])
    m = acc.result()
    m["circle"] = {"xc": xc, "yc": yc, "radius": radius}
    if joints:
        # the larger excursion of the two, as one pass over q1 then q2 finds it
        m.update(
            workspace_metrics(
                [],
                [],
                _reached_stop(result, scen),
                max(excursion["plant.q1"], excursion["plant.q2"]),
            )
        )
    else:
        m.update({"inside_workspace": None, "workspace_excursion": None})
    m["membership_spread"] = (
        membership_spread([[r.hi, r.lo] for r in spread.values() if r.hi is not None])
        if len(grades) == len(MEMBERSHIPS)
        else None
    )
    m["stability_margin"] = stability_margin(scen, (xc, yc))
    m.update(model_report(scen))
    m["units"] = dict(UNITS)
    m["summary"] = summary_line(m, scen)
    return m


#: the controller FMUs' names as Table 1 names the controllers
_TABLE1_CONTROLLERS = {"BiglidePdcController": "pdc", "BiglideCtcController": "ctc"}


def summary_line(metrics: dict, scenario) -> str:
    """The run's headline metrics in one line, with the paper's Table 1 entry beside them
    when the run is one of the table's (``cosim run`` prints it after the run).

    Parameters
    ----------
    metrics : dict
        The metrics of :func:`hook` (``IAE`` [m*s], ``ISV`` [N^2*s], ``max_radial_error`` [m]).
    scenario : cosim.scenario.Scenario or None
        The run's scenario: its controller FMU, the plant's ``delta_m`` [kg] and its duration
        [s] say which cell of Table 1 it is.

    Returns
    -------
    str
        For example ``"IAE 37.26 um*s, ISV 9.788 N^2*s, max radial error 0.288 mm; the
        paper's Table 1 (TS, 0 kg): IAE 0.4287 (read as um*s), ISV 50.05"``.
    """
    from pathlib import Path

    from .paper import IAE_UNIT_GUESS, table1_cell

    def num(v, scale, unit):
        return "n/a" if v is None else f"{v * scale:.4g} {unit}"

    line = (
        f"IAE {num(metrics.get('IAE'), 1e6, 'um*s')}, ISV {num(metrics.get('ISV'), 1.0, 'N^2*s')}, "
        f"max radial error {num(metrics.get('max_radial_error'), 1e3, 'mm')}"
    )
    fmus = getattr(scenario, "fmus", None) or {}
    if "controller" not in fmus or "plant" not in fmus:
        return line
    controller = _TABLE1_CONTROLLERS.get(Path(str(fmus["controller"].path)).stem)
    delta_m = float(fmus["plant"].parameters.get("delta_m", 0.0))
    duration = float(scenario.stop_time - scenario.start_time)
    cell = table1_cell(controller or "", delta_m, duration)
    if cell is None:
        return line
    name = "TS" if controller == "pdc" else "CTC"
    return (
        f"{line}; the paper's Table 1 ({name}, {delta_m:g} kg): IAE {cell['IAE']:g} (read as "
        f"{IAE_UNIT_GUESS[0]}), ISV {cell['ISV']:g} (docs/reproduction.md)"
    )


hook.units = UNITS  # type: ignore[attr-defined]  # a function attribute the study labels read

#: the columns :func:`hook` reads (one of each tuple): the master refuses a scenario that runs
#: the hook without recording them before the run, not after it
hook.requires = (  # type: ignore[attr-defined]
    ("plant.x",),
    ("plant.y",),
    ("trajectory.x_ref",),
    ("trajectory.y_ref",),
    ("controller.Gamma1", "plant.Gamma1_applied"),
    ("controller.Gamma2", "plant.Gamma2_applied"),
)
#: the hook reads the rows through ``result.chunks`` only: a streamed run need not be held in
#: memory for it (cosim's post-processing reads the file a chunk at a time)
hook.reads_chunks = True  # type: ignore[attr-defined]


def stability_margin(scenario, centre) -> float | None:
    """``alpha = -max Re(eig)`` [1/s] of the run's plant and controller linearised at rest at
    the circle's centre (:func:`biglide.stability.closed_loop_margin`: Coulomb and Stribeck
    friction and the communication step left out); negative: unstable there. From the
    scenario's ``plant`` and ``controller`` instances (the controller's own model: its FMU
    parameters over the nominal values); None when the scenario has no such pair, or for a
    PDC design that does not exist at that omega."""
    from .pdc_design import objective_of_code
    from .stability import closed_loop_margin

    pair = _plant_and_controller(scenario)
    if pair is None or pair[2] is None:
        return None
    kind, params, model, ctrl = pair
    omega = float(ctrl.parameters.get("omega", 50.0))
    design = (
        objective_of_code(int(ctrl.parameters.get("design", 0))) if kind == "pdc" else "min_gain"
    )
    try:
        r = closed_loop_margin(
            kind, omega, design=design, params=params, model=model, centre=centre
        )
    except Exception:  # noqa: BLE001 - no design at this omega, a point out of reach
        return None
    return float(r["alpha"])


def _plant_and_controller(scenario):
    """``(kind, plant parameters, controller model, controller config)`` of a scenario with a
    ``plant`` and a Biglide ``controller`` instance (the model None when the controller's
    values make none: its FMU refuses them too), else None. The plant's parameters are its
    FMU parameters over the nominal values; the controller's model, its FMU parameters of the
    nominal model (:func:`biglide.parameters.controller_model`: its slider masses m1, m2 may
    differ from the plant's, a model mismatch)."""
    from .parameters import MODEL_NAMES, NOMINAL, Parameters, controller_model

    fmus = getattr(scenario, "fmus", None) or {}
    plant, ctrl = fmus.get("plant"), fmus.get("controller")
    if plant is None or ctrl is None:
        return None
    kind = "ctc" if "Ctc" in ctrl.path.name else "pdc" if "Pdc" in ctrl.path.name else None
    if kind is None:
        return None
    fields = set(Parameters.__slots__)
    try:
        params = NOMINAL.with_(**{k: float(v) for k, v in plant.parameters.items() if k in fields})
    except (TypeError, ValueError):  # the plant FMU refuses these: no run got this far
        return None
    try:
        model = controller_model(
            {k: float(v) for k, v in ctrl.parameters.items() if k in MODEL_NAMES}
        )
    except (TypeError, ValueError):
        model = None
    return kind, params, model, ctrl


def model_report(scenario) -> dict:
    """The controller's model beside the plant's parameters, for metrics.json:
    ``controller_model`` (the values of :data:`biglide.parameters.MODEL_NAMES` the controller
    computes with [SI units]) and ``model_mismatch`` (``{name: {"plant": value, "controller":
    value}}`` for each that differs from the plant's; ``{}``: the controller knows the robot,
    save its payload ``delta_m``). Both None without a plant and a Biglide controller. The
    tracking metrics always come from the recorded plant, whatever the controller's model.

    Parameters
    ----------
    scenario : cosim.Scenario
        The run's scenario.

    Returns
    -------
    dict
        ``controller_model`` and ``model_mismatch``.
    """
    from .parameters import MODEL_NAMES

    pair = _plant_and_controller(scenario)
    if pair is None or pair[2] is None:
        return {"controller_model": None, "model_mismatch": None}
    _, params, model, _ = pair
    plant, own = params.as_dict(), model.as_dict()
    return {
        "controller_model": {n: own[n] for n in MODEL_NAMES},
        "model_mismatch": {
            n: {"plant": plant[n], "controller": own[n]} for n in MODEL_NAMES if own[n] != plant[n]
        },
    }
