"""The CSV text of streamed results, formatted in a child process (``python -S csv_writer.py
TMP FINAL NCOLS``): the run hands it raw float64 rows on stdin and goes on stepping while this
process turns them into text on the other core (float-to-text is what CSV costs; in the run's
own process it added about 18 % to the stepping loop).

Input and end: :mod:`cosim.observer.writer_io` (chunks of raw rows; TMP renamed FINAL and
``ok``, or ``error <text>`` and exit status 1). The rows are appended to TMP exactly as
:func:`cosim.results.write_csv` formats them (``repr`` of each value).

Plain Python, no import of the project (started with -S, quickly).
"""

import sys

from writer_io import chunks, finish, serve


def main(tmp: str, final: str, ncols: int) -> int:
    fmt = ",".join(["%r"] * ncols) + "\n"

    def body() -> None:
        with open(tmp, "a", newline="\n", encoding="utf-8") as f:
            for n, data in chunks(sys.stdin.buffer, ncols):
                values = data.tolist()
                for a in range(0, n, 256):
                    b = min(n, a + 256)
                    f.write((fmt * (b - a)) % tuple(values[a * ncols:b * ncols]))

    return serve(tmp, final, body)


if __name__ == "__main__":
    finish(main(sys.argv[1], sys.argv[2], int(sys.argv[3])))
