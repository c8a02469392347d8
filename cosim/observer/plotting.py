"""Plot hooks (``[postprocess] plots``) in a forked process that gets ready during the run.

Drawing a run's figures costs more than a short run itself: importing matplotlib alone takes
longer than the paper's 500 steps at 1 ms. So ``cosim run`` forks a plotting process before
it loads the FMUs; the process calls each hook's ``preload`` (if it has one: an import of
matplotlib, say) on the other core while the run goes on, then waits for the result. A hook
whose signature accepts ``part`` draws half of its figures (``part=(k, 2)``, ``k`` = 0, 1)
in each of two processes (the second one forked from the first after the preload, so the
import is paid once); a hook that takes only ``**kwargs`` is called once, without it. What the hooks return is merged as if they had run in the master's
process, in the same order; a list returned under the same key by both halves is joined.

The process needs ``os.fork`` (POSIX) and a caller without other threads (the ``cosim``
command has none at that point; a notebook or a GUI may, and a lock held by one of them would
stay held in the fork). Without either, or with ``COSIM_PLOTS=inline`` (a hook under a
debugger), the hooks run in the master's process after the run, as they always can.

A hook that raises is reported (``postprocess_errors``), like in the master's process; a
plotting process that dies (a crash in a hook's C code) is reported with its signal, and the
run's results, already written, stay. The process ignores SIGINT and SIGTERM (the master
decides what an interrupt means: a run stopped by one still gets its figures, like the
writer processes of :mod:`cosim.observer.stream`) and ends when the master does: it only ever
waits on a pipe from it.
"""

from __future__ import annotations

import inspect
import os
import pickle
import signal
import struct
import sys
import threading
from collections.abc import Callable
from typing import Any

from .. import config
from ..algorithm.signals import signal_name
from .postprocess import call_hook

__all__ = ["Plotter", "start"]

_LEN = struct.Struct("<Q")
PARTS = 2


def _send(fd: int, obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    for part in (_LEN.pack(len(data)), data):  # not joined: a long run's rows, copied once
        view = memoryview(part)
        while view:
            view = view[os.write(fd, view) :]


def _recv_exact(fd: int, n: int) -> bytearray | None:
    buf = bytearray(n)
    view, got = memoryview(buf), 0
    while got < n:
        k = os.readv(fd, [view[got : got + (1 << 24)]])
        if not k:
            return None
        got += k
    return buf


def _recv(fd: int) -> Any:
    """The next object from ``fd``, or None at end of file (the other side has gone)."""
    head = _recv_exact(fd, _LEN.size)
    if head is None:
        return None
    data = _recv_exact(fd, _LEN.unpack(head)[0])
    return None if data is None else pickle.loads(data)


def _died(status: int) -> str:
    if os.WIFSIGNALED(status):
        sig = os.WTERMSIG(status)
        return f"the plotting process died of signal {sig} ({signal_name(sig)})"
    return f"the plotting process ended with exit status {os.waitstatus_to_exitcode(status)}"


def _call(spec: str, hook: Callable, result, output_dir, options: dict) -> tuple:
    """``(spec, metrics, None)`` or ``(spec, {}, error message)``, as the master reports it."""
    try:
        return spec, call_hook(hook, result, output_dir, **options), None
    except Exception as e:  # noqa: BLE001 - reported, the results stay on disk
        return spec, {}, f"{spec}: {type(e).__name__}: {e}"


def _merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        if k in out and isinstance(out[k], list) and isinstance(v, list):
            out[k] = out[k] + v
        else:
            out[k] = v
    return out


def _split(hooks) -> list[bool]:
    """Which hooks draw halves: the ones that name ``part`` (not a ``**kwargs`` hook, which
    would draw everything twice)."""
    out = []
    for _, h in hooks:
        try:
            out.append("part" in inspect.signature(h).parameters)
        except (TypeError, ValueError):
            out.append(False)
    return out


def _run_hooks(
    hooks, split: list[bool], result, output_dir, options, part: int | None
) -> list[tuple]:
    """The hooks' answers in this process: with ``part`` set, only the halves of the
    splitting hooks (``split``: the second process); else every hook, the splitting ones'
    first half."""
    answers = []
    for (spec, hook), k in zip(hooks, split):
        if k:
            answers.append(
                _call(spec, hook, result, output_dir, dict(options, part=(part or 0, PARTS)))
            )
        elif part is None:
            answers.append(_call(spec, hook, result, output_dir, options))
    return answers


def _flush() -> None:
    """Before a fork (else the child would write the buffered text again) and before a
    child's ``os._exit`` (which does not flush)."""
    for f in (sys.stdout, sys.stderr):
        try:
            f.flush()
        except (AttributeError, OSError, ValueError):
            pass


def _fork(work, close: tuple[int, ...]) -> int:
    """Fork a process that closes the file descriptors ``close``, calls ``work()`` and ends
    (exit status 0, or 1 if it raised: whoever waits for it reports that); the pid here."""
    _flush()
    pid = os.fork()
    if pid == 0:
        code = 0
        try:
            for fd in close:
                os.close(fd)
            work()
        except BaseException:  # noqa: BLE001 - the parent reports the exit status
            code = 1
        finally:
            _flush()
            os._exit(code)
    return pid


def _second_half(hooks, split, result, output_dir, options, w_ans: int) -> tuple[int, int] | None:
    """Fork the process that draws the splitting hooks' second halves: (pid, read fd)."""
    if not any(split):
        return None
    r, w = os.pipe()
    pid = _fork(
        lambda: _send(w, _run_hooks(hooks, split, result, output_dir, options, part=1)),
        close=(r, w_ans),
    )
    os.close(w)
    return pid, r


def _join_second_half(hooks, split, answers: list[tuple], half) -> list[tuple]:
    if half is None:
        return answers
    pid, r = half
    try:
        second = _recv(r)
    finally:
        os.close(r)
        _, status = os.waitpid(pid, 0)
    if second is None:
        second = [
            (spec, {}, f"{spec}: {_died(status)} (second half of its figures)")
            for (spec, _), k in zip(hooks, split)
            if k
        ]
    halves = iter(second)  # the splitting hooks' second halves, in the hooks' order
    out = []
    for (spec, metrics, err), k in zip(answers, split):
        if k:
            _, m2, err2 = next(halves)
            metrics = _merge(metrics, m2)
            err = "; ".join(e for e in (err, err2) if e) or None
        out.append((spec, metrics, err))
    return out


def _child(hooks, output_dir, options, r_task: int, w_ans: int) -> None:
    for sig in (signal.SIGINT, signal.SIGTERM):  # the master decides, as for its writers
        signal.signal(sig, signal.SIG_IGN)
    for _, hook in hooks:
        preload = getattr(hook, "preload", None)
        if callable(preload):
            try:
                preload()
            except Exception:  # noqa: BLE001 - the hook itself will fail and say why
                pass
    result = _recv(r_task)
    if result is None:  # the master ended without results to draw
        return
    if "scenario" in options:  # the run's, as the master's checks left it
        options = dict(options, scenario=result.scenario)
    split = _split(hooks)
    half = _second_half(hooks, split, result, output_dir, options, w_ans)
    answers = _run_hooks(hooks, split, result, output_dir, options, part=None)
    _send(w_ans, _join_second_half(hooks, split, answers, half))


class Plotter:
    """The plotting process of one run: :meth:`submit` hands it the result, :meth:`collect`
    returns the hooks' answers; :meth:`close` (also on error paths) lets it end."""

    def __init__(self, pid: int, w_task: int, r_ans: int, hooks):
        self.pid: int | None = pid  # None once waited for
        self._w_task: int | None = w_task  # None once closed
        self._r_ans, self.hooks = r_ans, hooks

    def submit(self, result) -> None:
        """Start drawing ``result``."""
        assert self._w_task is not None, "a Plotter takes one result"  # (the pipe then closed)
        try:
            _send(self._w_task, result)
        except OSError:
            pass  # it has gone: :meth:`collect` says so, from its exit status
        self._close_task()

    def collect(self) -> list[tuple]:
        """``[(spec, metrics, error or None), ...]`` in the hooks' order."""
        self._close_task()
        answers = _recv(self._r_ans)
        status = self._wait()
        if answers is None:
            return [(spec, {}, f"{spec}: {_died(status)}") for spec, _ in self.hooks]
        return answers

    def _close_task(self) -> None:
        if self._w_task is not None:
            os.close(self._w_task)
            self._w_task = None

    def _wait(self) -> int:
        if self.pid is None:
            return 0
        _, status = os.waitpid(self.pid, 0)
        self.pid = None
        os.close(self._r_ans)
        return status

    def close(self) -> None:
        self._close_task()  # end of file: the process ends without drawing
        if self.pid is not None:
            self._wait()


def run_inline(hooks, result, output_dir, **options) -> list[tuple]:
    """The hooks in this process, one after the other (what :class:`Plotter` stands in for)."""
    return [_call(spec, hook, result, output_dir, options) for spec, hook in hooks]


def start(hooks, output_dir, **options) -> Plotter | None:
    """Fork the plotting process for ``hooks`` (``[(spec, hook), ...]``), or None: no hooks,
    no ``os.fork``, other threads running, or ``COSIM_PLOTS=inline``. Raises ValueError for
    another ``COSIM_PLOTS``."""
    mode = config.value("COSIM_PLOTS")
    if mode not in ("process", "inline"):
        raise ValueError(f"COSIM_PLOTS={mode!r}: allowed are 'process' and 'inline'")
    if not hooks or mode == "inline" or not hasattr(os, "fork"):
        return None
    if threading.active_count() > 1:
        # a host with threads (a notebook, a GUI): a lock one of them holds would stay held
        # forever in the fork, so the plots are drawn here after the run instead
        return None
    r_task, w_task = os.pipe()
    r_ans, w_ans = os.pipe()
    pid = _fork(lambda: _child(hooks, output_dir, options, r_task, w_ans), close=(w_task, r_ans))
    os.close(r_task)
    os.close(w_ans)
    return Plotter(pid, w_task, r_ans, hooks)
