"""What the writer child processes (:mod:`cosim.observer.csv_writer`,
:mod:`cosim.observer.parquet_writer`) share: the chunks they read on stdin and how they end.

Input: chunks of ``<n rows: uint32><n * NCOLS float64>`` (row-major), a chunk of 0 rows ends
the file. :func:`serve` runs a writer's body, then renames TMP to FINAL and writes ``ok`` on
stdout; on any error it removes TMP, writes one line ``error <type>: <text>`` and returns 1.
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
        yield n, memoryview(inp.read(8 * n * ncols)).cast("d")


def serve(tmp: str, final: str, body) -> int:
    """Run ``body()`` (which writes TMP), then rename TMP to FINAL; report on stdout."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        body()
        os.replace(tmp, final)
    except BaseException as e:  # noqa: BLE001 - reported to the run, which raises it
        try:
            os.unlink(tmp)
        except OSError:
            pass
        sys.stdout.write(f"error {type(e).__name__}: {e}\n".replace("\n", " ").strip() + "\n")
        sys.stdout.flush()
        return 1
    sys.stdout.write("ok\n")
    sys.stdout.flush()
    return 0


def finish(code: int) -> None:
    """End the writer once its report is out: ``os._exit`` skips the interpreter's teardown
    (with pyarrow loaded it takes tens of ms, which the run would wait for at close)."""
    sys.stdout.flush()
    os._exit(code)
