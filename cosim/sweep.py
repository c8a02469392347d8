"""``cosim sweep``: run a study (many co-simulations) on Dask, resumably.

    cosim sweep studies/smoke.toml                               # a LocalCluster on this machine
    cosim sweep studies/eps.toml --scheduler tcp://10.0.0.5:8786 # an existing cluster
    cosim sweep studies/eps.toml --output-dir out/eps --force     # a changed study, start over

One run = (base scenario, override dict) -> :func:`execute_run`, a pure function executed in a
Dask worker process, that returns one flat row: the run's id and parameters, the master's and
the scenario's post-processing metrics (no plots), the status, the wall time and the worker.

The client appends every finished row to ``runs.jsonl`` (the journal, fsync'ed) and rewrites
``sweep.csv`` and ``sweep.parquet`` from it, so an interrupted sweep loses no finished run;
re-running the same study into the same directory skips the runs already in the journal.
``study.json`` holds the study's hash: a changed study is refused (exit 2) unless ``--force``,
which moves the old results aside to ``previous-<time>/``.

Isolation: by default every run is a child process of the worker (``isolation =
"subprocess"``): a segfaulting FMU or a hung one (``timeout``) fails that run only, and
pythonfmu's process-wide caches start fresh each run. ``isolation = "worker"`` runs in the
worker process itself (less overhead; a crash then kills the worker, and Dask reschedules its
tasks, see docs/sweep.md). Killed workers are handled by Dask: their tasks are rescheduled;
the client keeps one row per run id.

Exit status: 0 every run finished ``ok`` or ``diverged`` (divergence is a result of a study);
1 some run ended in ``error``/``crashed``/``timeout``, or the sweep was interrupted; 2 bad
input (study, scenario, output directory, scheduler address).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from pathlib import Path
from typing import Any, Iterable

from .study import Run, Study, StudyError, apply_overrides, load_study

__all__ = ["add_arguments", "main", "execute_run", "run_in_process", "sweep", "read_journal",
           "finished_rows", "write_tables", "make_plots", "convergence_analysis", "OUTPUT_FILES"]

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2

JOURNAL = "runs.jsonl"
#: How often a run whose result was lost with its worker is submitted again.
LOST_RESUBMITS = 3
MANIFEST = "study.json"
SWEEP_CSV = "sweep.csv"
SWEEP_PARQUET = "sweep.parquet"
SIGNALS_DIR = "runs"
PLOTS_DIR = "plots"
OUTPUT_FILES = (JOURNAL, MANIFEST, SWEEP_CSV, SWEEP_PARQUET, "study.toml", SIGNALS_DIR,
                PLOTS_DIR, "convergence.csv", "convergence.json")

RUN_STATUSES = ("ok", "diverged", "error", "crashed", "timeout")
FAILED = ("error", "crashed", "timeout")
"""statuses that count as failures (and are re-run by --retry-failed)"""

_FIRST_COLUMNS = ("run_id", "index")
_LAST_COLUMNS = ("status", "message", "failed_instance", "stop_time", "steps",
                 "sim_wall_time_s", "wall_time_s", "worker", "host", "pid", "finished_at")


# --------------------------------------------------------------------------------------
# one run (in the worker)


_SCENARIO_CACHE: dict[tuple[str, float], Any] = {}


def _base_scenario(path: str):
    from . import scenario as sc

    p = Path(path)
    key = (str(p.resolve()), p.stat().st_mtime)
    if key not in _SCENARIO_CACHE:
        _SCENARIO_CACHE.clear()
        _SCENARIO_CACHE[key] = sc.load(p)
    return _SCENARIO_CACHE[key]


def _accepted_kwargs(func, **candidates) -> dict:
    import inspect

    try:
        params = inspect.signature(func).parameters
    except (TypeError, ValueError):
        return {}
    if any(p.kind == p.VAR_KEYWORD for p in params.values()):
        return candidates
    return {k: v for k, v in candidates.items() if k in params}


def _scalar(value: Any) -> bool:
    return value is None or isinstance(value, (bool, int, float, str))


def _clean_number(value: Any) -> Any:
    try:
        import numpy as np

        if isinstance(value, np.generic):
            value = value.item()
    except ImportError:  # pragma: no cover
        pass
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def run_in_process(task: dict) -> dict:
    """Run one co-simulation in this process; never raises for a failing run.

    ``task``: ``{"run_id", "index", "scenario": path, "overrides": {...}, "signals": [...]}``.
    Returns ``{"row": {...}, "signals": {"time": array, name: array, ...} | None}``."""
    from . import master
    from .scenario import ScenarioError, load_hook

    t0 = time.perf_counter()
    row: dict[str, Any] = {"run_id": task["run_id"], "index": task["index"],
                           **task["overrides"], "status": "error", "message": ""}
    signals = None
    try:
        s = apply_overrides(_base_scenario(task["scenario"]), task["overrides"])
        result = master.run(s)
        for k, v in result.metrics().items():
            if k == "wall_time_s":
                row["sim_wall_time_s"] = v
            elif _scalar(v):
                row[k] = _clean_number(v)
        errors = []
        with tempfile.TemporaryDirectory(prefix="cosim-sweep-run-") as tmp:
            for spec in s.postprocess:
                try:
                    hook = load_hook(spec, s.base_dir)
                    extra = hook(result, Path(tmp), **_accepted_kwargs(hook, plots=False,
                                                                        scenario=s))
                except Exception as e:  # noqa: BLE001 - reported in the row
                    errors.append(f"postprocess hook {spec}: {type(e).__name__}: {e}")
                    continue
                for k, v in (extra or {}).items() if isinstance(extra, dict) else ():
                    if k in ("status", "stop_time", "wall_time_s", "steps"):
                        continue
                    if isinstance(v, dict) and k not in ("units",):
                        for k2, v2 in v.items():
                            if _scalar(v2):
                                row[f"{k}_{k2}"] = _clean_number(v2)
                    elif _scalar(v):
                        row[k] = _clean_number(v)
        if errors:
            row["message"] = "; ".join(filter(None, [row.get("message"), *errors]))
            if row["status"] == "ok":
                row["status"] = "error"
        for mname, m in (task.get("metrics") or {}).items():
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
        return float(np.sqrt(np.mean(d * d))) if op == "rms_increment" else \
            float(np.max(np.abs(d)))
    if op == "final":
        return float(x[-1])
    if op == "integral_abs":
        return float(np.trapezoid(np.abs(x), t))
    raise ValueError(op)


def _watch_parent(ppid: int) -> None:
    """In a run subprocess: exit as soon as the worker that started us is gone."""

    def loop():
        while True:
            time.sleep(0.5)
            if os.getppid() != ppid:
                os._exit(3)

    threading.Thread(target=loop, daemon=True, name="cosim-parent-watch").start()


def _child_main(task_file: str, result_file: str, ppid: int) -> int:
    """Entry point of a run subprocess (``python -m cosim.sweep --execute ...``)."""
    _watch_parent(ppid)
    task = json.loads(Path(task_file).read_text())
    out = run_in_process(task)
    import numpy as np

    sig = out.pop("signals")
    if sig is not None:
        np.savez(result_file + ".npz", **sig)
        out["signals_file"] = result_file + ".npz"
    tmp = result_file + ".tmp"
    Path(tmp).write_text(json.dumps(out, default=str))
    os.replace(tmp, result_file)
    return 0


def _describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f"killed by signal {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit status {code}"


PRELOAD = ("numpy", "fmpy", "fmpy.fmi2", "cosim.master", "cosim.study", "cosim.results")
"""Modules the fork server imports once, so that a run's process starts warm."""


def _fork_server_main() -> int:
    """``python -m cosim.sweep --fork-server``: a single-threaded helper of one worker.

    Reads one JSON request per line on stdin (``{"task", "result", "log"}`` file names), forks
    a child per request that runs it, and answers ``{"pid": ...}`` at once, then
    ``{"pid": ..., "code": exit status or -signal}`` when the child ends. Exits when stdin
    closes (its worker is gone)."""
    import importlib

    proto = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # anything printed by the preloaded modules goes to stderr
    for m in PRELOAD:
        try:
            importlib.import_module(m)
        except Exception:  # noqa: BLE001 - the child imports it again and reports
            pass
    me = os.getpid()
    worker = os.getppid()
    current = {"pid": None}

    def watch():  # the worker is gone (killed): kill the run and exit
        while True:
            time.sleep(0.5)
            if os.getppid() != worker:
                pid = current["pid"]
                if pid:
                    try:
                        os.kill(pid, signal.SIGKILL)
                    except OSError:
                        pass
                _remove_all_unzipped()
                os._exit(0)

    threading.Thread(target=watch, daemon=True, name="cosim-worker-watch").start()
    try:
        _serve(proto, me, current)
    except (BrokenPipeError, KeyboardInterrupt):  # the worker is gone
        pass
    finally:
        _remove_all_unzipped()
    return 0


def _remove_all_unzipped() -> None:
    try:
        from . import master

        master.remove_unzipped()
    except Exception:  # noqa: BLE001
        pass


def _pre_extract(task_file: str) -> None:
    """In the fork server: unzip the run's FMUs once (cosim.master keeps one directory per FMU
    for the process), so that the forked runs inherit them instead of unzipping each time."""
    try:
        from . import master

        task = json.loads(Path(task_file).read_text())
        s = apply_overrides(_base_scenario(task["scenario"]), task["overrides"])
        for f in s.fmus.values():
            if f.path.exists():
                master.unzip_fmu(f.path)
    except Exception:  # noqa: BLE001 - the run itself reports any problem
        pass


_INHERITED: dict = {}


def _own_unzipped_only() -> None:
    """In a forked run: note the unzipped FMUs inherited from the fork server (shared: never
    removed by the run)."""
    from .fmi.files import unzip_roots, unzipped_dirs

    _INHERITED["roots"] = unzip_roots()
    _INHERITED["dirs"] = unzipped_dirs()


def _remove_own_unzipped() -> None:
    """Before a forked run exits (os._exit skips atexit): remove what it unzipped itself."""
    from .fmi.files import unzip_roots, unzipped_dirs

    for d in unzipped_dirs() - _INHERITED.get("dirs", set()):
        shutil.rmtree(d, ignore_errors=True)
    for root in unzip_roots():
        if root not in _INHERITED.get("roots", []):
            shutil.rmtree(root, ignore_errors=True)


def _serve(proto, me: int, current: dict) -> None:
    for line in sys.stdin:
        try:
            req = json.loads(line)
        except json.JSONDecodeError:
            continue
        _pre_extract(req["task"])
        pid = os.fork()
        if pid == 0:  # the run's process
            code = 70
            try:
                _own_unzipped_only()
                fd = os.open(req["log"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
                os.dup2(fd, 1)
                os.dup2(fd, 2)
                os.close(fd)
                sys.stdin.close()
                os.setsid()
                code = _child_main(req["task"], req["result"], me)
            except BaseException:  # noqa: BLE001
                traceback.print_exc()
            finally:
                try:
                    _remove_own_unzipped()
                    sys.stdout.flush()
                    sys.stderr.flush()
                finally:
                    os._exit(code)
        current["pid"] = pid
        proto.write(json.dumps({"pid": pid}) + "\n")
        _, status = os.waitpid(pid, 0)
        current["pid"] = None
        code = os.waitstatus_to_exitcode(status)
        proto.write(json.dumps({"pid": pid, "code": code}) + "\n")


class _ForkServer:
    """The worker's side of the fork server (one per worker process, started lazily)."""

    def __init__(self):
        self.proc = None
        self.lock = threading.Lock()

    def _start(self) -> None:
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[1])
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [root, env.get("PYTHONPATH")]))
        self.proc = subprocess.Popen([sys.executable, "-m", "cosim.sweep", "--fork-server"],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     env=env, text=True, bufsize=1)

    def _read(self, timeout: float | None) -> dict | None:
        import select

        fd = self.proc.stdout
        if timeout is not None:
            ready, _, _ = select.select([fd], [], [], max(0.0, timeout))
            if not ready:
                return None
        line = fd.readline()
        if not line:
            raise EOFError("the fork server exited")
        return json.loads(line)

    def run(self, task_file: str, result_file: str, log_file: str,
            timeout: float | None) -> tuple[int | None, bool]:
        """Run one request; returns (exit code, timed out)."""
        with self.lock:
            for attempt in (0, 1):
                if self.proc is None or self.proc.poll() is not None:
                    self._start()
                try:
                    self.proc.stdin.write(json.dumps({"task": task_file, "result": result_file,
                                                      "log": log_file}) + "\n")
                    self.proc.stdin.flush()
                    pid = self._read(30.0)["pid"]
                    break
                except (OSError, EOFError, TypeError, json.JSONDecodeError):
                    self.close()
                    if attempt:
                        raise
            deadline = None if not timeout else time.monotonic() + timeout
            while True:
                left = None if deadline is None else deadline - time.monotonic()
                try:
                    msg = self._read(left)
                except (OSError, EOFError, json.JSONDecodeError):
                    self.close()
                    return None, False
                if msg is None:  # timed out
                    try:
                        os.kill(pid, signal.SIGKILL)
                    except ProcessLookupError:
                        pass
                    self._read(30.0)
                    return None, True
                if msg.get("pid") == pid and "code" in msg:
                    return int(msg["code"]), False

    def close(self) -> None:
        if self.proc is not None:
            try:
                self.proc.stdin.close()
            except OSError:
                pass
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
            self.proc = None


_FORK_SERVER = _ForkServer()


def _run_subprocess(task: dict) -> dict:
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="cosim-sweep-") as tmp:
        task_file = os.path.join(tmp, "task.json")
        result_file = os.path.join(tmp, "result.json")
        log_file = os.path.join(tmp, "output.log")
        Path(task_file).write_text(json.dumps(task))
        timeout = task.get("timeout") or None
        code, timed_out = _FORK_SERVER.run(task_file, result_file, log_file, timeout)
        if not timed_out and code == 0 and os.path.exists(result_file):
            out = json.loads(Path(result_file).read_text())
            sig_file = out.pop("signals_file", None)
            out["signals"] = None
            if sig_file:
                import numpy as np

                with np.load(sig_file) as z:
                    out["signals"] = {k: z[k].copy() for k in z.files}
            out["row"]["wall_time_s"] = time.perf_counter() - t0
            return out
        tail = ""
        if os.path.exists(log_file):
            tail = Path(log_file).read_bytes()[-1500:].decode("utf-8", "replace").strip()
        if timed_out:
            status = "timeout"
            message = f"the run exceeded the timeout of {timeout:g} s and was killed"
        else:
            status = "crashed"
            message = ("the run process died (" +
                       (_describe_exit(code) if code is not None else "fork server lost") + ")")
        if tail:
            message += f"; its last output: {tail}"
        row = {"run_id": task["run_id"], "index": task["index"], **task["overrides"],
               "status": status, "message": message, "wall_time_s": time.perf_counter() - t0}
        return {"row": row, "signals": None}


def execute_run(task: dict) -> dict:
    """The function a Dask worker executes for one run (see :func:`run_in_process`).

    ``task["isolation"]``: ``"subprocess"`` (a child process per run) or ``"worker"``."""
    if task.get("isolation", "subprocess") == "subprocess":
        out = _run_subprocess(task)
    else:
        out = run_in_process(task)
    row = out["row"]
    try:
        from distributed import get_worker

        row["worker"] = get_worker().address
    except Exception:  # noqa: BLE001 - not in a Dask worker
        row["worker"] = "local"
    row["host"] = socket.gethostname()
    row["pid"] = os.getpid()
    row["finished_at"] = time.strftime("%Y-%m-%dT%H:%M:%S")
    return out


def make_task(study: Study, run: Run, isolation: str | None = None) -> dict:
    return {"run_id": run.id, "index": run.index, "scenario": str(study.scenario_path.resolve()),
            "overrides": dict(run.overrides), "signals": study.signals,
            "metrics": study.metrics,
            "isolation": isolation or study.isolation, "timeout": study.timeout}


# --------------------------------------------------------------------------------------
# journal and tables (in the client)


def _json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    value = _clean_number(value)
    if isinstance(value, Path):
        return str(value)
    return value


class Journal:
    """``runs.jsonl``: one JSON row per finished run, appended and fsync'ed."""

    def __init__(self, path: Path):
        self.path = Path(path)

    def append(self, row: dict) -> None:
        line = json.dumps(_json_safe(row), allow_nan=False)
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(line + "\n")
            f.flush()
            os.fsync(f.fileno())


def read_journal(path: Path) -> list[dict]:
    """Every row of a journal; a truncated last line (an interrupted write) is ignored."""
    path = Path(path)
    if not path.exists():
        return []
    rows = []
    for line in path.read_text(encoding="utf-8").splitlines():
        line = line.strip()
        if not line:
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return rows


def finished_rows(rows: Iterable[dict]) -> dict[str, dict]:
    """run id -> its latest row."""
    out: dict[str, dict] = {}
    for r in rows:
        if r.get("run_id"):
            out[r["run_id"]] = r
    return out


def _table(study: Study, rows: dict[str, dict]):
    import pandas as pd

    ids = {r.id: r for r in study.runs}
    records = [rows[i] for i in ids if i in rows]
    records += [r for i, r in rows.items() if i not in ids]  # (cannot happen: hash checked)
    df = pd.DataFrame.from_records(records)
    if df.empty:
        df = pd.DataFrame(columns=list(_FIRST_COLUMNS) + study.parameters + ["status"])
    params = [p for p in study.parameters if p in df.columns]
    last = [c for c in _LAST_COLUMNS if c in df.columns]
    first = [c for c in _FIRST_COLUMNS if c in df.columns]
    metrics = [c for c in df.columns if c not in set(first) | set(params) | set(last)]
    last_meta = [c for c in last if c not in ("status", "message")]
    cols = first + params + (["status"] if "status" in df else []) + metrics + \
        (["message"] if "message" in df else []) + last_meta
    df = df[cols]
    if "index" in df and len(df):
        df = df.sort_values("index", kind="stable").reset_index(drop=True)
    return df


def _atomic(path: Path, write) -> None:
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    os.replace(tmp, path)


def write_tables(study: Study, out: Path, rows: dict[str, dict] | None = None):
    """Rewrite ``sweep.csv`` and ``sweep.parquet`` from the journal; returns the DataFrame."""
    import pandas as pd

    out = Path(out)
    if rows is None:
        rows = finished_rows(read_journal(out / JOURNAL))
    df = _table(study, rows)
    _atomic(out / SWEEP_CSV, lambda p: df.to_csv(p, index=False))
    pq = df.copy()
    for c in pq.columns:
        if pq[c].dtype == object:
            kinds = {type(v) for v in pq[c] if v is not None and not (isinstance(v, float)
                                                                     and math.isnan(v))}
            if len(kinds) > 1 or (kinds and not kinds <= {str, bool}):
                if kinds <= {int, float}:
                    pq[c] = pd.to_numeric(pq[c])
                else:
                    pq[c] = pq[c].map(lambda v: None if v is None else str(v))
    _atomic(out / SWEEP_PARQUET, lambda p: pq.to_parquet(p, index=False))
    return df


# --------------------------------------------------------------------------------------
# the output directory


def _describe_change(old: dict, new: dict) -> str:
    parts = []
    if old.get("scenario") != new.get("scenario"):
        parts.append(f"base scenario {old.get('scenario')} -> {new.get('scenario')}")
    elif old.get("scenario_sha256") != new.get("scenario_sha256"):
        parts.append(f"the base scenario file {new.get('scenario')} has changed")
    o, n = set(old.get("runs", [])), set(new.get("runs", []))
    if o != n:
        parts.append(f"{len(n - o)} run(s) added, {len(o - n)} removed")
    if old.get("save") != new.get("save"):
        parts.append(f"saved signals {old.get('save')} -> {new.get('save')}")
    return "; ".join(parts) or "the study definition differs"


def prepare_output(study: Study, out: Path, force: bool) -> None:
    """Create the output directory and its manifest; refuse a different study (StudyError)
    unless ``force``, which moves the old results to ``previous-<time>/``."""
    from .results import check_writable

    out = Path(out)
    try:
        check_writable(out)
    except OSError as e:
        raise StudyError(str(e)) from None
    manifest = out / MANIFEST
    fingerprint = study.fingerprint()
    h = study.hash()
    old = None
    if manifest.exists():
        try:
            old = json.loads(manifest.read_text())
        except (OSError, json.JSONDecodeError):
            old = {"hash": "unreadable"}
    elif (out / JOURNAL).exists():
        old = {"hash": "unknown (no study.json)"}
    if old is not None and old.get("hash") != h:
        change = _describe_change(old.get("fingerprint", {}), fingerprint) \
            if "fingerprint" in old else "the directory's study is unknown"
        if not force:
            raise StudyError(
                f"{out} holds the results of a different study (hash {old.get('hash')}, this "
                f"study {h}: {change}). Refusing to mix them: choose another --output-dir, or "
                f"pass --force to move the old results to {out}/previous-<time>/ and start "
                f"afresh.")
        stamp = time.strftime("%Y%m%d-%H%M%S")
        dest = out / f"previous-{stamp}"
        dest.mkdir()
        for name in OUTPUT_FILES:
            if (out / name).exists():
                shutil.move(str(out / name), str(dest / name))
        print(f"cosim sweep: --force: the previous results moved to {dest}", file=sys.stderr)
        old = None
    if old is None:
        info = {"hash": h, "name": study.name, "study_file": str(study.path.resolve()),
                "created": time.strftime("%Y-%m-%dT%H:%M:%S"), "n_runs": len(study.runs),
                "parameters": study.parameters, "swept": study.swept,
                "fingerprint": fingerprint,
                "runs": [{"run_id": r.id, "index": r.index, "overrides": r.overrides}
                         for r in study.runs]}
        _atomic(manifest, lambda p: p.write_text(json.dumps(_json_safe(info), indent=1) + "\n"))
        try:
            shutil.copyfile(study.path, out / "study.toml")
        except OSError:
            pass


# --------------------------------------------------------------------------------------
# execution


def local_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover
        return os.cpu_count() or 1


class _Progress:
    def __init__(self, total: int, quiet: bool):
        self.counts = {s: 0 for s in RUN_STATUSES}
        self.bar = None
        if not quiet and total:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="run", file=sys.stderr, dynamic_ncols=True,
                            desc="sweep", disable=None)

    def update(self, status: str) -> None:
        self.counts[status] = self.counts.get(status, 0) + 1
        if self.bar is not None:
            failed = sum(self.counts.get(s, 0) for s in FAILED)
            self.bar.set_postfix_str(f"ok {self.counts['ok']}, diverged "
                                     f"{self.counts['diverged']}, failed {failed}",
                                     refresh=False)
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class _Sink:
    """Receives finished runs: journal, signals, periodic table rewrites, progress."""

    def __init__(self, study: Study, out: Path, rows: dict[str, dict], progress: _Progress,
                 every: float = 1.0):
        self.study, self.out, self.rows, self.progress = study, Path(out), rows, progress
        self.journal = Journal(self.out / JOURNAL)
        self.every = every
        self.last_write = 0.0
        self.done: list[str] = []

    def add(self, out: dict) -> None:
        row = out["row"]
        sig = out.get("signals")
        if sig is not None:
            import numpy as np

            d = self.out / SIGNALS_DIR
            d.mkdir(exist_ok=True)
            _atomic(d / f"{row['run_id']}.npz",
                    lambda p: np.savez(open(p, "wb"), **sig))
        self.journal.append(row)
        self.rows[row["run_id"]] = row
        self.done.append(row["run_id"])
        self.progress.update(row.get("status", "error"))
        now = time.monotonic()
        if now - self.last_write >= self.every:
            self.flush()

    def flush(self) -> None:
        write_tables(self.study, self.out, self.rows)
        self.last_write = time.monotonic()


def _failure_row(task: dict, exc: BaseException | None, what: str) -> dict:
    msg = f"{what}: {type(exc).__name__}: {exc}" if exc is not None else what
    row = {"run_id": task["run_id"], "index": task["index"], **task["overrides"],
           "status": "crashed", "message": msg, "worker": None}
    return {"row": row, "signals": None}


def run_serial(tasks: list[dict], sink: _Sink) -> None:
    """Run the tasks one by one in this process (``--serial``; no Dask)."""
    for task in tasks:
        sink.add(execute_run(task))


def run_dask(tasks: list[dict], sink: _Sink, client) -> None:
    from distributed import as_completed

    import importlib

    # by reference, also when this file runs as __main__ (python -m cosim.sweep)
    fn = importlib.import_module("cosim.sweep").execute_run
    token = f"{os.getpid()}-{time.time_ns() % 10**9}"
    futures = {}
    for task in tasks:
        fut = client.submit(fn, task, key=f"cosim-run-{task['run_id']}-{token}",
                            retries=task.get("retries", 0), pure=False)
        futures[fut] = task
    resubmitted: dict[str, int] = {}
    try:
        ac = as_completed(list(futures), with_results=True, raise_errors=False)
        for fut, res in ac:
            task = futures.pop(fut)
            if fut.status == "finished":
                sink.add(res)
            elif fut.status == "lost" and resubmitted.get(task["run_id"], 0) < LOST_RESUBMITS:
                # The run finished, but the worker holding its result died before we fetched
                # it (a killed worker): the run is deterministic, so run it again.
                n = resubmitted[task["run_id"]] = resubmitted.get(task["run_id"], 0) + 1
                again = client.submit(fn, task, key=f"cosim-run-{task['run_id']}-{token}-r{n}",
                                      retries=task.get("retries", 0), pure=False)
                futures[again] = task
                ac.add(again)
            else:
                exc = res[1] if isinstance(res, tuple) and len(res) == 3 else None
                sink.add(_failure_row(task, exc, f"the task {fut.status} on the cluster"))
            fut.release()
    finally:
        pending = [f for f in futures if f.status == "pending"]
        if pending:
            client.cancel(pending)


class _Cluster:
    """A Dask client: on an existing scheduler, or on a LocalCluster of worker processes."""

    def __init__(self, scheduler: str | None, workers: int | None, quiet: bool):
        self.scheduler, self.workers, self.quiet = scheduler, workers, quiet
        self.cluster = self.client = None

    def __enter__(self):
        import logging

        import dask
        from distributed import Client, LocalCluster

        if self.scheduler:
            try:
                self.client = Client(self.scheduler, timeout="20s")
            except (OSError, TimeoutError) as e:
                raise StudyError(f"--scheduler {self.scheduler}: cannot connect: {e}") from None
            return self.client
        with dask.config.set({"distributed.scheduler.allowed-failures": 3}):
            # dashboard off; the scheduler's HTTP endpoints (health, metrics) on a random
            # port of 127.0.0.1 instead of the default :8787
            self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1,
                                        processes=True, host="127.0.0.1",
                                        dashboard_address=None,
                                        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                                        silence_logs=logging.ERROR)
        self.client = Client(self.cluster)
        return self.client

    def __exit__(self, *exc):
        try:
            if self.client is not None:
                self.client.close(timeout=10)
        finally:
            if self.cluster is not None:
                self.cluster.close(timeout=20)
        return False

    def describe(self) -> str:
        if self.scheduler:
            n = len(self.client.scheduler_info().get("workers", {})) if self.client else 0
            return f"the cluster at {self.scheduler} ({n} workers)"
        return f"a local cluster of {self.workers} worker process(es)"


def sweep(study: Study, out: str | Path, *, scheduler: str | None = None,
          workers: int | None = None, force: bool = False, retry_failed: bool = False,
          isolation: str | None = None, serial: bool = False, plots: bool = True,
          quiet: bool = False, client=None) -> dict:
    """Run a study into ``out`` (resuming); returns a summary dict.

    ``client``: an existing ``distributed.Client`` to use (else ``scheduler`` or a
    LocalCluster of ``workers`` processes, default the machine's cores)."""
    out = Path(out)
    prepare_output(study, out, force)
    rows = finished_rows(read_journal(out / JOURNAL))
    ids = {r.id for r in study.runs}
    rows = {k: v for k, v in rows.items() if k in ids}
    skip = {k for k, v in rows.items() if not (retry_failed and v.get("status") in FAILED)}
    todo = [r for r in study.runs if r.id not in skip]
    tasks = []
    for r in todo:
        t = make_task(study, r, isolation)
        t["retries"] = study.retries
        tasks.append(t)
    summary = {"runs": len(study.runs), "skipped": len(study.runs) - len(todo),
               "to_run": len(todo), "output_dir": str(out), "interrupted": False}
    if not quiet:
        print(f"cosim sweep: study {study.name!r}: {len(study.runs)} runs, "
              f"{summary['skipped']} already done, {len(todo)} to run -> {out}",
              file=sys.stderr)
    progress = _Progress(len(tasks), quiet)
    sink = _Sink(study, out, rows, progress)
    t0 = time.perf_counter()
    old_term = None
    if threading.current_thread() is threading.main_thread():
        def on_term(signum, frame):
            raise KeyboardInterrupt

        old_term = signal.signal(signal.SIGTERM, on_term)
    try:
        if tasks:
            if serial:
                run_serial(tasks, sink)
            elif client is not None:
                run_dask(tasks, sink, client)
            else:
                n = workers or min(local_workers(), len(tasks))
                with _Cluster(scheduler, n, quiet) as c:
                    if not quiet:
                        where = f"the cluster at {scheduler}" if scheduler else \
                            f"a local cluster of {n} worker process(es)"
                        print(f"cosim sweep: running on {where}", file=sys.stderr)
                    run_dask(tasks, sink, c)
    except KeyboardInterrupt:
        summary["interrupted"] = True
    finally:
        progress.close()
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        # From the journal, not sink.rows: an interrupt can land between a row's journal
        # append and the in-memory update; the journal is what a resume trusts.
        df = write_tables(study, out)
    summary["wall_time_s"] = time.perf_counter() - t0
    summary["ran"] = len(sink.done)
    counts = df["status"].value_counts().to_dict() if "status" in df and len(df) else {}
    summary["status_counts"] = {k: int(v) for k, v in counts.items()}
    summary["missing"] = len(study.runs) - len(df)
    if plots and not summary["interrupted"] and len(df):
        try:
            summary["plots"] = [str(p) for p in make_plots(df, study, out / PLOTS_DIR)]
            if study.convergence:
                summary["convergence"] = convergence_analysis(df, study, out)
        except Exception as e:  # noqa: BLE001 - plots never lose results
            summary["plot_error"] = f"{type(e).__name__}: {e}"
    return summary


# --------------------------------------------------------------------------------------
# plots


_DEFAULT_METRICS = ("IAE", "IAE_tracking", "ISV", "max_radial_error")


def _numeric(values) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _label(key: str, value: Any) -> str:
    short = key.split(".")[-1]
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{short}={value:g}"
    return "" if value is None else f"{short}={value}"


def _labels(keys, values) -> str:
    return ", ".join(filter(None, (_label(k, v) for k, v in zip(keys, values))))


def _auto_log(values, ratio: float) -> bool:
    vals = [v for v in values if isinstance(v, (int, float)) and v == v]
    return bool(vals) and min(vals) > 0 and max(vals) / min(vals) >= ratio


def make_plots(df, study: Study, directory: Path) -> list[Path]:
    """Every metric against every swept numeric parameter, one line per combination of the
    other swept parameters (e.g. controller and payload). Non-ok runs are marked with x at
    the top of the axes. Returns the PNG paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.transforms as mtransforms

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    cfg = study.plots
    swept = [k for k in study.swept if k in df.columns]
    metrics = cfg.get("metrics") or [m for m in _DEFAULT_METRICS if m in df.columns] or \
        _metric_columns(df, study)
    metrics = [m for m in metrics if m in df.columns]
    if not metrics:
        return []
    xs = cfg.get("x") or [k for k in swept if _numeric(df[k].dropna().unique())
                          and df[k].nunique() > 1]
    paths = []
    for x in xs:
        if x not in df.columns:
            continue
        others = [k for k in swept if k != x]
        lines = cfg.get("lines") or others
        lines = [k for k in lines if k in others]
        facets = [k for k in others if k not in lines]
        facet_groups = df.groupby(facets, dropna=False, sort=False) if facets else \
            [((), df)]
        for fkey, fdf in facet_groups:
            fkey = fkey if isinstance(fkey, tuple) else (fkey,)
            nm = len(metrics)
            ncols = 2 if nm == 4 else min(nm, 3)
            nrows = math.ceil(nm / ncols)
            fig, axes = plt.subplots(nrows, ncols, figsize=(3.4 * ncols, 2.7 * nrows),
                                     squeeze=False, dpi=90)
            flat = list(axes.flat)
            for ax in flat[nm:]:
                ax.set_visible(False)
            axes = [flat[:nm]]
            groups = list(fdf.groupby(lines, dropna=False, sort=False)) if lines else \
                [((), fdf)]
            for lkey, ldf in groups:
                lkey = lkey if isinstance(lkey, tuple) else (lkey,)
                label = _labels(lines, lkey) or None
                ldf = ldf.sort_values(x)
                ok = ldf[ldf["status"] == "ok"]
                bad = ldf[ldf["status"] != "ok"]
                for ax, m in zip(axes[0], metrics):
                    line, = ax.plot(ok[x], ok[m], "o-", ms=3, lw=1.2, label=label)
                    if len(bad):
                        trans = mtransforms.blended_transform_factory(ax.transData,
                                                                      ax.transAxes)
                        ax.plot(bad[x], [0.97] * len(bad), "x", color=line.get_color(),
                                transform=trans, ms=6, clip_on=False)
            for ax, m in zip(axes[0], metrics):
                ax.set_xlabel(x)
                ax.set_ylabel(m)
                logx = cfg.get("logx", "auto")
                if logx is True or (logx == "auto" and _auto_log(df[x], 50)):
                    ax.set_xscale("log")
                logy = cfg.get("logy", "auto")
                if logy is True or (logy == "auto" and _auto_log(df[m].dropna(), 30)):
                    ax.set_yscale("log")
                ax.grid(True, which="both", alpha=0.3)
            title = f"{study.name}: metrics against {x}"
            if facets:
                title += " (" + _labels(facets, fkey) + ")"
            fig.suptitle(title + "  (x: run not ok)", fontsize=9)
            fig.tight_layout()
            if lines and len(groups) > 1:
                handles, labels = axes[0][0].get_legend_handles_labels()
                fig.legend(handles, labels, fontsize=7, loc="center left",
                           bbox_to_anchor=(1.0, 0.5), frameon=False)
            name = f"metrics_vs_{_slug(x)}"
            if facets:
                name += "_" + "_".join(_slug(_label(k, v)) for k, v in zip(facets, fkey))
            p = directory / f"{name}.png"
            fig.savefig(p, bbox_inches="tight")
            plt.close(fig)
            paths.append(p)
    return paths


_META = {"start_time", "stop_time", "steps", "sim_wall_time_s", "wall_time_s", "pid", "index"}


def _metric_columns(df, study: Study) -> list[str]:
    import pandas as pd

    params = set(study.parameters)
    return [c for c in df.columns if c not in params and c not in _META
            and pd.api.types.is_numeric_dtype(df[c]) and df[c].notna().any()]


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_=" else "_" for ch in str(text))


# --------------------------------------------------------------------------------------
# convergence


def _signal_error(run: dict, ref: dict, names: list[str]) -> float:
    import numpy as np

    t, tr = np.asarray(run["time"]), np.asarray(ref["time"])
    tt, tref = np.round(t, 12), np.round(tr, 12)
    common, i1, i2 = np.intersect1d(tt, tref, return_indices=True)
    err = 0.0
    for n in names:
        a, b = np.asarray(run[n]), np.asarray(ref[n])
        if len(common) >= max(2, len(t) // 2):
            d = np.abs(a[i1] - b[i2])
        else:
            d = np.abs(a - np.interp(t, tr, b))
        err = max(err, float(np.max(d)) if len(d) else math.nan)
    return err


def _fit_order(h, e) -> float | None:
    import numpy as np

    pts = [(a, b) for a, b in zip(h, e) if a > 0 and b > 0 and math.isfinite(b)]
    if len(pts) < 2:
        return None
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def convergence_analysis(df, study: Study, out: Path) -> dict:
    """Error of each run's saved signals against a fine-step reference, against the swept
    step (``[convergence] parameter``): ``convergence.csv``, ``convergence.json`` (fitted
    orders, the slope of log error against log step) and ``plots/convergence.png``."""
    import numpy as np
    import pandas as pd

    cfg = study.convergence
    p = cfg["parameter"]
    names = cfg["signals"]
    others = [k for k in study.swept if k != p and k in df.columns]
    group_keys = cfg.get("group") or others
    out = Path(out)
    records = []
    fits = {}
    groups = df.groupby(group_keys, dropna=False, sort=False) if group_keys else [((), df)]
    for gkey, gdf in groups:
        gkey = gkey if isinstance(gkey, tuple) else (gkey,)
        label = _labels(group_keys, gkey) or "all"
        ok = gdf[gdf["status"] == "ok"].sort_values(p)
        if ok.empty:
            continue
        ref_val = cfg.get("reference", "finest")
        ref_row = ok.iloc[0] if ref_val == "finest" else \
            ok[np.isclose(ok[p].astype(float), float(ref_val))].iloc[0]
        ref_file = out / SIGNALS_DIR / f"{ref_row['run_id']}.npz"
        if not ref_file.exists():
            continue
        with np.load(ref_file) as z:
            ref = {k: z[k] for k in z.files}
        hs, es = [], []
        for _, r in gdf.sort_values(p).iterrows():
            rec = {**{k: v for k, v in zip(group_keys, gkey)}, p: r[p], "run_id": r["run_id"],
                   "status": r["status"], "reference": r["run_id"] == ref_row["run_id"],
                   "error": math.nan}
            f = out / SIGNALS_DIR / f"{r['run_id']}.npz"
            if r["status"] == "ok" and f.exists() and not rec["reference"]:
                with np.load(f) as z:
                    rec["error"] = _signal_error({k: z[k] for k in z.files}, ref, names)
                hs.append(float(r[p]))
                es.append(rec["error"])
            records.append(rec)
        fine = sorted(zip(hs, es))[:3]
        href = float(ref_row[p])
        fits[label] = {"order": _fit_order(hs, es),
                       "reference_ratio": (min(hs) / href) if hs and href > 0 else None,
                       "order_finest3": _fit_order([a for a, _ in fine], [b for _, b in fine]),
                       "reference": {p: float(ref_row[p]), "run_id": ref_row["run_id"]},
                       "points": len(hs), "h": hs, "error": es}
    table = pd.DataFrame.from_records(records)
    _atomic(out / "convergence.csv", lambda q: table.to_csv(q, index=False))
    info = {"parameter": p, "signals": names, "error": "max over time and signals of "
            "|signal - reference| at the common record times",
            "note": "reference_ratio = smallest compared step / reference step; with an "
                    "error e(h) ~ C (h - h_ref) the fitted order is biased upwards unless "
                    "the ratio is large (8: ~5 %)", "groups": fits}
    _atomic(out / "convergence.json", lambda q: q.write_text(json.dumps(_json_safe(info),
                                                                        indent=1) + "\n"))
    _plot_convergence(fits, p, names, study.name, out / PLOTS_DIR / "convergence.png")
    return {k: {"order": v["order"], "order_finest3": v["order_finest3"]}
            for k, v in fits.items()}


def _plot_convergence(fits: dict, p: str, names: list[str], title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(4.8, 3.6), dpi=90)
    allh = []
    for label, f in fits.items():
        pts = sorted((h, e) for h, e in zip(f["h"], f["error"]) if e > 0 and math.isfinite(e))
        if not pts:
            continue
        h, e = zip(*pts)
        allh += h
        o, o3 = f["order"], f["order_finest3"]
        tag = "" if o is None else f" (order {o:.2f}" + ("" if o3 is None else
                                                           f"; finest 3: {o3:.2f}") + ")"
        ax.loglog(h, e, "o-", ms=4, label=label + tag)
    if allh:
        h0, h1 = min(allh), max(allh)
        for k, ls in ((1, ":"), (2, "--")):
            yy = np.array([h0, h1]) ** k
            ax.loglog([h0, h1], yy / yy[-1] * ax.get_ylim()[1] * 0.5, "k" + ls, lw=0.8,
                      alpha=0.6, label=f"slope {k}")
    from matplotlib.ticker import NullFormatter

    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel(p)
    ax.set_ylabel(f"max |error| of {', '.join(names)}")
    ax.set_title(f"{title}: convergence against a fine-step reference", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)


# --------------------------------------------------------------------------------------
# command line


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The ``cosim sweep`` options (for the CLI's subcommand)."""
    parser.add_argument("study", metavar="SWEEP", help="study file (TOML)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="use the Dask scheduler at ADDRESS (e.g. tcp://host:8786) instead "
                             "of a local cluster")
    parser.add_argument("--output-dir", metavar="DIR",
                        help="where to write the results (default: out/sweeps/<study name>)")
    parser.add_argument("--workers", type=int, metavar="N",
                        help="size of the local cluster (default: the machine's cores)")
    parser.add_argument("--force", action="store_true",
                        help="the output directory holds a different study: move its results "
                             "to previous-<time>/ and start afresh")
    parser.add_argument("--retry-failed", action="store_true",
                        help="re-run the runs that ended in error, crashed or timeout")
    parser.add_argument("--isolation", choices=("subprocess", "worker"),
                        help="override the study's isolation: a child process per run "
                             "(default) or in the worker process")
    parser.add_argument("--serial", action="store_true",
                        help="no Dask: run the runs one by one in this process")
    parser.add_argument("--dry-run", action="store_true",
                        help="validate the study and list its runs; run nothing")
    parser.add_argument("--no-plots", action="store_true", help="skip the plots")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no summary")
    return parser


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="cosim sweep",
        description="Run a study (a grid of co-simulations) on Dask; resumable. Exit status: "
                    "0 every run ok or diverged, 1 some run failed or interrupted, 2 bad input.")
    return add_arguments(p)


def _default_output(study: Study) -> Path:
    return Path("out") / "sweeps" / study.name


def main(args: list[str] | argparse.Namespace | None = None) -> int:
    """``cosim sweep``: takes the argument list (or a Namespace parsed with
    :func:`add_arguments`); returns the exit status."""
    if not isinstance(args, argparse.Namespace):
        try:
            args = build_parser().parse_args(args)
        except SystemExit as e:
            return int(e.code or 0) if e.code in (0, None) else EXIT_BAD_INPUT

    def err(msg: str) -> None:
        print(f"cosim sweep: error: {msg}", file=sys.stderr)

    from .scenario import ScenarioError

    try:
        study = load_study(args.study)
    except (StudyError, ScenarioError) as e:
        err(str(e))
        return EXIT_BAD_INPUT
    if args.workers is not None and args.workers < 1:
        err(f"--workers {args.workers}: expected a positive number")
        return EXIT_BAD_INPUT
    if args.dry_run:
        print(f"{study.path}: valid; {len(study.runs)} runs"
              + (f" ({study.duplicates} duplicates dropped)" if study.duplicates else "")
              + f"; swept: {', '.join(study.swept) or 'nothing'}; hash {study.hash()}")
        for r in study.runs:
            print(f"  {r.index:4d} {r.id}  " + ", ".join(f"{k}={v!r}" for k, v in
                                                        r.varied.items()))
        return EXIT_OK
    out = Path(args.output_dir) if args.output_dir else _default_output(study)
    try:
        summary = sweep(study, out, scheduler=args.scheduler, workers=args.workers,
                        force=args.force, retry_failed=args.retry_failed,
                        isolation=args.isolation, serial=args.serial,
                        plots=not args.no_plots, quiet=args.quiet)
    except (StudyError, ScenarioError) as e:
        err(str(e))
        return EXIT_BAD_INPUT
    counts = summary["status_counts"]
    failed = sum(counts.get(s, 0) for s in FAILED)
    if not args.quiet:
        parts = ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
        print(f"cosim sweep: {summary['ran']} run(s) made in {summary['wall_time_s']:.1f} s, "
              f"{summary['skipped']} skipped; {len(study.runs)} runs: {parts or 'none'}; "
              f"results in {out}/{SWEEP_CSV} and {SWEEP_PARQUET}", file=sys.stderr)
        if summary.get("plot_error"):
            print(f"cosim sweep: plots failed: {summary['plot_error']}", file=sys.stderr)
        if summary.get("convergence"):
            for g, f in summary["convergence"].items():
                o = f["order"]
                print(f"  convergence {g}: order {o:.2f}" if o is not None else
                      f"  convergence {g}: no fit", file=sys.stderr)
    if summary["interrupted"]:
        err(f"interrupted: {summary['ran']} finished run(s) are kept in {out}; run the same "
            f"command again to resume")
        return EXIT_FAILED
    if failed or summary["missing"]:
        return EXIT_FAILED
    return EXIT_OK


if __name__ == "__main__":
    if len(sys.argv) == 2 and sys.argv[1] == "--fork-server":
        sys.exit(_fork_server_main())
    sys.exit(main(sys.argv[1:]))
