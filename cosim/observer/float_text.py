"""CSV rows of doubles with the bytes of Python's ``repr`` of each value, formatted in C
(``float_text.c``: Ryu's shortest digits, laid out as ``float.__repr__``), about ten times
faster than ``repr``: the text is what a CSV of results costs.

* :func:`library_path` (in a run's process) compiles the C source once per source,
  compiler and kind of machine into the user's cache (``$COSIM_LOOP_CACHE``, beside the C
  loop: :func:`cosim.build.buildenv.compiled_library`), or gives None without a C compiler, with
  ``COSIM_FLOAT_TEXT=python``, or with a warning when the compiled file does not load.
* :class:`RowFormatter` (anywhere: plain Python, ``ctypes`` only, so that the CSV writer
  process, started with ``-S``, can use it) loads that library and formats rows.
* :class:`PythonRowFormatter` is the same text through ``repr``: the fallback, and the
  reference of the tests. :func:`row_formatter` gives the one to use.
"""

import ctypes
import os

#: ``COSIM_FLOAT_TEXT=python`` formats with ``repr`` always.
FLOAT_TEXT_ENV = "COSIM_FLOAT_TEXT"
SOURCE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "float_text.c")
#: the tables' sizes and scale in float_text.c
_POW5_COUNT, _POW5_INV_COUNT, _POW5_BITS = 326, 342, 125
_M64 = (1 << 64) - 1


def pow5_tables() -> tuple[list[int], list[int]]:
    """``(POW5, POW5_INV)`` of float_text.c as flat [low, high] 64-bit words: 5^i scaled to
    125 bits (truncated), and 2^(bits(5^i) - 1 + 125) / 5^i rounded up."""
    pow5, inv = [], []
    for i in range(_POW5_COUNT):
        p = 5**i
        shift = p.bit_length() - _POW5_BITS
        v = p >> shift if shift >= 0 else p << -shift
        pow5 += [v & _M64, v >> 64]
    for i in range(_POW5_INV_COUNT):
        p = 5**i
        v = (1 << (p.bit_length() - 1 + _POW5_BITS)) // p + 1
        inv += [v & _M64, v >> 64]
    return pow5, inv


def choice() -> str:
    """``COSIM_FLOAT_TEXT``: ``"c"`` (the default) or ``"python"``; ValueError otherwise (the
    CLI checks it before any work)."""
    from cosim import config  # (absolute: the writer processes import this file on its own)

    value = config.value(FLOAT_TEXT_ENV)
    if value not in ("c", "python"):
        raise ValueError(f"{FLOAT_TEXT_ENV}={value!r}: allowed are 'c' (the default) and 'python'")
    return value


def library_path() -> "str | None":
    """The compiled formatter (compiled now if it is not in the cache yet), or None: no C
    compiler, ``COSIM_FLOAT_TEXT=python``, or a file that does not load (with a warning). A
    compile error raises (not hidden)."""
    if choice() == "python":
        return None
    if not _COMPILED:  # once a process
        from cosim.build.buildenv import compiled_library

        so = compiled_library(SOURCE, "loop", "COSIM_LOOP_CACHE")
        _COMPILED.append(None if so is None else str(so))
    return _COMPILED[0]


_COMPILED: list = []  # [the library's path or None], once a process


_LIBRARIES: dict = {}  # path -> the loaded library, its tables handed over (once a process)


def _load(path: str):
    lib = _LIBRARIES.get(path)
    if lib is None:
        lib = ctypes.CDLL(path)
        lib.cosim_float_text_init.argtypes = [
            ctypes.c_void_p,
            ctypes.c_size_t,
            ctypes.c_void_p,
            ctypes.c_size_t,
        ]
        lib.cosim_format_rows.argtypes = [
            ctypes.c_void_p,
            ctypes.c_size_t,
            ctypes.c_size_t,
            ctypes.c_void_p,
        ]
        lib.cosim_format_rows.restype = ctypes.c_size_t
        lib.cosim_float_text_max.restype = ctypes.c_size_t
        pow5, inv = pow5_tables()
        t5 = (ctypes.c_uint64 * len(pow5))(*pow5)
        ti = (ctypes.c_uint64 * len(inv))(*inv)
        if lib.cosim_float_text_init(t5, len(pow5), ti, len(inv)) != 0:
            raise RuntimeError(f"{path}: its tables do not have the sizes of {__file__}")
        _LIBRARIES[path] = lib
    return lib


def row_formatter(ncols: int) -> "RowFormatter | PythonRowFormatter":
    """A :class:`RowFormatter` of the compiled library (:func:`library_path`), else a
    :class:`PythonRowFormatter`."""
    path = library_path()
    return PythonRowFormatter(ncols) if path is None else RowFormatter(path, ncols)


class RowFormatter:
    """Rows of float64 (row-major, ``ncols`` a row) as CSV text, from the library at
    ``path`` (:func:`library_path`)."""

    def __init__(self, path: str, ncols: int):
        self._lib, self.ncols = _load(path), ncols
        self._per_row = self._lib.cosim_float_text_max() * max(ncols, 1) + 1
        self._out = ctypes.create_string_buffer(0)

    def rows(self, values, nrows: int) -> bytes:
        """The text of ``nrows`` rows of ``values``: a bytes object of at least
        nrows * ncols float64 (native byte order), or a C-contiguous float64 numpy array."""
        if isinstance(values, bytes):
            if len(values) < 8 * nrows * self.ncols:
                raise ValueError(
                    f"{len(values)} bytes hold fewer than {nrows} rows of {self.ncols} float64"
                )
            src = values
        else:
            dt = values.dtype
            if (
                (dt.kind, dt.itemsize, dt.isnative) != ("f", 8, True)
                or not values.flags.c_contiguous
                or values.size < nrows * self.ncols
            ):
                raise ValueError(
                    f"the rows must be C-contiguous float64, {nrows} x {self.ncols} at least"
                )
            src = values.ctypes.data
        need = nrows * self._per_row
        if ctypes.sizeof(self._out) < need:
            self._out = ctypes.create_string_buffer(need)
        n = self._lib.cosim_format_rows(src, nrows, self.ncols, self._out)
        return ctypes.string_at(self._out, n)


class PythonRowFormatter:
    """The text of :class:`RowFormatter` through ``repr``, the same bytes (slower: about
    1 us a value)."""

    def __init__(self, ncols: int):
        self.ncols = ncols
        self._fmt = ",".join(["%r"] * ncols) + "\n"

    def rows(self, values, nrows: int) -> bytes:
        """As :meth:`RowFormatter.rows`."""
        n = nrows * self.ncols
        flat = memoryview(values).cast("d") if isinstance(values, bytes) else values.reshape(-1)
        if len(flat) < n:
            raise ValueError(f"{len(flat)} values hold fewer than {nrows} rows of {self.ncols}")
        return ((self._fmt * nrows) % tuple(flat[:n].tolist())).encode()
