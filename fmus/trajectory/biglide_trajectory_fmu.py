"""BiglideTrajectory: the circular reference (operational and joint space) as an FMI 2.0 CS FMU.

A thin adapter over :class:`biglide.trajectory.CircleTrajectory`: the outputs are the reference
at the FMU's current time (``t = start time`` before the first step, ``current_time + h`` after
a step), exact analytic derivatives, and depend on no input. Parameters are validated at
``fmi2ExitInitializationMode`` (``TrajectoryError`` names the field, value and allowed range).
The module name ``biglide_trajectory_fmu`` is unique among the project's FMUs.
"""

from biglide.trajectory import (
    DEFAULT_CENTRE,
    DEFAULT_PERIOD,
    DEFAULT_RADIUS,
    CircleTrajectory,
    TrajectoryClock,
    TrajectoryPoint,
)
from biglide_fmu_support import FAULT_CODE, FmuAdapter, out, par
from biglide_fmu_support.controller import default_experiment

_XC, _YC = DEFAULT_CENTRE
#: CircleTrajectory's keyword defaults (a, t_start, t_approach, phase0, direction, profile): the FMU's
_KW = CircleTrajectory.__init__.__kwdefaults__
#: The outputs: the fields of the trajectory's point ("x_ref", "y_ref", ..., "ddq2_ref"), in its order.
_FIELDS = TrajectoryPoint._fields


def _real_row(fmu):
    """All the Real outputs (the point's fields, in its order) in one read."""
    return fmu._model.row()


def _getter(name):
    def get(fmu):
        return getattr(fmu._model.point(), name)

    return get


_UNITS = ("m", "m", "m/s", "m/s", "m/s2", "m/s2", "m", "m", "m/s", "m/s", "m/s2", "m/s2")
_DESCR = (
    "reference end-effector position, x",
    "reference end-effector position, y",
    "reference end-effector velocity, x",
    "reference end-effector velocity, y",
    "reference end-effector acceleration, x",
    "reference end-effector acceleration, y",
    "reference position of slider 1 (inverse kinematics)",
    "reference position of slider 2",
    "reference velocity of slider 1 (J_q^-1 J_x Xdot)",
    "reference velocity of slider 2",
    "reference acceleration of slider 1 (exact derivative)",
    "reference acceleration of slider 2",
)


class BiglideTrajectory(FmuAdapter):
    """Circular reference trajectory of the Biglide, rest to rest."""

    author = "biglide-cosim"
    description = (
        "Reference source: a circle in operational space (default: the paper's scenario, centre = "
        "workspace centre, radius 7 mm, one revolution in 0.5 s from (xc + radius, yc), quintic "
        "rest-to-rest angle law) and its joint-space image with exact derivatives; SI units"
    )
    default_experiment = default_experiment()
    OUTPUT_ROWS = {"Real": (_FIELDS, _real_row)}

    VARIABLES = tuple(out(n, u, d, _getter(n)) for n, u, d in zip(_FIELDS, _UNITS, _DESCR)) + (
        FAULT_CODE,
        par(
            "xc",
            "m",
            "circle centre, x (default: workspace centre FK(72 mm, 147 mm), 109.5 mm: the paper's "
            "scenario)",
            _XC,
        ),
        par(
            "yc",
            "m",
            "circle centre, y (default: workspace centre FK(72 mm, 147 mm): the paper's scenario)",
            _YC,
        ),
        par("radius", "m", "circle radius", DEFAULT_RADIUS),
        par("period", "s", "duration of the revolution (rest to rest)", DEFAULT_PERIOD),
        par("a", "m", "leg length used by the inverse kinematics (Table IA)", _KW["a"]),
        par(
            "t_start",
            "s",
            "start-up shaping: time at rest before the motion starts",
            _KW["t_start"],
        ),
        par(
            "t_approach",
            "s",
            "start-up shaping: duration of a radial approach from the centre to the "
            "circle's start point (0: none; the reference then starts on the circle)",
            _KW["t_approach"],
        ),
        par(
            "phase0",
            "rad",
            "start angle on the circle (0: start at (xc + radius, yc))",
            _KW["phase0"],
        ),
        par("direction", "", "1 counter-clockwise, -1 clockwise", _KW["direction"], type="Integer"),
        par(
            "profile",
            "",
            "angle law: 5 quintic (zero velocity and acceleration at the ends), 7 septic "
            "(zero jerk too)",
            _KW["profile"],
            type="Integer",
        ),
    )

    def _create_model(self):
        tr = CircleTrajectory(
            self.xc,
            self.yc,
            self.radius,
            self.period,
            a=self.a,
            t_start=self.t_start,
            t_approach=self.t_approach,
            phase0=self.phase0,
            direction=int(self.direction),
            profile=int(self.profile),
        )
        return TrajectoryClock(tr, self._start_time)

    def _advance(self, current_time, step_size):
        self._model.t = current_time + step_size

    def _model_time(self):
        return None if self._model is None else self._model.t - self._start_time
