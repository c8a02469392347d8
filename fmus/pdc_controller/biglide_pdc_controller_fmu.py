"""BiglidePdcController: Takagi-Sugeno PDC with integral action as an FMI 2.0 CS FMU.

A thin adapter over :class:`biglide.control.PdcController`. The LMI gains are embedded at build
time (``biglide/data/pdc_gains.json`` inside the bundled ``biglide`` package: one design per
omega of :data:`biglide.pdc_design.EMBEDDED_OMEGAS` (20, 30, ..., 100 rad/s, default 50 rad/s)
and per LMI objective, chosen by the Integer parameter ``design``:
:data:`biglide.pdc_design.DESIGN_CODES`, 0 min_gain (default), 1 feasibility, 2 matched); the
run-time ``omega`` must be one of them, otherwise initialisation fails with a message naming the
available values, and a design stored as infeasible (omega = 100 rad/s: the saturation set) is
refused at initialisation with a message naming omega, the objective and the reason (no LMI is
solved inside the FMU: cvxpy's import alone exceeds the 1 s budget).

Or the design is given as parameters (``gains_source`` = 1, what ``cosim design pdc --output
X.ssv`` writes): the gains ``K[i,r,c]``, the Lyapunov matrix ``P[r,c]`` (the design's scaled
coordinates), the premise bounds ``lambda_lo[k]``/``lambda_hi[k]`` and the description
(``omega``, ``design``, ``decay_ratio``, ``disk_ratio``, ``u_max``, ``e_max``). At
initialisation the LMIs of Theorem 1 are evaluated for them on the TS model of this FMU's
nominal model (:func:`biglide.pdc_design.check_parameters`, numpy eigenvalues); a violated one
refuses the initialisation (fmi2Error, the message names the LMI, the rules and the margin)
unless ``certificate`` = 1 (a warning). Their start values are the default embedded design.

Every output except the counters depends directly on the inputs (computed in the getters from
the current inputs): ``lambda1_hat``/``lambda2_hat`` [N] are the leg forces a*lambda from the
algebraic equation (eq. 17) on the nominal model with the measured state and ``Gamma1_prev``/
``Gamma2_prev`` (the applied force of the previous communication step: epsilon_t), and so
depend on those inputs and on ``q1_ref``/``q2_ref`` (off the rails: the safe output);
``h1..h4`` the memberships (clamped to the premise bounds; ``premise_violation`` = 1 when
clamped); ``premise_violations`` counts the committed steps with a violation.
Start values and defaults are the paper scenario's; position inputs outside the plant's rails
give the safe command (``biglide_fmu_support.controller``, docs/fmus.md). Module name ``biglide_pdc_controller_fmu`` (unique among the project's FMUs).
"""

from pathlib import Path
from typing import NamedTuple

from pythonfmu.enums import Fmi2Status

from biglide.control import PdcController, PdcOutput
from biglide.parameters import NOMINAL
from biglide.pdc_design import (
    CERTIFICATE_MODES,
    DEFAULT_OMEGA,
    DESIGN_CODES,
    EMBEDDED_OMEGAS,
    GAIN_NAMES,
    GAIN_UNITS,
    GAINS_FILE,
    GAINS_SOURCES,
    LYAPUNOV_NAMES,
    PREMISE_NAMES,
    RULES,
    SPEC_PARAMETERS,
    STATE,
    CertificateError,
    check_parameters,
    embedded_entry,
    embedded_gains,
    entry_parameters,
    gain_name,
    gains_of_parameters,
    lyapunov_name,
    objective_of_code,
)
from biglide_fmu_support import FAULT_CODE, inp, out, par
from biglide_fmu_support.controller import (
    MEASUREMENT_AND_REFERENCE,
    PLANT_COMMAND_START,
    ControllerFmu,
    law_output as _o,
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
    "Gamma1_prev",
    "Gamma2_prev",
)
_MODES = ("tracking", "paper")
_OMEGAS = ", ".join(f"{w:g}" for w in EMBEDDED_OMEGAS)
_DESIGNS = ", ".join(f"{k} {v}" for k, v in DESIGN_CODES.items())


def _own_gains_file() -> Path:
    """The gains file of this FMU's own resources (this module's folder): the bundled ``biglide``
    package may have been imported from another FMU's folder, which its host may have deleted
    (see ``_embedded_gains``); the source tree's file when the module runs outside an FMU."""
    package = embedded_gains.__module__.split(".")[0]  # biglide_<id> inside an FMU
    own = Path(__file__).resolve().parent / package / "data" / GAINS_FILE.name
    return own if own.is_file() else GAINS_FILE


#: the given design's start values: the default embedded design (omega 50 rad/s, min_gain), so
#: that gains_source = 1 with nothing else set runs that design, certified
_GIVEN_START = entry_parameters(embedded_entry(path=_own_gains_file()))
_PREMISE_TEXT = (
    "lower bound of lambda1",
    "upper bound of lambda1",
    "lower bound of lambda2",
    "upper bound of lambda2",
)


def _given_design_variables() -> tuple:
    """The given design (gains_source = 1) as parameters: generated, one family per loop."""
    given = "given design (gains_source = 1): "
    spec = tuple(
        par(name, unit, given + meaning, _GIVEN_START[name], min=0.0)
        for name, (_field, unit, meaning) in SPEC_PARAMETERS.items()
    )
    premises = tuple(
        par(
            name,
            "N/m",
            given + "premise bound, " + text + " (eq. 17; leg force = a*lambda)",
            _GIVEN_START[name],
        )
        for name, text in zip(PREMISE_NAMES, _PREMISE_TEXT)
    )
    gains = tuple(
        par(
            gain_name(i, r, c),
            GAIN_UNITS[c - 1],
            given + f"gain of rule {i}, actuator {r}, state {STATE[c - 1]} "
            "(Gamma = -sum_i h_i K_i xbar; the xi columns are the integral gains)",
            _GIVEN_START[gain_name(i, r, c)],
        )
        for i in range(1, RULES + 1)
        for r in (1, 2)
        for c in range(1, 7)
    )
    lyapunov = tuple(
        par(
            lyapunov_name(r, c),
            "1",
            given + f"Lyapunov matrix of the certificate, entry ({r}, {c}), in the design's scaled "
            "coordinates (state / (e_max, e_max, omega e_max, omega e_max, e_max/omega, "
            "e_max/omega), time * omega, force / u_max); symmetric",
            _GIVEN_START[lyapunov_name(r, c)],
        )
        for r in range(1, 7)
        for c in range(1, 7)
    )
    return spec + premises + gains + lyapunov


#: the given design's own families (summarised, not listed, in fault messages)
_DESIGN_FAMILY = frozenset((*PREMISE_NAMES, *GAIN_NAMES, *LYAPUNOV_NAMES))
#: the parameters of a given design (its description, premise bounds, gains, Lyapunov matrix)
_GIVEN_NAMES = ("omega", *SPEC_PARAMETERS, *PREMISE_NAMES, *GAIN_NAMES, *LYAPUNOV_NAMES)


class _Bounds(NamedTuple):
    """The premise bounds as leg forces [N] (a * lambda bounds)."""

    lambda1_lo: float
    lambda1_hi: float
    lambda2_lo: float
    lambda2_hi: float


def _bounds(fmu):
    return tuple.__new__(_Bounds, fmu._model.ctrl.premise_bounds())


def _bound(field: str):
    def get(fmu):
        return getattr(_bounds(fmu), field)

    return get


def _integer_row(fmu):
    law = fmu._model
    o = law.output(fmu)
    return [
        int(o.premise_violation),
        int(law.ctrl.violations),
        int(o.saturated1 or o.saturated2),
        int(fmu._fault),
    ]


class BiglidePdcController(ControllerFmu):
    """Takagi-Sugeno PDC (4 rules, premises lambda1, lambda2) with integral action."""

    author = "biglide-cosim"
    description = (
        "Takagi-Sugeno PDC controller of the Biglide (Allouche et al. 2017, eqs. 22-30): premises = "
        "internal forces from the algebraic equation (eq. 17, nominal model, Gamma_prev), 4 rules, "
        "LMI gains embedded for omega in {20, 30, ..., 100} rad/s and three LMI objectives (parameter "
        "design: 0 min_gain, 1 feasibility, 2 matched to the CTC's poles; a design infeasible at an "
        "omega is refused at initialisation), or given as parameters (gains_source = 1: K[i,r,c], "
        "P[r,c], ..., Theorem 1's LMIs checked at initialisation); integral action, saturation with "
        "anti-windup; mode 0 tracking (error feedback + nominal feed-forward, not in the paper), "
        "1 paper (eqs. 28-30 as printed); position inputs outside the plant's rails (a loop not "
        "closed yet): the safe command, the nominal holding force at the default start point, "
        "integral states frozen, fmi2Warning; defaults = the paper's scenario; SI units"
    )

    # the batch reads (FmuAdapter.OUTPUT_ROWS): the law's fields, its integral states, the bounds
    OUTPUT_ROWS = {
        "Real": law_row(
            PdcOutput,
            ("Gamma1", "Gamma2", "lambda1_hat", "lambda2_hat", "h1", "h2", "h3", "h4"),
            ("xi1", "xi2"),
            ("premise_bounds", _Bounds._fields),
        ),
        "Integer": (
            ("premise_violation", "premise_violations", "saturated", "fault_code"),
            _integer_row,
        ),
    }

    VARIABLES = (
        MEASUREMENT_AND_REFERENCE
        + (
            inp(
                "Gamma1_prev",
                "N",
                "applied force of actuator 1, one communication step old (epsilon_t) "
                "(start: the plant's default applied force at t = 0)",
                PLANT_COMMAND_START,
            ),
            inp(
                "Gamma2_prev",
                "N",
                "applied force of actuator 2, one communication step old (epsilon_t) "
                "(start: the plant's default applied force at t = 0)",
                PLANT_COMMAND_START,
            ),
            out(
                "Gamma1",
                "N",
                "force command of actuator 1 (saturated at +-Gamma_max)",
                _o("Gamma1"),
            ),
            out(
                "Gamma2",
                "N",
                "force command of actuator 2 (saturated at +-Gamma_max)",
                _o("Gamma2"),
            ),
            out(
                "lambda1_hat",
                "N",
                "internal (axial) force of leg 1, a*lambda1 from eq. 17 (nominal model, Gamma_prev)",
                _o("lambda1_hat"),
            ),
            out(
                "lambda2_hat",
                "N",
                "internal (axial) force of leg 2, a*lambda2 from eq. 17 (nominal model, Gamma_prev)",
                _o("lambda2_hat"),
            ),
            out("h1", "1", "membership of rule 1 (lambda1 low, lambda2 low)", _o("h1")),
            out("h2", "1", "membership of rule 2 (lambda1 low, lambda2 high)", _o("h2")),
            out("h3", "1", "membership of rule 3 (lambda1 high, lambda2 low)", _o("h3")),
            out("h4", "1", "membership of rule 4 (lambda1 high, lambda2 high)", _o("h4")),
            out(
                "premise_violation",
                "",
                "1 if lambda_hat is outside the premise bounds at the current inputs "
                "(memberships clamped: the TS model is not exact there), else 0",
                _o("premise_violation"),
                type="Integer",
            ),
            out(
                "premise_violations",
                "",
                "number of communication steps so far with a premise violation",
                "_model.ctrl.violations",
                type="Integer",
            ),
            out(
                "saturated",
                "",
                "1 if a command is saturated at the current inputs, else 0",
                lambda f: int(f._model.output(f).saturated1 or f._model.output(f).saturated2),
                type="Integer",
            ),
            out(
                "xi1",
                "m.s",
                "integral state 1 (xi_dot = q1_ref - q1), as committed by the last step (paper mode: "
                "0 until the first step sets the bumpless start value)",
                "_model.ctrl.xi1",
            ),
            out(
                "xi2",
                "m.s",
                "integral state 2 (xi_dot = q2_ref - q2), as committed by the last step",
                "_model.ctrl.xi2",
            ),
            out(
                "lambda1_lo",
                "N",
                "premise bound: lower leg force of leg 1 (a*lambda1 lower bound)",
                _bound("lambda1_lo"),
            ),
            out("lambda1_hi", "N", "premise bound: upper leg force of leg 1", _bound("lambda1_hi")),
            out("lambda2_lo", "N", "premise bound: lower leg force of leg 2", _bound("lambda2_lo")),
            out("lambda2_hi", "N", "premise bound: upper leg force of leg 2", _bound("lambda2_hi")),
            FAULT_CODE,
            par(
                "omega",
                "rad/s",
                "tuning frequency (the CTC's triple pole); gains_source = 0: must be one of the "
                f"embedded designs {_OMEGAS} rad/s (for the chosen design; an infeasible one is "
                "refused at initialisation: at 100 rad/s every objective is); gains_source = 1: "
                "the given design's omega (any > 0)",
                DEFAULT_OMEGA,
            ),
            par(
                "design",
                "",
                f"LMI objective of the embedded PDC design (gains_source = 1: of the given "
                f"design; docs/controllers.md): {_DESIGNS} "
                "(0 min_gain: smallest gains, the default; 1 feasibility: the solver's interior point; "
                "2 matched: vertex poles equal to the CTC's triple pole at -omega where the LMIs allow "
                "it, omega <= 60 rad/s, else the closest design)",
                0,
                type="Integer",
            ),
            par(
                "mode",
                "",
                "0 tracking (error-state feedback + nominal inverse-dynamics feed-forward; not in the "
                "paper), 1 paper (eqs. 28-30 as printed: absolute state, reference through the integrator)",
                0,
                type="Integer",
            ),
            par("Gamma_max", "N", "actuator saturation of the command", NOMINAL.Gamma_max),
        )
        + nominal_model_variables()
        + (
            par(
                "gains_source",
                "",
                "where the gains come from: 0 embedded (the grid chosen by omega and design, the "
                "default), 1 given (the parameters K[i,r,c], P[r,c], lambda_lo/hi[k], "
                "decay_ratio, disk_ratio, u_max, e_max: a design of `cosim design pdc`, checked "
                "against Theorem 1's LMIs at initialisation)",
                0,
                type="Integer",
            ),
            par(
                "certificate",
                "",
                "gains_source = 1, a design that Theorem 1's LMIs do not certify (for this FMU's "
                "nominal model and premise bounds): 0 refuse at initialisation (fmi2Error, the "
                "default), 1 run it with a warning",
                0,
                type="Integer",
            ),
        )
        + _given_design_variables()
    )

    def _create_model(self):
        mode = int(self.mode)
        if mode not in (0, 1):
            raise ValueError(f"parameter mode={self.mode!r}: allowed: 0 (tracking) or 1 (paper)")
        source = int(self.gains_source)
        if source not in GAINS_SOURCES:
            raise ValueError(
                f"parameter gains_source={self.gains_source!r}: allowed: 0 (embedded), 1 (given)"
            )
        # checked whatever the source: a mistyped value is refused, not ignored until the day
        # a given design makes it count
        if int(self.certificate) not in CERTIFICATE_MODES:
            raise ValueError(
                f"parameter certificate={self.certificate!r}: allowed: 0 (refuse), 1 (warn)"
            )
        objective = objective_of_code(int(self.design))
        params = nominal_model_params(self)
        if source == 1:
            gains = self._given_gains(params)
        else:
            gains = self._embedded_gains(objective)
        return self._law(
            PdcController(gains, params, mode=_MODES[mode], Gamma_max=self.Gamma_max),
            _INPUTS,
        )

    def _embedded_gains(self, objective):
        # Read the gains from this instance's own resources: in a host that loads several FMUs
        # into one interpreter, the bundled `biglide` package may have been imported from another
        # FMU's unzipped folder, which the host may already have deleted (libcosim does).
        # the package directory under its build-unique name in the FMU (biglide_<id>)
        own = (
            Path(self.resources or "")
            / embedded_gains.__module__.split(".")[0]
            / "data"
            / GAINS_FILE.name
        )
        return embedded_gains(
            float(self.omega), own if own.is_file() else GAINS_FILE, objective=objective
        )

    def _parameter_summary(self) -> str:
        """The adapter's summary, with a given design's 100 values counted rather than listed
        (the message that names the violated condition stays readable)."""
        defaults = {v.name: v.start for v in type(self).VARIABLES if v.causality == "parameter"}
        changed = [n for n in self._param_names if getattr(self, n) != defaults[n]]
        shown = [f"{n}={getattr(self, n)!r}" for n in changed if n not in _DESIGN_FAMILY]
        given = sum(1 for n in changed if n in _DESIGN_FAMILY)
        if given:
            shown.append(f"{given} values of the given design (K, P, lambda_lo/hi, ...) changed")
        return ", ".join(shown) if shown else "all parameters at their defaults"

    def _given_gains(self, params):
        """The given design, its certificate checked (Theorem 1's LMIs, numpy eigenvalues)."""
        check = int(self.certificate)  # (0 or 1: checked by _create_model)
        values = {n: getattr(self, n) for n in _GIVEN_NAMES}
        violations = check_parameters(values, params)
        if violations:
            error = CertificateError(violations)
            if check == 0:
                raise error
            self.log(
                f"{error} (parameter certificate = 1: running it anyway, without the guarantee)",
                Fmi2Status.warning,
            )
        return gains_of_parameters(values)
