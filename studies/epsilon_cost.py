"""What epsilon_t itself costs: the paper's PDC scenario at several communication steps, with
the lambda loop delayed (``coupling = delay``, epsilon_t = the step) and solved
(``coupling = iterate``, epsilon_t = 0); the difference is the delay's own cost.

    .venv/bin/python studies/epsilon_cost.py [--payload KG ...] [--eps S ...]

With ``--master jacobi`` (the default here) the two modes differ by the loop's delay only:
every connection carries the values of the communication point, and the plant's command is
the controller's output there in both. Under Gauss-Seidel the plant's command in delay mode is
read after the controller's step (its integrator advanced), in iterate mode before it, so the
difference there also holds that. Prints a markdown table (docs/sensitivity.md).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def run(eps: float, payload: float, coupling: str, algorithm: str) -> dict:
    import cosim
    from biglide.metrics import hook
    from cosim import scenario as sc
    from cosim.scenario.coupling import set_coupling
    from cosim.scenario.prepare import build_missing

    s = sc.load(ROOT / "scenarios" / "paper.toml")
    s = sc.apply_option(s, "eps", eps)
    s = sc.apply_option(s, "payload", payload)
    set_coupling(s, coupling)
    sc.set_algorithm(s, algorithm)
    build_missing(s)
    sc.validate(s)
    r = cosim.run(s)
    m = hook(r, None, scenario=s) if len(r.time) > 1 else {}
    return {"status": r.status, **m, **r.metrics()}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--eps", type=float, nargs="*", default=[1e-4, 5e-4, 1e-3, 2e-3])
    p.add_argument("--payload", type=float, nargs="*", default=[0.0, 0.816])
    p.add_argument(
        "--master",
        default="jacobi",
        choices=("jacobi", "gauss-seidel"),
        help="jacobi (default): the modes differ by the loop's delay only",
    )
    a = p.parse_args()
    print(
        "| payload kg | eps s | IAE delay / iterate [m*s] | max tracking error delay / "
        "iterate [mm] | ISV delay / iterate [N^2 s] | evaluations per point (mean/max) |"
    )
    print("|---:|---:|---|---|---|---|")
    for payload in a.payload:
        for eps in a.eps:
            d, i = run(eps, payload, "delay", a.master), run(eps, payload, "iterate", a.master)
            it = i.get("loop_iterations", {})

            def f(m, k, scale=1.0, fmt="{:.4e}"):
                return fmt.format(m[k] * scale) if k in m else m["status"]

            print(
                f"| {payload:g} | {eps:g} | {f(d, 'IAE')} / {f(i, 'IAE')} | "
                f"{f(d, 'max_tracking_error', 1e3, '{:.4f}')} / "
                f"{f(i, 'max_tracking_error', 1e3, '{:.4f}')} | "
                f"{f(d, 'ISV', 1, '{:.4f}')} / {f(i, 'ISV', 1, '{:.4f}')} | "
                f"{it.get('mean', 0):.2f} / {it.get('max', 0)} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    from cosim.fmi.files import exit_process

    exit_process(main())
