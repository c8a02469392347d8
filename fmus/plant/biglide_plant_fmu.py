"""BiglidePlant: the augmented plant of Appendix 2 as an FMI 2.0 co-simulation FMU (pythonfmu).

A thin adapter over :class:`biglide.plant.AugmentedPlant`: the variables come from one table
(names, units, descriptions and start values of docs/interface.md; every Table IA value
of :data:`biglide.parameters.PARAMETER_SPECS` is a parameter), and each communication step is
one call ``plant.step(h, Gamma1, Gamma2)``. Sub-stepping, friction events, saturation and the
consistent rest state at (x0, y0) are the model's. Life cycle, fault reporting and the FMU state
are the shared :class:`biglide_fmu_support.FmuAdapter`'s (see docs/fmus.md).

Built by ``cosim build`` (``fmus.build_all``) into ``BiglidePlant.fmu``; the module name
``biglide_plant_fmu`` is unique among the project's FMUs (pythonfmu caches script modules by
name in the process).
"""

from biglide.parameters import NOMINAL, PARAMETER_SPECS, Parameters
from biglide.plant import OUTPUT_NAMES, AugmentedPlant, StepRejected
from biglide_fmu_support import FAULT_CODE, FmuAdapter, inp, out, par
from biglide_fmu_support.controller import PLANT_COMMAND_START, START, default_experiment

_PARAMETER_NAMES = tuple(s.name for s in PARAMETER_SPECS)
_X0, _Y0 = START.x_ref, START.y_ref  # the default trajectory's start point (the paper's scenario)


def _applied1(fmu):
    return fmu._model.applied_forces(fmu.Gamma1, fmu.Gamma2)[0]


def _applied2(fmu):
    return fmu._model.applied_forces(fmu.Gamma1, fmu.Gamma2)[1]


def _stored(fmu):
    return fmu._model.energy()[0]


def _real_row(fmu):
    """All the Real outputs (OUTPUT_NAMES) in one call into the model."""
    return fmu._model.outputs(fmu.Gamma1, fmu.Gamma2)


class BiglidePlant(FmuAdapter):
    """Biglide augmented plant (payload, elastic transmission, Stribeck friction, saturation)."""

    author = "biglide-cosim"
    description = (
        "Biglide planar parallel robot, augmented plant of Allouche et al. 2017 Appendix 2: "
        "rigid linkage with payload, elastic transmissions, Stribeck friction and actuator "
        "saturation; SI units; starts at rest at (x0, y0)"
    )
    default_experiment = default_experiment()

    VARIABLES = (
        (
            inp("Gamma1", "N", "commanded force of actuator 1", PLANT_COMMAND_START),
            inp("Gamma2", "N", "commanded force of actuator 2", PLANT_COMMAND_START),
            out(
                "Gamma1_applied",
                "N",
                "force actually applied by actuator 1 (Gamma1 saturated at +-Gamma_max)",
                _applied1,
            ),
            out(
                "Gamma2_applied",
                "N",
                "force actually applied by actuator 2 (Gamma2 saturated at +-Gamma_max)",
                _applied2,
            ),
            out("q1", "m", "link-side position of slider 1", "_model.q1"),
            out("q2", "m", "link-side position of slider 2", "_model.q2"),
            out("dq1", "m/s", "link-side velocity of slider 1", "_model.dq1"),
            out("dq2", "m/s", "link-side velocity of slider 2", "_model.dq2"),
            out("qa1", "m", "actuator-side position of actuator 1", "_model.qa1"),
            out("qa2", "m", "actuator-side position of actuator 2", "_model.qa2"),
            out("dqa1", "m/s", "actuator-side velocity of actuator 1", "_model.dqa1"),
            out("dqa2", "m/s", "actuator-side velocity of actuator 2", "_model.dqa2"),
            out("x", "m", "end-effector position, x (along the rail)", "_model.x"),
            out("y", "m", "end-effector position, y (height above the rail)", "_model.y"),
            out("dx", "m/s", "end-effector velocity, x", "_model.dx"),
            out("dy", "m/s", "end-effector velocity, y", "_model.dy"),
            out(
                "lambda1",
                "N",
                "internal (axial) force in leg 1, from the plant's own dynamics",
                "_model.lambda1",
            ),
            out(
                "lambda2",
                "N",
                "internal (axial) force in leg 2, from the plant's own dynamics",
                "_model.lambda2",
            ),
            out(
                "E_stored", "J", "stored energy: kinetic + gravity + transmission springs", _stored
            ),
            out("W_in", "J", "work of the applied actuator forces since t = 0", "_model.W_in"),
            out(
                "E_diss",
                "J",
                "energy dissipated since t = 0 (viscous b, transmission damping b_t, friction)",
                "_model.E_diss",
            ),
            out(
                "mode1",
                "",
                "friction mode of actuator 1: 0 stuck, +1/-1 slipping forwards/backwards",
                "_model.mode1",
                type="Integer",
            ),
            out(
                "mode2",
                "",
                "friction mode of actuator 2: 0 stuck, +1/-1 slipping forwards/backwards",
                "_model.mode2",
                type="Integer",
            ),
            FAULT_CODE,
        )
        + tuple(
            par(
                s.name,
                s.unit,
                s.description + " (Table IA)"
                if s.name not in ("b1", "b2", "delta_m", "Gamma_max")
                else s.description,
                getattr(NOMINAL, s.name),
                min=s.lower,
            )
            for s in PARAMETER_SPECS
        )
        + (
            par(
                "x0",
                "m",
                "initial end-effector position, x; the plant starts at rest there "
                "(default: the trajectory's default start point xc + radius, the paper's scenario)",
                _X0,
            ),
            par(
                "y0",
                "m",
                "initial end-effector position, y; the plant starts at rest there "
                "(default: the trajectory's default start point yc, the paper's scenario)",
                _Y0,
            ),
        )
    )

    DISCARD_EXCEPTIONS = (StepRejected,)
    OUTPUT_ROWS = {"Real": (OUTPUT_NAMES, _real_row)}

    def _create_model(self):
        params = Parameters(**{n: getattr(self, n) for n in _PARAMETER_NAMES})
        return AugmentedPlant(params, self.x0, self.y0)

    def _advance(self, current_time, step_size):
        self._model.step(step_size, self.Gamma1, self.Gamma2)
