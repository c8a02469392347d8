"""The C text of doubles (cosim/observer/float_text.c) against Python's repr, byte for byte:
random bit patterns over the whole range, the edges of the exponent layout, powers of two and
ten with their neighbours, decimals rounded to every length with their neighbours; and the
CSV writers that use it, with its fallback and the refusal of a bad COSIM_FLOAT_TEXT."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.observer import float_text

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(float_text.library_path() is None, reason="no C compiler")


def _c_text(values: np.ndarray) -> list[str]:
    values = np.ascontiguousarray(values, dtype=np.float64)
    return float_text.row_formatter(1).rows(values, values.size).decode().split("\n")[:-1]


def _assert_like_repr(values: np.ndarray) -> None:
    got = _c_text(values)
    expected = [repr(v) for v in np.asarray(values, dtype=float).tolist()]
    assert len(got) == len(expected)
    bad = [(e, g) for e, g in zip(expected, got) if e != g]
    assert not bad, f"{len(bad)} of {len(expected)} differ from repr, e.g. {bad[:5]}"


@pytest.mark.rule("master-csv-repr")
def test_random_bit_patterns_like_repr():
    """Uniform over all 2^64 patterns: every exponent, subnormals, NaNs with payloads."""
    rng = np.random.default_rng(20261218)
    _assert_like_repr(
        rng.integers(0, 2**64, 1_000_000, dtype=np.uint64, endpoint=False).view(np.float64)
    )


def test_the_portable_multiplication_gives_the_same_text(tmp_path):
    """Compiled for a target without 128-bit integers (the 64-bit halves path), the text is
    the same: random bit patterns and the powers of two with their neighbours."""
    from cosim.build.buildenv import SHARED_CFLAGS, c_compiler

    so = tmp_path / "float_text_portable.so"
    subprocess.run(
        [c_compiler(), *SHARED_CFLAGS, "-DFLOAT_TEXT_PORTABLE", "-o", str(so), float_text.SOURCE],
        check=True,
        capture_output=True,
    )
    rng = np.random.default_rng(11)
    p2 = np.ldexp(1.0, np.arange(-1074, 1024))
    values = np.concatenate(
        [
            rng.integers(0, 2**64, 300_000, dtype=np.uint64, endpoint=False).view(np.float64),
            p2,
            np.nextafter(p2, np.inf),
            np.nextafter(p2, -np.inf),
        ]
    )
    portable = float_text.RowFormatter(str(so), 1).rows(values, values.size)
    assert portable == float_text.row_formatter(1).rows(values, values.size)
    assert portable.decode().split("\n")[:-1] == [repr(v) for v in values.tolist()]


@pytest.mark.rule("master-csv-repr")
def test_powers_of_two_and_ten_and_their_neighbours_like_repr():
    p2 = np.ldexp(1.0, np.arange(-1074, 1024))
    p10 = np.array([float(f"1e{k}") for k in range(-323, 309)])
    for p in (p2, p10):
        _assert_like_repr(
            np.concatenate([p, np.nextafter(p, np.inf), np.nextafter(p, -np.inf), -p])
        )


@pytest.mark.rule("master-csv-repr")
def test_rounded_decimals_and_their_neighbours_like_repr():
    """Values with short shortest forms and the doubles next to them (which need 16-17
    digits): where a wrong interval or a wrong rounding of the last digit would show."""
    rng = np.random.default_rng(7)
    x = rng.uniform(-1e3, 1e3, 200_000) * 10.0 ** rng.integers(-30, 30, 200_000)
    digits = rng.integers(1, 17, 200_000)
    r = np.array([float(f"{a:.{d}g}") for a, d in zip(x.tolist(), digits.tolist())])
    _assert_like_repr(np.concatenate([r, np.nextafter(r, np.inf), np.nextafter(r, -np.inf)]))


@pytest.mark.rule("master-csv-repr")
def test_layout_edges_like_repr():
    """Where repr switches between positional and exponent form, integers, the extremes."""
    edges = [
        0.0,
        -0.0,
        float("nan"),
        -float("nan"),
        float("inf"),
        -float("inf"),
        5e-324,
        -5e-324,
        2.2250738585072014e-308,
        2.225073858507201e-308,
        1.7976931348623157e308,
        1e16,
        9999999999999998.0,
        1e16 + 2,
        1e15,
        123456789012345.6,
        1e-4,
        9.999999999999999e-05,
        1e-5,
        0.1,
        0.2,
        0.30000000000000004,
        1 / 3,
        2 / 3,
        2.0**53,
        2.0**53 + 2,
        2.0**63,
        2.0**64,
        1e22,
        1e23,
        5e-310,
        1e100,
        1e-100,
    ]
    _assert_like_repr(np.array(edges + [-v for v in edges]))
    _assert_like_repr(np.arange(-100_000, 100_000, dtype=float) * 0.5)
    assert _c_text(np.array([1e16, 1e-5, 1e100, -1e-300, 1234.5, 5.0])) == [
        "1e+16",
        "1e-05",
        "1e+100",
        "-1e-300",
        "1234.5",
        "5.0",
    ]


def test_rows_have_the_csv_layout_and_check_their_input():
    f = float_text.row_formatter(3)
    rows = np.array([[0.0, 1.5, -2.0], [1e-3, float("nan"), 1e30]])  # float32-safe values
    assert f.rows(rows, 2) == b"0.0,1.5,-2.0\n0.001,nan,1e+30\n"
    assert f.rows(rows.tobytes(), 2) == f.rows(rows, 2)
    assert f.rows(rows, 0) == b""
    py = float_text.PythonRowFormatter(3)
    assert py.rows(rows, 2) == py.rows(rows.tobytes(), 2) == f.rows(rows, 2)
    with pytest.raises(ValueError, match="C-contiguous float64"):
        f.rows(rows.astype(np.float32), 2)
    with pytest.raises(ValueError, match="C-contiguous float64"):
        f.rows(rows.astype(">f8"), 2)
    with pytest.raises(ValueError, match="C-contiguous float64"):
        f.rows(rows[:, ::2], 2)
    with pytest.raises(ValueError, match="fewer than 3 rows"):
        f.rows(rows.tobytes(), 3)


def _csv_values(rng) -> tuple[np.ndarray, np.ndarray]:
    values = np.column_stack(
        [
            rng.standard_normal(900) * 10.0 ** rng.integers(-300, 300, 900),
            np.r_[[5e-324, -0.0, 1 / 3, float("nan"), float("inf")], rng.standard_normal(895)],
        ]
    )
    return np.arange(900) * 1e-4, values


@pytest.mark.rule("master-float-text-fallback")
def test_write_csv_same_bytes_with_and_without_the_c_text(tmp_path, monkeypatch):
    """write_csv with the C text, with COSIM_FLOAT_TEXT=python, and without a C compiler
    writes the same bytes (over more than one chunk of rows)."""
    from cosim.build import buildenv
    from cosim.observer import results

    monkeypatch.setattr(results, "CSV_CHUNK_ROWS", 256)
    times, values = _csv_values(np.random.default_rng(5))
    names = ["p.a", "p.b"]
    results.write_csv(tmp_path / "c.csv", names, times, values)
    monkeypatch.setenv("COSIM_FLOAT_TEXT", "python")
    assert float_text.library_path() is None
    results.write_csv(tmp_path / "py.csv", names, times, values)
    monkeypatch.delenv("COSIM_FLOAT_TEXT")
    monkeypatch.setattr(buildenv, "c_compiler", lambda: None)
    monkeypatch.setattr(float_text, "_COMPILED", [])  # not the path found before
    assert float_text.library_path() is None
    results.write_csv(tmp_path / "nocc.csv", names, times, values)
    text = (tmp_path / "py.csv").read_bytes()
    assert text.count(b"\n") == 901 and b"5e-324" in text and b"-0.0" in text
    assert (tmp_path / "c.csv").read_bytes() == text == (tmp_path / "nocc.csv").read_bytes()


def test_the_csv_writer_process_without_the_library_formats_the_same(tmp_path, monkeypatch):
    from cosim.observer import stream

    times, values = _csv_values(np.random.default_rng(6))
    for choice in ("c", "python"):
        monkeypatch.setenv("COSIM_FLOAT_TEXT", choice)
        sink = stream.CsvSink(tmp_path / f"{choice}.csv", ["p.a", "p.b"])
        for a in range(0, 900, 256):
            sink.write(times[a : a + 256], values[a : a + 256])
        sink.close()
    assert (tmp_path / "c.csv").read_bytes() == (tmp_path / "python.csv").read_bytes()


@pytest.mark.rule("master-float-text-knob")
def test_a_bad_cosim_float_text_is_refused_before_any_work(tmp_path):
    out = tmp_path / "out"
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "cosim",
            "run",
            str(ROOT / "scenarios" / "paper.toml"),
            "-q",
            "--no-plots",
            "--output-dir",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "COSIM_FLOAT_TEXT": "fast"},
    )
    assert p.returncode == 2
    assert p.stderr.strip() == (
        "cosim: error: COSIM_FLOAT_TEXT='fast': allowed are 'c' (the default) and 'python'"
    )
    assert not out.exists()
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "cosim",
            "sweep",
            str(ROOT / "studies" / "smoke.toml"),
            "--output-dir",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "COSIM_FLOAT_TEXT": "fast"},
    )
    assert p.returncode == 2 and "COSIM_FLOAT_TEXT='fast'" in p.stderr and not out.exists()


@pytest.mark.rule("master-float-text-fallback")
def test_a_damaged_library_warns_and_the_text_falls_back_to_repr(tmp_path, monkeypatch):
    """A library in the cache that does not load (damaged, or built for another kind of
    machine sharing the cache) is not used: a warning, then repr writes the same bytes."""
    import platform

    from cosim.build import buildenv
    from cosim.observer import results

    monkeypatch.setenv("COSIM_LOOP_CACHE", str(tmp_path / "cache"))
    so = buildenv.compiled_library(float_text.SOURCE, "loop", "COSIM_LOOP_CACHE")
    assert so is not None and so.parent == tmp_path / "cache"
    monkeypatch.setattr(platform, "machine", lambda: "another-cpu")
    other = buildenv.compiled_library(float_text.SOURCE, "loop", "COSIM_LOOP_CACHE")
    assert other is not None and other != so  # one library per kind of machine
    monkeypatch.undo()
    damaged = tmp_path / "damaged"  # a new path: dlopen reuses a library loaded by its path
    damaged.mkdir()
    (damaged / so.name).write_bytes(b"not a shared library")
    monkeypatch.setenv("COSIM_LOOP_CACHE", str(damaged))
    monkeypatch.setattr(float_text, "_COMPILED", [])
    with pytest.warns(RuntimeWarning, match="does not load"):
        assert float_text.library_path() is None
    times, values = _csv_values(np.random.default_rng(8))
    results.write_csv(tmp_path / "fallback.csv", ["p.a", "p.b"], times, values)
    monkeypatch.setenv("COSIM_FLOAT_TEXT", "python")
    results.write_csv(tmp_path / "repr.csv", ["p.a", "p.b"], times, values)
    assert (tmp_path / "fallback.csv").read_bytes() == (tmp_path / "repr.csv").read_bytes()
