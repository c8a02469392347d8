"""Running a task in the worker or isolated from it in a child process (``isolation``).

Each run is a child process: a segfaulting FMU or a hung one (``timeout``) fails that run
only, and pythonfmu's process-wide caches start fresh each run. The children are forked by a
small single-threaded *fork server* per worker (``python -m cosim.sweep --fork-server``) that
has the heavy modules imported and the FMUs unzipped already (docs/sweep.md, "Isolation").
:func:`execute_run` is what a Dask worker calls.
"""

from __future__ import annotations

import json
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

from .study import apply_overrides, with_parameter_sets
from .task import base_scenario, run_in_process

__all__ = ["execute_run", "execute_runs", "fork_server_main", "PRELOAD"]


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


PRELOAD = (
    "numpy",
    "fmpy",
    "fmpy.fmi2",
    "cosim.algorithm.execution",
    "cosim.sweep.study",
    "cosim.sweep.task",
    "cosim.observer.results",
)
"""Modules the fork server imports once, so that a run's process starts warm."""


def fork_server_main() -> int:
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
        from ..fmi.files import remove_unzipped

        remove_unzipped()
    except Exception:  # noqa: BLE001
        pass


def _pre_extract(task_file: str) -> None:
    """In the fork server: unzip the run's FMUs once (cosim keeps one directory per FMU
    for the process), so that the forked runs inherit them instead of unzipping each time."""
    try:
        from ..fmi.files import unzip_fmu

        task = json.loads(Path(task_file).read_text())
        s = apply_overrides(
            base_scenario(task["scenario"], task.get("allow_hooks", False)), task["overrides"]
        )
        for f in s.fmus.values():
            if f.path.exists():
                unzip_fmu(f.path)
    except Exception:  # noqa: BLE001 - the run itself reports any problem
        pass


_INHERITED: dict = {}


def _own_unzipped_only() -> None:
    """In a forked run: note the unzipped FMUs inherited from the fork server (shared: never
    removed by the run)."""
    from ..fmi.files import unzip_roots, unzipped_dirs

    _INHERITED["roots"] = unzip_roots()
    _INHERITED["dirs"] = unzipped_dirs()


def _remove_own_unzipped() -> None:
    """Before a forked run exits (os._exit skips atexit): remove what it unzipped itself."""
    from ..fmi.files import unzip_roots, unzipped_dirs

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
        root = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [root, env.get("PYTHONPATH")]))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "cosim.sweep", "--fork-server"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=env,
            text=True,
            bufsize=1,
        )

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

    def run(
        self, task_file: str, result_file: str, log_file: str, timeout: float | None
    ) -> tuple[int | None, bool]:
        """Run one request; returns (exit code, timed out)."""
        with self.lock:
            for attempt in (0, 1):
                if self.proc is None or self.proc.poll() is not None:
                    self._start()
                try:
                    self.proc.stdin.write(
                        json.dumps({"task": task_file, "result": result_file, "log": log_file})
                        + "\n"
                    )
                    self.proc.stdin.flush()
                    answer = self._read(30.0)
                    if answer is None:  # (an OSError: the server is restarted, once)
                        raise TimeoutError("the fork server did not answer in 30 s")
                    pid = answer["pid"]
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
    from ..fmi.files import process_tmp_dir

    t0 = time.perf_counter()
    # in the worker's own directory: removed with it, also when the worker is killed
    with tempfile.TemporaryDirectory(prefix="sweep-", dir=process_tmp_dir()) as tmp:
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
            message = (
                "the run process died ("
                + (_describe_exit(code) if code is not None else "fork server lost")
                + ")"
            )
        if tail:
            message += f"; its last output: {tail}"
        row = {
            "run_id": task["run_id"],
            "index": task["index"],
            **task["overrides"],
            "status": status,
            "message": message,
            "wall_time_s": time.perf_counter() - t0,
        }
        return {"row": row, "signals": None}


def _worker_address() -> str | None:
    """The address of the Dask worker running this call; None outside a worker."""
    try:
        from distributed import get_worker

        return get_worker().address
    except Exception:  # noqa: BLE001 - not in a Dask worker (or no distributed)
        return None


def _stop_worker(task: dict, timeout: float) -> None:
    """The in-worker watchdog of ``isolation = "auto"``: a run past its timeout cannot be
    stopped inside an FMU call, so the worker process ends itself; the client then runs
    the run again in a child process, where the timeout kills the child only."""
    print(
        f"cosim sweep: run {task['run_id']} exceeded the timeout of {timeout:g} s in the "
        f"worker: stopping the worker; the run is retried in a child process",
        file=sys.stderr,
        flush=True,
    )
    os.kill(os.getpid(), signal.SIGKILL)


def _run_in_worker(task: dict, watchdog: bool) -> dict:
    timeout = task.get("timeout") or None
    timer = None
    if watchdog and timeout:
        timer = threading.Timer(timeout, _stop_worker, (task, timeout))
        timer.daemon = True
        timer.start()
    try:
        return run_in_process(task)
    finally:
        if timer is not None:
            timer.cancel()


def _designed(task: dict) -> dict:
    """The task with its designs (:func:`cosim.sweep.designs.designs_for_task`), computed
    here, in the process that takes the run (cached across its runs), not in a child process
    that would design them again; as it was if its scenario cannot be made (the run says
    why)."""
    from .designs import designs_for_task

    try:
        s = apply_overrides(
            base_scenario(task["scenario"], task.get("allow_hooks", False)), task["overrides"]
        )
        with_parameter_sets(s, task.get("parameter_sets"))
    except Exception:  # noqa: BLE001 - the run reports it itself
        return task
    return dict(task, design=designs_for_task(task, s))


def execute_run(task: dict) -> dict:
    """The function a Dask worker executes for one run (see :func:`run_in_process`).

    ``task["isolation"]``: ``"subprocess"`` (a child process per run), ``"worker"`` (in the
    worker process) or ``"auto"`` (the default): in the worker process when called in a Dask
    worker, with a watchdog that ends the worker at the run's timeout; in a child process
    otherwise (``--serial``: the driver itself must not crash). A run that crashed or hung its
    worker is submitted again by the client with ``"subprocess"``
    (:func:`cosim.sweep.execution.run_dask`). The row's ``isolation`` says where it ran."""
    if task.get("designs") and "design" not in task:
        task = _designed(task)
    worker = _worker_address()
    iso = task.get("isolation", "auto")
    auto = iso == "auto"
    if auto:
        iso = "worker" if worker is not None else "subprocess"
    out = _run_subprocess(task) if iso == "subprocess" else _run_in_worker(task, watchdog=auto)
    row = out["row"]
    row["isolation"] = iso + (" (fallback)" if task.get("fallback") else "")
    row["worker"] = worker or "local"
    row["host"] = socket.gethostname()
    row["pid"] = os.getpid()
    row["finished_at"] = time.strftime("%Y-%m-%dT%H:%M:%S")
    return out


def execute_runs(tasks: list[dict]) -> list[dict]:
    """:func:`execute_run` for each of a batch of tasks (the client batches short runs);
    each row's ``batch`` is the number of runs its task carried."""
    outs = [execute_run(t) for t in tasks]
    for out in outs:
        out["row"]["batch"] = len(tasks)
    return outs
