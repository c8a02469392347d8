"""The CSV text of streamed results, formatted in a child process (``python -S csv_writer.py
TMP FINAL NCOLS``): the run hands it raw float64 rows on stdin and goes on stepping while this
process turns them into text on the other core (float-to-text is what CSV costs; in the run's
own process it added about 18 % to the stepping loop).

Input: chunks of ``<n rows: uint32><n * NCOLS float64>``, a chunk of 0 rows ends the file. Output:
the rows appended to TMP exactly as :func:`cosim.results.write_csv` formats them (``repr`` of
each value); at the end TMP is renamed FINAL and ``ok`` is written on stdout; on an error one
line ``error <text>`` and exit status 1 (TMP removed). SIGINT and SIGTERM are ignored: the run
decides when the file ends (it stops at a communication point and closes the sink).

Plain Python, no import of the project (started with -S, quickly).
"""

import os
import signal
import struct
import sys


def main(tmp: str, final: str, ncols: int) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    inp = sys.stdin.buffer
    fmt = ",".join(["%r"] * ncols) + "\n"
    try:
        with open(tmp, "a", newline="\n", encoding="utf-8") as f:
            while True:
                head = inp.read(4)
                if len(head) < 4:
                    raise EOFError("the run ended without closing the results")
                (n,) = struct.unpack("<I", head)
                if n == 0:
                    break
                data = memoryview(inp.read(8 * n * ncols)).cast("d")
                values = data.tolist()
                for a in range(0, n, 256):
                    b = min(n, a + 256)
                    f.write((fmt * (b - a)) % tuple(values[a * ncols:b * ncols]))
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


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2], int(sys.argv[3])))
