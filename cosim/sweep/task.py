"""One run of a study: the task a worker executes.

A task is a JSON-able dict (:func:`make_task`): the base scenario's path, the run's
overrides, the signals to save and the study's ``[metrics]``. :func:`run_in_process` runs it
and returns one flat row: the run's id and parameters, the master's metrics and the
scenario's post-processing metrics (no plots), the status and the wall time; it never raises
for a failing run.
"""

from __future__ import annotations

import contextlib
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any

from ..fmi.files import process_tmp_dir
from ..observer.postprocess import call_hook
from .journal import clean_number
from .study import Run, Study, apply_overrides, with_parameter_sets

__all__ = ["make_task", "run_in_process", "signal_metric", "base_scenario"]


_SCENARIO_CACHE: dict[tuple[str, float], Any] = {}


def base_scenario(path: str, allow_hooks: bool = False):
    """The study's base scenario, loaded once per file version in this process;
    ``allow_hooks``: ``cosim sweep --allow-hooks`` (an SSP's hooks allowed)."""
    from .. import scenario as sc

    sc.allow_data_file_hooks(allow_hooks)
    p = Path(path)
    key = (str(p.resolve()), p.stat().st_mtime)
    if key not in _SCENARIO_CACHE:
        _SCENARIO_CACHE.clear()
        _SCENARIO_CACHE[key] = sc.load(p)
    return _SCENARIO_CACHE[key]


def _scalar(value: Any) -> bool:
    return value is None or isinstance(value, (bool, int, float, str))


def run_in_process(task: dict) -> dict:
    """Run one co-simulation in this process; never raises for a failing run.

    ``task``: ``{"run_id", "index", "scenario": path, "overrides": {...}, "signals": [...]}``.
    Returns ``{"row": {...}, "signals": {"time": array, name: array, ...} | None}``."""
    from ..algorithm import execution
    from ..scenario import ScenarioError

    t0 = time.perf_counter()
    row: dict[str, Any] = {
        "run_id": task["run_id"],
        "index": task["index"],
        **task["overrides"],
        "status": "error",
        "message": "",
    }
    signals = None
    try:
        s = apply_overrides(
            base_scenario(task["scenario"], task.get("allow_hooks", False)), task["overrides"]
        )
        with_parameter_sets(s, task.get("parameter_sets"))  # cosim sweep --parameters
        if not _with_designs(s, task, row):
            row["wall_time_s"] = time.perf_counter() - t0
            return {"row": row, "signals": None}
        result = execution.run(s)
        _note_replaced(s, row)
        for k, v in result.metrics().items():
            if k == "wall_time_s":
                row["sim_wall_time_s"] = v
            elif _scalar(v):
                row[k] = clean_number(v)
        if not getattr(result, "initialized", True):
            # the FMUs refused their values: nothing ran, so no metric (empty in the tables,
            # not the 0.0 of an empty record, which would read as a perfect run)
            row["wall_time_s"] = time.perf_counter() - t0
            return {"row": row, "signals": None}
        _hook_metrics(s, result, row)
        for mname, m in (task.get("metrics") or {}).items():
            if mname in row:  # a hook's metric of that name: kept, never replaced
                row["message"] = "; ".join(
                    filter(
                        None,
                        [
                            row.get("message"),
                            f"[metrics] {mname}: the scenario's postprocess hook "
                            f"gives a metric of that name; the hook's value is kept (rename the "
                            f"study's metric)",
                        ],
                    )
                )
                continue
            row[mname] = signal_metric(result, m)
        names = task.get("signals") or []
        if names:
            signals = {"time": result.time.copy()}
            for n in names:
                signals[n] = result[n].copy()
    except ScenarioError as e:
        row["status"], row["message"] = "error", f"bad scenario: {e}"
    except Exception as e:  # noqa: BLE001 - a run's failure is a row, not a crash
        tb = traceback.format_exc(limit=4)
        row["status"], row["message"] = "error", f"{type(e).__name__}: {e}\n{tb}"
    row["wall_time_s"] = time.perf_counter() - t0
    return {"row": row, "signals": signals}


def _with_designs(s, task: dict, row: dict) -> bool:
    """The run's designs (computed by the process that took the run:
    :func:`cosim.sweep.designs.designs_for_task`) added to ``s``; False, with the row's
    status and message, when a design failed (an infeasible specification)."""
    from .designs import apply_designs, designs_for_task

    if not task.get("designs"):
        return True
    found = task.get("design")
    if found is None:  # not computed by the caller (run_in_process called directly)
        found = designs_for_task(task, s)
    if found.get("error"):
        row["status"], row["message"] = "error", found["error"]
        row.update({f"design.{inst}": label for inst, label in found.get("failed", {}).items()})
        return False
    apply_designs(s, found.get("values") or {}, row)
    return True


def _note_replaced(s, row: dict) -> None:
    """The values of a design a run's own override replaced, in the row's message."""
    notes = [
        f"{ps.label}: {ps.instance}.{name} not applied, {by} is stronger"
        for ps in s.parameter_sets
        if ps.origin == "design"
        for name, by in ps.replaced.items()
    ]
    if notes:
        row["message"] = "; ".join(filter(None, [row.get("message"), *notes]))


def _hook_metrics(s, result, row: dict) -> None:
    """The scenario's postprocess hooks' metrics into ``row`` (flat); a failing hook is
    reported in the row's message and makes its status error."""
    from ..scenario import load_hook

    errors = []
    # a hook may write files: a scratch directory, made only when there are hooks (in
    # the process's own directory: removed with it, also when a killed worker leaves it)
    with (
        tempfile.TemporaryDirectory(prefix="sweep-run-", dir=process_tmp_dir())
        if s.postprocess
        else contextlib.nullcontext("")
    ) as tmp:
        for spec in s.postprocess:
            try:
                extra = call_hook(
                    load_hook(spec, s.base_dir), result, Path(tmp), plots=False, scenario=s
                )
            except Exception as e:  # noqa: BLE001 - reported in the row
                errors.append(f"postprocess hook {spec}: {type(e).__name__}: {e}")
                continue
            for k, v in extra.items():
                # a row is flat: a table of metrics becomes key_subkey (units: text)
                if isinstance(v, dict) and k not in ("units",):
                    for k2, v2 in v.items():
                        if _scalar(v2):
                            row[f"{k}_{k2}"] = clean_number(v2)
                elif _scalar(v):
                    row[k] = clean_number(v)
    if errors:
        row["message"] = "; ".join(filter(None, [row.get("message"), *errors]))
        if row["status"] == "ok":
            row["status"] = "error"


def signal_metric(result, spec: dict) -> float | None:
    """A ``[metrics]`` entry of the study on a run's recorded signals; None if a signal is
    not recorded in this run (e.g. a variant without it) or nothing is left after ``after``."""
    import numpy as np

    try:
        sig = [np.asarray(result[n], dtype=float) for n in spec["signals"]]
    except KeyError:
        return None
    t = np.asarray(result.time, dtype=float)
    keep = t >= (spec.get("after") or -np.inf) - 1e-12
    t = t[keep]
    sig = [s[keep] for s in sig]
    if len(t) == 0:
        return None
    x = sig[0] - sig[1] if len(sig) == 2 else sig[0]
    op = spec["op"]
    if op in ("rms", "rms_diff"):
        if len(t) < 2:
            return float(abs(x[0]))
        return float(np.sqrt(np.trapezoid(x * x, t) / (t[-1] - t[0])))
    if op in ("max_abs", "max_abs_diff"):
        return float(np.max(np.abs(x)))
    if op == "mean":
        return float(np.trapezoid(x, t) / (t[-1] - t[0])) if len(t) > 1 else float(x[0])
    if op in ("rms_increment", "max_abs_increment"):  # change between record points
        d = np.diff(x)
        if len(d) == 0:
            return None
        return float(np.sqrt(np.mean(d * d))) if op == "rms_increment" else float(np.max(np.abs(d)))
    if op == "final":
        return float(x[-1])
    if op == "integral_abs":
        return float(np.trapezoid(np.abs(x), t))
    raise ValueError(op)


def make_task(study: Study, run: Run, isolation: str | None = None) -> dict:
    from ..scenario import data_file_hooks_allowed

    return {
        "run_id": run.id,
        "index": run.index,
        "scenario": str(study.scenario_path.resolve()),
        "overrides": dict(run.overrides),
        "signals": study.signals,
        "metrics": study.metrics,
        "isolation": isolation or study.isolation,
        "timeout": study.timeout,
        # `cosim sweep --allow-hooks`: the workers load an SSP's hooks as the parent did
        "allow_hooks": data_file_hooks_allowed(),
        # the instances designed per run (docs/sweep.md "Design inputs in a grid")
        "designs": study.designs,
        # `cosim sweep --parameters`: [instance, file, sha256], read again by each run
        "parameter_sets": study.parameter_sets,
    }
