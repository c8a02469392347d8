"""The Parquet file of streamed results, encoded in a child process (``python
parquet_writer.py TMP FINAL NCOLS``): the run hands it raw float64 rows on stdin (as to the
CSV writer) and goes on stepping while this process encodes them on the other core.

Input: first ``<n bytes: uint32><the column names, JSON, UTF-8>``, then the chunks of
:mod:`cosim.observer.writer_io`; each chunk becomes one row group of TMP (columns float64,
``time`` first); the end as in :mod:`cosim.observer.writer_io` (TMP renamed FINAL and ``ok``,
or ``error <text>`` and exit status 1).

No import of the project; pyarrow and numpy, imported here and not in the run.
"""

import json
import struct
import sys

from writer_io import chunks, serve


def main(tmp: str, final: str, ncols: int) -> int:
    inp = sys.stdin.buffer

    def body() -> None:
        (size,) = struct.unpack("<I", inp.read(4))
        names = json.loads(inp.read(size).decode("utf-8"))
        import numpy as np
        import pyarrow as pa
        import pyarrow.parquet as pq

        f64 = pa.float64()
        schema = pa.schema([(n, f64) for n in names])
        with pq.ParquetWriter(tmp, schema) as writer:
            for n, data in chunks(inp, ncols):
                columns = np.frombuffer(data, dtype=np.float64).reshape(n, ncols).T.copy()
                # the columns' bytes as they are (pa.array would convert through pandas,
                # whose first import costs more than the whole file)
                arrays = [pa.Array.from_buffers(f64, n, [None, pa.py_buffer(c)])
                          for c in columns]
                writer.write_table(pa.Table.from_arrays(arrays, schema=schema))

    return serve(tmp, final, body)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2], int(sys.argv[3])))
