"""BiglideCtcController: computed torque control with PID action as an FMI 2.0 CS FMU.

A thin adapter over :class:`biglide.control.CtcController` (nominal model, no payload knowledge,
gains from the real triple pole at -omega). ``Gamma1``/``Gamma2`` depend directly on every input
(computed in the getter from the current inputs, saturated at ``Gamma_max``); ``fmi2DoStep``
advances the integral state by h with the error at the step's start (anti-windup: no
integration that drives a saturated command further out). Start values and defaults are the paper
scenario's; position inputs outside the plant's rails give the safe command
(``biglide_fmu_support.controller``, docs/fmus.md). ``gains_source`` = 1 takes the PID gains
per axis from the parameters ``Kp[k]``, ``Kd[k]``, ``Ki[k]`` (``cosim design ctc --output
X.ssv`` writes them) instead of from ``omega``. Module name ``biglide_ctc_controller_fmu``
(unique among the project's FMUs).
"""

from biglide.control import CtcController, CtcOutput
from biglide.parameters import NOMINAL
from biglide.pdc_design import CTC_GAIN_NAMES, CTC_GAIN_UNITS, DEFAULT_OMEGA, ctc_design_parameters
from biglide_fmu_support import FAULT_CODE, out, par
from biglide_fmu_support.controller import (
    MEASUREMENT_AND_REFERENCE,
    ControllerFmu,
    law_output,
    law_row,
    nominal_model_params,
    nominal_model_variables,
)

_INPUTS = (
    "q1",
    "q2",
    "dq1",
    "dq2",
    "q1_ref",
    "q2_ref",
    "dq1_ref",
    "dq2_ref",
    "ddq1_ref",
    "ddq2_ref",
)
#: the given gains' start values: the pole placement at the default omega
_GIVEN_START = ctc_design_parameters(DEFAULT_OMEGA)
_GAIN_TEXT = {
    "Kp": "proportional gain (v = ddq_ref + Kd de + Kp e + Ki z)",
    "Kd": "derivative gain",
    "Ki": "integral gain",
}


def _integer_row(fmu):
    o = fmu._model.output(fmu)
    return [int(o.saturated1 or o.saturated2), int(fmu._fault)]


class BiglideCtcController(ControllerFmu):
    """Computed torque control (nominal model) with PID action, triple pole at -omega."""

    author = "biglide-cosim"
    description = (
        "Computed torque controller of the Biglide on the nominal rigid model (no payload knowledge) "
        "with PID action: Gamma = M(q) v + n(q, dq), v = ddq_ref + 3 omega de + 3 omega^2 e + "
        "omega^3 int e; saturation with anti-windup; position inputs outside the plant's rails (a "
        "loop not closed yet): the safe command, the nominal holding force at the default start "
        "point, integral states frozen, fmi2Warning; defaults = the paper's scenario; SI units"
    )

    # the batch reads (FmuAdapter.OUTPUT_ROWS)
    OUTPUT_ROWS = {
        "Real": law_row(CtcOutput, ("Gamma1", "Gamma2"), ("z1", "z2")),
        "Integer": (("saturated", "fault_code"), _integer_row),
    }

    VARIABLES = (
        MEASUREMENT_AND_REFERENCE
        + (
            out(
                "Gamma1",
                "N",
                "force command of actuator 1 (saturated at +-Gamma_max)",
                law_output("Gamma1"),
            ),
            out(
                "Gamma2",
                "N",
                "force command of actuator 2 (saturated at +-Gamma_max)",
                law_output("Gamma2"),
            ),
            out(
                "saturated",
                "",
                "1 if a command is saturated at the current inputs, else 0",
                lambda f: int(f._model.output(f).saturated1 or f._model.output(f).saturated2),
                type="Integer",
            ),
            out("z1", "m.s", "integral of the position error q1_ref - q1", "_model.ctrl.z1"),
            out("z2", "m.s", "integral of the position error q2_ref - q2", "_model.ctrl.z2"),
            FAULT_CODE,
            par(
                "omega",
                "rad/s",
                "tuning frequency: the error dynamics have a real triple pole at -omega",
                DEFAULT_OMEGA,
            ),
            par("Gamma_max", "N", "actuator saturation of the command", NOMINAL.Gamma_max),
        )
        + nominal_model_variables()
        + (
            par(
                "gains_source",
                "",
                "where the PID gains come from: 0 from omega (the triple pole at -omega, the "
                "default), 1 given (the parameters Kp[k], Kd[k], Ki[k] of axis k = 1, 2; omega is "
                "then only the design's description)",
                0,
                type="Integer",
            ),
        )
        + tuple(
            par(
                name,
                unit,
                f"given gains (gains_source = 1): axis {name[3]}'s {_GAIN_TEXT[name[:2]]}",
                _GIVEN_START[name],
                min=0.0,
            )
            for name, unit in zip(CTC_GAIN_NAMES, CTC_GAIN_UNITS)
        )
    )

    def _create_model(self):
        source = int(self.gains_source)
        if source not in (0, 1):
            raise ValueError(
                f"parameter gains_source={self.gains_source!r}: allowed: 0 (from omega), 1 (given)"
            )
        gains = tuple(getattr(self, n) for n in CTC_GAIN_NAMES) if source == 1 else None
        return self._law(
            CtcController(
                self.omega, nominal_model_params(self), Gamma_max=self.Gamma_max, gains=gains
            ),
            _INPUTS,
        )
