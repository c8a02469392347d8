"""What the controller FMUs share: a controller law wrapped with its outputs cached per input set.

Every output getter asks for the law's outputs (up to 14 getters per step when a master
records them all); the law's ``compute`` is pure, so its result is cached until an input is set
(the adapter's ``inputs_version`` counts fmi2Set* calls) or the law's state changes
(:meth:`CachedLaw.invalidate`, after each step and state restore). No mutable module state
(pythonfmu shares this module across instances and FMU kinds in one process).
"""

from __future__ import annotations

from biglide.kinematics import inverse_kinematics, workspace_centre
from biglide.parameters import NOMINAL, Parameters

from .adapter import inp

__all__ = ["CachedLaw", "NOMINAL_MODEL_NAMES", "nominal_model_params", "MEASUREMENT_AND_REFERENCE"]

_Q1, _Q2 = inverse_kinematics(NOMINAL.a, *workspace_centre(NOMINAL.a))

#: The inputs every controller FMU has (INTERFACE.md), in this order; start values at rest at
#: the workspace centre.
MEASUREMENT_AND_REFERENCE = (
    inp("q1", "m", "measured position of slider 1", _Q1),
    inp("q2", "m", "measured position of slider 2", _Q2),
    inp("dq1", "m/s", "measured velocity of slider 1", 0.0),
    inp("dq2", "m/s", "measured velocity of slider 2", 0.0),
    inp("q1_ref", "m", "reference position of slider 1", _Q1),
    inp("q2_ref", "m", "reference position of slider 2", _Q2),
    inp("dq1_ref", "m/s", "reference velocity of slider 1", 0.0),
    inp("dq2_ref", "m/s", "reference velocity of slider 2", 0.0),
    inp("ddq1_ref", "m/s2", "reference acceleration of slider 1", 0.0),
    inp("ddq2_ref", "m/s2", "reference acceleration of slider 2", 0.0),
)

#: The nominal-model parameters a controller FMU exposes (eq. 9's model; no payload).
NOMINAL_MODEL_NAMES = ("a", "m", "m1", "m2", "ms1", "ms2", "J1", "J2", "g", "b1", "b2")


class CachedLaw:
    """A control law (``compute(*inputs)``, ``commit``, ``get_state``, ``set_state``, ``t``)
    whose outputs are cached for the current values of the FMU's inputs ``input_names``."""

    def __init__(self, law, input_names):
        self.ctrl = law
        self._names = tuple(input_names)
        self._key = None
        self._out = None

    def output(self, fmu):
        if fmu.inputs_version != self._key:
            self._out = self.ctrl.compute(*[getattr(fmu, n) for n in self._names])
            self._key = fmu.inputs_version
        return self._out

    def invalidate(self):
        self._key = None

    def get_state(self):
        return self.ctrl.get_state()

    def set_state(self, state):
        self.ctrl.set_state(state)
        self._key = None

    @property
    def t(self):
        return self.ctrl.t


def nominal_model_params(fmu) -> Parameters:
    """The controller's nominal model from the FMU's parameters (slider masses split as in
    Table IA: the actuator mass m_a stays, the link-side masses follow m1, m2)."""
    values = {n: getattr(fmu, n) for n in NOMINAL_MODEL_NAMES}
    return NOMINAL.with_(m_L1=values["m1"] - NOMINAL.m_a, m_L2=values["m2"] - NOMINAL.m_a, **values)
