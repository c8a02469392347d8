"""What the controller FMUs share: a controller law wrapped with its outputs cached per input set,
the safe command before the loop is closed, and the system's defaults (the paper's run).

Every output getter asks for the law's outputs (up to 14 getters per step when a master
records them all); the law's ``compute`` is pure, so its result is cached until an input is set
(the adapter's ``inputs_version`` counts fmi2Set* calls) or the law's state changes
(:meth:`CachedLaw.invalidate`, after each step and state restore). No mutable module state
(pythonfmu shares this module across instances and FMU kinds in one process).

Defaults (docs/fmus.md, "Before the loop is closed"): every FMU's start values and default
parameters are those of ``scenarios/paper.toml``, derived here from ``biglide`` once:
:data:`START` is the default trajectory's point at t = 0, where the plant starts at rest by
default (its ``x0, y0``); the controllers' measured inputs start at its joint position with
dq = 0, their reference inputs at the trajectory's outputs there, the PDC's ``Gamma*_prev`` at
the plant's default applied force at t = 0 (:data:`PLANT_COMMAND_START`, the plant's own
input start value, saturated: 0 N).

Inputs outside the rails (:data:`RAILS`) that are finite are not a fault but a loop that is not
closed yet (an importer that starts every connection at 0): the outputs are the law's *safe
output*, its outputs at the inputs' start values before any step (the nominal holding force at
the start point), a step taken there keeps the integral states frozen, logs one warning per set
of input values and returns fmi2Warning. Non-finite
inputs stay an error (:class:`biglide.control.ControllerError`).
"""

from __future__ import annotations

import math

try:
    import cython
except ImportError:  # no Cython: the declarations are no-ops
    from biglide import cython_shim as cython

from pythonfmu import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from biglide.control import ControllerError
from biglide.kinematics import WORKSPACE_Q1, WORKSPACE_Q2
from biglide.parameters import NOMINAL, PARAMETER_SPECS, Parameters, controller_model
from biglide.plant import STROKE_MARGIN
from biglide.trajectory import CircleTrajectory

from .adapter import FmuAdapter, inp, par

__all__ = [
    "nominal_model_variables",
    "CachedLaw",
    "ControllerFmu",
    "law_output",
    "law_row",
    "NOMINAL_MODEL_NAMES",
    "nominal_model_params",
    "MEASUREMENT_AND_REFERENCE",
    "START",
    "PLANT_COMMAND_START",
    "RAILS",
    "DEFAULT_STEP",
    "DEFAULT_STOP",
    "default_experiment",
]

_DEFAULT_TRAJECTORY = CircleTrajectory()
#: The default trajectory at t = 0 (:class:`biglide.trajectory.TrajectoryPoint`): (xc + radius,
#: yc) at rest; the plant's default (x0, y0) and the controllers' start values.
START = _DEFAULT_TRAJECTORY.evaluate(0.0)
#: The plant's commanded force before anything is connected (its Gamma1/Gamma2 start value) [N];
#: so its applied force at t = 0 and the PDC's Gamma1_prev/Gamma2_prev start value.
PLANT_COMMAND_START = 0.0
#: The paper's epsilon_t [s]: scenarios/paper.toml's base step, every FMU's default step.
DEFAULT_STEP = 1e-4
#: The default trajectory's end [s] (one revolution): the paper's T, the default stop time.
DEFAULT_STOP = _DEFAULT_TRAJECTORY.t_end
#: The plant's rails [m]: the paper's workspace box widened by ``biglide.plant.STROKE_MARGIN``
#: (the plant fails outside them). Positions (measured and reference) outside are not a plant's.
RAILS = (
    (WORKSPACE_Q1[0] - STROKE_MARGIN, WORKSPACE_Q1[1] + STROKE_MARGIN),
    (WORKSPACE_Q2[0] - STROKE_MARGIN, WORKSPACE_Q2[1] + STROKE_MARGIN),
)
del _DEFAULT_TRAJECTORY


_WARNING = int(Fmi2Status.warning)


def default_experiment() -> DefaultExperiment:
    """Every FMU's DefaultExperiment: the paper's run (0 .. 0.5 s, step epsilon_t = 1e-4 s)."""
    return DefaultExperiment(start_time=0.0, stop_time=DEFAULT_STOP, step_size=DEFAULT_STEP)


_AT_REST = " (start: the plant's default state, at rest at the trajectory's start point)"
# (+ 0.0: the start values read 0.0, not the trajectory's -0.0, in the modelDescription)
_REF_START = " (start: the trajectory's default output at t = 0)"

#: The inputs every controller FMU has (docs/interface.md), in this order; start values: the
#: plant's default state (at rest at :data:`START`) and the trajectory's default outputs at t = 0.
MEASUREMENT_AND_REFERENCE = (
    inp("q1", "m", "measured position of slider 1" + _AT_REST, START.q1_ref),
    inp("q2", "m", "measured position of slider 2" + _AT_REST, START.q2_ref),
    inp("dq1", "m/s", "measured velocity of slider 1" + _AT_REST, 0.0),
    inp("dq2", "m/s", "measured velocity of slider 2" + _AT_REST, 0.0),
    inp("q1_ref", "m", "reference position of slider 1" + _REF_START, START.q1_ref),
    inp("q2_ref", "m", "reference position of slider 2" + _REF_START, START.q2_ref),
    inp("dq1_ref", "m/s", "reference velocity of slider 1" + _REF_START, START.dq1_ref + 0.0),
    inp("dq2_ref", "m/s", "reference velocity of slider 2" + _REF_START, START.dq2_ref + 0.0),
    inp(
        "ddq1_ref", "m/s2", "reference acceleration of slider 1" + _REF_START, START.ddq1_ref + 0.0
    ),
    inp(
        "ddq2_ref", "m/s2", "reference acceleration of slider 2" + _REF_START, START.ddq2_ref + 0.0
    ),
)

#: The nominal-model parameters a controller FMU exposes (eq. 9's model; no payload).
NOMINAL_MODEL_NAMES = ("a", "m", "m1", "m2", "ms1", "ms2", "J1", "J2", "g", "b1", "b2")

#: The position inputs checked against :data:`RAILS` (index 0: rail 1, 1: rail 2).
_CHECKED = (("q1", 0), ("q2", 1), ("q1_ref", 0), ("q2_ref", 1))
# CachedLaw._inside checks them in C with this rail order
assert tuple(r for _, r in _CHECKED) == (0, 1, 0, 1)


def law_output(field: str):
    """The getter of one field of the law's output (:meth:`CachedLaw.output`; a batch read of
    all the outputs is the class's ``OUTPUT_ROWS`` row, :func:`law_row`)."""

    def get(fmu, _field=field):
        return getattr(fmu._model.output(fmu), _field)

    return get


def law_row(output_type, fields: tuple, state: tuple = (), more: tuple = ()) -> tuple:
    """An ``OUTPUT_ROWS`` entry (:class:`biglide_fmu_support.FmuAdapter`) of a controller FMU
    whose outputs of one type are the fields ``fields`` of the law's output (a named tuple of
    type ``output_type``), then the law's attributes ``state``, then ``more = (method, names)``:
    the values of the law's ``method()`` (a sequence, one per name), in this order: (names, row).
    The row reads the law's output once, in compiled code when the FMU ships it compiled."""
    index = tuple(output_type._fields.index(f) for f in fields)
    method, extra = more if more else (None, ())

    def row(fmu, _index=index, _state=tuple(state), _method=method):
        return fmu._model.row(fmu, _index, _state, _method)

    return tuple(fields) + tuple(state) + tuple(extra), row


def _finite(values) -> bool:
    try:
        return math.isfinite(math.fsum(values))
    except (TypeError, OverflowError, ValueError):
        return False


@cython.cclass
class CachedLaw:
    """A control law (``compute(*inputs)``, ``commit``, ``get_state``, ``set_state``, ``t``)
    whose outputs are cached for the current values of the FMU's inputs ``input_names``.

    ``safe_inputs``: the inputs' start values; the law's output there, before any step, is the
    safe output used while a position input is outside :data:`RAILS`.
    """

    # compiled (cosim/fmucompile.py) these are the extension type's C fields: the law's output
    # is asked for twice per step, and attribute lookups were most of that
    ctrl = cython.declare(object, visibility="public")
    _names = cython.declare(tuple)
    _key = cython.declare(object)
    _out = cython.declare(object)
    _checked = cython.declare(tuple)
    # the rail check in C (compiled): the indices of q1, q2, q1_ref, q2_ref among the inputs, the rails
    _c0 = cython.declare(cython.Py_ssize_t)
    _c1 = cython.declare(cython.Py_ssize_t)
    _c2 = cython.declare(cython.Py_ssize_t)
    _c3 = cython.declare(cython.Py_ssize_t)
    _lo1 = cython.declare(cython.double)
    _hi1 = cython.declare(cython.double)
    _lo2 = cython.declare(cython.double)
    _hi2 = cython.declare(cython.double)
    outside = cython.declare(object, visibility="public")
    _warned = cython.declare(object)
    held = cython.declare(cython.bint, visibility="public")
    safe = cython.declare(object, visibility="public")
    _safe_error = cython.declare(object)

    def __init__(self, law, input_names, safe_inputs):
        self.ctrl = law
        self._names = tuple(input_names)
        self._key = None
        self._out = None
        self._checked = tuple((n, self._names.index(n), RAILS[r]) for n, r in _CHECKED)
        self._c0, self._c1, self._c2, self._c3 = (i for _, i, _ in self._checked)
        (self._lo1, self._hi1), (self._lo2, self._hi2) = RAILS
        #: the input values of the current output if it is the safe one, else None
        self.outside = None
        #: the input values last warned about (one message per set of values)
        self._warned = None
        #: True when the last committed step used the safe output
        self.held = False
        try:
            self.safe = law.compute(*safe_inputs)  # the reset state: no step taken yet
            self._safe_error = ""
        except Exception as exc:  # e.g. a leg length for which the start point is unreachable
            self.safe = None
            self._safe_error = f"{type(exc).__name__}: {exc}"

    @cython.ccall
    def output(self, fmu):
        """The law's output at the FMU's current inputs (cached until an input is set or the
        law's state changes)."""
        if fmu.inputs_version != self._key:
            d = fmu.__dict__  # the inputs are instance attributes: a dict lookup is cheaper
            try:
                values = [d[n] for n in self._names]
            except KeyError:
                values = [getattr(fmu, n) for n in self._names]
            if self._inside(values) or not _finite(values):
                self._out = self.ctrl.compute(*values)  # non-finite: ControllerError
                self.outside = None
            else:
                if self.safe is None:
                    raise ControllerError(
                        f"{self._describe(values)}; no safe command for these parameters "
                        f"({self._safe_error})"
                    )
                self._out = self.safe
                self.outside = tuple(values)
            self._key = fmu.inputs_version
        return self._out

    @cython.cfunc
    @cython.locals(a=cython.double, b=cython.double, c=cython.double, d=cython.double)
    def _inside(self, values: list) -> cython.bint:
        """The position inputs (``_CHECKED``) are on their rails."""
        a, b, c, d = values[self._c0], values[self._c1], values[self._c2], values[self._c3]
        return (
            self._lo1 <= a <= self._hi1
            and self._lo2 <= b <= self._hi2
            and self._lo1 <= c <= self._hi1
            and self._lo2 <= d <= self._hi2
        )

    @cython.ccall
    def row(self, fmu, fields: tuple, state: tuple, more) -> list:
        """A batch read: the output's items at the indices ``fields``, then the law's attributes
        ``state``, then the items of the law's method ``more()`` if not None (see :func:`law_row`)."""
        out = self.output(fmu)
        values = [out[i] for i in fields]
        ctrl = self.ctrl
        for name in state:
            values.append(getattr(ctrl, name))
        if more is not None:
            values.extend(getattr(ctrl, more)())
        return values

    def _describe(self, values) -> str:
        bad = [
            f"{n}={values[i]!r} m" for n, i, (lo, hi) in self._checked if not lo <= values[i] <= hi
        ]
        (l1, h1), (l2, h2) = RAILS
        return (
            f"position inputs outside the plant's rails: {', '.join(bad)} (allowed: q1, q1_ref in "
            f"[{l1:.4f}, {h1:.4f}] m; q2, q2_ref in [{l2:.4f}, {h2:.4f}] m: the workspace box "
            f"q1 in {list(WORKSPACE_Q1)} m, q2 in {list(WORKSPACE_Q2)} m widened by {STROKE_MARGIN} m)"
        )

    def commit(self, h: float, fmu) -> None:
        """Advance the law by one communication step of h [s] from the current inputs; with the
        safe output only the time advances (integral states frozen), and a warning is logged
        once per set of input values."""
        out = self.output(fmu)
        if self.outside is None:
            self.ctrl.commit(h, out)
            self.held = False
            self._warned = None
        else:
            if self.outside != self._warned:
                self._warned = self.outside
                self._warn(fmu, h)
            self.ctrl.t += h
            self.held = True
        self.invalidate()  # the state changed: the outputs must be recomputed even for the same inputs

    def _warn(self, fmu, h) -> None:
        try:
            s = self.safe
            t = fmu._time_for_log()
            status = fmu._fmi("fmi2Warning")
            fmu.log(
                f"step at t={t!r} s (h={h!r} s): {self._describe(self.outside)}: the loop is not closed "
                f"yet (an importer that starts its connections at 0?). The step used the safe command "
                f"Gamma1={s.Gamma1!r} N, Gamma2={s.Gamma2!r} N (the nominal holding force at the default "
                f"start point (x, y) = ({START.x_ref!r}, {START.y_ref!r}) m) with the integral states "
                f"frozen; {fmu._fmi('fmi2DoStep')} returns {status}. Logged once per set of input values.",
                Fmi2Status.warning,
            )
        except Exception:  # logging must never fail a step
            pass

    def invalidate(self):
        self._key = None

    def get_state(self):
        return self.ctrl.get_state()

    def set_state(self, state):
        self.ctrl.set_state(state)
        self._key = None
        self._warned = None

    @property
    def t(self):
        return self.ctrl.t


class ControllerFmu(FmuAdapter):
    """Base of the controller FMUs (abstract): the law is a :class:`CachedLaw` in ``_model``;
    a step taken with the safe output returns fmi2Warning."""

    default_experiment = default_experiment()

    def _law(self, law, input_names) -> CachedLaw:
        starts = {v.name: v.start for v in type(self).VARIABLES if v.causality == "input"}
        return CachedLaw(law, input_names, [starts[n] for n in input_names])

    def _advance(self, current_time, step_size):
        law = self._model
        law.commit(step_size, self)
        if law.held:
            return _WARNING
        return None


def nominal_model_variables() -> tuple:
    """The controller's nominal model as FMU parameters, one per :data:`NOMINAL_MODEL_NAMES`
    (unit, description and lower bound from ``biglide.parameters``; start: the nominal
    value), declared alike by both controller FMUs."""
    specs = {s.name: s for s in PARAMETER_SPECS}
    return tuple(
        par(
            n,
            specs[n].unit,
            "controller's nominal model: " + specs[n].description,
            getattr(NOMINAL, n),
            min=specs[n].lower,
        )
        for n in NOMINAL_MODEL_NAMES
    )


def nominal_model_params(fmu) -> Parameters:
    """The controller's nominal model from the FMU's parameters (slider masses split as in
    Table IA: the actuator mass m_a stays, the link-side masses follow m1, m2; the rule the
    metrics use too: biglide.parameters.controller_model)."""
    return controller_model({n: getattr(fmu, n) for n in NOMINAL_MODEL_NAMES}, NOMINAL)
