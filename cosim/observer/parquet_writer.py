"""The Parquet file of streamed results, encoded in a child process (``python
parquet_writer.py TMP FINAL NCOLS``): the run hands it raw float64 rows on stdin (as to the
CSV writer) and goes on stepping while this process encodes them on the other core.

Input: first ``<n bytes: uint32><the column names, JSON, UTF-8>``, then the chunks of
:mod:`cosim.observer.writer_io`; each chunk becomes one row group of TMP (columns float64,
``time`` first); the end as in :mod:`cosim.observer.writer_io` (TMP renamed FINAL and ``ok``,
or ``error <text>`` and exit status 1). When the pipe closes without the end mark (the run
killed), the writer's close still writes the footer: the row groups received stay readable
in TMP.

No import of the project; pyarrow and numpy, imported here and not in the run.
"""

import json
import struct
import sys

from writer_io import chunks, finish, serve

#: chunks read ahead of the encoder (about 300 kB each for the paper's 36 columns)
READ_AHEAD = 64


def _drain(inp, ncols: int, queue) -> None:
    """Read the chunks into ``queue`` as they come (then None, or the exception)."""
    try:
        for item in chunks(inp, ncols):
            queue.put(item)
        queue.put(None)
    except BaseException as e:  # noqa: BLE001 - raised by the encoder
        queue.put(e)


def _received(queue):
    while True:
        item = queue.get()
        if item is None:
            return
        if isinstance(item, BaseException):
            raise item
        yield item


def main(tmp: str, final: str, ncols: int) -> int:
    inp = sys.stdin.buffer

    def body() -> None:
        import queue
        import threading

        (size,) = struct.unpack("<I", inp.read(4))
        names = json.loads(inp.read(size).decode("utf-8"))
        # the chunks are read while pyarrow is imported (0.3 s): a chunk is larger than the
        # pipe, so the run would otherwise wait for the import at its first write
        received: queue.Queue = queue.Queue(READ_AHEAD)
        threading.Thread(target=_drain, args=(inp, ncols, received), daemon=True).start()
        import numpy as np
        import pyarrow as pa
        import pyarrow.parquet as pq

        f64 = pa.float64()
        schema = pa.schema([(n, f64) for n in names])
        with pq.ParquetWriter(tmp, schema) as writer:
            for n, data in _received(received):
                columns = np.frombuffer(data, dtype=np.float64).reshape(n, ncols).T.copy()
                # the columns' bytes as they are (pa.array would convert through pandas,
                # whose first import costs more than the whole file)
                arrays = [pa.Array.from_buffers(f64, n, [None, pa.py_buffer(c)]) for c in columns]
                writer.write_table(pa.Table.from_arrays(arrays, schema=schema))

    return serve(tmp, final, body)


if __name__ == "__main__":
    finish(main(sys.argv[1], sys.argv[2], int(sys.argv[3])))
