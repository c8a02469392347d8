"""What the writer child processes (:mod:`cosim.observer.csv_writer`,
:mod:`cosim.observer.parquet_writer`) share: the chunks they read on stdin and how they end.

Input: chunks of ``<n rows: uint32><n * NCOLS float64>`` (row-major), a chunk of 0 rows ends
the file. :func:`serve` runs a writer's body, then renames TMP (``results.partial.csv``) to
FINAL (``results.csv``) and writes ``ok`` on stdout. TMP is never removed: its rows are the
run's, whatever ends it.

* The pipe closes without the end mark (the run was killed, SIGKILL included): the body ends
  the file as it would at the end (the CSV's lines are complete, the Parquet file gets its
  footer), TMP keeps its name, which says the rows are partial, and the writer exits 3.
* Any other error (a full disk): one line ``error <type>: <text>`` and exit status 1; TMP
  keeps the rows written before it.

SIGINT and SIGTERM are ignored: the run decides when the file ends (it stops at a
communication point and closes the sink).

Plain Python, no import of the project (the CSV writer starts with -S, quickly).
"""

import os
import signal
import struct
import sys


def chunks(inp, ncols: int):
    """``(n, memoryview of n * ncols doubles)`` for each chunk until the end mark."""
    while True:
        head = inp.read(4)
        if len(head) < 4:
            raise EOFError("the run ended without closing the results")
        (n,) = struct.unpack("<I", head)
        if n == 0:
            return
        data = inp.read(8 * n * ncols)
        if len(data) < 8 * n * ncols:  # the run died while writing this chunk: it is lost
            raise EOFError("the run ended in the middle of a chunk")
        yield n, memoryview(data).cast("d")


def serve(tmp: str, final: str, body) -> int:
    """Run ``body()`` (which writes TMP), then rename TMP to FINAL; report on stdout."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        body()
        os.replace(tmp, final)
    except EOFError:  # the run is gone: the rows stay in TMP, the file ended by body()
        _report("partial\n")
        return 3
    except BaseException as e:  # noqa: BLE001 - reported to the run, which raises it
        _report(f"error {type(e).__name__}: {e}\n".replace("\n", " ").strip() + "\n")
        return 1
    _report("ok\n")
    return 0


def _report(line: str) -> None:
    """``line`` to the run; nobody may be listening any more (the run killed)."""
    try:
        sys.stdout.write(line)
        sys.stdout.flush()
    except OSError:
        pass


def finish(code: int) -> None:
    """End the writer once its report is out: ``os._exit`` skips the interpreter's teardown
    (with pyarrow loaded it takes tens of ms, which the run would wait for at close)."""
    try:
        sys.stdout.flush()
    except OSError:
        pass
    os._exit(code)
