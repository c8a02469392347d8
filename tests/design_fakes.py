"""Design providers for the tests of the sweep's design mechanics (tests/test_sweep_designs.py):
a fake that gives the PDC controller a feedback budget that follows omega, and fails for one
omega as an infeasible design does."""

from __future__ import annotations

import os

LOG_ENV = "COSIM_TEST_DESIGN_LOG"
"""a file each call appends a line to (the calls of worker processes are counted there)"""

INFEASIBLE_OMEGA = 40.0
"""the omega the fake refuses, as an infeasible LMI design is refused"""


def gamma_for_omega(spec: dict) -> tuple[str, dict]:
    """``Gamma_max`` (N) = omega / 200 (rad/s: a budget small enough to saturate), labelled by omega; ValueError at
    :data:`INFEASIBLE_OMEGA`."""
    omega = float(spec.get("omega", 50.0))
    if os.environ.get(LOG_ENV):
        with open(os.environ[LOG_ENV], "a") as f:
            f.write(f"{os.getpid()} {omega:g}\n")
    if omega == INFEASIBLE_OMEGA:
        raise ValueError(f"no design satisfies the LMIs at omega = {omega:g} rad/s")
    return f"omega={omega:g}", {"Gamma_max": omega / 200}
