"""Cost of one call of the rigid-dynamics kernels (plain floats, in-process).

* ``joint_accelerations``: the plant's kernel (five calls per 1 ms plant step: four RK4 stages
  and the outputs);
* ``internal_forces`` (eq. 17 through the closed-form reduction, what the PDC evaluates) against
  ``internal_forces_eq17`` (P, L, Q, W assembled term by term);
* ``inverse_dynamics`` (the CTC's), ``joint_mass_matrix``;
* the price of writing the joint-space terms once and calling them from the kernel: the same
  kernel with its shared terms in a helper function (checked to give the same floats).

Interleaved blocks (timeit), medians, at the workspace centre with a velocity and a force.
Register in ``benchmarks/run.py``: ``"dynamics": "benchmarks.bench_dynamics:bench_dynamics"``.
"""

from __future__ import annotations

import statistics
import timeit


def _factored_kernel():
    """joint_accelerations with its joint-space terms in a helper: the same arithmetic in the
    same order, one more call."""
    from biglide.dynamics import _geometry

    def terms(body, q1, q2, dq1, dq2):
        a, m1, m2, ms1, ms2, J1, J2, mX, b1, b2, g = body
        c, y = _geometry(a, q1, q2)
        r = c / (2.0 * y)
        u = dq1 - dq2
        dy = r * u
        d_y = -a * a * u * u / (4.0 * y * y * y)
        e1 = ms1 / (2.0 * a)
        e2 = ms2 / (2.0 * a)
        Jt = J1 + J2
        c2 = c * c
        D2 = mX + Jt / c2
        quarter = 0.25 * mX
        rrD = r * r * D2
        M11 = m1 - 2.0 * e1 + quarter + rrD
        M22 = m2 - 2.0 * e2 + quarter + rrD
        M12 = e1 + e2 + quarter - rrD
        cent = a * dy * dy / (c2 * c)
        k = y * d_y / (a * c)
        w = Jt * y * dy * dy / (c2 * c2) + g * (mX + (ms1 + ms2) / a) + D2 * d_y
        return c, y, r, d_y, cent, k, w, M11, M12, M22

    def kernel(body, q1, q2, dq1, dq2, G1, G2):
        c, y, r, d_y, cent, k, w, M11, M12, M22 = terms(body, q1, q2, dq1, dq2)
        a, m1, m2, ms1, ms2, J1, J2, mX, b1, b2, g = body
        f1 = G1 - b1 * dq1 + ms1 * (cent + k) - r * w
        f2 = G2 - b2 * dq2 - ms2 * (cent + k) + r * w
        det = M11 * M22 - M12 * M12
        qdd1 = (M22 * f1 - M12 * f2) / det
        qdd2 = (M11 * f2 - M12 * f1) / det
        ydd = r * (qdd1 - qdd2) + d_y
        s = y / (a * c)
        lam1 = (G1 - m1 * qdd1 + ms1 * s * ydd - b1 * dq1 + ms1 * cent) / c
        lam2 = -(G2 - m2 * qdd2 - ms2 * s * ydd - b2 * dq2 - ms2 * cent) / c
        return qdd1, qdd2, lam1, lam2

    return kernel


def bench_dynamics(quick: bool = False) -> dict:
    from biglide import dynamics as dyn
    from biglide.kinematics import inverse_kinematics, workspace_centre
    from biglide.parameters import Parameters

    p = Parameters()
    body = dyn.linkage_body(p)
    q1, q2 = inverse_kinematics(p.a, *workspace_centre(p.a))
    state = (body, q1, q2, 0.01, -0.02)
    factored = _factored_kernel()
    assert factored(*state, 3.0, -2.0) == dyn.joint_accelerations(*state, 3.0, -2.0)
    calls = {
        "joint_accelerations": lambda: dyn.joint_accelerations(*state, 3.0, -2.0),
        "joint_accelerations, shared terms in a helper": lambda: factored(*state, 3.0, -2.0),
        "internal_forces (closed form)": lambda: dyn.internal_forces(*state, 3.0, -2.0),
        "internal_forces_eq17 (P, L, Q, W term by term)": lambda: dyn.internal_forces_eq17(
            *state, 3.0, -2.0
        ),
        "inverse_dynamics": lambda: dyn.inverse_dynamics(*state, 0.5, -0.5),
        "joint_mass_matrix": lambda: dyn.joint_mass_matrix(body, q1, q2),
    }
    blocks, number = (3, 5_000) if quick else (15, 40_000)
    times: dict[str, list[float]] = {k: [] for k in calls}
    for _ in range(blocks):
        for label, f in calls.items():
            times[label].append(timeit.timeit(f, number=number) / number)
    med = {k: statistics.median(v) for k, v in times.items()}
    kernel = med["joint_accelerations"]
    extra = med["joint_accelerations, shared terms in a helper"] - kernel
    figures = {f"{k}, per call": (v * 1e6, "us") for k, v in med.items()}
    figures["helper call, added to the kernel"] = (extra * 1e6, "us")
    figures["helper call, relative to the kernel"] = (extra / kernel, "")
    return {
        "figures": figures,
        "notes": f"{blocks} interleaved blocks of {number} calls, medians (timeit; the lambda "
        f"wrapper's own cost is included in every figure).",
    }
