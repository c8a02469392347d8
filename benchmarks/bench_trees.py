"""Two checkouts side by side, master and FMUs together: this one and the one named by
``$BIGLIDE_BENCH_BASE_TREE`` (``checkout_dir:fmu_dir``, e.g. a ``git worktree`` of an older
commit and the FMUs built from it with that tree on ``PYTHONPATH``).

    git worktree add --detach /tmp/base COMMIT
    PYTHONPATH=/tmp/base .venv/bin/python -c "import fmus; fmus.build_all('/tmp/base_fmus')"
    BIGLIDE_BENCH_BASE_TREE=/tmp/base:/tmp/base_fmus .venv/bin/python benchmarks/run.py trees

Each run is one process (``PYTHONPATH`` = its checkout) timing ``cosim.run`` of
``scenarios/paper.toml`` (PDC and CTC at 1 ms, PDC at 0.1 ms) for a short and a long duration;
the per-step cost is their difference over the steps between, so the set-up cancels. The two
checkouts alternate ``rounds`` times (5; 2 with --quick); medians.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# self-contained (not bench_cosim._scenario): it runs against the other checkout's code too
_RUN = r"""
import json, sys, time
from pathlib import Path
from cosim import scenario as sc
import cosim
root, controller, eps, duration, fmu_dir = sys.argv[1:6]
s = sc.load(root + "/scenarios/paper.toml")
s = sc.apply_option(s, "controller", controller)
s = sc.apply_option(s, "eps", float(eps))
sc.set_times(s, None, float(duration))
for f in s.fmus.values():
    f.path = Path(fmu_dir) / f.path.name
sc.validate(s)
t = time.perf_counter()
r = cosim.run(s)
w = time.perf_counter() - t
assert r.ok, r.message
print(json.dumps(w))
"""

#: (controller, eps [s], short duration [s], long duration [s])
CASES = (("pdc", 1e-3, 0.5, 5.0), ("ctc", 1e-3, 0.5, 5.0), ("pdc", 1e-4, 0.05, 0.5))


def _wall(root: str, fmu_dir: str, controller: str, eps: float, duration: float) -> float:
    env = dict(os.environ, PYTHONPATH=root)
    p = subprocess.run(
        [sys.executable, "-c", _RUN, root, controller, repr(eps), repr(duration), fmu_dir],
        capture_output=True,
        text=True,
        env=env,
        cwd=root,
    )
    if p.returncode != 0:
        raise RuntimeError(f"run in {root} failed: {p.stderr[-1500:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def bench_trees(quick: bool = False) -> dict:
    base = os.environ.get("BIGLIDE_BENCH_BASE_TREE")
    if not base or ":" not in base:
        return {"figures": {}, "notes": "skipped: set BIGLIDE_BENCH_BASE_TREE=checkout_dir:fmu_dir"}
    from benchmarks.bench_cosim import _scenario

    here_fmus = str(_scenario("pdc").fmus["plant"].path.parent)  # builds ours if out of date
    trees = {"this checkout": (str(ROOT), here_fmus), "base": tuple(base.split(":", 1))}
    walls: dict = {}
    for r in range(2 if quick else 5):
        for name in list(trees) if r % 2 == 0 else list(reversed(list(trees))):
            root, fmu_dir = trees[name]
            for ctrl, eps, short, long in CASES:
                for d in (short, long):
                    walls.setdefault((name, ctrl, eps, d), []).append(
                        _wall(root, fmu_dir, ctrl, eps, d)
                    )
    med = {k: statistics.median(v) for k, v in walls.items()}
    figures = {}
    for ctrl, eps, short, long in CASES:
        per = {}
        for name in trees:
            per[name] = (med[(name, ctrl, eps, long)] - med[(name, ctrl, eps, short)]) / (
                (long - short) / eps
            )
            label = f"{ctrl.upper()} eps={eps:g}: {name}"
            figures[f"{label}, per step"] = (per[name] * 1e6, "us")
            figures[f"{label}, stepping-loop RTF"] = (eps / per[name], "")
            figures[f"{label}, cosim.run of {long:g} s, RTF"] = (
                long / med[(name, ctrl, eps, long)],
                "",
            )
        figures[f"{ctrl.upper()} eps={eps:g}: base / this checkout, per step"] = (
            per["base"] / per["this checkout"],
            "",
        )
    return {
        "figures": figures,
        "notes": f"{2 if quick else 5} alternated rounds, one process per run, medians; base = {base}",
    }


def bench_trees_instructions(quick: bool = False) -> dict:
    """The same two checkouts, by callgrind's instruction count per 1 ms step of the paper's
    co-simulation (PDC and CTC; the stepping loop only, ``bench_instructions.count``): not moved
    by the machine's load, where the wall-clock comparison above is."""
    import shutil
    import tempfile

    from benchmarks.bench_cosim import _scenario
    from benchmarks.bench_instructions import _marker, count

    base = os.environ.get("BIGLIDE_BENCH_BASE_TREE")
    if not base or ":" not in base:
        return {"figures": {}, "notes": "skipped: set BIGLIDE_BENCH_BASE_TREE=checkout_dir:fmu_dir"}
    base_root, base_fmus = base.split(":", 1)
    tmp = Path(tempfile.mkdtemp(prefix="bench_trees_instr_"))
    try:
        lib = _marker(tmp)
        if lib is None:
            return {
                "figures": {},
                "notes": "skipped: needs valgrind, valgrind/callgrind.h and a C compiler",
            }
        here_fmus = _scenario("pdc").fmus["plant"].path.parent  # builds ours if out of date
        figures = {}
        for ctrl in ("pdc", "ctc"):
            here = count(here_fmus, ctrl, lib, tmp)
            there = count(Path(base_fmus), ctrl, lib, tmp, root=Path(base_root))
            figures[f"{ctrl.upper()}: this checkout, instructions per 1 ms step"] = (
                here / 1e3,
                "k",
            )
            figures[f"{ctrl.upper()}: base, instructions per 1 ms step"] = (there / 1e3, "k")
            figures[f"{ctrl.upper()}: this checkout / base"] = (here / there, "")
        return {
            "figures": figures,
            "notes": "callgrind, 500 steps of 1 ms, the stepping loop only; base = commit "
            + _commit(base_root),
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _commit(root: str) -> str:
    """The commit checked out in ``root`` (its short hash), or ``"unknown"``."""
    p = subprocess.run(
        ["git", "-C", root, "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    )
    return p.stdout.strip() or "unknown"
