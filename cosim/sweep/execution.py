"""Running a study's tasks: on Dask (a LocalCluster, or the scheduler at ``--scheduler``), or
one by one in this process (``--serial``); every finished run goes to the journal at once.

Killed workers are handled by Dask (their tasks are rescheduled); a run whose result was lost
with its worker is submitted again (:data:`LOST_RESUBMITS`); the client keeps one row per run
id. :func:`sweep` is the whole of ``cosim sweep`` but the command line.
"""

from __future__ import annotations

import itertools
import os
import signal
import sys
import threading
import time
from pathlib import Path

from .. import config
from ..observer.locks import locked
from ..scenario import ScenarioError
from ..scenario.checks import check_output_dir, check_output_files
from .analysis import convergence_analysis, make_plots, plotted_metrics
from .isolation import execute_run
from .journal import (
    FAILED,
    JOURNAL,
    MANIFEST,
    PLOTS_DIR,
    RUN_STATUSES,
    SIGNALS_DIR,
    SWEEP_CSV,
    SWEEP_PARQUET,
    Journal,
    atomic_write,
    end_fragment,
    finished_rows,
    prepare_output,
    read_journal,
    write_tables,
)
from .study import Study, StudyError
from .summary import write_summary
from .task import make_task

__all__ = [
    "sweep",
    "run_serial",
    "run_dask",
    "local_workers",
    "LOST_RESUBMITS",
    "check_scheduler_address",
    "check_workers",
    "connect_scheduler",
]

#: How often a run is submitted again whose worker died under it: its result lost with the
#: worker, or a child-process run on a worker that another run took down.
LOST_RESUBMITS = 3


#: What the local cluster's worker processes are forked with (see :func:`start_forkserver`):
#: Dask's worker and what a run needs (the master, fmpy), imported once.
FORKSERVER_PRELOAD = [
    "distributed",
    "cosim.sweep.task",
    "cosim.sweep.isolation",
    "cosim.algorithm.execution",
    "fmpy",
    "fmpy.fmi2",
    "fmpy.model_description",
]


START_METHODS = ("forkserver", "spawn")


def worker_start_method() -> str:
    """How the local cluster starts its workers: ``"forkserver"`` (the default), or
    ``"spawn"`` (Dask's default: a new interpreter per worker) where there is no forkserver
    (Windows) or with ``COSIM_WORKER_START=spawn``. Raises StudyError for another value."""
    import multiprocessing

    method = config.value("COSIM_WORKER_START")
    if method not in START_METHODS:
        raise StudyError(
            f"COSIM_WORKER_START={method!r}: allowed are {', '.join(map(repr, START_METHODS))}"
        )
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return "spawn"
    return method


def start_forkserver() -> str:
    """Start the process that the local cluster's workers are forked from, now (with
    :func:`worker_start_method` ``"forkserver"``): it imports :data:`FORKSERVER_PRELOAD` on
    the other core while this process imports the driver's libraries, and each worker is
    then a fork of it (no interpreter start and import of Dask per worker). Returns the
    start method: ``"spawn"`` also when the server cannot start (its socket, a process
    limit), with a warning; the sweep then runs as with Dask's default."""
    import multiprocessing
    import multiprocessing.forkserver
    import warnings

    if worker_start_method() == "spawn":
        return "spawn"
    try:
        multiprocessing.get_context("forkserver").set_forkserver_preload(FORKSERVER_PRELOAD)
        multiprocessing.forkserver.ensure_running()
    except OSError as e:
        warnings.warn(
            f"cosim sweep: the workers' forkserver did not start ({e}); new "
            f"interpreters instead (COSIM_WORKER_START=spawn)",
            RuntimeWarning,
            stacklevel=2,
        )
        return "spawn"
    return "forkserver"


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

            self.bar = tqdm(
                total=total,
                unit="run",
                file=sys.stderr,
                dynamic_ncols=True,
                desc="sweep",
                disable=None,
            )

    def update(self, status: str) -> None:
        self.counts[status] = self.counts.get(status, 0) + 1
        if self.bar is not None:
            failed = sum(self.counts.get(s, 0) for s in FAILED)
            self.bar.set_postfix_str(
                f"ok {self.counts['ok']}, diverged {self.counts['diverged']}, failed {failed}",
                refresh=False,
            )
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class _Sink:
    """Receives finished runs: journal, signals, periodic table rewrites, progress.

    The tables are rewritten from all rows, so a rewrite costs more as the sweep grows: the
    next one waits at least ``every`` seconds and ten times the last rewrite's duration (the
    rewrites take at most about a tenth of the driver's time, however many runs)."""

    def __init__(
        self,
        study: Study,
        out: Path,
        rows: dict[str, dict],
        progress: _Progress,
        every: float = 1.0,
    ):
        self.study, self.out, self.rows, self.progress = study, Path(out), rows, progress
        self.journal = Journal(self.out / JOURNAL)
        self.every = every
        self.last_write = 0.0
        self.last_cost = 0.0
        self.done: list[str] = []
        #: ``() -> bool``: a signal arrived (checked after each row: the handler's own
        #: KeyboardInterrupt is lost when it lands in a gc callback or a ``__del__``)
        self.signalled = lambda: False
        #: ``() -> None``: returns once the tables' libraries are imported
        self.tables_ready = lambda: None

    def add(self, out: dict) -> None:
        row = out["row"]
        sig = out.get("signals")
        if sig is not None:
            import numpy as np

            d = self.out / SIGNALS_DIR
            d.mkdir(exist_ok=True)
            atomic_write(d / f"{row['run_id']}.npz", lambda p: np.savez(open(p, "wb"), **sig))
        self.journal.append(row)
        self.rows[row["run_id"]] = row
        self.done.append(row["run_id"])
        self.progress.update(row.get("status", "error"))
        now = time.monotonic()
        if now - self.last_write >= max(self.every, 10.0 * self.last_cost):
            self.flush()
        if self.signalled():
            raise KeyboardInterrupt

    def flush(self) -> None:
        t0 = time.monotonic()
        self.tables_ready()
        write_tables(self.study, self.out, self.rows)
        self.last_write = time.monotonic()
        self.last_cost = self.last_write - t0

    def close(self) -> None:
        self.journal.close()


def _import_table_libraries() -> threading.Thread:
    """Import what the tables need (pandas, pyarrow) in a thread, started now; ``join`` it
    before the first table is written.

    In a thread for two reasons. Speed: the driver spends most of the local cluster's start
    waiting for its workers, and the import (about 0.4 s) fills that wait. Safety: the
    driver's signal handler raises KeyboardInterrupt in the main thread wherever it is, and
    one that landed inside a first ``import pandas`` there would leave a half-initialised
    module that the interrupt path's tables could not use; in this thread the import always
    completes."""

    def work() -> None:
        import pandas  # noqa: F401

        try:
            import pyarrow  # noqa: F401
            import pyarrow.parquet  # noqa: F401
        except ImportError:  # parquet is optional; the CSV table is still written
            pass

    t = threading.Thread(target=work, name="cosim-sweep-imports", daemon=True)
    t.start()
    return t


def _failure_row(task: dict, exc: BaseException | None, what: str) -> dict:
    msg = f"{what}: {type(exc).__name__}: {exc}" if exc is not None else what
    row = {
        "run_id": task["run_id"],
        "index": task["index"],
        **task["overrides"],
        "status": "crashed",
        "message": msg,
        "worker": None,
    }
    return {"row": row, "signals": None}


def run_serial(tasks: list[dict], sink: _Sink) -> None:
    """Run the tasks one by one in this process (``--serial``; no Dask).

    A SIGINT or SIGTERM only sets :data:`cosim.algorithm.signals.STATE` here (nothing is raised inside an
    FMU's callback, where it would read as the FMU's fault): a run in this process stops at its
    next communication point and is not journaled (a resume runs it again), a run in a child
    process finishes and is kept; then the sweep stops (KeyboardInterrupt)."""
    from ..algorithm.signals import INTERRUPTED, STATE, deferred

    with deferred():
        for task in tasks:
            if STATE.signum:
                break
            out = execute_run(task)
            if out["row"].get("status") != INTERRUPTED:
                sink.add(out)
    if STATE.signum:
        raise KeyboardInterrupt


#: Runs in flight on the cluster per worker (at least MIN_WINDOW): the client submits more as
#: results arrive, so the scheduler holds a bounded number of tasks whatever the study's size.
WINDOW_PER_WORKER = 64
MIN_WINDOW = 256
#: Short runs go to the cluster in batches (one task, several runs) lasting about this long
#: [s]: a Dask task costs some milliseconds of scheduling and transfer whatever it does.
BATCH_SECONDS = 0.2
MAX_BATCH = 64


class _Batcher:
    """How many runs one task carries: 1 until runs have been timed, then enough runs for
    about :data:`BATCH_SECONDS` (the median wall time of the finished runs), at most
    :data:`MAX_BATCH`."""

    def __init__(self):
        self.times: list[float] = []

    def note(self, row: dict) -> None:
        t = row.get("wall_time_s")
        if isinstance(t, (int, float)) and t > 0 and len(self.times) < 1000:
            self.times.append(float(t))

    def timed(self) -> bool:
        return len(self.times) >= 4

    def size(self) -> int:
        if not self.timed():
            return 1
        med = sorted(self.times)[len(self.times) // 2]
        return max(1, min(MAX_BATCH, int(BATCH_SECONDS / med)))


class _Flight:
    """The runs on the cluster: which future carries which tasks, how many are in flight,
    submitting more (in batches) and again (after a worker died)."""

    def __init__(self, tasks: list[dict], client, window: int | None):
        import importlib

        from distributed import as_completed

        # by reference (the workers import it), also when started as python -m cosim.sweep
        self.fn = importlib.import_module("cosim.sweep.isolation").execute_runs
        self.client = client
        self.token = f"{os.getpid()}-{time.time_ns() % 10**9}"
        self.n_workers = len(client.scheduler_info().get("workers", {})) or 1
        self.window = window or max(MIN_WINDOW, WINDOW_PER_WORKER * self.n_workers)
        self.todo = iter(tasks)
        # isolation "worker" has no fallback: a crash fails every run of its task, so one each
        self.single = bool(tasks) and tasks[0].get("isolation") == "worker"
        self.futures: dict = {}  # future -> the tasks it carries
        self.in_flight = 0
        self.batcher = _Batcher()
        self.resubmitted: dict[str, int] = {}
        self.completed = as_completed([], with_results=True, raise_errors=False)

    def _key(self, batch: list[dict], suffix: str = "") -> str:
        return f"cosim-run-{batch[0]['run_id']}-{len(batch)}-{self.token}{suffix}"

    def _track(self, futs, batches) -> None:
        for fut, batch in zip(futs, batches):
            self.futures[fut] = batch
            self.in_flight += len(batch)
        self.completed.update(futs)

    def submit(self, batch: list[dict], suffix: str = "") -> None:
        fut = self.client.submit(
            self.fn,
            batch,
            retries=batch[0].get("retries", 0),
            pure=False,
            key=self._key(batch, suffix),
        )
        self._track([fut], [batch])

    def refill(self) -> None:
        size = 1 if self.single else self.batcher.size()
        # until runs have been timed, two runs per worker: enough to keep them busy, few
        # enough that the rest can still go in batches
        limit = self.window if self.batcher.timed() else min(self.window, 2 * self.n_workers)
        batches: list[list[dict]] = []
        while self.in_flight + sum(map(len, batches)) < limit:
            batch = list(itertools.islice(self.todo, size))
            if not batch:
                break
            batches.append(batch)
        if len(batches) == 1:
            self.submit(batches[0])
        elif batches:  # one client.map for many batches: a submit costs the client ~4 ms
            futs = self.client.map(
                self.fn,
                batches,
                retries=batches[0][0].get("retries", 0),
                pure=False,
                key=[self._key(bt) for bt in batches],
            )
            self._track(futs, batches)

    def done(self, fut, res, sink: _Sink) -> None:
        """One finished future: its rows to the sink, or its runs submitted again."""
        batch = self.futures.pop(fut)
        self.in_flight -= len(batch)
        if fut.status == "finished":
            for out in res:
                self.batcher.note(out["row"])
                sink.add(out)
        elif fut.status == "lost":
            # The runs finished, but the worker holding their result died before we
            # fetched it (a killed worker): the runs are deterministic; run them again.
            for task in batch:
                if not self._again(task):
                    sink.add(_failure_row(task, None, "the task lost on the cluster"))
        else:
            for task in batch:
                if task.get("isolation") == "auto":
                    # In-worker runs (the default): a run that crashed or hung its worker,
                    # or was beside one that did, runs again alone in a child process,
                    # where a crash or a timeout ends that child only. Any failed task is
                    # such a case: execute_runs returns a run's own failure as its row, so
                    # the error is the cluster's (KilledWorker; or, with a LocalCluster's
                    # allowed-failures 0, a connection closed with the dying worker).
                    self.submit([dict(task, isolation="subprocess", fallback=True)], "-sub")
                elif task.get("isolation") == "subprocess" and self._again(task):
                    # a run in a child process cannot take its worker down: the worker died
                    # under it (another run's crash or timeout on it); it runs again
                    pass
                else:
                    exc = res[1] if isinstance(res, tuple) and len(res) == 3 else None
                    sink.add(_failure_row(task, exc, f"the task {fut.status} on the cluster"))
        fut.release()
        if self.in_flight <= self.window // 2 or not self.batcher.timed():
            self.refill()

    def _again(self, task: dict) -> bool:
        """Submit ``task`` once more, unless it was already LOST_RESUBMITS times."""
        n = self.resubmitted[task["run_id"]] = self.resubmitted.get(task["run_id"], 0) + 1
        if n > LOST_RESUBMITS:
            return False
        self.submit([task], f"-r{n}")
        return True

    def cancel(self) -> None:
        pending = [f for f in self.futures if f.status == "pending"]
        if pending:
            self.client.cancel(pending)


def run_dask(tasks: list[dict], sink: _Sink, client, window: int | None = None) -> None:
    """Run ``tasks`` on the cluster of ``client``, each finished row to ``sink`` as it comes.

    At most ``window`` runs are in flight; short runs travel in batches (:class:`_Batcher`).
    A run whose worker died is run again: alone in a child process when its isolation is
    ``auto`` (a crashing or hanging run, or one that was beside it in its batch or its
    worker), in the same way when its result was lost with a killed worker."""
    flight = _Flight(tasks, client, window)
    flight.refill()
    try:
        for fut, res in flight.completed:
            flight.done(fut, res, sink)
    finally:
        flight.cancel()


class _Cluster:
    """A Dask client: on an existing scheduler, or on a LocalCluster of worker processes."""

    def __init__(
        self,
        scheduler: str | None,
        workers: int | None,
        quiet: bool,
        allowed_failures: int = 3,
        start_method: str | None = None,
    ):
        self.scheduler, self.workers, self.quiet = scheduler, workers, quiet
        self.allowed_failures = allowed_failures
        self.start_method = start_method or "spawn"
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
        # In-worker runs (isolation "auto") fall back to a child process on the first death
        # of their worker: no retry in a worker that just crashed.
        with dask.config.set(
            {
                "distributed.scheduler.allowed-failures": self.allowed_failures,
                "distributed.worker.multiprocessing-method": self.start_method,
            }
        ):
            # dashboard off; the scheduler's HTTP endpoints (health, metrics) on a random
            # port of 127.0.0.1 instead of the default :8787
            self.cluster = LocalCluster(
                n_workers=self.workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
                scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                silence_logs=logging.ERROR,
            )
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


def sweep(
    study: Study,
    out: str | Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    force: bool = False,
    retry_failed: bool = False,
    isolation: str | None = None,
    serial: bool = False,
    plots: bool = True,
    quiet: bool = False,
    client=None,
) -> dict:
    """Run a study into ``out`` (resuming); returns a summary dict.

    ``client``: an existing ``distributed.Client`` to use (else ``scheduler`` or a
    LocalCluster of ``workers`` processes, default the machine's cores)."""
    out = Path(out)
    remote = scheduler is not None and client is None and not serial
    if remote:
        assert scheduler is not None  # remote says so
        check_scheduler_address(scheduler)
    check_workers(workers)
    worker_start_method()  # refuses a bad COSIM_WORKER_START before anything is written
    try:
        check_output_dir(out)
        # what the sweep writes or replaces there: never a FIFO, a device or a link
        check_output_files(out, (JOURNAL, MANIFEST, SWEEP_CSV, SWEEP_PARQUET))
    except ScenarioError as e:
        raise StudyError(str(e)) from None
    if remote:  # connected (or refused, exit 2) before anything is written
        assert scheduler is not None
        client = connect_scheduler(scheduler)
        if workers is not None:
            print(
                f"cosim sweep: --workers {workers} is the size of a local cluster; ignored "
                f"with --scheduler (the cluster's own workers run the study)",
                file=sys.stderr,
            )
    try:
        with locked(out, "cosim sweep"):
            return _sweep(
                study,
                out,
                scheduler=scheduler,
                workers=workers,
                force=force,
                retry_failed=retry_failed,
                isolation=isolation,
                serial=serial,
                plots=plots,
                quiet=quiet,
                client=client,
            )
    finally:
        if remote:
            client.close(timeout=10)


#: ``--workers N`` is refused above this many times the CPUs this process may use: the runs
#: are CPU-bound, more local worker processes than that only share the same cores (and each
#: costs a process and its memory); a larger cluster is started apart and given by --scheduler
MAX_WORKERS_PER_CPU = 4


def check_workers(workers: int | None) -> None:
    """Refuse a local cluster size below 1 or above :data:`MAX_WORKERS_PER_CPU` x the CPUs
    (StudyError)."""
    if workers is None:
        return
    cpus = local_workers()
    limit = MAX_WORKERS_PER_CPU * cpus
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise StudyError(f"--workers {workers!r}: expected a positive integer")
    if workers > limit:
        raise StudyError(
            f"--workers {workers}: at most {limit} local workers ("
            f"{MAX_WORKERS_PER_CPU} x the {cpus} CPU(s) this process may use); "
            f"for a larger cluster start dask workers and pass --scheduler"
        )


#: seconds to connect to a ``--scheduler`` and hear it answer as a Dask scheduler
SCHEDULER_TIMEOUT = 10.0
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss")


def connect_scheduler(address: str, timeout: float = SCHEDULER_TIMEOUT):
    """A ``distributed.Client`` on the scheduler at ``address``, or StudyError naming
    --scheduler, the address and the reason: nothing listening, not a Dask scheduler, no answer
    within ``timeout`` seconds. Nothing is written."""
    import concurrent.futures
    import socket

    from distributed.comm.addressing import parse_address, parse_host_port

    def refuse(reason: str) -> StudyError:
        return StudyError(f"--scheduler {address}: {reason}")

    host, port = parse_host_port(parse_address(address)[1])
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as e:
        raise refuse(f"cannot connect: {e.strerror or e}") from None
    pool = concurrent.futures.ThreadPoolExecutor(1)  # its own event loop, whatever the caller's
    try:
        info = pool.submit(_identity, address, timeout).result()
    except Exception as e:  # noqa: BLE001 - anything but a scheduler's answer: refused
        what = (
            f"no answer as a Dask scheduler within {timeout:g} s"
            if isinstance(e, TimeoutError)
            else "its answer is not Dask's protocol"
            if isinstance(e, MemoryError)
            else f"{type(e).__name__}: {e}"
        )
        raise refuse(f"not a Dask scheduler ({what})") from None
    finally:
        pool.shutdown(wait=False)
    if not isinstance(info, dict) or info.get("type") != "Scheduler":
        kind = info.get("type") if isinstance(info, dict) else type(info).__name__
        raise refuse(f"answers as {kind!r}, not as a Dask scheduler")
    from distributed import Client

    try:
        client = Client(address, timeout=f"{timeout:g}s")
    except Exception as e:  # noqa: BLE001
        raise refuse(f"cannot connect: {type(e).__name__}: {e}") from None
    if not client.scheduler_info().get("workers"):
        print(
            f"cosim sweep: the scheduler at {address} has no workers yet; the runs wait "
            f"for some (start dask workers on it)",
            file=sys.stderr,
        )
    return client


def _identity(address: str, timeout: float) -> dict:
    """The ``identity`` of the Dask server at ``address``, within ``timeout`` seconds."""
    import asyncio

    from distributed.core import rpc

    async def ask():
        r = rpc(address, timeout=timeout)
        try:
            return await r.identity()
        finally:
            await r.close_rpc()

    return asyncio.run(asyncio.wait_for(ask(), timeout))


def check_scheduler_address(address: str) -> None:
    """Refuse a scheduler address Dask cannot parse (StudyError), before anything is
    written."""
    from distributed.comm.addressing import parse_address, parse_host_port
    from distributed.comm.registry import get_backend

    allowed = (
        f"allowed: SCHEME://HOST:PORT with SCHEME {', '.join(SCHEDULER_SCHEMES)} and "
        f"PORT 1-65535, e.g. tcp://127.0.0.1:8786"
    )
    if not isinstance(address, str) or not address.strip():
        raise StudyError(f"--scheduler {address!r}: empty; {allowed}")
    try:
        scheme, loc = parse_address(address)
        if scheme not in SCHEDULER_SCHEMES:
            raise ValueError(f"scheme {scheme!r} cannot reach a scheduler in another process")
        get_backend(scheme)
        host, port = parse_host_port(loc)
        if not isinstance(port, int) or not 1 <= port <= 65535:
            raise ValueError(f"port {port} is out of range")
        _check_host(host)
    except (ValueError, TypeError) as e:
        raise StudyError(f"--scheduler {address!r}: {e}; {allowed}") from None


def _check_host(host: str) -> None:
    """ValueError for a host that is no IP address nor host name."""
    import ipaddress
    import re

    if not host:
        raise ValueError("no host")
    if ":" in host or re.fullmatch(r"[0-9.]+", host):  # an IPv6 or an IPv4 address
        try:
            ipaddress.ip_address(host)
        except ValueError:
            raise ValueError(f"{host!r} is not an IP address") from None
        return
    label = r"(?!-)[A-Za-z0-9-]{1,63}(?<!-)"
    if len(host) > 253 or not re.fullmatch(rf"{label}(\.{label})*\.?", host):
        raise ValueError(f"{host!r} is not a host name")


def _run_tasks(
    tasks, sink, *, serial, client, scheduler, workers, quiet, auto, start_method=None
) -> None:
    """In this process (``--serial``), on the given client, or on a cluster of our own."""
    if serial:
        run_serial(tasks, sink)
    elif client is not None:
        if scheduler and not quiet:
            print(f"cosim sweep: running on the cluster at {scheduler}", file=sys.stderr)
        run_dask(tasks, sink, client)
    else:
        n = workers or min(local_workers(), len(tasks))
        if n > len(tasks):
            print(
                f"cosim sweep: --workers {n} reduced to {len(tasks)}: no more workers than "
                f"runs to do",
                file=sys.stderr,
            )
            n = len(tasks)
        with _Cluster(
            scheduler, n, quiet, allowed_failures=0 if auto else 3, start_method=start_method
        ) as c:
            if not quiet:
                where = (
                    f"the cluster at {scheduler}"
                    if scheduler
                    else f"a local cluster of {n} worker process(es)"
                )
                print(f"cosim sweep: running on {where}", file=sys.stderr)
            run_dask(tasks, sink, c)


def _sweep(
    study: Study,
    out: Path,
    *,
    scheduler,
    workers,
    force,
    retry_failed,
    isolation,
    serial,
    plots,
    quiet,
    client,
) -> dict:
    prepare_output(study, out, force)
    cut = end_fragment(out / JOURNAL)
    if cut:
        print(
            f"cosim sweep: {out / JOURNAL} ended in a half-written line ({cut} bytes, an "
            f"interrupted write): ended it with a newline; that line is ignored and its run "
            f"runs again",
            file=sys.stderr,
        )
    ids = {r.id for r in study.runs}
    rows = finished_rows(read_journal(out / JOURNAL, ids))  # odd lines reported, not counted
    skip = {k for k, v in rows.items() if not (retry_failed and v.get("status") in FAILED)}
    todo = [r for r in study.runs if r.id not in skip]
    tasks = []
    for r in todo:
        t = make_task(study, r, isolation)
        t["retries"] = study.retries
        tasks.append(t)
    summary = {
        "runs": len(study.runs),
        "skipped": len(study.runs) - len(todo),
        "to_run": len(todo),
        "output_dir": str(out),
        "interrupted": False,
    }
    if not quiet:
        print(
            f"cosim sweep: study {study.name!r}: {len(study.runs)} runs, "
            f"{summary['skipped']} already done, {len(todo)} to run -> {out}",
            file=sys.stderr,
        )
    progress = _Progress(len(tasks), quiet)
    sink = _Sink(study, out, rows, progress)
    t0 = time.perf_counter()
    local = tasks and not serial and client is None and scheduler is None
    start_method = start_forkserver() if local else None  # before the imports below
    sink.tables_ready = _import_table_libraries().join
    old_handlers = {}
    summary["signal"] = 0
    if threading.current_thread() is threading.main_thread():

        def on_signal(signum, frame):
            summary["signal"] = summary["signal"] or signum
            raise KeyboardInterrupt

        old_handlers = {
            sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)
        }
        sink.signalled = lambda: bool(summary["signal"])
    try:
        if tasks:
            _run_tasks(
                tasks,
                sink,
                serial=serial,
                client=client,
                scheduler=scheduler,
                workers=workers,
                quiet=quiet,
                auto=(isolation or study.isolation) == "auto",
                start_method=start_method,
            )
    except KeyboardInterrupt:
        from ..algorithm.signals import STATE

        summary["interrupted"] = True
        summary["signal"] = summary["signal"] or STATE.signum
    finally:
        progress.close()
        for sig, handler in old_handlers.items():
            signal.signal(sig, handler)
        sink.close()
        sink.tables_ready()
        # From the journal, not sink.rows: an interrupt can land between a row's journal
        # append and the in-memory update; the journal is what a resume trusts.
        df = write_tables(study, out)
    summary["wall_time_s"] = time.perf_counter() - t0
    summary["ran"] = len(sink.done)
    counts = df["status"].value_counts().to_dict() if "status" in df and len(df) else {}
    summary["status_counts"] = {k: int(v) for k, v in counts.items()}
    summary["missing"] = len(study.runs) - len(df)
    if len(df):
        try:
            summary["summary"] = [
                str(p) for p in write_summary(df, study, out, plotted_metrics(df, study))
            ]
        except Exception as e:  # noqa: BLE001 - a table never loses results
            summary["summary_error"] = f"{type(e).__name__}: {e}"
    if plots and not summary["interrupted"] and len(df):
        try:
            summary["plots"] = [str(p) for p in make_plots(df, study, out / PLOTS_DIR)]
            if study.convergence:
                summary["convergence"] = convergence_analysis(df, study, out)
        except Exception as e:  # noqa: BLE001 - plots never lose results
            summary["plot_error"] = f"{type(e).__name__}: {e}"
    return summary
