"""Results written as the run goes (cosim/observer/stream.py).

* CSV, Parquet and one CSV per instance hold the same values as the rows a run keeps in
  memory; the streamed results.csv has the same bytes as the one written at the end;
* the peak memory (VmHWM, each run in its own process) of a 20 s run is within 20 MB of a
  2 s run's when streamed (and is not when the rows are kept: the test measures something);
* ``cosim run --stream --csv-per-instance --record-interval`` and ``--format parquet``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim import scenario as sc
from cosim.observer import results, stream

REPO = Path(__file__).resolve().parents[1]
N_OUT = 64

WIDE_SCRIPT = f'''
"""Streaming test FMU: {N_OUT} outputs y_k = sin(k t) + u."""
import math
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class CosimTestWide(Fmi2Slave):
    description = "many outputs"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.t = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input, start=0.0,
                                    description="input"))
        for k in range({N_OUT}):
            setattr(self, f"y{{k}}", 0.0)
            self.register_variable(Real(f"y{{k}}", causality=Fmi2Causality.output,
                                        description=f"output {{k}}"))

    def do_step(self, current_time, step_size):
        self.t = current_time + step_size
        for k in range({N_OUT}):
            setattr(self, f"y{{k}}", math.sin(k * self.t) + self.u)
        return True
'''


@pytest.fixture(scope="module")
def wide_fmu(tmp_path_factory) -> Path:
    from cosim.build.fmubuild import FmuSpec, build_fmu, native_toolchain

    if native_toolchain() is None:
        pytest.skip("no C compiler or Python headers")
    src = tmp_path_factory.mktemp("wide_src") / "cosimtest_wide.py"
    src.write_text(textwrap.dedent(WIDE_SCRIPT))
    return build_fmu(
        FmuSpec("CosimTestWide", src, binary="native"), tmp_path_factory.mktemp("wide_fmu")
    )


def wide_text(fmu: Path, duration: float, base: float = 5e-4) -> str:
    return f'''
[simulation]
stop_time = {duration}
base_step = {base}
[fmus.a]
path = "{fmu.as_posix()}"
[fmus.b]
path = "{fmu.as_posix()}"
[[connections]]
from = "a.y1"
to = "b.u"
[[connections]]
from = "b.y2"
to = "a.u"
[record]
variables = "all outputs"
'''


def wide(fmu: Path, duration: float, base: float = 5e-4) -> sc.Scenario:
    import tomllib

    s = sc.from_dict(tomllib.loads(wide_text(fmu, duration, base)), fmu.parent, "wide.toml")
    sc.validate(s)
    return s


@pytest.mark.rule("master-stream-same-bytes")
def test_formats_hold_the_same_values(wide_fmu, tmp_path):
    s = wide(wide_fmu, 0.5, 1e-3)  # 501 rows: several chunks below
    kept = cosim.run(s)
    assert kept.ok
    results.write_result_csv(kept, tmp_path / "kept.csv")
    d_csv, d_pq = tmp_path / "csv", tmp_path / "pq"
    d_csv.mkdir()
    d_pq.mkdir()
    import cosim.observer.stream as st

    old = st.CHUNK_ROWS
    st.CHUNK_ROWS = 64
    try:
        sinks = stream.make_sinks(d_csv, s.record, "csv", per_instance=True)
        r1 = cosim.run(s, sinks=sinks)
        r2 = cosim.run(s, sinks=stream.make_sinks(d_pq, s.record, "parquet"))
    finally:
        st.CHUNK_ROWS = old
    assert r1.ok and r2.ok and len(r1.time) == 0  # streamed: nothing kept
    assert (d_csv / "results.csv").read_bytes() == (tmp_path / "kept.csv").read_bytes()
    import pyarrow.parquet as pq

    table = pq.read_table(d_pq / "results.parquet")
    assert table.column_names == ["time", *s.record]
    assert np.array_equal(table.column("time").to_numpy(), kept.time)
    for k, name in enumerate(s.record):
        assert np.array_equal(table.column(name).to_numpy(), kept.values[:, k]), name
    for inst in ("a", "b"):
        data = results.read_csv(d_csv / f"{inst}.csv")
        assert list(data)[0] == "Time"
        assert np.array_equal(data["Time"], kept.time)
        for var in list(data)[1:]:
            assert np.array_equal(data[var], kept[f"{inst}.{var}"]), var
    assert sorted(list(results.read_csv(d_csv / "a.csv"))[1:]) == sorted(
        f"y{k}" for k in range(N_OUT)
    )


@pytest.mark.rule("master-stream-stop-row")
def test_small_chunks_and_a_stop_keep_every_row(wide_fmu, tmp_path):
    s = wide(wide_fmu, 0.05, 1e-3)
    kept = cosim.run(s, stop_condition=lambda t, v: t >= 0.0305)
    import cosim.observer.stream as st

    old = st.CHUNK_ROWS
    sink = stream.CsvSink(tmp_path / "results.csv", s.record)
    try:
        st.CHUNK_ROWS = 7
        r = cosim.run(s, stop_condition=lambda t, v: t >= 0.0305, sinks=[sink])
    finally:
        st.CHUNK_ROWS = old
    assert r.status == kept.status == "diverged"
    data = results.read_csv(tmp_path / "results.csv")
    assert np.array_equal(data["time"], kept.time)  # the stopping row kept, as in memory


MEASURE = r"""
import json, sys, tomllib
sys.path.insert(0, {root!r})
from pathlib import Path
from cosim import scenario as sc
import cosim
from cosim.observer import stream
s = sc.from_dict(tomllib.loads({text!r}), Path({base!r}), "wide.toml")
sc.validate(s)
out = Path({out!r})
sinks = stream.make_sinks(out, s.record, "csv") if {streamed!r} else None
r = cosim.run(s, sinks=sinks)
# VmHWM: the peak resident set of this program (ru_maxrss would include the parent's
# memory before exec)
hwm = next(int(x.split()[1]) for x in open("/proc/self/status") if x.startswith("VmHWM:"))
print(json.dumps({{"ok": r.ok, "maxrss_kb": hwm}}))
from cosim.fmi.files import exit_process
exit_process(0)
"""


def _peak_mb(fmu: Path, duration: float, out: Path, streamed: bool) -> float:
    out.mkdir(parents=True, exist_ok=True)
    code = MEASURE.format(
        root=str(REPO),
        text=wide_text(fmu, duration),
        base=str(fmu.parent),
        out=str(out),
        streamed=streamed,
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    info = json.loads(p.stdout.strip().splitlines()[-1])
    assert info["ok"]
    return info["maxrss_kb"] / 1024.0


@pytest.mark.rule("master-stream-memory")
def test_peak_memory_bounded_when_streamed(wide_fmu, tmp_path):
    short = _peak_mb(wide_fmu, 2.0, tmp_path / "s2", True)
    long = _peak_mb(wide_fmu, 20.0, tmp_path / "s20", True)
    assert long - short <= 20.0, (short, long)
    # kept in memory: 40001 rows x 129 columns x 8 B = 41 MB more
    kept = _peak_mb(wide_fmu, 20.0, tmp_path / "k20", False)
    print(f"peak MB: streamed 2 s {short:.1f}, 20 s {long:.1f}; kept 20 s {kept:.1f}")
    assert kept - short > 30.0, (short, kept)
    n_rows = len((tmp_path / "s20" / "results.csv").read_text().splitlines()) - 1
    assert n_rows == 40001


def test_cli_stream_options(wide_fmu, tmp_path):
    from cosim.app.cli import main

    path = tmp_path / "wide.toml"
    path.write_text(wide_text(wide_fmu, 0.1, 1e-3))
    out = tmp_path / "out"
    assert (
        main(
            [
                "run",
                str(path),
                "--output-dir",
                str(out),
                "-q",
                "--csv-per-instance",
                "--record-interval",
                "0.01",
            ]
        )
        == 0
    )
    data = results.read_csv(out / "results.csv")
    assert len(data["time"]) == 11 and data["time"][1] == 0.01
    assert (out / "a.csv").is_file() and (out / "b.csv").is_file()
    units = json.loads((out / "units.json").read_text())
    assert units["time"] == "s" and "a.y0" in units
    assert (
        main(["run", str(path), "--output-dir", str(tmp_path / "pq"), "-q", "--format", "parquet"])
        == 0
    )
    assert (tmp_path / "pq" / "results.parquet").is_file()
    assert not (tmp_path / "pq" / "results.csv").exists()
    assert (
        main(
            [
                "run",
                str(path),
                "--output-dir",
                str(tmp_path / "bad"),
                "-q",
                "--record-interval",
                "0.0015",
            ]
        )
        == 2
    )


def test_the_csv_writer_process_reports_a_write_error(tmp_path):
    """The CSV text is formatted by a child process; a failure there (here: its directory is
    gone) reaches the run as a WriteError naming the partial file it was writing."""
    import shutil

    import numpy as np

    from cosim.observer import stream
    from cosim.observer.results import WriteError

    d = tmp_path / "out"
    d.mkdir()
    sink = stream.CsvSink(d / "results.csv", ["a.x", "a.y"])
    shutil.rmtree(d)
    sink.write(np.array([0.0, 0.1]), np.array([[1.0, 2.0], [3.0, 4.0]]))
    with pytest.raises(WriteError) as e:
        sink.close()
    assert "results.partial.csv" in str(e.value) and "FileNotFoundError" in str(e.value)
    assert not d.exists()


def test_the_csv_writer_process_formats_like_write_csv(tmp_path):
    """Values that stress repr (subnormals, -0.0, 1/3, large exponents, NaN, inf) give the
    same bytes through the writer process as through cosim.observer.results.write_csv."""
    import numpy as np

    from cosim.observer import results, stream

    rng = np.random.default_rng(3)
    values = np.column_stack(
        [
            rng.standard_normal(700) * 10.0 ** rng.integers(-300, 300, 700),
            np.r_[[5e-324, -0.0, 1 / 3, float("nan"), float("inf")], rng.standard_normal(695)],
        ]
    )
    times = np.arange(700) * 1e-4
    names = ["p.a", "p.b"]
    results.write_csv(tmp_path / "kept.csv", names, times, values)
    sink = stream.CsvSink(tmp_path / "results.csv", names)
    for a in range(0, 700, 256):
        sink.write(times[a : a + 256], values[a : a + 256])
    sink.close()
    assert (tmp_path / "results.csv").read_bytes() == (tmp_path / "kept.csv").read_bytes()


def test_the_parquet_writer_process_reports_a_write_error(tmp_path):
    """Parquet is encoded by a child process too; its failure (the directory gone) reaches
    the run as a WriteError naming the partial file it was writing."""
    import shutil

    from cosim.observer.results import WriteError

    d = tmp_path / "out"
    d.mkdir()
    sink = stream.ParquetSink(d / "results.parquet", ["a.x", "a.y"])
    shutil.rmtree(d)
    sink.write(np.array([0.0, 0.1]), np.array([[1.0, 2.0], [3.0, 4.0]]))
    with pytest.raises(WriteError) as e:
        sink.close()
    assert "results.partial.parquet" in str(e.value) and "FileNotFoundError" in str(e.value)
    assert not d.exists()


def test_a_parquet_writer_that_dies_is_a_write_error(tmp_path):
    """The writer process killed mid-run: the next write or the close raises a WriteError
    (the broken pipe); whatever the writer wrote is never renamed to the complete file's
    name (here it was killed before it opened the file)."""
    from cosim.observer.results import WriteError

    sink = stream.ParquetSink(tmp_path / "results.parquet", ["a.x"])
    sink.write(np.array([0.0]), np.array([[1.0]]))
    sink.proc.kill()
    sink.proc.wait()
    with pytest.raises(WriteError) as e:
        for _ in range(100):  # past the pipe's buffer
            sink.write(np.zeros(1024), np.zeros((1024, 1)))
        sink.close()
    assert "results.partial.parquet" in str(e.value) and "exited with -9" in str(e.value)
    assert not (tmp_path / "results.parquet").exists()


def test_the_parquet_writer_process_writes_one_row_group_per_chunk(tmp_path):
    import pyarrow.parquet as pq

    rng = np.random.default_rng(5)
    values = rng.standard_normal((700, 3))
    values[3, 1], values[4, 2] = float("nan"), -0.0
    times = np.arange(700) * 1e-4
    sink = stream.ParquetSink(tmp_path / "results.parquet", ["p.a", "p.b", "p.c"])
    for a in range(0, 700, 256):
        sink.write(times[a : a + 256], values[a : a + 256])
    sink.close()
    f = pq.ParquetFile(tmp_path / "results.parquet")
    assert f.metadata.num_row_groups == 3
    table = f.read()
    assert table.column_names == ["time", "p.a", "p.b", "p.c"]
    assert np.array_equal(table.column("time").to_numpy(), times)
    got = np.column_stack([table.column(n).to_numpy() for n in ("p.a", "p.b", "p.c")])
    assert np.array_equal(got, values, equal_nan=True)
    assert np.signbit(got[4, 2])
    assert not (tmp_path / "results.partial.parquet").exists()


class _FailingSink:
    """A sink whose ``write`` fails after ``ok_writes`` chunks (or, with ``at_close``, whose
    ``close`` fails): what a full disk does to a streamed run."""

    def __init__(self, path, ok_writes: int = 2, at_close: bool = False):
        self.path, self.ok_writes, self.at_close = Path(path), ok_writes, at_close
        self.rows = 0
        self.closed = False

    def write(self, times, values) -> None:
        import errno
        import os

        if not self.at_close and self.ok_writes == 0:
            raise results.WriteError(self.path, OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)))
        self.ok_writes -= 1
        self.rows += len(times)

    def close(self) -> None:
        import errno
        import os

        self.closed = True
        if self.at_close:
            raise results.WriteError(self.path, OSError(errno.EIO, os.strerror(errno.EIO)))


@pytest.mark.rule("master-stream-write-error")
def test_a_sink_that_cannot_write_stops_the_run_as_an_error(wide_fmu, tmp_path):
    """The write error stops the run at the record point where it is found (status "error",
    the FMUs closed as after any failure), is kept in RunResult.write_error and is not
    raised; no row is handed to the sinks after it."""
    s = wide(wide_fmu, 2.0)
    sink = _FailingSink(tmp_path / "results.partial.csv")
    r = cosim.run(s, sinks=[sink])
    assert r.status == "error" and "No space left on device" in r.message
    assert isinstance(r.write_error, results.WriteError)
    assert r.rows_written == sink.rows == 2 * stream.CHUNK_ROWS
    assert 0 < r.stop_time < 2.0 and sink.closed


def test_a_write_error_found_at_close_is_kept(wide_fmu, tmp_path):
    s = wide(wide_fmu, 0.2)
    r = cosim.run(s, sinks=[_FailingSink(tmp_path / "results.partial.csv", at_close=True)])
    assert r.status == "ok" and r.stop_time == 0.2
    assert "Input/output error" in str(r.write_error)
