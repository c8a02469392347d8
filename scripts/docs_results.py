"""The numbers and figures the docs quote from runs and studies, from files that runs write.

    .venv/bin/python scripts/docs_results.py regenerate [--work DIR] [--runs NAME ... | --inprocess]
    .venv/bin/python scripts/docs_results.py render
    .venv/bin/python scripts/docs_results.py check

``regenerate`` reruns what the pages quote: the studies ``studies/eps.toml``,
``convergence.toml`` and ``sample_period.toml`` (``cosim sweep``, niced) and the paper's runs
(``cosim table1`` and a few ``cosim run``), all into the scratch folder DIR (default: a new
temporary folder; a DIR that exists and is not empty is refused); then it stores the small
summaries the pages quote in ``docs/results/`` (CSV and JSON, a few kB each), copies the
studies' figures into ``docs/figures/sensitivity/`` and renders. It writes nothing else.
``--runs NAME ...`` reruns only those runs of :data:`RUNS` and replaces only their entries of
``docs/results/paper_runs.json``; ``--inprocess`` recomputes only docs/controllers.md's
in-process closed loops and linearised margins (``docs/results/controllers.json``,
``margins.json``, no FMU, seconds); ``--importers``
reruns only the comparisons of docs/using-the-fmus.md with libcosim, fmpy, Ecos and
OMSimulator (each one that is installed here; ``docs/results/importers_compare.json``, a
minute), the exports and runs in DIR.
``regenerate --robustness`` does the same for docs/robustness.md: it reruns the studies
``studies/robustness_{grid,kt,mc,preview}.toml`` into DIR, stores ``robustness.json`` and
``robustness_cells.csv`` in ``docs/results/``, draws ``docs/figures/robustness_*.png`` with
``studies/robustness_report.py`` and renders.

``render`` rewrites every generated region of the pages in :data:`PAGES` from the stored files
alone (no run): a region is the text between ``<!-- generated: NAME (COMMAND) -->`` and
``<!-- end generated: NAME -->``, written by the renderer NAME of :data:`RENDERERS`.
A region ``bench-NAME`` shows the newest record of ``benchmarks/run.py NAME`` in
``benchmarks/results/`` (written by ``benchmarks/run.py NAME --record``, not by ``regenerate``).
``check`` exits 1, naming the regions, when a page differs from a rendering (the test
``tests/test_docs_results.py`` does the same).
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
FIGURES = ROOT / "docs" / "figures" / "sensitivity"
PAGES = (
    "docs/sensitivity.md",
    "docs/reproduction.md",
    "docs/master.md",
    "docs/using-the-fmus.md",
    "docs/sweep.md",
    "README.md",
    "docs/controllers.md",
    "docs/robustness.md",
)
COMMAND = "python scripts/docs_results.py render"

#: the studies rerun, each with the figures copied: {study: {figure in plots/: name in docs}}
STUDIES = {
    "eps": {"metrics_vs_options_eps.png": "eps_metrics.png"},
    "convergence": {"convergence.png": "convergence.png"},
    "sample_period": {"metrics_vs_fmus_controller_step.png": "sample_period_metrics.png"},
    "coupling": {},
}
#: the columns of a study's rows kept in docs/results/<study>.csv
KEPT = {
    "eps": ("options.eps", "controller.m", "IAE", "IAE_tracking", "ISV", "max_radial_error",
            "lambda1_err_rms", "dGamma1_rms", "sim_wall_time_s"),
    "convergence": ("simulation.macro_step", "simulation.algorithm", "IAE", "ISV"),
    "sample_period": ("fmus.controller.step", "IAE", "ISV", "max_tracking_error",
                      "track_err_end"),
    "coupling": ("options.eps", "coupling.algebraic_loops", "controller.m", "IAE",
                 "IAE_tracking", "ISV"),
}  # fmt: skip
#: the paper's runs quoted one by one: name -> the arguments of ``cosim run``
RUNS = {
    "paper": [],
    "preview_off": ["--preview", "off"],
    "eps_1ms": ["--eps", "1e-3"],
    "eps_1ms_preview_off": ["--eps", "1e-3", "--preview", "off"],
    "payload_20": ["--payload", "20"],
    "pdc_paper_mode": ["--set", "controller.mode=1"],
    "pdc_paper_mode_0.816": ["--set", "controller.mode=1", "--payload", "0.816"],
    "pdc_paper_mode_1.632": ["--set", "controller.mode=1", "--payload", "1.632"],
}
#: the runs that end with exit status 1 (diverged), by design
DIVERGING = ("payload_20",)
#: how many times the paper's run is made: its wall time quoted is the best of them (the
#: other runs of a shared machine only ever slow a run down)
REPEAT = 3
#: the metrics kept of each run (metrics.json), SI units
RUN_METRICS = ("IAE", "IAE_tracking", "ISV", "max_radial_error", "max_tracking_error")
#: the columns kept of table1.json's rows
TABLE1_KEYS = ("controller", "delta_m", "status", "verdict", "IAE", "ISV", "IAE_tracking",
               "max_radial_error")  # fmt: skip
#: the cases of studies/eps.toml, by the label the pages give them, in the tables' order
EPS_CASES = ("PDC 0", "PDC 0.816", "PDC 0.816 aware", "PDC 1.632", "PDC 1.632 aware",
             "CTC 0", "CTC 0.816", "CTC 1.632")  # fmt: skip


class RegenerationError(RuntimeError):
    """A step of the regeneration failed; the message says which and what it printed."""


# ---------------------------------------------------------------- running and storing


def _cosim(args: list[str], log: Path, code: int = 0) -> None:
    """``nice -n 10 python -m cosim ARGS``, its output appended to ``log``; an exit status
    other than ``code`` is a :class:`RegenerationError`."""
    cmd = ["nice", "-n", "10", sys.executable, "-m", "cosim", *args]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    with log.open("a", encoding="utf-8") as f:
        f.write("$ cosim " + " ".join(args) + "\n")
        f.flush()
        p = subprocess.run(cmd, cwd=ROOT, stdout=f, stderr=subprocess.STDOUT, env=env)
    if p.returncode != code:
        raise RegenerationError(f"cosim {' '.join(args)}: exit {p.returncode} (see {log})")


def run_all(work: Path) -> dict[str, float]:
    """Rerun the studies and the paper's runs into ``work``; ``{step: wall time [s]}``."""
    log = work / "regenerate.log"
    times = {}
    for study in STUDIES:
        t0 = time.perf_counter()
        _cosim(["sweep", f"studies/{study}.toml", "--output-dir", str(work / study), "-q"], log)
        times[study] = time.perf_counter() - t0
    t0 = time.perf_counter()
    script = work / "margin.py"
    script.write_text(appendix_script(), encoding="utf-8")
    with log.open("a", encoding="utf-8") as f:
        f.write("$ python margin.py linear.json\n")
        f.flush()
        cmd = ["nice", "-n", "10", sys.executable, str(script), str(work / "linear.json")]
        p = subprocess.run(cmd, cwd=work, stdout=f, stderr=subprocess.STDOUT)
    if p.returncode != 0:
        raise RegenerationError(f"the appendix script of docs/sensitivity.md: exit {p.returncode}")
    times["linear analysis"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    _cosim(["table1", "--no-plots", "--output-dir", str(work / "table1"), "-q"], log)
    times["table1"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    bench = ["nice", "-n", "10", sys.executable, "benchmarks/run.py", "importers"]
    with log.open("a", encoding="utf-8") as f:
        f.write("$ python benchmarks/run.py importers --json importers.json\n")
        f.flush()
        cmd = [*bench, "--json", str(work / "importers.json")]
        p = subprocess.run(cmd, cwd=ROOT, stdout=f, stderr=subprocess.STDOUT)
    if p.returncode != 0:
        raise RegenerationError(f"benchmarks/run.py importers: exit {p.returncode} (see {log})")
    times["importers"] = time.perf_counter() - t0
    for name, args in RUNS.items():
        t0 = time.perf_counter()
        for i in range(REPEAT if name == "paper" else 1):
            out = work / "runs" / (name if i == 0 else f"{name}-{i + 1}")
            code = 1 if name in DIVERGING else 0
            _cosim(["run", *args, "--no-plots", "--output-dir", str(out)], log, code)
        times[name] = time.perf_counter() - t0
    return times


def regenerate_runs(names: list[str], work: Path, results: Path = RESULTS) -> Path:
    """Rerun only the runs ``names`` of :data:`RUNS` into ``work`` and replace their entries
    in ``results/paper_runs.json`` (the others are kept as stored); the file written."""
    log = work / "regenerate.log"
    for name in names:
        out = work / "runs" / name
        _cosim(["run", *RUNS[name], "--no-plots", "--output-dir", str(out)], log,
               1 if name in DIVERGING else 0)  # fmt: skip
    path = results / "paper_runs.json"
    runs = json.loads(path.read_text(encoding="utf-8"))
    for name in names:
        runs[name] = run_summary(work / "runs" / name, RUNS[name])
    path.write_text(json.dumps(runs, indent=1) + "\n", encoding="utf-8")
    return path


#: the tuning frequencies [rad/s] of docs/controllers.md's in-process sweep, and the payloads [kg]
INPROCESS_OMEGAS = (30.0, 40.0, 50.0, 60.0, 70.0, 90.0)
INPROCESS_PAYLOADS = (0.0, 0.816, 1.632)
#: its controllers, by the label the page gives them (the PDC's `min_gain` design, tracking
#: and paper modes, then the tracking mode with the two other objectives' designs)
INPROCESS_CONTROLLERS = ("CTC", "PDC tracking", "PDC paper", "PDC feasibility", "PDC matched")
#: the omegas [rad/s] of the objectives' table
OBJECTIVE_OMEGAS = (30.0, 50.0, 70.0)


def inprocess_row(omega: float, delta_m: float, controller: str) -> dict:
    """One closed loop of docs/controllers.md, in-process (``biglide.control.closed_loop``: the
    default plant, 1 ms, the embedded PDC designs); a run that leaves the rails has status
    ``fails`` and the time the failing step started from."""
    sys.path.insert(0, str(ROOT))
    from biglide.control import CtcController, PdcController, closed_loop
    from biglide.parameters import Parameters
    from biglide.pdc_design import embedded_gains
    from biglide.plant import WorkspaceError

    if controller == "CTC":
        ctrl = CtcController(omega)
    else:
        mode = "paper" if controller == "PDC paper" else "tracking"
        objective = controller.split()[1] if controller.split()[1] in (
            "feasibility", "matched") else "min_gain"  # fmt: skip
        ctrl = PdcController(embedded_gains(omega, objective=objective), mode=mode)
    row = {"omega": omega, "delta_m": delta_m, "controller": controller}
    try:
        r = closed_loop(ctrl, Parameters().with_(delta_m=delta_m))
    except WorkspaceError as e:
        return row | {"status": "fails", "stop_time": e.time}
    gamma = max(max(map(abs, r.Gamma1)), max(map(abs, r.Gamma2)))
    return row | {
        "status": "ok",
        "max_radial_error": r.max_radial_error,
        "IAE": r.IAE,
        "ISV": r.ISV,
        "premise_violations": r.premise_violations if controller != "CTC" else None,
        "max_abs_Gamma": gamma,
        "Gamma_max": ctrl.Gamma_max,
    }


def store_inprocess(results: Path = RESULTS) -> Path:
    """Compute every closed loop of docs/controllers.md's sweep (seconds) into
    ``results/controllers.json``."""
    rows = [inprocess_row(w, p, c) for w in INPROCESS_OMEGAS for p in INPROCESS_PAYLOADS
            for c in INPROCESS_CONTROLLERS]  # fmt: skip
    path = results / "controllers.json"
    path.write_text(json.dumps({"rows": rows}, indent=1) + "\n", encoding="utf-8")
    return path


#: docs/controllers.md's linearised margins: the tuning frequencies [rad/s], the payloads [kg],
#: the controllers (by the label the page gives them: the CTC, the PDC's three designs)
MARGIN_OMEGAS = (20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0)
MARGIN_PAYLOADS = (0.0, 0.816, 1.632)
MARGIN_CONTROLLERS = (("ctc", "min_gain"), ("pdc", "min_gain"), ("pdc", "feasibility"),
                      ("pdc", "matched"))  # fmt: skip


#: the transmission stiffnesses [N/m] of docs/controllers.md's "rigid transmission for a study"
STIFF_K_TS = (1e4, 1e5, 1e6, 1e7, 1e8)


def stiff_row(k_t: float) -> dict:
    """At the stiffness ``k_t`` [N/m]: the CTC's margin at 50 rad/s [1/s] with ``b_t`` left at
    its default (0 and 1.632 kg), and with ``b_t`` scaled (``stiff_transmission``) the worst
    relative distance of every margin of :data:`MARGIN_CONTROLLERS` x :data:`MARGIN_OMEGAS` x
    :data:`MARGIN_PAYLOADS` to its rigid limit (and where), the plant's RK4 sub-step [s]."""
    sys.path.insert(0, str(ROOT))
    from biglide.parameters import Parameters
    from biglide.plant import AugmentedPlant
    from biglide.stability import closed_loop_margin, stiff_transmission
    from biglide.trajectory import DEFAULT_CENTRE

    fixed = [closed_loop_margin("ctc", 50.0, params=Parameters().with_(delta_m=dm, k_t=k_t))[
        "alpha"] for dm in (0.0, 1.632)]  # fmt: skip
    worst, at = 0.0, None
    for omega in MARGIN_OMEGAS:
        for dm in MARGIN_PAYLOADS:
            params = Parameters().with_(delta_m=dm)
            for c, d in MARGIN_CONTROLLERS:
                rigid = closed_loop_margin(c, omega, d, params, rigid=True)["alpha"]
                stiff = closed_loop_margin(c, omega, d, stiff_transmission(params, k_t))["alpha"]
                if abs(stiff - rigid) / abs(rigid) > worst:
                    worst, at = abs(stiff - rigid) / abs(rigid), [f"{c} {d}", omega, dm]
    stiff_params = stiff_transmission(Parameters(), k_t)
    return {"k_t": k_t, "ctc_50_fixed_b_t": fixed, "worst_distance_to_rigid": worst, "at": at,
            "b_t": stiff_params.b_t, "h_max": AugmentedPlant(stiff_params, *DEFAULT_CENTRE).h_max}  # fmt: skip


def store_margins(results: Path = RESULTS) -> Path:
    """The closed loops' linearised margins alpha [1/s] (``biglide.stability``, controllers on
    the nominal model; the CTC payload-aware at 50 rad/s, 0.816 kg too), elastic and rigid
    transmission, into ``results/margins.json`` (seconds, no FMU)."""
    sys.path.insert(0, str(ROOT))
    from biglide.parameters import Parameters
    from biglide.stability import closed_loop_margin

    rows = []
    for omega in MARGIN_OMEGAS:
        for rigid in (False, True):
            for dm in MARGIN_PAYLOADS:
                params = Parameters().with_(delta_m=dm)
                alphas = [closed_loop_margin(c, omega, d, params, rigid=rigid)["alpha"]
                          for c, d in MARGIN_CONTROLLERS]  # fmt: skip
                rows.append({"omega": omega, "rigid": rigid, "delta_m": dm, "alpha": alphas})
    params = Parameters().with_(delta_m=0.816)
    aware = params.nominal().with_(m=params.m + params.delta_m)
    ctc_aware = closed_loop_margin("ctc", 50.0, params=params, model=aware)["alpha"]
    data = {"unit": "1/s", "controllers": [f"{c} {d}" for c, d in MARGIN_CONTROLLERS],
            "rows": rows, "ctc_payload_aware_50_0.816": ctc_aware,
            "stiff": [stiff_row(k_t) for k_t in STIFF_K_TS]}  # fmt: skip
    path = results / "margins.json"
    path.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    return path


# ---------------------------------------------------------------- the other importers


#: the signals compared with the other importers, by group: (names, unit)
IMPORTER_SIGNALS = {
    "positions": (("plant.x", "plant.y", "plant.q1", "plant.q2"), "m"),
    "velocities": (("plant.dq1", "plant.dq2"), "m/s"),
    "commands": (("controller.Gamma1", "controller.Gamma2"), "N"),
}
#: the comparisons of docs/using-the-fmus.md, as the tests make them: name -> (importer,
#: options of ``cosim export-ssp`` and of our ``cosim run`` on scenarios/paper.toml, the
#: options of our run only (OMSimulator solves the loop: ours with ``--coupling iterate``))
IMPORTER_CASES = {
    "libcosim": ("libcosim", ["--master", "jacobi"], []),
    "fmpy": ("fmpy", ["--master", "jacobi"], []),
    "ecos": ("ecos", ["--master", "jacobi"], []),
    "ecos_1ms_sets": ("ecos", ["--master", "jacobi", "--eps", "1e-3", "--payload", "1.632",
                               "--set", "controller.omega=40", "--set", "trajectory.period=0.55"],
                      []),
    "omsimulator_1ms": ("omsimulator", ["--master", "jacobi", "--eps", "1e-3"],
                        ["--coupling", "iterate"]),
    "omsimulator_1ms_sets": ("omsimulator", ["--master", "jacobi", "--eps", "1e-3", "--payload",
                                             "1.632", "--set", "controller.omega=40", "--set",
                                             "trajectory.period=0.55"], ["--coupling", "iterate"]),
}  # fmt: skip


def _results_csv(path: Path) -> tuple[list[str], Any]:
    """(column names, values array) of a ``results.csv``."""
    import numpy as np

    with path.open(encoding="utf-8", newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


def importer_unavailable(importer: str) -> str | None:
    """Why ``importer`` cannot run here (None when it can)."""
    sys.path.insert(0, str(ROOT))
    from cosim.ssp import importers

    if importer == "ecos":
        return importers.ecos_unavailable()
    if importer == "omsimulator":
        if importers.omsimulator_executable() is None:
            return "OMSimulator not found (COSIM_OMSIMULATOR unset and none on the PATH)"
        return None
    module = {"libcosim": "libcosimpy", "fmpy": "fmpy.ssp.simulation"}[importer]
    try:
        __import__(module)
    except ImportError as e:
        return f"{module} is not installed ({e})"
    return None


def importer_differences(time, ours: dict, theirs) -> dict:
    """The largest difference per signal group of :data:`IMPORTER_SIGNALS` between our run
    (``time`` [s], ``ours``: name -> values) and an importer's result, at the communication
    points both have (fmpy has no initial values: NaN, left out); a mismatch of the time points
    is a :class:`RegenerationError`."""
    import numpy as np

    k = np.searchsorted(time, theirs.time - 1e-9)
    if (
        np.any(k >= len(time))
        or np.max(np.abs(time[np.minimum(k, len(time) - 1)] - theirs.time)) > 1e-9
    ):
        raise RegenerationError(f"{theirs.importer}: time points unlike ours")
    out = {"points": int(len(k))}
    for group, (names, unit) in IMPORTER_SIGNALS.items():
        d = np.vstack([np.abs(theirs[n] - ours[n][k]) for n in names])
        out[group] = [float(np.nanmax(d)), unit]
    return out


def compare_importer(case: str, work: Path) -> dict:
    """One comparison of :data:`IMPORTER_CASES`, as the tests make it: the paper's scenario
    exported into ``work/CASE``, run there by ``cosim run`` and by the importer (in a fresh
    process); its entry of ``docs/results/importers_compare.json`` (``status`` "not run" and
    the reason when the importer is not installed here)."""
    sys.path.insert(0, str(ROOT))
    from cosim.ssp import importers

    importer, common, ours_only = IMPORTER_CASES[case]
    entry = {"importer": importer, "export": ["cosim export-ssp", *common],
             "ours": ["cosim run", *common, *ours_only]}  # fmt: skip
    why = importer_unavailable(importer)
    if why:
        return entry | {"status": "not run", "reason": why}
    log, d = work / "regenerate.log", work / case
    names = [n for group, _ in IMPORTER_SIGNALS.values() for n in group]
    _cosim(["export-ssp", "scenarios/paper.toml", *common, "-O", str(d / "paper.ssp"), "-q"], log)
    _cosim(["run", "scenarios/paper.toml", *common, *ours_only, "--no-plots", "-q",
            "--output-dir", str(d / "ours")], log)  # fmt: skip
    header, data = _results_csv(d / "ours" / "results.csv")
    ours = {n: data[:, j] for j, n in enumerate(header)}
    try:
        if importer == "omsimulator":
            theirs = importers.run_omsimulator(d / "paper.ssp", names)
        else:
            theirs = importers.run_isolated(importer, d / "paper.ssp", names)
    except (importers.ImporterError, KeyError) as e:
        raise RegenerationError(f"{case}: {importer} failed: {e}") from None
    return entry | {"status": "compared"} | importer_differences(data[:, 0], ours, theirs)


def compare_algorithms(work: Path) -> dict:
    """The paper's scenario in Jacobi against its own Gauss-Seidel (two ``cosim run`` into
    ``work/algorithms``): the largest distance of the end effector's positions, when, and the
    two IAE."""
    import numpy as np

    runs = {}
    for name, args in (("gauss-seidel", []), ("jacobi", ["--master", "jacobi"])):
        out = work / "algorithms" / name
        _cosim(
            ["run", *args, "--no-plots", "-q", "--output-dir", str(out)], work / "regenerate.log"
        )
        header, data = _results_csv(out / "results.csv")
        metrics = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
        runs[name] = (header, data, metrics)
    (hg, g, mg), (hj, j, mj) = runs["gauss-seidel"], runs["jacobi"]
    dist = np.hypot(g[:, hg.index("plant.x")] - j[:, hj.index("plant.x")],
                    g[:, hg.index("plant.y")] - j[:, hj.index("plant.y")])  # fmt: skip
    return {
        "max_position_difference": [float(dist.max()), "m"],
        "at_time": [float(g[int(dist.argmax()), 0]), "s"],
        "IAE_jacobi": [mj["IAE"], "m s"],
        "IAE_gauss_seidel": [mg["IAE"], "m s"],
    }


def store_importers(work: Path, results: Path = RESULTS) -> Path:
    """Run every comparison of :data:`IMPORTER_CASES` and :func:`compare_algorithms` into
    ``work`` and store them in ``results/importers_compare.json``."""
    data = {"cases": {case: compare_importer(case, work) for case in IMPORTER_CASES},
            "jacobi_vs_gauss_seidel": compare_algorithms(work)}  # fmt: skip
    path = results / "importers_compare.json"
    path.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    return path


def appendix_script(root: Path = ROOT) -> str:
    """The linear analysis: the Python block of docs/sensitivity.md's appendix, as printed."""
    text = (root / "docs" / "sensitivity.md").read_text(encoding="utf-8")
    m = re.search(r"## Appendix: the linear analysis.*?```python\n(.*?)```", text, re.DOTALL)
    if m is None:
        raise RegenerationError("docs/sensitivity.md has no Python block in its appendix")
    return m[1]


def _number(text: str):
    try:
        return float(text)
    except ValueError:
        return text


def study_rows(study_dir: Path, study: str) -> list[dict]:
    """The kept columns of a study's ``sweep.csv``, with its ``case`` label and status."""
    with (study_dir / "sweep.csv").open(encoding="utf-8", newline="") as f:
        rows = list(csv.DictReader(f))
    keep = ("options.controller", "options.payload", *KEPT[study], "status", "stop_time")
    return [{k: r[k] for k in keep if k in r} for r in rows]


def run_summary(run_dir: Path, args: list[str]) -> dict:
    """What a page quotes of one ``cosim run``: its arguments, status, metrics, wall time and
    the sha256 of its results.csv."""
    m = json.loads((run_dir / "metrics.json").read_text(encoding="utf-8"))
    digest = hashlib.sha256((run_dir / "results.csv").read_bytes()).hexdigest()
    out = {
        "args": args,
        "status": m["status"],
        "stop_time": m["stop_time"],
        "message": m["message"],
    }
    out.update({k: m[k] for k in RUN_METRICS})
    out.update({"wall_time_s": m["wall_time_s"], "results_sha256": digest})
    return out


def store(work: Path, results: Path = RESULTS) -> list[Path]:
    """Write the stored summaries from the runs in ``work`` into ``results``."""
    results.mkdir(parents=True, exist_ok=True)
    written = []
    for study in ("eps", "sample_period", "coupling"):
        rows = study_rows(work / study, study)
        path = results / f"{study}.csv"
        with path.open("w", encoding="utf-8", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
            w.writeheader()
            w.writerows(rows)
        written.append(path)
    conv = json.loads((work / "convergence" / "convergence.json").read_text(encoding="utf-8"))
    path = results / "convergence.json"
    path.write_text(json.dumps(conv, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    written.append(path)
    path = results / "linear.json"
    shutil.copyfile(work / "linear.json", path)
    written.append(path)
    t1 = json.loads((work / "table1" / "table1.json").read_text(encoding="utf-8"))
    rows = [{k: r.get(k) for k in TABLE1_KEYS} for r in t1["rows"]]
    path = results / "table1.json"
    path.write_text(json.dumps({"rows": rows}, indent=1) + "\n", encoding="utf-8")
    written.append(path)
    bench = json.loads((work / "importers.json").read_text(encoding="utf-8"))
    path = results / "importers.json"
    path.write_text(json.dumps(bench, indent=1) + "\n", encoding="utf-8")
    written.append(path)
    runs = {n: run_summary(work / "runs" / n, a) for n, a in RUNS.items()}
    repeats = [work / "runs" / f"paper-{i + 1}" for i in range(1, REPEAT)]
    walls = [runs["paper"]["wall_time_s"]]
    walls += [run_summary(d, [])["wall_time_s"] for d in repeats if d.is_dir()]
    runs["paper"]["wall_time_s"] = min(walls)
    runs["paper"]["repeats"] = len(walls)
    path = results / "paper_runs.json"
    path.write_text(json.dumps(runs, indent=1) + "\n", encoding="utf-8")
    written.append(path)
    return written


def copy_figures(work: Path, figures: Path = FIGURES) -> list[Path]:
    """Copy the studies' figures into ``figures``."""
    figures.mkdir(parents=True, exist_ok=True)
    out = []
    for study, names in STUDIES.items():
        for src, dst in names.items():
            shutil.copyfile(work / study / "plots" / src, figures / dst)
            out.append(figures / dst)
    return out


def draw_margin(results: Path = RESULTS, figures: Path = FIGURES) -> Path:
    """``margin.png``: the linear margin against T_s (linear.json) beside the co-simulation's
    IAE ratio and first divergences (sample_period.csv)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lin = load_json("linear.json", results)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.4))
    styles = {"pdc dm=0.0": ("pdc, 0 kg", "o-"), "pdc dm=0.0 Gamma_prev frozen": (
        "pdc, 0 kg, Gamma_prev frozen (no epsilon_t loop)", "x:"), "ctc dm=0.0": ("ctc, 0 kg", "s-")}  # fmt: skip
    for case, (label, style) in styles.items():
        pts = [(t, v[0]) for t, v in zip(lin["Ts"], lin["rho"][case], strict=True) if v[0] > 0]
        a1.plot([t for t, _ in pts], [-math.log(r) / t for t, r in pts], style, ms=4, label=label)
    a1.axhline(0, color="k", lw=0.8)
    a1.set(xscale="log", xlabel="controller sample period T_s [s]",
           ylabel="decay rate sigma = -ln(rho)/T_s [1/s]",
           title="linearised sampled loop at rest (no Coulomb friction)")  # fmt: skip
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, ((ctrl, p), rs) in enumerate(sorted(_sample_period_cases(results).items())):
        c = colours[i % len(colours)]
        base = rs[0]["IAE"]
        ok = [r for r in rs if _ok(r)]
        a2.plot([r["fmus.controller.step"] for r in ok], [r["IAE"] / base for r in ok],
                "o-" if ctrl == "pdc" else "s--", ms=3, color=c, label=f"{ctrl}, {p:g} kg")  # fmt: skip
        bad = [r for r in rs if not _ok(r)]
        if bad:
            a2.plot([bad[0]["fmus.controller.step"]], [60], "x", color=c, ms=8, mew=2)
    a2.set(xscale="log", yscale="log", xlabel="controller sample period T_s [s]",
           ylabel="IAE(T_s) / IAE(0.1 ms) [1]",
           title="co-simulation (studies/sample_period.toml); x: first divergence")  # fmt: skip
    for ax in (a1, a2):
        ax.title.set_fontsize(9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, ncol=2 if ax is a2 else 1)
    fig.tight_layout()
    figures.mkdir(parents=True, exist_ok=True)
    path = figures / "margin.png"
    # the axes' labels in the PNG's text chunk (what a test reads); no version string, so that a
    # regeneration with another matplotlib gives the same chunks
    from cosim.sweep.analysis import axes_metadata

    fig.savefig(path, dpi=100, metadata={"Software": None, **axes_metadata(fig)})
    plt.close(fig)
    return path


# ---------------------------------------------------------------- reading the stored files


def load_csv(name: str, results: Path = RESULTS) -> list[dict]:
    """A stored CSV, numbers as floats."""
    with (results / name).open(encoding="utf-8", newline="") as f:
        return [{k: _number(v) for k, v in r.items()} for r in csv.DictReader(f)]


def load_json(name: str, results: Path = RESULTS):
    """A stored JSON file."""
    return json.loads((results / name).read_text(encoding="utf-8"))


def eps_label(row: dict) -> str:
    """The case label of a row of studies/eps.toml (``PDC 0.816 aware``, ``CTC 0``)."""
    c = str(row["options.controller"]).upper()
    p = f"{float(row['options.payload']):g}"
    aware = " aware" if row.get("controller.m") not in (None, "") else ""
    return f"{c} {p}{aware}"


def _um(v: float) -> str:
    """A value in m*s (or m) in um*s (um), to four significant digits at most."""
    return f"{v * 1e6:.1f}"


def _sig3(v: float) -> str:
    """Three significant digits, without an exponent (16.6, 109, 2470)."""
    return f"{v:.3g}" if abs(v) < 1000 else f"{float(f'{v:.3g}'):.0f}"


def _eps(v: float) -> str:
    """A step in s as a reader writes it: 10 us, 100 us, 1 ms."""
    us = v * 1e6
    return f"{us:g} us" if us < 1000 else f"{us / 1000:g} ms"


def _ok(row: dict) -> bool:
    return row.get("status") == "ok"


# ---------------------------------------------------------------- renderers


def render_eps_iae(results: Path = RESULTS) -> str:
    """The IAE of studies/eps.toml at the steps the page shows, one column per case."""
    rows = load_csv("eps.csv", results)
    shown = (1e-5, 1e-4, 1e-3, 2e-3, 4e-3, 5e-3, 1e-2)
    by = {(eps_label(r), r["options.eps"]): r for r in rows}
    head = "| epsilon_t | " + " | ".join(EPS_CASES) + " |"
    lines = [head, "|---|" + "---:|" * len(EPS_CASES)]
    for e in shown:
        cells = []
        for c in EPS_CASES:
            r = by[(c, e)]
            cells.append(_um(r["IAE"]) + ("" if _ok(r) else " x"))
        lines.append(f"| {_eps(e)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def render_eps_isv(results: Path = RESULTS) -> str:
    """One sentence: the ISV of the nominal PDC and the CTC at 10 us, 1 ms and 10 ms."""
    rows = load_csv("eps.csv", results)
    by = {(eps_label(r), r["options.eps"]): r for r in rows}

    def isv(ctrl: str, e: float) -> str:
        cells = []
        for p in ("0", "0.816", "1.632"):
            r = by[(f"{ctrl} {p}", e)]
            cells.append(f"{r['ISV']:.3g}" + ("" if _ok(r) else " x"))
        return " / ".join(cells)

    return (
        f"ISV [N^2 s] (0 / 0.816 / 1.632 kg): PDC {isv('PDC', 1e-5)} at 10 us, "
        f"{isv('PDC', 1e-3)} at 1 ms, {isv('PDC', 1e-2)} at 10 ms; CTC {isv('CTC', 1e-5)}, "
        f"{isv('CTC', 1e-3)}, {isv('CTC', 1e-2)}."
    )


def render_eps_diverged(results: Path = RESULTS) -> str:
    """One sentence: which runs of studies/eps.toml diverged, and when."""
    rows = load_csv("eps.csv", results)
    bad = [r for r in rows if not _ok(r)]
    if not bad:
        return "Every run of the study completes (status ok)."
    parts = [
        f"{eps_label(r)} kg at {_eps(r['options.eps'])} (t = {r['stop_time']:.3g} s)"
        for r in sorted(bad, key=lambda r: (EPS_CASES.index(eps_label(r)), r["options.eps"]))
    ]
    return (
        f"{len(bad)} of the {len(rows)} runs diverge (the robot leaves the workspace): "
        + ", ".join(parts)
        + "; every other run completes."
    )


def _group(label: str) -> str:
    """A convergence group's column label: ``GS PDC 0.816`` from its key."""
    k = dict(part.split("=", 1) for part in label.split(", "))
    alg = "GS" if k["algorithm"] == "gauss-seidel" else "J"
    return f"{alg} {k['controller'].upper()} {float(k['payload']):g}"


#: the cases of the feedthrough table, by the label the pages give them: (key in
#: linear.json's feedthrough, the model's end-effector mass [kg], label)
FEEDTHROUGH = (
    ("nominal", 0.034, "nominal (the paper's, and the FMU's default)"),
    ("aware_0.816", 0.850, "payload-aware, 0.816 kg"),
    ("aware_1.632", 1.666, "payload-aware, 1.632 kg"),
)


def _norm(v: float) -> str:
    return f"{v:.2f}" if v >= 0.1 else f"{v:.3f}"


def render_feedthrough(results: Path = RESULTS) -> str:
    """The spectral norm of d(a lambda_hat)/d Gamma around the circle, per controller model."""
    ft = load_json("linear.json", results)["feedthrough"]
    lines = [
        "| controller's model | end-effector mass | ||a P^-1 W|| [N/N] |",
        "|---|---:|---:|",
    ]
    for key, mass, label in FEEDTHROUGH:
        lo, hi = ft[key]
        lines.append(f"| {label} | {mass:.3f} kg | {_norm(lo)} - {_norm(hi)} |")
    return "\n".join(lines)


def render_eps_feedthrough(results: Path = RESULTS) -> str:
    """The delay's bound on lambda_hat's error against the error measured in studies/eps.toml."""
    ft = load_json("linear.json", results)["feedthrough"]
    rows = load_csv("eps.csv", results)
    by = {(eps_label(r), r["options.eps"]): r for r in rows}
    shown = (("PDC 0", 1e-3), ("PDC 0", 1e-2), ("PDC 0.816", 1e-3), ("PDC 0.816 aware", 1e-3),
             ("PDC 1.632", 1e-3), ("PDC 1.632 aware", 1e-3), ("PDC 1.632 aware", 5e-3))  # fmt: skip
    lines = [
        "| case | epsilon_t | dGamma rms per step | bound on the delay's lambda_hat error | "
        "measured lambda_hat error (rms) | IAE / IAE(10 us) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for case, e in shown:
        r, r0 = by[(case, e)], by[(case, 1e-5)]
        norm = ft["nominal" if not case.endswith("aware") else f"aware_{case.split()[1]}"][1]
        name = case.replace(" aware", " kg aware") if case.endswith("aware") else f"{case} kg"
        lines.append(
            f"| {name} | {_eps(e)} | {r['dGamma1_rms']:.2g} N | "
            f"{norm * r['dGamma1_rms']:.2g} N | {r['lambda1_err_rms']:.3g} N | "
            f"{r['IAE'] / r0['IAE']:.3g} |"
        )
    return "\n".join(lines)


def _rho(case: str, results: Path) -> dict[float, float]:
    lin = load_json("linear.json", results)
    return {ts: v[0] for ts, v in zip(lin["Ts"], lin["rho"][case], strict=True)}


def render_margin(results: Path = RESULTS) -> str:
    """The spectral radius and decay rate of the sampled loop at rest, PDC and CTC at 0 kg."""
    shown = (1e-4, 1e-3, 2e-3, 5e-3, 1e-2, 1.5e-2, 2e-2)
    lines = ["| T_s | " + " | ".join(_eps(t) for t in shown) + " |", "|---|" + "---:|" * 7]
    for ctrl in ("pdc", "ctc"):
        rho = _rho(f"{ctrl} dm=0.0", results)
        r = [rho[t] for t in shown]
        cells = [f"{v:.4f}" if v < 1.2 else f"{v:.4g}" for v in r]
        lines.append(f"| {ctrl.upper()}, 0 kg: rho | " + " | ".join(cells) + " |")
        sig = [f"{-math.log(v) / t:.1f}" for v, t in zip(r, shown, strict=True)]
        lines.append(f"| {ctrl.upper()}, 0 kg: sigma [1/s] | " + " | ".join(sig) + " |")
    return "\n".join(lines)


def _crossing(case: str, results: Path) -> float | None:
    """The first T_s [s] at which the spectral radius reaches 1, interpolated in the grid."""
    rho = sorted(_rho(case, results).items())
    for (t0, r0), (t1, r1) in zip(rho, rho[1:]):
        if r0 < 1 <= r1:
            return t0 + (1 - r0) / (r1 - r0) * (t1 - t0)
    return None


def render_margin_limits(results: Path = RESULTS) -> str:
    """One sentence: where the linearised sampled loops lose stability (0 kg)."""
    pdc, ctc = (_crossing(f"{c} dm=0.0", results) for c in ("pdc", "ctc"))

    def ms(t: float | None) -> str:
        return "beyond the grid" if t is None else f"T_s ~ {t * 1e3:.1f} ms"

    return (
        f"Linearised at rest without Coulomb friction (0 kg), the sampled loop loses stability "
        f"(spectral radius 1, interpolated between the appendix script's values of T_s) at "
        f"{ms(pdc)} with the PDC and {ms(ctc)} with the CTC."
    )


def render_convergence(results: Path = RESULTS) -> str:
    """The convergence table: max position error per step and group, and the fitted orders."""
    groups = load_json("convergence.json", results)["groups"]
    cols = sorted(
        ((_group(k), g) for k, g in groups.items()),
        key=lambda c: (c[0].split()[0] != "GS", c[0].split()[1] != "PDC", c[0]),
    )
    steps = sorted({h for _, g in cols for h in g["h"]})
    lines = [
        "| H | " + " | ".join(c for c, _ in cols) + " |",
        "|---|" + "---:|" * len(cols),
    ]
    for h in steps:
        cells = []
        for _, g in cols:
            e = dict(zip(g["h"], g["error"], strict=True)).get(h)
            cells.append("x" if e is None or not math.isfinite(e) else _sig3(e * 1e6))
        lines.append(f"| {_eps(h)} | " + " | ".join(cells) + " |")
    for key, what in (("order_finest3", "fitted order, finest 3"), ("order", "fitted order, all")):
        cells = ["" if g.get(key) is None else f"{g[key]:.2f}" for _, g in cols]
        lines.append(f"| {what} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _sample_period_cases(results: Path) -> dict[tuple[str, float], list[dict]]:
    rows = load_csv("sample_period.csv", results)
    cases: dict[tuple[str, float], list[dict]] = {}
    for r in rows:
        key = (str(r["options.controller"]), float(r["options.payload"]))
        cases.setdefault(key, []).append(r)
    for v in cases.values():
        v.sort(key=lambda r: r["fmus.controller.step"])
    return cases


def render_sample_period(results: Path = RESULTS) -> str:
    """Per case of studies/sample_period.toml: IAE at the finest T_s, where it doubles, the
    last T_s that completes and the first divergence."""
    lines = [
        "| controller, payload | IAE at 0.1 ms [um s] | IAE doubles at | "
        "last T_s that completes | first divergence |",
        "|---|---:|---:|---:|---:|",
    ]
    for (ctrl, p), rs in sorted(_sample_period_cases(results).items(), key=lambda kv: (
        kv[0][0] != "pdc", kv[0][1])):  # fmt: skip
        base = rs[0]["IAE"]
        doubles = next((r for r in rs if _ok(r) and r["IAE"] >= 2 * base), None)
        bad = [r for r in rs if not _ok(r)]
        ok = [r for r in rs if _ok(r)]
        first_bad = bad[0]["fmus.controller.step"] if bad else None
        last_ok = max(r["fmus.controller.step"] for r in ok) if ok else None
        below = [r["fmus.controller.step"] for r in ok if first_bad is None
                 or r["fmus.controller.step"] < first_bad]  # fmt: skip
        last = _eps(max(below)) if below else "none"
        if last_ok is not None and below and last_ok > max(below):
            last += f" (and {_eps(last_ok)})"
        lines.append(
            f"| {ctrl.upper()}, {p:g} kg | {_um(base)} | "
            f"{_eps(doubles['fmus.controller.step']) if doubles else 'not before it diverges'} | "
            f"{last} | "
            f"{_eps(first_bad) if first_bad else 'none up to 50 ms'} |"
        )
    return "\n".join(lines)


def render_coupling(results: Path = RESULTS) -> str:
    """studies/coupling.toml: each case and step, delayed against solved, and their ratio."""
    rows = load_csv("coupling.csv", results)
    cases = (("nominal, 0 kg", 0.0, ""), ("nominal, 0.816 kg", 0.816, ""),
             ("payload-aware, 0.816 kg", 0.816, 0.85))  # fmt: skip
    lines = [
        "| case | eps ms | IAE delay / iterate | ratio | tracking IAE delay / iterate | ratio | "
        "ISV delay / iterate | ratio |",
        "|---|---:|---|---:|---|---:|---|---:|",
    ]
    for label, p, m in cases:
        mine = [r for r in rows if r["options.payload"] == p and r["controller.m"] == m]
        for i, e in enumerate(sorted({r["options.eps"] for r in mine})):
            d, it = (
                next(r for r in mine if r["options.eps"] == e
                     and r["coupling.algebraic_loops"] == mode)
                for mode in ("delay", "iterate")
            )  # fmt: skip
            cells = []
            for k, scale in (("IAE", 1e6), ("IAE_tracking", 1e6), ("ISV", 1.0)):
                cells.append(f"{d[k] * scale:.2f} / {it[k] * scale:.2f} | {d[k] / it[k]:.3f}")
            lines.append(f"| {label if i == 0 else ''} | {e * 1e3:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def render_table1(results: Path = RESULTS) -> str:
    """Table 1, ours beside the paper's."""
    sys.path.insert(0, str(ROOT))
    from biglide.paper import PAYLOADS, TABLE1

    rows = load_json("table1.json", results)["rows"]
    lines = [
        "| | delta_m [kg] | ISV ours [N^2 s] | ISV paper | IAE ours [um s] | IAE paper | "
        "max radial error [mm] | status | verdict |",
        "|---|---:|---:|---:|---:|---:|---:|---|---|",
    ]
    for r in rows:
        i = PAYLOADS.index(r["delta_m"])
        paper = {k: TABLE1[k][r["controller"]][i] for k in ("IAE", "ISV")}
        name = "TS-PDC" if r["controller"] == "pdc" else "CTC"
        lines.append(
            f"| {name} | {r['delta_m']:g} | {r['ISV']:.3g} | {paper['ISV']:g} | "
            f"{_um(r['IAE'])} | {paper['IAE']:g} | {r['max_radial_error'] * 1e3:.3g} | "
            f"{r['status']} | {r['verdict']} |"
        )
    return "\n".join(lines)


def render_table1_tracking(results: Path = RESULTS) -> str:
    """One sentence: the tracking IAE of the six runs."""
    rows = load_json("table1.json", results)["rows"]

    def of(ctrl: str) -> str:
        return " / ".join(f"{r['IAE_tracking'] * 1e6:.4g}" for r in rows
                          if r["controller"] == ctrl)  # fmt: skip

    return (
        f"IAE_tracking (|X - X_ref|, 0 / 0.816 / 1.632 kg): {of('pdc')} um s for the PDC and "
        f"{of('ctc')} um s for the CTC."
    )


def render_preview(results: Path = RESULTS) -> str:
    """One sentence: the tracking and radial IAE with and without the preview."""
    r = load_json("paper_runs.json", results)

    def t(n: str) -> str:
        return f"{r[n]['IAE_tracking'] * 1e6:.1f}"

    def rad(n: str) -> str:
        return f"{r[n]['IAE'] * 1e6:.1f}"

    def change(a: str, b: str) -> str:
        return f"{(r[b]['IAE_tracking'] / r[a]['IAE_tracking'] - 1) * 100:+.1f} %"

    return (
        f"With the preview the tracking IAE of the PDC at 0 kg is {t('paper')} um s at "
        f"eps = 0.1 ms and {t('eps_1ms')} at 1 ms ({change('paper', 'eps_1ms')}: the "
        f"reference runs 1 ms ahead); without it, {t('preview_off')} and "
        f"{t('eps_1ms_preview_off')} ({change('preview_off', 'eps_1ms_preview_off')}). The "
        f"radial IAE hardly moves: {rad('paper')} / {rad('eps_1ms')} um s with the preview, "
        f"{rad('preview_off')} / {rad('eps_1ms_preview_off')} without "
        "(`docs/results/paper_runs.json`)."
    )


def render_reproduction_eps(results: Path = RESULTS) -> str:
    """IAE and the master's wall time of one run at several eps, from studies/eps.toml."""
    rows = load_csv("eps.csv", results)
    by = {(eps_label(r), r["options.eps"]): r for r in rows}
    cases = ("PDC 0", "PDC 1.632", "CTC 0", "CTC 1.632")
    lines = [
        "| eps [s] | " + " | ".join(f"{c} kg" for c in cases) + " | master's wall time of a run |",
        "|---|" + "---:|" * (len(cases) + 1),
    ]
    for e in (1e-5, 1e-4, 1e-3, 2e-3):
        walls = [by[(c, e)]["sim_wall_time_s"] for c in cases]
        cells = [f"{by[(c, e)]['IAE'] * 1e6:.4g}" for c in cases]
        e_txt = f"{e:.0e}".replace("e-0", "e-")
        e_txt = f"**{e_txt}**" if e == 1e-4 else e_txt
        lines.append(
            f"| {e_txt} | " + " | ".join(cells) + f" | {min(walls):.2g}-{max(walls):.2g} s |"
        )
    return "\n".join(lines)


def render_real_time(results: Path = RESULTS) -> str:
    """One sentence: how fast the paper's run at 0.1 ms goes against real time."""
    r = load_json("paper_runs.json", results)["paper"]
    factor = r["stop_time"] / r["wall_time_s"]
    speed = f"{factor:.1f}x faster than real time" if factor >= 1 else f"{factor:.2f}x real time"
    return (
        f"The paper's scenario at 0.1 ms (`cosim run --eps 1e-4`) takes {r['wall_time_s']:.2f} s "
        f"of master wall time for its {r['stop_time']:g} s (best of {r.get('repeats', 1)} "
        f"runs on a 2-core machine, `docs/results/paper_runs.json`): {speed}, so "
        "`--real-time` keeps up with it there; docs/performance.md has the other costs."
    )


def render_first_divergence(results: Path = RESULTS) -> str:
    """One sentence: the first T_s of studies/sample_period.toml at which each case diverges."""
    cases = _sample_period_cases(results)

    def first(ctrl: str) -> str:
        out = []
        for p in (0.0, 0.816, 1.632):
            bad = [r for r in cases[(ctrl, p)] if not _ok(r)]
            out.append(f"{bad[0]['fmus.controller.step'] * 1e3:g}" if bad else "none")
        return " / ".join(out)

    return (
        f"In co-simulation (with friction) the first divergence is at T_s = {first('pdc')} ms "
        f"for the PDC (0 / 0.816 / 1.632 kg) and {first('ctc')} ms for the CTC."
    )


def render_fault(results: Path = RESULTS) -> str:
    """One sentence: what the run with a payload the actuators cannot hold gives."""
    r = load_json("paper_runs.json", results)["payload_20"]
    return (
        f"A robust trigger: `cosim run {' '.join(r['args'])}` (196 N of weight against two 50 N "
        f"actuators): the robot sinks, and the run stops at t = {r['stop_time']:g} s with status "
        f"`{r['status']}` and the message `{r['message']}`."
    )


def render_importers(results: Path = RESULTS) -> str:
    """The paper's scenario in cosim and in libcosim (``benchmarks/run.py importers``)."""
    bench = load_json("importers.json", results)
    f = {k: v[0] for k, v in bench["results"]["importers"]["figures"].items()}
    rows = (
        ("cosim, Jacobi", f"{f['cosim (jacobi) wall time']:.2f} s"),
        ("cosim, Gauss-Seidel (the paper's scenario as written)",
         f"{f['cosim (gauss-seidel) wall time']:.2f} s"),
        ("libcosim", f"{f['libcosim wall time']:.2f} s"),
        ("libcosim's `simulate_until` alone", f"{f['libcosim simulate_until only']:.2f} s"),
        ("**ratio cosim (Jacobi) / libcosim**", f"**{f['ratio cosim (jacobi) / libcosim']:.2f}**"),
        ("ratio cosim (Gauss-Seidel) / libcosim",
         f"{f['ratio cosim (gauss-seidel) / libcosim']:.2f}"),
    )  # fmt: skip
    diff = f["max |libcosim - cosim (jacobi)| / max(1, |value|)"]
    lines = ["| | wall time |", "|---|---:|", *(f"| {a} | {b} |" for a, b in rows)]
    lines += [
        "",
        f"(Machine: {bench['machine']}; `docs/results/importers.json`. The ratio, measured side "
        f"by side, is what to compare on a shared machine; the largest difference of the values "
        f"was {diff:.1e}.)",
    ]
    return "\n".join(lines)


#: the systems of the importers' comparisons, by case of :data:`IMPORTER_CASES`, as the table says
IMPORTER_SYSTEMS = {
    "libcosim": ("libcosim", "the paper's scenario (PDC, 0.1 ms, 0.5 s)"),
    "fmpy": ("fmpy `simulate_ssp`", "the paper's scenario (PDC, 0.1 ms, 0.5 s)"),
    "ecos": ("Ecos", "the paper's scenario (PDC, 0.1 ms, 0.5 s)"),
    "ecos_1ms_sets": ("Ecos", "1 ms, 1.632 kg, omega 40 rad/s, period 0.55 s (every set applied)"),
    "omsimulator_1ms": ("OMSimulator (command line)", "1 ms, loop solved"),
    "omsimulator_1ms_sets": ("OMSimulator (command line)", "1 ms, 1.632 kg, omega 40 rad/s, "
                             "period 0.55 s, loop solved"),
}  # fmt: skip


def _sci(v: float, digits: int) -> str:
    """``v`` with ``digits`` significant digits, the exponent without its zeros (1.5e-5)."""
    text = f"{v:.{digits}g}" if digits < 3 else f"{v:.{digits - 1}e}"
    return re.sub(r"e([+-])0*(\d)", lambda m: f"e{'-' if m[1] == '-' else ''}{m[2]}", text)


def _diff(v: list) -> str:
    """A stored difference ``[value, unit]``: 0 as "0 (bit for bit)", else two digits."""
    return "0 (bit for bit)" if v[0] == 0 else f"{_sci(v[0], 2)} {v[1]}"


def render_importers_compare(results: Path = RESULTS) -> str:
    """The largest differences between the other importers' results and ours
    (``docs/results/importers_compare.json``, ``regenerate --importers``)."""
    data = load_json("importers_compare.json", results)
    a = data["jacobi_vs_gauss_seidel"]
    lines = [
        "Against the paper's own Gauss-Seidel run the difference is the algorithm: "
        f"{_sci(a['max_position_difference'][0], 2)} m at t = {a['at_time'][0]:.3g} s; IAE "
        f"{_sci(a['IAE_jacobi'][0], 5)} m s (Jacobi) vs {_sci(a['IAE_gauss_seidel'][0], 5)} m s "
        "(Gauss-Seidel, the paper's run).",
        "",
        "| importer | system | ours | x, y, q1, q2 | dq1, dq2 | commands `controller.Gamma*` |",
        "|---|---|---|---|---|---|",
    ]
    missing = []
    for case, c in data["cases"].items():
        name, system = IMPORTER_SYSTEMS[case]
        ours = "`" + " ".join(c["ours"]) + "`"
        if c["status"] != "compared":
            if f"{name}: {c['reason']}" not in missing:
                missing.append(f"{name}: {c['reason']}")
            lines.append(f"| {name} | {system} | {ours} | not run (below) | | |")
            continue
        lines.append(f"| {name} | {system} | {ours} | {_diff(c['positions'])} | "
                     f"{_diff(c['velocities'])} | {_diff(c['commands'])} |")  # fmt: skip
    lines += ["", "(The largest absolute difference over every communication point; "
              "`docs/results/importers_compare.json`, written by "
              "`python scripts/docs_results.py regenerate --importers`."]  # fmt: skip
    if missing:
        lines[-1] += (" Not run for the stored table: " + "; ".join(missing) + ". "
                      "tests/test_ssp_omsimulator_ecos.py checks OMSimulator, bound 1e-9 m, "
                      "where `COSIM_OMSIMULATOR` names it or it is on the PATH.")  # fmt: skip
    lines[-1] += ")"
    return "\n".join(lines)


def render_controllers_stiff(results: Path = RESULTS) -> str:
    """docs/controllers.md's stiff transmissions (``docs/results/margins.json``, "stiff")."""
    rows = load_json("margins.json", results)["stiff"]
    lines = ["| k_t [N/m] | CTC 50 rad/s, b_t = 17.48 N s/m: alpha at 0 / 1.632 kg [1/s] | "
             "b_t scaled [N s/m] | its RK4 sub-step | worst distance of the margins to the rigid "
             "limit (where) |", "|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        c, omega, dm = r["at"]
        pct = 100 * r["worst_distance_to_rigid"]
        pct_text = f"{pct:.2g}" if pct < 10 else f"{pct:.0f}"
        alpha = " / ".join(f"{a:.1f}" for a in r["ctc_50_fixed_b_t"])
        lines.append(f"| 1e{math.log10(r['k_t']):.0f} | {alpha} | {r['b_t']:.0f} | "
                     f"{r['h_max'] * 1e6:.3g} us | {pct_text} % ({c}, {omega:g} rad/s, "
                     f"{dm:g} kg) |")  # fmt: skip
    lines += ["", "(`docs/results/margins.json`, `python scripts/docs_results.py regenerate "
              "--inprocess`.)"]  # fmt: skip
    return "\n".join(lines)


def render_controllers_margins(results: Path = RESULTS) -> str:
    """docs/controllers.md's table of the linearised margins (``docs/results/margins.json``)."""
    data = load_json("margins.json", results)
    by = {(r["omega"], r["rigid"], r["delta_m"]): r["alpha"] for r in data["rows"]}
    cols = [(rigid, dm) for rigid in (False, True) for dm in MARGIN_PAYLOADS]
    head = " | ".join(f"{'rigid' if r else 'elastic'}, {dm:g} kg" for r, dm in cols)
    lines = [f"| omega | {head} |", "|---" * (len(cols) + 1) + "|"]
    for omega in sorted({r["omega"] for r in data["rows"]}):
        cells = [" / ".join(f"{a:.1f}" for a in by[(omega, r, dm)]) for r, dm in cols]
        lines.append(f"| {omega:g} | " + " | ".join(cells) + " |")
    aware = data["ctc_payload_aware_50_0.816"]
    lines += ["", f"(`docs/results/margins.json`, `python scripts/docs_results.py regenerate "
              f"--inprocess`; the CTC with a payload-aware model at 50 rad/s, 0.816 kg, elastic: "
              f"{aware:.1f} /s.)"]  # fmt: skip
    return "\n".join(lines)


def _inprocess(results: Path) -> dict[tuple[float, float, str], dict]:
    rows = load_json("controllers.json", results)["rows"]
    return {(r["omega"], r["delta_m"], r["controller"]): r for r in rows}


def render_controllers_sweep(results: Path = RESULTS) -> str:
    """docs/controllers.md's omega sweep: max radial error [mm] / ISV [N^2 s] per case."""
    by = _inprocess(results)
    shown = INPROCESS_CONTROLLERS[:3]
    lines = ["| omega | delta_m [kg] | " + " | ".join(shown) + " |", "|---|---|---|---|---|"]
    for w in INPROCESS_OMEGAS:
        for p in INPROCESS_PAYLOADS:
            cells = []
            for c in shown:
                r = by[(w, p, c)]
                if r["status"] != "ok":
                    cells.append(f"fails (t = {r['stop_time']:.3f} s)")
                else:
                    cells.append(f"{r['max_radial_error'] * 1e3:.3f} / {r['ISV']:.1f}")
            om = f"**{w:g}**" if w == 50 else f"{w:g}"
            lines.append(f"| {om} | {p:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def render_controllers_objectives(results: Path = RESULTS) -> str:
    """docs/controllers.md's closed loops of the three PDC objectives beside the CTC."""
    by = _inprocess(results)
    shown = ("CTC", "PDC tracking", "PDC feasibility", "PDC matched")
    lines = ["| omega | delta_m [kg] | CTC | PDC `min_gain` | PDC `feasibility` | PDC `matched` |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for w in OBJECTIVE_OMEGAS:
        for p in INPROCESS_PAYLOADS:
            cells = []
            for c in shown:
                r = by[(w, p, c)]
                if r["status"] != "ok":
                    cells.append(f"fails (t = {r['stop_time']:.3f} s)")
                else:
                    cells.append(f"{r['max_radial_error'] * 1e3:.3f} / {r['ISV']:.1f}")
            lines.append(f"| {w:g} | {p:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def render_controllers_default(results: Path = RESULTS) -> str:
    """docs/controllers.md's results at omega = 50 rad/s: every metric of the nine runs."""
    by = _inprocess(results)
    lines = [
        "| delta_m [kg] | controller | max radial error [mm] | IAE radial [mm s] | ISV [N^2 s] | "
        "premise violations | max abs Gamma [N] |",
        "|---|---|---|---|---|---|---|",
    ]
    for p in INPROCESS_PAYLOADS:
        for c in INPROCESS_CONTROLLERS[:3]:
            r = by[(50.0, p, c)]
            if r["status"] != "ok":
                lines.append(f"| {p:g} | {c} | fails (t = {r['stop_time']:.3f} s) | | | | |")
                continue
            viol = "-" if r["premise_violations"] is None else str(r["premise_violations"])
            g = f"{r['max_abs_Gamma']:.1f}"
            if r["max_abs_Gamma"] >= r["Gamma_max"]:
                g += " (saturates)"
            lines.append(
                f"| {p:g} | {c} | {r['max_radial_error'] * 1e3:.3f} | {r['IAE'] * 1e3:.4f} | "
                f"{r['ISV']:.2f} | {viol} | {g} |"
            )
    return "\n".join(lines)


def render_controllers_fine_step(results: Path = RESULTS) -> str:
    """One sentence: the max radial error and ISV of the CTC, the PDC tracking and the PDC in
    the paper's mode at 0.1 ms, per payload (table1.json and paper_runs.json)."""
    t1 = {(r["controller"], r["delta_m"]): r for r in load_json("table1.json", results)["rows"]}
    runs = load_json("paper_runs.json", results)
    paper = {0.0: runs["pdc_paper_mode"], 0.816: runs["pdc_paper_mode_0.816"],
             1.632: runs["pdc_paper_mode_1.632"]}  # fmt: skip
    err, isv = [], []
    for p in (0.0, 0.816, 1.632):
        three = (t1[("ctc", p)], t1[("pdc", p)], paper[p])
        mark = ["" if r["status"] == "ok" else f" ({r['status']})" for r in three]
        err.append(" / ".join(f"{r['max_radial_error'] * 1e3:.3f}{m}"
                              for r, m in zip(three, mark, strict=True)) + f" mm at {p:g} kg")  # fmt: skip
        isv.append(" / ".join(f"{r['ISV']:.3g}" for r in three))
    return (
        "With epsilon_t = 0.1 ms (the base step of `scenarios/paper.toml`) the picture is the "
        f"same: max radial error CTC / PDC tracking / PDC paper = {', '.join(err)} (ISV "
        f"{', '.join(isv)} N^2 s; `docs/results/table1.json`, `docs/results/paper_runs.json`)."
    )


def render_readme_reproduction(results: Path = RESULTS) -> str:
    """The README's paragraph on what reproduces: how far the PDC's IAE is from the paper's, and how the two
    controllers compare at 0 kg, ours against the paper's (table1.json)."""
    sys.path.insert(0, str(ROOT))
    from biglide.paper import PAYLOADS, TABLE1

    rows = load_json("table1.json", results)["rows"]
    ratios = [r["IAE"] * 1e6 / TABLE1["IAE"]["pdc"][PAYLOADS.index(r["delta_m"])]
              for r in rows if r["controller"] == "pdc"]  # fmt: skip
    at0 = {r["controller"]: r["IAE"] for r in rows if r["delta_m"] == 0}
    ours = "better" if at0["ctc"] < at0["pdc"] else "worse"
    paper = "better" if TABLE1["IAE"]["ctc"][0] < TABLE1["IAE"]["pdc"][0] else "worse"
    same = "as in the paper" if ours == paper else "the opposite of the paper"
    return (
        "What reproduces the paper and what does not ([docs/reproduction.md]"
        "(docs/reproduction.md)): both controllers track at 0 kg and the TS-PDC stays on the "
        "path under payload where the CTC loses it, but the paper's headline numbers do not: "
        f"our PDC's IAE is "
        f"{min(ratios):.0f}-{max(ratios):.0f}x the paper's TS (read as um*s), and at 0 kg our "
        f"CTC is {ours} than our PDC (IAE {_um(at0['ctc'])} against {_um(at0['pdc'])} um*s), "
        f"{same}."
    )


#: the records of ``benchmarks/run.py``, whose newest record per benchmark the regions
#: ``bench-NAME`` show (a module attribute, so that a test can point it at a copy)
BENCHMARK_RESULTS = ROOT / "benchmarks" / "results"


def render_benchmark(name: str, records: Path | None = None) -> str:
    """Every figure of the newest record of benchmark ``name``, as a table with the record's
    file, command, machine and load.

    Parameters
    ----------
    name : str
        The benchmark (``benchmarks/run.py NAME``).
    records : pathlib.Path, optional
        The folder of the records; default :data:`BENCHMARK_RESULTS`.

    Returns
    -------
    str
        Markdown lines (no trailing newline).
    """
    sys.path.insert(0, str(ROOT))
    from benchmarks import report

    folder = BENCHMARK_RESULTS if records is None else records
    path = report.latest_records(folder).get(name)
    if path is None:
        raise KeyError(f"benchmark {name!r}: no record {name}-*.json in {folder}")
    rec = json.loads(path.read_text(encoding="utf-8"))
    said = [f"`benchmarks/results/{path.name}`", f"command `{rec['command']}`"]
    said.append("a quick run" if rec.get("quick") else "a full run")
    said.append(f"machine: {rec['machine']}")
    if rec.get("load"):
        said.append(
            "load average {:.1f} before, {:.1f} after (above 2, the 2 cores were shared with "
            "other work)".format(*rec["load"])
        )
    lines = ["Newest record: " + "; ".join(said) + ".", "", "| figure | value | unit |"]
    lines.append("|---|---:|---|")
    for label, (value, unit) in rec["figures"].items():
        cell = label.replace("|", "\\|")  # a table cell cannot hold a bare bar
        lines.append(f"| {cell} | {report._value(value)} | {unit} |")
    return "\n".join(lines)


def render_bench_sweep(results: Path = RESULTS) -> str:
    """The newest record of ``benchmarks/run.py sweep`` (``results`` is not read)."""
    return render_benchmark("sweep")


def render_bench_sweep_scale(results: Path = RESULTS) -> str:
    """The newest record of ``benchmarks/run.py sweep_scale`` (``results`` is not read)."""
    return render_benchmark("sweep_scale")


# ---------------------------------------------------------------- the robustness studies

#: the studies docs/robustness.md quotes, rerun by ``regenerate --robustness``
ROBUSTNESS = ("robustness_grid", "robustness_kt", "robustness_mc", "robustness_preview")
#: the columns of the rows kept in docs/results/robustness_cells.csv (the page's tables' cells
#: and the cells the quick source check reruns), after the study, the variant and ``lost``
ROBUSTNESS_KEPT = ("run_id", "index", "case", "options.controller", "controller.omega",
                   "options.payload", "plant.k_t", "options.eps", "coupling.algebraic_loops",
                   "options.preview", "status", "stop_time", "IAE", "IAE_tracking", "ISV",
                   "max_radial_error", "membership_spread", "stability_margin")  # fmt: skip
#: the grid's cells rerun by the quick source check (tests/test_docs_results_source.py):
#: (case, omega [rad/s], payload [kg]): one that tracks, one that loses the path
ROBUSTNESS_CHECK_CELLS = (("pdc_min_gain", 50.0, 0.8), ("ctc", 60.0, 1.6))
#: the variants' labels in docs/robustness.md's order (studies/robustness_report.py's ORDER)
VARIANTS = ("CTC", "PDC min_gain", "PDC feasibility", "PDC matched", "PDC payload-aware",
            "CTC payload-aware")  # fmt: skip
#: a payload above this [kg] is "heavy" in the Monte Carlo's payload sentence
MC_HEAVY = 0.4


def robustness_report():
    """studies/robustness_report.py as a module (the figures and the summary of the studies)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "robustness_report", ROOT / "studies" / "robustness_report.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def run_robustness(work: Path) -> dict[str, float]:
    """Rerun the robustness studies into ``work`` (niced); ``{study: wall time [s]}``, the time
    its summary line gives for making the runs (the start-up, which expands and validates the
    runs, not counted). A sweep exits 1 when some run ends in ``error`` (the PDC has no design
    at omega = 100): a result."""
    log = work / "regenerate.log"
    times = {}
    for study in ROBUSTNESS:
        args = ["sweep", f"studies/{study}.toml", "--output-dir", str(work / study)]
        try:
            _cosim([*args, "--no-plots"], log, 0)
        except RegenerationError:
            if not (work / study / "sweep.parquet").is_file():
                raise
        made = re.findall(r"run\(s\) made in ([0-9.]+) s", log.read_text(encoding="utf-8"))
        if not made:
            raise RegenerationError(f"cosim sweep {study}: no summary line in {log}")
        times[study] = float(made[-1])
    return times


def _robustness_rows(work: Path, rep) -> tuple[dict, list[dict]]:
    """The report's summary of the studies in ``work`` and the rows kept of them."""
    out: dict = {"lost_path_m": rep.LOST_PATH}
    kept: list[dict] = []
    for key in ("grid", "kt", "mc", "preview"):
        df = rep._load(work / f"robustness_{key}")
        out[key + "_runs"] = {
            "runs": len(df),
            "status": {k: int(v) for k, v in df["status"].value_counts().items()},
        }
        rows = df.to_dict("records")
        if key == "grid":
            chosen = [r for r in rows if r["options.payload"] == 0.0 or any(
                (r["case"], r["controller.omega"], r["options.payload"]) == c
                for c in ROBUSTNESS_CHECK_CELLS)]  # fmt: skip
            out["grid_membership_spread"] = _spread(df)
            out["grid_lost_region_omega"] = _lost_region(df)
        elif key == "mc":
            first = df.groupby("case")["index"].min().to_dict()  # sample 0 of each case
            chosen = [r for r in rows if r["index"] == first[r["case"]]]
            out["mc_payload"] = _mc_payload(df)
        else:
            chosen = rows
        for r in chosen:
            # the rows the quick source check reruns keep every digit; the others six, which
            # is more than the page shows (a stored file of a few tens of kB)
            exact = (
                key == "mc"
                or key == "grid"
                and any(
                    (r["case"], r["controller.omega"], r["options.payload"]) == c
                    for c in ROBUSTNESS_CHECK_CELLS
                )
            )
            row = {"study": key, "variant": r["variant"], "lost": bool(r["lost"])}
            for k in ROBUSTNESS_KEPT:
                v = r.get(k)
                if v is None or (isinstance(v, float) and math.isnan(v)):
                    v = ""
                elif isinstance(v, float) and not exact:
                    v = float(f"{v:.6g}")
                row[k] = v
            kept.append(row)
    return out, kept


def _lost_region(df) -> dict:
    """Per variant: the lowest omega [rad/s] from which every omega of the grid where the
    variant runs (no design: no run), up to the largest, has a lost cell (the lost region;
    isolated lost cells below it are not counted); None if the largest has none."""
    out = {}
    for v in VARIANTS:
        sub = df[(df["variant"] == v) & df["usable"]]
        lost = set(sub[sub["lost"]]["controller.omega"])
        start = None
        for w in sorted(sub["controller.omega"].unique(), reverse=True):
            if w not in lost:
                break
            start = float(w)
        out[v] = start
    return out


def _spread(df) -> dict:
    """Per PDC variant: the median and the largest membership spread over the grid's runs."""
    out = {}
    for v in VARIANTS:
        s = df[(df["variant"] == v) & df["usable"]]["membership_spread"].dropna()
        if len(s):
            out[v] = {"median": float(s.median()), "max": float(s.max())}
    return out


def _mc_payload(df) -> dict:
    """Per variant of the Monte Carlo: the lightest payload of a plant whose path is lost, and
    how many plants heavier than :data:`MC_HEAVY` keep the path."""
    out = {}
    for v in VARIANTS:
        sub = df[df["variant"] == v]
        lost = sub[sub["lost"]]
        heavy = sub[sub["options.payload"] > MC_HEAVY]
        out[v] = {
            "lightest_lost_kg": float(lost["options.payload"].min()) if len(lost) else None,
            "heavy": len(heavy),
            "heavy_kept": int((~heavy["lost"]).sum()),
        }
    return out


def store_robustness(
    work: Path, times: dict[str, float], results: Path = RESULTS, figures: Path | None = None
) -> list[Path]:
    """Write docs/results/robustness.json (the report's summary, the studies' run counts,
    statuses and wall times, the page's derived numbers) and robustness_cells.csv (the rows
    the page's tables quote) from the studies in ``work``, and the report's four figures."""
    rep = robustness_report()
    figures = ROOT / "docs" / "figures" if figures is None else figures
    figures.mkdir(parents=True, exist_ok=True)
    summary, kept = _robustness_rows(work, rep)
    summary["grid"] = rep.grid_figures(rep._load(work / "robustness_grid"), figures)
    summary["kt"] = rep.kt_figure(rep._load(work / "robustness_kt"), figures)
    summary["mc"] = rep.mc_figure(rep._load(work / "robustness_mc"), figures)
    summary["wall_time_s"] = {k: round(v, 1) for k, v in times.items()}
    results.mkdir(parents=True, exist_ok=True)
    path = results / "robustness.json"
    path.write_text(json.dumps(summary, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    cells = results / "robustness_cells.csv"
    with cells.open("w", encoding="utf-8", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(kept[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(kept)
    names = ("grid", "ratio", "kt", "mc")
    return [path, cells, *(figures / f"robustness_{n}.png" for n in names)]


def _cells(study: str, results: Path) -> list[dict]:
    return [r for r in load_csv("robustness_cells.csv", results) if r["study"] == study]


def _mm(v) -> str:
    """A length in m in mm, two decimals below 10 mm, three digits above."""
    if v in ("", None):
        return "-"
    mm = v * 1e3
    return f"{mm:.2f}" if mm < 10 else f"{mm:.3g}"


def _span(values, fmt=_mm) -> str:
    """``lo-hi`` of values (one value when they agree to the format)."""
    lo, hi = fmt(min(values)), fmt(max(values))
    return lo if lo == hi else f"{lo}-{hi}"


def render_robustness_studies(results: Path = RESULTS) -> str:
    """The three studies: runs, wall time and statuses."""
    s = load_json("robustness.json", results)
    what = {
        "grid": "`studies/robustness_grid.toml`: omega 20, 30, ..., 100 rad/s x payload 0, "
        "0.1, ..., 2 kg x 6 variants",
        "kt": "`studies/robustness_kt.toml`: eps {0 (the loop iterated), 0.1 ms, 1 ms} x k_t "
        "{1.94e3, 3.88e3, 1e4, 1e5, 1e7} N/m x payload {0, 0.816, 1.632} kg x 5 variants, "
        "omega 50",
        "mc": "`studies/robustness_mc.toml`: 500 perturbed plants x 6 variants, omega 50",
        "preview": "`studies/robustness_preview.toml`: preview on / off x eps {1 ms, 0.1 ms} x "
        "payload {0, 0.816, 1.632} kg x CTC, PDC min_gain",
    }
    lines = ["| study | runs | wall time | statuses |", "|---|---:|---:|---|"]
    for key, text in what.items():
        r = s[f"{key}_runs"]
        st = ", ".join(f"{n} {k}" for k, n in sorted(r["status"].items(), key=lambda kv: -kv[1]))
        if key == "grid" and r["status"].get("error"):
            st += " (no PDC design at 100 rad/s)"
        lines.append(f"| {text} | {r['runs']} | {s['wall_time_s'][f'robustness_{key}']:.0f} s "
                     f"| {st} |")  # fmt: skip
    return "\n".join(lines)


def _grid_variant(v: str, results: Path) -> dict:
    return load_json("robustness.json", results)["grid"]["variants"][v]


def render_robustness_grid(results: Path = RESULTS) -> str:
    """Three bullets: the grid's nominal robot, its lost regions and its lost cells at low
    omega."""
    return "\n".join(
        f(results)
        for f in (render_robustness_nominal, render_robustness_lost, render_robustness_low_omega)
    )


def render_robustness_nominal(results: Path = RESULTS) -> str:
    """One bullet: the grid's nominal robot (payload 0), every variant."""
    rows = [r for r in _cells("grid", results) if r["options.payload"] == 0.0 and _ok(r)]
    mid = [r["max_radial_error"] for r in rows if 40 <= r["controller.omega"] <= 70]
    at30 = [r["max_radial_error"] for r in rows if r["controller.omega"] == 30]
    low = [r["max_radial_error"] for r in rows if r["controller.omega"] == 20]
    fast = [r for r in rows if r["controller.omega"] >= 80]
    ctc = [r["max_radial_error"] for r in fast if r["variant"] == "CTC"]
    pdc = [r["max_radial_error"] for r in fast if r["variant"].startswith("PDC")
           and r["variant"] != "PDC payload-aware"]  # fmt: skip
    return (
        f"* The nominal robot (payload 0): every variant within {_mm(max(mid))} mm from omega = "
        f"40 to 70 rad/s ({_span(at30)} mm at 30, {_span(low)} mm at 20); the CTC reaches "
        f"{_span(ctc)} mm at omega >= "
        f"80, the nominal-model PDCs stay at {_span(pdc)} mm there (up to 90 rad/s: no design "
        "at 100)."
    )


def render_robustness_lost(results: Path = RESULTS) -> str:
    """One sentence: where each variant's lost region starts in omega, and its lost cells."""
    s = load_json("robustness.json", results)
    first = s["grid_lost_region_omega"]
    by: dict[float, list[str]] = {}
    for v in VARIANTS:
        by.setdefault(first[v], []).append(v)
    starts = "; ".join(f"at omega = {w:g} for {', '.join(vs)}" for w, vs in sorted(by.items()))
    counts = ", ".join(
        f"{v} {_grid_variant(v, results)['lost']} of {_grid_variant(v, results)['cells']}"
        for v in VARIANTS
    )
    return (
        f"* The lost region (red crosses, up to omega = 100) starts {starts}. Lost cells: {counts}."
    )


def render_robustness_low_omega(results: Path = RESULTS) -> str:
    """One sentence: the lost cells at omega <= 40 rad/s, per variant."""
    parts = []
    for v in VARIANTS:
        cells = [c for c in _grid_variant(v, results)["lost_cells"] if c[0] <= 40]
        if not cells:
            parts.append(f"{v}: none")
            continue
        by: dict[float, list[float]] = {}
        for w, p in cells:
            by.setdefault(w, []).append(p)
        txt = ", ".join(f"{_span(ps, lambda x: f'{x:g}')} kg at {w:g}"
                        for w, ps in sorted(by.items()))  # fmt: skip
        parts.append(f"{v}: {len(cells)} ({txt})")
    return "* Lost cells at omega <= 40 rad/s: " + "; ".join(parts) + "."


def render_robustness_ratio(results: Path = RESULTS) -> str:
    """One sentence: the median radial IAE ratio to the CTC and the cells where it is < 1."""
    parts = []
    for v in VARIANTS[1:]:
        r = _grid_variant(v, results)["iae_ratio_to_ctc"]
        parts.append(f"{v} {r['median']:.2f} (better in {r['better_cells']} of {r['cells']})")
    return "Median over the cells of the radial IAE over the CTC's: " + ", ".join(parts) + "."


def render_robustness_answer(results: Path = RESULTS) -> str:
    """The answer's table: per variant, the grid's lost cells and median IAE ratio, the Monte
    Carlo's probability of losing the path, the stiff transmission's error, the memberships'
    spread."""
    s = load_json("robustness.json", results)
    kt = _kt(results)
    lines = [
        "| variant | grid: cells lost | grid: median radial IAE / CTC's | Monte Carlo: P(path "
        "lost) [95 %] | Monte Carlo: left the workspace | k_t = 1e4 N/m, 1.632 kg: max radial "
        "error [mm] | membership spread: median (max) [-] |",
        "|---|---:|---:|---|---:|---:|---:|",
    ]
    for v in VARIANTS:
        g, m = s["grid"]["variants"][v], s["mc"][v]
        ratio = g.get("iae_ratio_to_ctc", {}).get("median")
        r = kt.get((v, 1.632, 1e4, "1 ms"))
        spread = s["grid_membership_spread"].get(v)
        lo, hi = m["p_lost_95"]
        sp = "-" if spread is None else f"{spread['median']:.2g} ({spread['max']:.2g})"
        lines.append(
            f"| {v} | {g['lost']} of {g['cells']} | {'1' if ratio is None else f'{ratio:.2f}'} "
            f"| {100 * m['p_lost']:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}] | {m['diverged']} "
            f"| {'-' if r is None else _mm(r['max_radial_error'])} | {sp} |"
        )
    return "\n".join(lines)


def render_robustness_spread(results: Path = RESULTS) -> str:
    """One sentence: the membership spread over the grid's runs, per PDC variant."""
    s = load_json("robustness.json", results)["grid_membership_spread"]
    parts = [f"{v} {d['median']:.2g} (at most {d['max']:.2g})" for v, d in s.items()]
    return (
        "Membership spread (the largest range of a rule's grade h_i over a run), median over "
        "the grid's runs: " + ", ".join(parts) + "."
    )


def _kt_label(r: dict) -> str:
    if r.get("coupling.algebraic_loops") == "iterate":
        return "0"
    return f"{r['options.eps'] * 1e3:g} ms"


def _kt(results: Path) -> dict[tuple, dict]:
    return {(r["variant"], r["options.payload"], r["plant.k_t"], _kt_label(r)): r
            for r in _cells("kt", results)}  # fmt: skip


def render_robustness_kt(results: Path = RESULTS) -> str:
    """The k_t table: max radial error [mm] at eps = 1 ms (x: path lost)."""
    by = _kt(results)
    variants = VARIANTS[:5]
    names = {1940.0: "1.94e3", 3880.0: "3.88e3 (nominal)", 1e4: "1e4", 1e7: "1e7 (rigid)"}
    shown = ((0.0, 3880.0), (0.816, 1940.0), (0.816, 3880.0), (0.816, 1e4), (0.816, 1e7),
             (1.632, 3880.0), (1.632, 1e4), (1.632, 1e7))  # fmt: skip
    head = "| payload | k_t [N/m] | " + " | ".join(v.replace("PDC ", "PDC ") for v in variants)
    lines = [head + " |", "|---|---:|" + "---:|" * len(variants)]
    for p, k in shown:
        cells = []
        for v in variants:
            r = by[(v, p, k, "1 ms")]
            cells.append(_mm(r["max_radial_error"]) + (" x" if r["lost"] == "True" else ""))
        lines.append(f"| {p:g} | {names.get(k, f'{k:g}')} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def render_robustness_kt_text(results: Path = RESULTS) -> str:
    """Three sentences: the k_t extremes, the three eps of the min-gain PDC and the CTC, and
    how far eps = 0 (the loop iterated) is from 0.1 ms."""
    by = _kt(results)
    soft = [r["max_radial_error"] for (v, p, k, e), r in by.items()
            if k == 1940.0 and p > 0 and e == "1 ms" and r["max_radial_error"] != ""]  # fmt: skip
    ratio = [by[("PDC min_gain", p, k, "1 ms")]["max_radial_error"]
             / by[("CTC", p, k, "1 ms")]["max_radial_error"]
             for p in (0.816, 1.632) for k in (1e4, 1e5, 1e7)]  # fmt: skip

    iterate = max(
        abs(r["max_radial_error"] / by[(v, p, k, "0.1 ms")]["max_radial_error"] - 1)
        for (v, p, k, e), r in by.items()
        if e == "0"
    )

    def eps3(v: str, p: float) -> str:
        return " / ".join(_mm(by[(v, p, 3880.0, e)]["max_radial_error"])
                          for e in ("0", "0.1 ms", "1 ms"))  # fmt: skip

    return (
        f"At half the nominal stiffness the variants reach {_span(soft)} mm with a payload; "
        f"from 1e4 N/m up the min-gain PDC's maximum radial error is {min(ratio):.2f}-"
        f"{max(ratio):.2f} times the CTC's (0.816 and 1.632 kg). Max radial error [mm] at the "
        f"nominal k_t for eps = 0 / 0.1 ms / 1 ms: the min-gain PDC {eps3('PDC min_gain', 0.816)}"
        f" at 0.816 kg and {eps3('PDC min_gain', 1.632)} at 1.632 kg, the CTC "
        f"{eps3('CTC', 0.816)} and {eps3('CTC', 1.632)}. Between eps = 0 and 0.1 ms the maximum "
        f"radial errors differ by at most {iterate * 100:.1f} % in every cell of the study."
    )


def render_robustness_margin(results: Path = RESULTS) -> str:
    """One sentence: the linearised margin alpha at omega = 50, 0.816 kg, nominal k_t."""
    by = _kt(results)
    a = {v: by[(v, 0.816, 3880.0, "1 ms")]["stability_margin"] for v in ("PDC min_gain", "CTC")}
    e = by[("PDC min_gain", 0.816, 3880.0, "1 ms")]["max_radial_error"]
    return (
        f"Example: the min-gain PDC at omega = 50 and 0.816 kg has `alpha = "
        f"{a['PDC min_gain']:.2g} 1/s` (the CTC: `{a['CTC']:.2g} 1/s`) and a maximum radial "
        f"error of {_mm(e)} mm over the 0.5 s run."
    )


def render_robustness_mc(results: Path = RESULTS) -> str:
    """The Monte Carlo table, per variant."""
    mc = load_json("robustness.json", results)["mc"]
    lines = [
        "| variant | P(path lost) [95 % interval] | max radial error p50 / p90 / p99 [mm] | "
        "left the workspace |",
        "|---|---|---|---:|",
    ]
    for v in VARIANTS:
        o = mc[v]
        lo, hi = o["p_lost_95"]
        q = " / ".join(f"{o['max_radial_error_mm'][k]:.3g}" for k in ("p50", "p90", "p99"))
        lines.append(f"| {v} | {o['p_lost']:.3g} [{lo:.3f}, {hi:.3f}] | {q} | {o['diverged']} |")
    return "\n".join(lines)


def render_robustness_mc_payload(results: Path = RESULTS) -> str:
    """One sentence: the lightest payload lost and the heavy plants kept, per variant."""
    mp = load_json("robustness.json", results)["mc_payload"]
    parts = []
    for v in VARIANTS:
        o = mp[v]
        if o["lightest_lost_kg"] is None:
            continue
        parts.append(
            f"{v} from {o['lightest_lost_kg']:.2f} kg, {o['heavy_kept']} of its {o['heavy']} "
            f"plants above {MC_HEAVY:g} kg kept"
        )
    return "Plants whose path is lost, by payload: " + "; ".join(parts) + "."


def _preview(results: Path) -> dict[tuple, dict]:
    return {(r["options.controller"], r["options.eps"], r["options.payload"],
             r["options.preview"]): r for r in _cells("preview", results)}  # fmt: skip


def render_robustness_preview(results: Path = RESULTS) -> str:
    """The preview table: radial / tracking IAE at 0 kg, on and off."""
    by = _preview(results)
    lines = ["| controller | eps | preview on | preview off |", "|---|---|---:|---:|"]
    for c in ("pdc", "ctc"):
        for e in (1e-3, 1e-4):
            cells = [f"{_um(by[(c, e, 0.0, p)]['IAE'])} / {_um(by[(c, e, 0.0, p)]['IAE_tracking'])}"
                     for p in ("on", "off")]  # fmt: skip
            lines.append(f"| {c.upper()} | {e * 1e3:g} ms | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def render_robustness_preview_text(results: Path = RESULTS) -> str:
    """One sentence: what the preview changes, tracking IAE at 0 kg and the payloads' errors."""
    by = _preview(results)

    def change(c: str, p: str) -> float:
        return by[(c, 1e-3, 0.0, p)]["IAE_tracking"] / by[(c, 1e-4, 0.0, p)]["IAE_tracking"] - 1

    def moved(c: str) -> float:
        return max(abs(by[(c, e, m, "on")]["max_radial_error"]
                       / by[(c, e, m, "off")]["max_radial_error"] - 1)
                   for e in (1e-3, 1e-4) for m in (0.816, 1.632))  # fmt: skip

    ctc_on, ctc_off = (by[("ctc", 1e-3, 1.632, p)]["max_radial_error"] for p in ("on", "off"))

    def pc(c: str, p: str) -> str:
        d = change(c, p)
        return f"{abs(d) * 100:.1f} % {'lower' if d < 0 else 'higher'}"

    return (
        f"At 0 kg the PDC's tracking IAE is {pc('pdc', 'on')} at 1 ms than at 0.1 ms with the "
        f"preview and {pc('pdc', 'off')} without it (the CTC: {pc('ctc', 'on')} and "
        f"{pc('ctc', 'off')}). With a payload the preview moves the maximum radial error by at "
        f"most {moved('ctc') * 100:.1f} % for the CTC (1.632 kg, 1 ms: {_mm(ctc_on)} mm with "
        f"it, {_mm(ctc_off)} mm without) and {moved('pdc') * 100:.1f} % for the PDC."
    )


#: the renderers of docs/robustness.md, by region name
ROBUSTNESS_RENDERERS: dict[str, Callable[..., str]] = {
    "robustness-studies": render_robustness_studies,
    "robustness-grid": render_robustness_grid,
    "robustness-ratio": render_robustness_ratio,
    "robustness-answer": render_robustness_answer,
    "robustness-margin": render_robustness_margin,
    "robustness-kt": render_robustness_kt,
    "robustness-kt-text": render_robustness_kt_text,
    "robustness-mc": render_robustness_mc,
    "robustness-mc-payload": render_robustness_mc_payload,
    "robustness-preview": render_robustness_preview,
    "robustness-preview-text": render_robustness_preview_text,
}


#: the renderers, by region name
RENDERERS: dict[str, Callable[..., str]] = {
    "eps-iae": render_eps_iae,
    "eps-isv": render_eps_isv,
    "eps-diverged": render_eps_diverged,
    "feedthrough": render_feedthrough,
    "eps-feedthrough": render_eps_feedthrough,
    "margin": render_margin,
    "margin-limits": render_margin_limits,
    "convergence": render_convergence,
    "sample-period": render_sample_period,
    "first-divergence": render_first_divergence,
    "coupling": render_coupling,
    "table1": render_table1,
    "table1-tracking": render_table1_tracking,
    "preview": render_preview,
    "reproduction-eps": render_reproduction_eps,
    "real-time": render_real_time,
    "fault": render_fault,
    "importers": render_importers,
    "importers-compare": render_importers_compare,
    "readme-reproduction": render_readme_reproduction,
    "controllers-fine-step": render_controllers_fine_step,
    "controllers-sweep": render_controllers_sweep,
    "controllers-default": render_controllers_default,
    "controllers-objectives": render_controllers_objectives,
    "controllers-margins": render_controllers_margins,
    "controllers-stiff": render_controllers_stiff,
    "bench-sweep": render_bench_sweep,
    "bench-sweep-scale": render_bench_sweep_scale,
    **ROBUSTNESS_RENDERERS,
}

REGION = re.compile(
    r"(?P<open><!-- generated: (?P<name>[\w-]+) \((?P<cmd>[^)]*)\) -->\n)"
    r"(?P<body>.*?)"
    r"(?P<close>\n?<!-- end generated: (?P=name) -->)",
    re.DOTALL,
)


def regions(text: str) -> list[tuple[str, str]]:
    """``[(name, body)]`` of the generated regions of a page, in order."""
    return [(m["name"], m["body"]) for m in REGION.finditer(text)]


def render_page(text: str, results: Path = RESULTS) -> str:
    """The page with every generated region rewritten from the stored files."""

    def sub(m: re.Match) -> str:
        name = m["name"]
        if name not in RENDERERS:
            raise KeyError(f"generated region {name!r} has no renderer ({', '.join(RENDERERS)})")
        return f"{m['open']}{RENDERERS[name](results)}\n<!-- end generated: {name} -->"

    return REGION.sub(sub, text)


def stale(root: Path = ROOT, results: Path = RESULTS) -> list[str]:
    """``page: region`` of every generated region that differs from its rendering."""
    out = []
    for page in PAGES:
        text = (root / page).read_text(encoding="utf-8")
        new = dict(regions(render_page(text, results)))
        out += [f"{page}: {n}" for n, body in regions(text) if new[n] != body]
    return out


def render_all(root: Path = ROOT, results: Path = RESULTS) -> list[str]:
    """Rewrite the pages; the pages changed."""
    changed = []
    for page in PAGES:
        path = root / page
        text = path.read_text(encoding="utf-8")
        new = render_page(text, results)
        if new != text:
            path.write_text(new, encoding="utf-8")
            changed.append(page)
    return changed


def _regenerate_importers(work: Path) -> int:
    """``regenerate --importers``: the comparisons into ``work``, stored, the pages rendered."""
    try:
        print(f"wrote {store_importers(work).relative_to(ROOT)}")
    except RegenerationError as e:
        print(f"regenerate: {e}; nothing stored", file=sys.stderr)
        return 1
    for page in render_all():
        print(f"rendered {page}")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    g = sub.add_parser("regenerate", help="rerun the studies and runs, store, render")
    g.add_argument("--work", type=Path, help="scratch folder for the runs (new or empty)")
    g.add_argument(
        "--inprocess",
        action="store_true",
        help="recompute only docs/controllers.md's in-process closed loops (seconds) and store them",
    )
    g.add_argument(
        "--runs",
        nargs="+",
        metavar="NAME",
        help="rerun only these of the paper's runs (not 'paper') and store them; nothing else",
    )
    g.add_argument(
        "--importers",
        action="store_true",
        help="rerun only the comparisons with the other importers (docs/using-the-fmus.md) "
        "into the scratch folder and store them",
    )
    g.add_argument(
        "--robustness",
        action="store_true",
        help="rerun the robustness studies instead (docs/robustness.md; 4383 runs, about 10 "
        "min on 2 idle cores): store robustness.json and robustness_cells.csv, draw the "
        "report's figures into docs/figures/, render",
    )
    sub.add_parser("render", help="rewrite the generated regions from docs/results/")
    sub.add_parser("check", help="exit 1 if a generated region differs from a rendering")
    a = p.parse_args(argv)
    if a.command == "check":
        bad = stale()
        for b in bad:
            print(f"stale: {b} (run: {COMMAND})", file=sys.stderr)
        return 1 if bad else 0
    if a.command == "regenerate":
        work = a.work
        if work is None:
            work = Path(tempfile.mkdtemp(prefix="docs-results-"))
        elif work.exists() and (not work.is_dir() or any(work.iterdir())):
            print(
                f"--work {work}: exists and is not an empty folder; give a new one "
                "(the runs go there, nothing in it is removed)",
                file=sys.stderr,
            )
            return 2
        if a.runs:
            allowed = [n for n in RUNS if n != "paper"]
            bad = [n for n in a.runs if n not in allowed]
            if bad:
                print(f"--runs {' '.join(bad)}: not a run of RUNS; allowed: {', '.join(allowed)} "
                      "('paper' and its repeats only with the whole regeneration)",
                      file=sys.stderr)  # fmt: skip
                return 2
        if a.robustness and (a.runs or a.inprocess or a.importers):
            print(
                "--robustness: give it alone (not with --runs, --inprocess or --importers)",
                file=sys.stderr,
            )
            return 2
        if a.importers and (a.runs or a.inprocess):
            print("--importers: give it alone (not with --runs or --inprocess)", file=sys.stderr)
            return 2
        if a.inprocess and not a.runs:
            print(f"wrote {store_inprocess().relative_to(ROOT)}")
            print(f"wrote {store_margins().relative_to(ROOT)}")
            for page in render_all():
                print(f"rendered {page}")
            return 0
        work.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        if a.importers:
            return _regenerate_importers(work)
        if a.runs:
            try:
                print(f"wrote {regenerate_runs(a.runs, work).relative_to(ROOT)}")
            except RegenerationError as e:
                print(f"regenerate: {e}; nothing stored", file=sys.stderr)
                return 1
            for page in render_all():
                print(f"rendered {page}")
            return 0
        try:
            times = run_robustness(work) if a.robustness else run_all(work)
        except RegenerationError as e:
            print(f"regenerate: {e}; nothing stored", file=sys.stderr)
            return 1
        if a.robustness:
            written = store_robustness(work, times)
        else:
            written = [
                *store(work),
                store_inprocess(),
                store_margins(),
                *copy_figures(work),
                draw_margin(),
            ]
        for f in written:
            print(f"wrote {f.relative_to(ROOT)}")
        steps = ", ".join(f"{k} {v:.0f} s" for k, v in times.items())
        print(f"runs in {work}: {steps}; {time.perf_counter() - t0:.0f} s in all")
    for page in render_all():
        print(f"rendered {page}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
