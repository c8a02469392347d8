"""The paper's closed loop in one function: compiled with the models, the limit of the
co-simulation (``benchmarks/bench_limit.py``).

The data flow of the co-simulation under Gauss-Seidel (as ``bench_cosim._inprocess``): the
reference at ``t + h``, the plant's state and applied force at ``t``, the controller's
integrator advanced by its step before its command is read, the command held over the step.
It keeps the values the co-simulation records (the plant's position, velocity, forces, the
command, the reference) in one flat list per step, as a result would.
"""

from __future__ import annotations

try:
    import cython
except ImportError:  # run as plain Python (bench_limit.py times that too)
    from biglide import cython_shim as cython


@cython.locals(
    n=cython.Py_ssize_t, k=cython.Py_ssize_t, t0=cython.double, h=cython.double, t=cython.double
)
def run(tr, ctrl, plant, n, t0, h, pdc) -> list:
    """``n`` steps of ``h`` [s] from ``t0``; returns the rows kept (plant.x first)."""
    compute, commit, step, evaluate = ctrl.compute, ctrl.commit, plant.step, tr.evaluate
    rows = []
    for k in range(n):
        t = t0 + k * h
        r = evaluate(t + h)
        if pdc:
            args = (
                plant.q1,
                plant.q2,
                plant.dq1,
                plant.dq2,
                r.q1_ref,
                r.q2_ref,
                r.dq1_ref,
                r.dq2_ref,
                r.ddq1_ref,
                r.ddq2_ref,
                plant.Gamma1_applied,
                plant.Gamma2_applied,
            )
        else:
            args = (
                plant.q1,
                plant.q2,
                plant.dq1,
                plant.dq2,
                r.q1_ref,
                r.q2_ref,
                r.dq1_ref,
                r.dq2_ref,
                r.ddq1_ref,
                r.ddq2_ref,
            )
        commit(h, compute(*args))
        out = compute(*args)
        step(h, out.Gamma1, out.Gamma2)
        rows.append(
            (
                plant.x,
                plant.y,
                plant.dx,
                plant.dy,
                plant.q1,
                plant.q2,
                plant.dq1,
                plant.dq2,
                plant.Gamma1_applied,
                plant.Gamma2_applied,
                plant.lambda1,
                plant.lambda2,
                out.Gamma1,
                out.Gamma2,
                r.x_ref,
                r.y_ref,
                r.dx_ref,
                r.dy_ref,
                r.q1_ref,
                r.q2_ref,
            )
        )
    return rows
