"""Run one fault case against an FMU in THIS process and print a JSON report on stdout.

    python tests/fault_cases/run_fault_case.py BiglidePlant.fmu CASE

Run by tests/test_plant_fmu_faults.py in a subprocess, so that a crash of the host (segfault at
freeInstance, ...) fails that test instead of killing the suite. The last line of stdout is the
JSON report; the process exits 0 when the script reached its end (instance freed).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from biglide.kinematics import workspace_centre  # noqa: E402
from tests.conftest_fmus import FmuRun  # noqa: E402

#: The pushes and the value checks start at the workspace centre (q = (72, 147) mm), not at the
#: plant's default start (the circle's start point).
CENTRE = dict(zip(("x0", "y0"), workspace_centre(0.07)))


#: Whether the FMU has the native binary (set by main): it enforces the FMI 2.0 state machine,
#: so that after an fmi2Error only getters, fmi2Reset, fmi2SetFMUstate and fmi2FreeInstance
#: are permitted, and after fmi2Discard a retry starts with fmi2SetFMUstate.
NATIVE = False


def _set(r: FmuRun, **values) -> int:
    """fmi2SetReal of ``values``; the FMI status (fmpy's exception turned into it)."""
    return r.call("setReal", [r.vr[k] for k in values], [float(v) for v in values.values()])


def _common(r: FmuRun, report: dict) -> None:
    report["fault_code"] = r.get("fault_code")[0]
    report["q"] = r.get("q1", "q2")


def case_nan_input(r, report):
    report["init"] = r.initialize()
    for _ in range(5):
        r.step(1e-3)
    before = r.get("q1", "q2", "dq1", "dq2")
    r.set(Gamma1=float("nan"))
    report["step"] = r.step(1e-3)
    report["unchanged"] = r.get("q1", "q2", "dq1", "dq2") == before
    _common(r, report)
    report["set_after"] = _set(r, Gamma1=0.0)
    report["next_step"] = r.step(1e-3)  # refused: the instance is latched in error


def case_inf_input(r, report):
    report["init"] = r.initialize()
    r.set(Gamma2=float("-inf"))
    report["step"] = r.step(1e-3)
    _common(r, report)
    report["next_step"] = r.step(1e-3)


def _push(r, report, G1, G2, n=200):
    report["init"] = r.initialize(**CENTRE)
    r.set(Gamma1=G1, Gamma2=G2)
    status = 0
    for _ in range(n):
        status = r.step(1e-3)
        if status:
            break
    report["step"] = status
    report["t"] = r.t
    _common(r, report)
    report["next_step"] = r.step(1e-3)


def case_leave_workspace(r, report):
    _push(r, report, -50.0, 50.0)  # pulls the sliders apart: off the rails' stroke


def case_singularity(r, report):
    _push(r, report, 50.0, -50.0)  # pushes them together: legs vertical (y -> a)


def case_integrator_failure(r, report):
    report["init"] = r.initialize(Gamma_max=1e9)
    before = r.get("q1", "q2", "qa1", "qa2")
    r.set(Gamma1=-1e9, Gamma2=1e9)
    state = r.fmu.getFMUstate()
    report["step"] = r.step(1e-3)
    report["unchanged"] = r.get("q1", "q2", "qa1", "qa2") == before
    _common(r, report)
    # not latched: the master may retry (smaller step, other input), after restoring the state
    # it saved before the step, as the FMI 2.0 standard asks
    r.fmu.setFMUstate(state)
    r.fmu.freeFMUstate(state)
    r.t = 0.0
    r.set(Gamma1=0.0, Gamma2=0.0)
    report["next_step"] = r.step(1e-4)
    report["fault_code_after_retry"] = r.get("fault_code")[0]


def case_invalid_parameter(r, report):
    report["init"] = r.initialize(k_t=-1.0)
    report["outputs"] = r.get("q1", "x")
    report["step"] = r.step(1e-3)
    report["fault_code"] = r.get("fault_code")[0]


def case_invalid_initial_position(r, report):
    report["init"] = r.initialize(x0=0.0, y0=0.069)  # outside the rails' stroke / near y = a
    report["step"] = r.step(1e-3)
    report["fault_code"] = r.get("fault_code")[0]


def case_inconsistent_masses(r, report):
    report["init"] = r.initialize(m_a=0.8)  # m1 = m_a + m_L1 no longer holds
    report["step"] = r.step(1e-3)
    report["fault_code"] = r.get("fault_code")[0]


def case_restore_after_error(r, report):
    report["init"] = r.initialize()
    r.step(1e-3)
    state = r.fmu.getFMUstate()
    t1 = r.t
    r.set(Gamma1=float("nan"))
    report["step"] = r.step(1e-3)
    r.fmu.setFMUstate(state)
    r.fmu.freeFMUstate(state)
    r.t = t1
    report["fault_code_restored"] = r.get("fault_code")[0]
    report["gamma1_restored"] = r.get("Gamma1")[0]
    report["next_step"] = r.step(1e-3)
    report["fault_code"] = r.get("fault_code")[0]


def case_reset_after_error(r, report):
    report["init"] = r.initialize(delta_m=0.3)
    r.set(Gamma1=float("inf"))
    report["step"] = r.step(1e-3)
    report["reset"] = r.call("reset")  # pythonfmu re-creates the Python instance
    report["init_again"] = r.initialize()
    report["delta_m_after_reset"] = r.get("delta_m")[0]
    report["next_step"] = r.step(1e-3)
    report["fault_code"] = r.get("fault_code")[0]


def case_bad_serialized_state(r, report):
    report["init"] = r.initialize()
    if NATIVE:  # the binary checks its header: refused before the model sees it
        report["deserialize"] = r.call("deSerializeFMUstate", b"\x00not json")
        report["step"] = r.step(1e-3)  # the error state: refused
        report["fault_code"] = r.get("fault_code")[0]
        return
    st = r.fmu.deSerializeFMUstate(b"\x00not json")
    r.fmu.setFMUstate(st)
    r.fmu.freeFMUstate(st)
    report["step"] = r.step(1e-3)  # unaffected
    report["fault_code"] = r.get("fault_code")[0]


def case_step_before_init(r, report):
    report["step"] = r.step(1e-3)
    if NATIVE:  # refused by the state machine: the error state, which fmi2Reset leaves
        report["reset"] = r.call("reset")
    report["init"] = r.initialize()
    report["next_step"] = r.step(1e-3)


def case_absurd_step(r, report):
    """h = 1e6 s: more sub-steps than MAX_SUBSTEPS_PER_STEP, refused at once (Discard)."""
    import time

    report["init"] = r.initialize()
    state = r.fmu.getFMUstate()
    t0 = time.perf_counter()
    report["step"] = r.step(1e6)
    report["wall_s"] = time.perf_counter() - t0
    _common(r, report)
    r.fmu.setFMUstate(state)
    r.fmu.freeFMUstate(state)
    r.t = 0.0
    report["next_step"] = r.step(1e-3)


def case_bad_step_size(r, report):
    report["init"] = r.initialize()
    report["step"] = r.step(-1e-3)
    report["fault_code"] = r.get("fault_code")[0]


CASES = {name[5:]: f for name, f in globals().items() if name.startswith("case_")}


def main(argv: list[str]) -> int:
    global NATIVE
    from cosim.build.fmubuild import read_build_info

    fmu, case = Path(argv[1]), argv[2]
    NATIVE = (read_build_info(fmu) or {}).get("binary") == "native"
    report: dict = {"case": case, "native": NATIVE}
    r = FmuRun(fmu)
    try:
        CASES[case](r, report)
    finally:
        report["terminate"] = r.call("terminate")
        r.free()
        report["freed"] = True
        report["log"] = r.log
        print(json.dumps(report), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
