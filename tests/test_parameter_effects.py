"""Every parameter of every project FMU, set to a value other than its default, has the effect
it should have on the outputs.

A parameter whose default equals the code's own fallback is never seen by a test that runs on
the defaults: a mutation that ignores it (reads the fallback, or another parameter) survives.
So each parameter of each built FMU's modelDescription has a row in :data:`ROWS`: the value it
is set to (with the companions a consistent set needs: ``m1`` with ``m_L1``), and the effect
on one output of a short run, compared with the same run on the defaults: it ``changes``, or
``rises`` / ``falls`` where the physics says which (a larger payload moves the slider less
under the same force, a smaller ``Gamma_max`` applies less force), or the value is ``refused``
at ``fmi2ExitInitializationMode`` with a message naming it. The completeness test fails for a
parameter without a row, naming it and the row to add.

Each FMU has one experiment (:data:`EXPERIMENTS`): a few steps from initialisation with fixed
inputs, returning its outputs after initialisation (``0:NAME``) and at the end (``NAME``),
plus derived quantities (``disp1``: how far slider 1 moved).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field

import pytest

from tests.conftest_fmus import FmuRun

PLANT, PDC, CTC, TRAJ = (
    "BiglidePlant",
    "BiglidePdcController",
    "BiglideCtcController",
    "BiglideTrajectory",
)


@dataclass(frozen=True)
class Row:
    """One parameter (or an indexed family: ``*`` in ``name`` matches any text, ``K[*]``), the
    value it gets (a number, or a function of its default), and its effect: ``"OUTPUT
    changes|rises|falls"`` against the default run (or a run with ``against`` set: the
    companions ``also`` alone, where they change the outputs too), or ``"refused: WORDS"``
    (initialisation fails with an error message holding WORDS)."""

    fmu: str
    name: str
    value: float | Callable[[float], float]
    effect: str
    also: dict[str, float] = field(default_factory=dict)
    against: dict[str, float] = field(default_factory=dict)


# the plant at rest at its default start point, pushed by constant forces for 50 ms
PLANT_PUSH = {"Gamma1": 5.0, "Gamma2": 4.0}

ROWS: tuple[Row, ...] = (
    # -- the plant: Table IA, the augmented plant's additions, the start point ------------------
    Row(PLANT, "a", 0.075, "0:q1 changes"),  # the same start point, reached with longer legs
    Row(PLANT, "m", 0.3, "disp1 falls"),  # a heavier end effector: slower under the same force
    Row(PLANT, "delta_m", 0.3, "disp1 falls"),  # the payload adds to it
    # the plant computes with m_a and m_L1; m1 (= m_a + m_L1, checked) moves with m_L1
    Row(PLANT, "m1", 1.604, "disp1 falls", also={"m_L1": 0.904}),
    Row(PLANT, "m2", 1.594, "disp2 falls", also={"m_L2": 0.894}),
    Row(PLANT, "m_L1", 0.2, "refused: m1"),  # m1 = m_a + m_L1 no longer holds
    Row(PLANT, "m_L2", 0.2, "refused: m2"),
    Row(PLANT, "m_a", 1.5, "dispa1 falls", also={"m1": 1.604, "m2": 1.594}),
    Row(PLANT, "ms1", 0.002, "lambda1 changes"),
    Row(PLANT, "ms2", 0.002, "lambda2 changes"),
    Row(PLANT, "J1", 5e-4, "lambda1 changes"),
    Row(PLANT, "J2", 5e-4, "lambda2 changes"),
    Row(PLANT, "g", 20.0, "0:lambda1 rises"),  # more weight on the legs at rest
    Row(PLANT, "b1", 20.0, "dqa1 falls"),  # viscous friction slows the slider
    Row(PLANT, "b2", 20.0, "dqa2 falls"),
    Row(PLANT, "k_t", 1e3, "defl1 rises"),  # a softer transmission deflects more
    Row(PLANT, "b_t", 2.0, "E_diss changes"),
    Row(PLANT, "Gamma_fs", 8.0, "disp1 falls"),  # more break-away friction than the push
    Row(PLANT, "Gamma_fc", 1.4, "disp1 falls"),
    Row(PLANT, "v_s", 1.0, "disp1 falls"),  # friction nearer break-away while sliding
    Row(PLANT, "Gamma_max", 2.0, "Gamma1_applied falls"),  # the push saturated at 2 N
    Row(PLANT, "x0", 0.112, "0:x falls"),
    Row(PLANT, "y0", 0.062, "0:y rises"),
    # -- the trajectory: the circle, its time law, the start-up shaping -------------------------
    Row(TRAJ, "xc", 0.1097, "x_ref rises"),
    Row(TRAJ, "yc", 0.0593, "y_ref rises"),
    Row(TRAJ, "radius", 0.006, "0:x_ref falls"),
    Row(TRAJ, "period", 1.0, "y_ref falls"),  # at t = 0.1 s: a slower revolution is less far on
    Row(TRAJ, "a", 0.0705, "q1_ref changes"),
    Row(TRAJ, "t_start", 0.2, "dy_ref falls"),  # still at rest at t = 0.1 s
    Row(TRAJ, "t_approach", 0.3, "0:x_ref falls"),  # starts at the centre
    Row(TRAJ, "phase0", 1.0, "0:x_ref falls"),  # xc + radius cos(phase0)
    Row(TRAJ, "direction", -1, "y_ref falls"),  # clockwise: downwards first
    # the septic law starts more gently (and needs a longer revolution within the speed limit)
    Row(TRAJ, "profile", 7, "y_ref falls", also={"period": 0.6}, against={"period": 0.6}),
    Row(TRAJ, "profile", 6, "refused: profile"),
)

# the two controllers: a 1 mm position error, a moving reference, 5 steps of 1 ms
_MODEL_ROWS = (
    ("a", 0.075, "Gamma1 changes"),
    ("m", 0.3, "0:Gamma1 rises"),  # a heavier end effector needs more holding force
    ("m1", 1.6, "Gamma1 rises"),  # more mass to accelerate (ddq1_ref > 0)
    ("m2", 1.6, "Gamma2 falls"),  # the same for slider 2 (ddq2_ref < 0)
    ("ms1", 0.002, "Gamma1 changes"),
    ("ms2", 0.002, "Gamma2 changes"),
    ("J1", 5e-4, "Gamma1 rises"),  # more inertia to accelerate
    ("J2", 5e-4, "Gamma2 falls"),
    ("g", 20.0, "0:Gamma1 rises"),  # more weight to hold
    ("b1", 20.0, "Gamma1 rises"),  # viscous friction to overcome (dq1 > 0)
    ("b2", 20.0, "Gamma2 falls"),  # dq2 < 0
)
ROWS += tuple(Row(c, n, v, e) for c in (PDC, CTC) for n, v, e in _MODEL_ROWS)
ROWS += (
    Row(CTC, "omega", 80.0, "Gamma1 rises"),  # stiffer error dynamics: more force for the error
    Row(CTC, "Gamma_max", 0.3, "Gamma1 falls"),
    # the CTC's given gains (their start values: omega = 50's)
    Row(CTC, "gains_source", 1, "Gamma1 falls", also={"omega": 80.0}, against={"omega": 80.0}),
    *(
        Row(
            CTC,
            f"{g}[{k}]",
            lambda d: 2.0 * d + 1.0,
            f"Gamma{k} changes",
            also={"gains_source": 1},
            against={"gains_source": 1},
        )
        for g in ("Kp", "Kd", "Ki")
        for k in (1, 2)
    ),
    Row(PDC, "omega", 30.0, "Gamma1 falls"),  # a softer design: less force for the error
    Row(PDC, "omega", 55.0, "refused: omega"),  # not one of the embedded designs
    Row(PDC, "omega", 100.0, "refused: omega"),  # stored as infeasible
    Row(PDC, "design", 1, "Gamma1 changes"),
    Row(PDC, "design", 2, "Gamma1 changes"),
    Row(PDC, "design", 3, "refused: design"),
    Row(PDC, "mode", 1, "Gamma1 changes"),
    Row(PDC, "mode", 2, "refused: mode"),
    Row(PDC, "Gamma_max", 0.3, "Gamma1 falls"),
    # -- a given design (gains_source = 1): its start values are the default embedded design,
    # so each row compares with a run that gives it too; certificate = 1 (warn) lets a design
    # the LMIs do not certify run, so that its effect on the command is seen
    Row(
        PDC,
        "gains_source",
        1,
        "Gamma1 changes",
        also={"omega": 30.0, "certificate": 1},
        against={"omega": 30.0, "certificate": 1},
    ),  # the given (omega 50) gains, not omega 30's
    Row(PDC, "certificate", 2, "refused: certificate"),
    # rule i's gain row r acts on actuator r's command (every rule has weight in the experiment)
    *(
        Row(
            PDC,
            f"K[{i},{r},{c}]",
            lambda d: 1.1 * d + 0.1,
            f"Gamma{r} changes",
            also={"gains_source": 1, "certificate": 1},
            against={"gains_source": 1, "certificate": 1},
        )
        for i in range(1, 5)
        for r in (1, 2)
        for c in range(1, 7)
    ),
    Row(PDC, "P[*]", lambda d: 1.1 * d + 0.1, "refused: certificate", also={"gains_source": 1}),
    Row(
        PDC,
        "lambda_lo[*]",
        lambda d: 0.5 * d - 1.0,
        "h1 changes",
        also={"gains_source": 1, "certificate": 1},
        against={"gains_source": 1, "certificate": 1},
    ),
    Row(
        PDC,
        "lambda_hi[*]",
        lambda d: 2.0 * d + 1.0,
        "h1 changes",
        also={"gains_source": 1, "certificate": 1},
        against={"gains_source": 1, "certificate": 1},
    ),
    Row(PDC, "decay_ratio", 0.95, "refused: certificate", also={"gains_source": 1}),
    Row(PDC, "disk_ratio", 0.05, "refused: certificate", also={"gains_source": 1}),
    Row(PDC, "u_max", 0.5, "refused: certificate", also={"gains_source": 1}),
    Row(PDC, "e_max", 0.05, "refused: certificate", also={"gains_source": 1}),
)


def _plant(run: FmuRun) -> dict[str, float]:
    first = _outputs(run, "0:")
    run.set(**PLANT_PUSH)
    for _ in range(50):
        assert run.step(1e-3) <= 1, run.messages()
    out = {**first, **_outputs(run, "")}
    out["disp1"] = abs(out["q1"] - out["0:q1"])
    out["disp2"] = abs(out["q2"] - out["0:q2"])
    out["dispa1"] = abs(out["qa1"] - out["0:qa1"])
    out["defl1"] = abs(out["qa1"] - out["q1"])
    return out


def _trajectory(run: FmuRun) -> dict[str, float]:
    first = _outputs(run, "0:")
    for _ in range(100):
        assert run.step(1e-3) <= 1, run.messages()
    return {**first, **_outputs(run, "")}


def _controller(run: FmuRun) -> dict[str, float]:
    first = _outputs(run, "0:")
    q1, q2 = first["0:q1_ref"], first["0:q2_ref"]
    run.set(q1_ref=q1 + 1e-3, q2_ref=q2 - 1e-3, dq1_ref=0.05, dq2_ref=-0.05)
    run.set(ddq1_ref=1.0, ddq2_ref=-1.0, dq1=0.04, dq2=-0.04)
    for _ in range(5):
        assert run.step(1e-3) <= 1, run.messages()
    return {**first, **_outputs(run, "")}


EXPERIMENTS: dict[str, Callable[[FmuRun], dict[str, float]]] = {
    PLANT: _plant,
    TRAJ: _trajectory,
    PDC: _controller,
    CTC: _controller,
}


def _outputs(run: FmuRun, prefix: str) -> dict[str, float]:
    names = [
        v.name
        for v in run.md.modelVariables
        if v.causality in ("output", "input") and v.type in ("Real", "Integer")
    ]
    return {prefix + n: float(v) for n, v in zip(names, run.get(*names))}


def parameters(fmu) -> dict[str, float]:
    """``{name: start value}`` of the FMU's parameters, from its modelDescription."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    # a calculated parameter has no start value: NaN, so that any value a row gives differs
    return {
        v.name: math.nan if v.start is None else float(v.start)
        for v in md.modelVariables
        if v.causality == "parameter"
    }


def matches(row: Row, name: str) -> bool:
    pattern = ".*".join(re.escape(part) for part in row.name.split("*"))
    return re.fullmatch(pattern, name) is not None


def experiment(fmu, model: str, params: dict[str, float]) -> tuple[int, dict, FmuRun]:
    """``(status of fmi2ExitInitializationMode, outputs, the run)`` with ``params`` set."""
    run = FmuRun(fmu, instance_name=model)
    try:
        status = run.initialize(**params)
        out = EXPERIMENTS[model](run) if status <= 1 else {}
        return status, out, run
    finally:
        if status > 1:
            run.free()
        else:
            run.call("terminate")
            run.free()


_REFERENCE: dict[tuple, dict] = {}


def reference_run(fmu, model: str, params: dict[str, float]) -> dict[str, float]:
    """The experiment's outputs with ``params`` (the defaults: none), run once per process."""
    key = (model, tuple(sorted(params.items())))
    if key not in _REFERENCE:
        status, out, run = experiment(fmu, model, params)
        assert status == 0, run.messages()
        _REFERENCE[key] = out
    return _REFERENCE[key]


def check_row(fmu, row: Row, name: str, default: float) -> str | None:
    """None if setting ``name`` as ``row`` says has its effect, else what happened."""
    value = row.value(default) if callable(row.value) else row.value
    if value == default:
        return f"{name} = {value!r} is its default: the row must set another value"
    status, out, run = experiment(fmu, row.fmu, {**row.also, name: value})
    if row.effect.startswith("refused:"):
        words = row.effect.split(":", 1)[1].strip()
        errors = " | ".join(run.messages("error"))
        if status != 3 or words not in errors:
            return f"{name} = {value!r}: expected a refusal naming {words!r}; status {status}, errors: {errors!r}"
        return None
    if status != 0:
        return f"{name} = {value!r}: initialisation status {status}: {run.messages()}"
    output, how = row.effect.split()
    base, got = reference_run(fmu, row.fmu, row.against)[output], out[output]
    ok = {
        "changes": got != base,
        "rises": got > base,
        "falls": got < base,
    }[how]
    assert math.isfinite(got), (name, output, got)
    return (
        None
        if ok
        else f"{name} = {value!r}: {output} {got!r} against {base!r} with {row.against or 'the defaults'}; expected: {how}"
    )


@pytest.mark.parametrize("row", ROWS, ids=[f"{r.fmu}.{r.name}={r.value}" for r in ROWS])
def test_a_parameter_set_away_from_its_default_has_its_effect(project_fmus, row):
    fmu = project_fmus[row.fmu]
    params = parameters(fmu)
    names = [n for n in params if matches(row, n)]
    assert names, f"row {row}: no parameter of {row.fmu} matches {row.name!r}"
    failures = [f for n in names if (f := check_row(fmu, row, n, params[n])) is not None]
    assert not failures, "\n".join(failures)


def test_every_parameter_of_every_fmu_has_a_row(project_fmus):
    missing = [
        f"{model}.{name}"
        for model, fmu in sorted(project_fmus.items())
        for name in parameters(fmu)
        if not any(r.fmu == model and matches(r, name) for r in ROWS)
    ]
    assert not missing, (
        f"parameters without a row in ROWS of {__name__}: {', '.join(missing)}.\n"
        "Add one per parameter, Row(MODEL, NAME, VALUE, EFFECT): VALUE another than the default "
        "(or a function of the default, lambda d: 1.1 * d + 0.1), EFFECT 'OUTPUT changes', "
        "'OUTPUT rises' or 'OUTPUT falls' (an output of the FMU's experiment in EXPERIMENTS, "
        "'0:OUTPUT' for its value after initialisation) or 'refused: WORDS'; an indexed family "
        "takes one row with * for its indices, e.g. "
        "Row('BiglidePdcController', 'K[*]', lambda d: 1.1 * d + 0.1, 'Gamma1 changes')"
    )


def test_every_row_names_a_parameter(project_fmus):
    stale = [
        r
        for r in ROWS
        if r.fmu not in project_fmus
        or not any(matches(r, n) for n in parameters(project_fmus[r.fmu]))
    ]
    assert not stale, f"rows of no parameter (renamed or removed?): {stale}"
