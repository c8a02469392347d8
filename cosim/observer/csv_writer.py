"""The CSV text of streamed results, formatted in a child process (``python -S csv_writer.py
TMP FINAL NCOLS [LIBRARY]``): the run hands it raw float64 rows on stdin and goes on stepping
while this process turns them into text on the other core (float-to-text is what CSV costs;
in the run's own process it added about 18 % to the stepping loop). With LIBRARY (the
compiled formatter of :mod:`cosim.observer.float_text`) the text is made in C, else by
``repr``.

Input and end: :mod:`cosim.observer.writer_io` (chunks of raw rows; TMP renamed FINAL and
``ok``, or ``error <text>`` and exit status 1; TMP is kept in every case). The rows are
appended to TMP exactly as :func:`cosim.observer.results.write_csv` formats them (``repr`` of each
value), each chunk handed to the system at once.

Plain Python, no import of the project (started with -S, quickly).
"""

import sys

from writer_io import chunks, finish, serve


def main(tmp: str, final: str, ncols: int, library: str = "") -> int:
    def body() -> None:
        from float_text import PythonRowFormatter, RowFormatter

        rows = (RowFormatter(library, ncols) if library else PythonRowFormatter(ncols)).rows
        with open(tmp, "ab") as f:
            for n, data in chunks(sys.stdin.buffer, ncols):
                f.write(rows(data.obj, n))
                # to the system at once: the lines written stay if this process is killed too
                f.flush()

    return serve(tmp, final, body)


if __name__ == "__main__":
    finish(main(sys.argv[1], sys.argv[2], int(sys.argv[3]), *sys.argv[4:5]))
