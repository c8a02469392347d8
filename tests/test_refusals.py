"""Bad input, one case per category (docs/master.md, "Refused before any work"): each
invocation in a subprocess exits 2 with one line naming the field, the value and what is
allowed, no traceback, and nothing written."""

from __future__ import annotations

import subprocess
from functools import partial
from pathlib import Path

import pytest

from tests.hostile.corpus import cosim as run_cli

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "scenarios" / "paper.toml"


cosim = partial(run_cli, timeout=180)


def _study(tmp: Path, body: str, name: str = "study.toml") -> Path:
    p = tmp / name
    p.write_text(f'[study]\nscenario = "{PAPER}"\n{body}')
    return p


def _files(tmp: Path):
    bad = tmp / "latin1.toml"
    bad.write_bytes(b"[simulation]\nstop_time = 1.0 # \xe9t\xe9\n")
    (tmp / "notoml.toml").write_text("[simulation\nstop_time = = 1\n")
    (tmp / "a_file").write_text("not a directory")
    _study(
        tmp,
        '[grid]\n"options.payload" = [0.0]\n[random]\nsamples = 1000000000\n'
        'parameters = { "plant.b1" = { uniform = [1.0, 2.0] } }\n',
        "huge.toml",
    )
    (tmp / "latin1_study.toml").write_bytes(b'[study]\nname = "\xe9"\n')
    _study(
        tmp,
        '[base]\n"simulation.start_time" = 1e12\n"simulation.duration" = 1.0\n'
        '[grid]\n"options.payload" = [0.0]\n',
        "late.toml",
    )
    _study(
        tmp,
        '[base]\n"simulation.duration" = 1e6\n[grid]\n"options.payload" = [0.0]\n',
        "long_runs.toml",
    )
    _study(
        tmp,
        '[base]\n"simulation.duration" = 0.01\n[grid]\n"options.payload" = [0.0]\n',
        "small.toml",
    )


# (id, argv with {tmp} and {out}, words the one line must hold)
CASES = [
    ("scenario-not-utf8", ["run", "{tmp}/latin1.toml"], ["latin1.toml", "not UTF-8"]),
    ("scenario-not-toml", ["run", "{tmp}/notoml.toml"], ["notoml.toml", "not valid TOML"]),
    ("study-not-utf8", ["sweep", "{tmp}/latin1_study.toml"], ["latin1_study.toml", "not UTF-8"]),
    ("results-too-large", ["run", "-d", "1e6"], ["10000000001 rows", "allowed", "record_interval"]),
    (
        "step-below-time-resolution",
        ["run", "-b", "1e12", "-d", "1"],
        ["simulation.base_step = 0.0001", "resolution", "allowed >="],
    ),
    (
        "eps-and-option-eps",
        ["run", "--eps", "1e-4", "-o", "eps=1e-3"],
        ["--eps 0.0001", "-o eps=1e-3", "allowed: one of them"],
    ),
    (
        "option-twice",
        ["run", "-o", "eps=1e-4", "-o", "eps=1e-3"],
        ["-o eps=1e-4", "-o eps=1e-3", "allowed: one value"],
    ),
    ("negative-eps", ["run", "--eps", "-1e-4"], ["--eps -0.0001", "positive number"]),
    ("negative-duration", ["run", "-d", "-1"], ["-1"]),
    ("negative-payload", ["run", "--payload", "-1"], ["delta_m = -1.0", "allowed >= 0"]),
    (
        "parameter-out-of-range",
        ["run", "--set", "plant.a=-1"],
        ["fmus.plant.parameters.a = -1.0", "allowed >= 0"],
    ),
    (
        "eps-not-dividing",
        ["run", "--eps", "0.0338", "-d", "0.1"],
        ["base_step = 0.0338", "not an integer multiple"],
    ),
    (
        "output-is-a-file",
        ["run", "-d", "0.01", "--output-dir", "{tmp}/a_file"],
        ["a_file", "is a file", "allowed"],
    ),
    (
        "output-under-a-file",
        ["run", "-d", "0.01", "--output-dir", "{tmp}/a_file/sub"],
        ["a_file", "not a directory"],
    ),
    (
        "initialization-refused",
        ["run", "-d", "0.01", "--set", "plant.x0=5"],
        ["initialization failed"],
    ),
    (
        "bad-scheduler-scheme",
        ["sweep", "{tmp}/small.toml", "--scheduler", "bogus:://x"],
        ["--scheduler 'bogus:://x'", "allowed: SCHEME://HOST:PORT"],
    ),
    (
        "scheduler-without-port",
        ["sweep", "{tmp}/small.toml", "--scheduler", "tcp://host"],
        ["--scheduler 'tcp://host'", "port"],
    ),
    (
        "sweep-output-is-a-file",
        ["sweep", "{tmp}/small.toml", "--output-dir", "{tmp}/a_file"],
        ["a_file", "is a file"],
    ),
    (
        "random-samples-huge",
        ["sweep", "{tmp}/huge.toml"],
        ["random.samples", "1000000000", "at most 100000"],
    ),
    (
        "sweep-step-below-time-resolution",
        ["sweep", "{tmp}/late.toml"],
        ["run 0", "simulation.base_step = 0.0001", "resolution"],
    ),
    (
        "sweep-results-too-large",
        ["sweep", "{tmp}/long_runs.toml"],
        ["run 0", "rows x 36 columns", "record_interval"],
    ),
    ("workers-zero", ["sweep", "{tmp}/small.toml", "--workers", "0"], ["--workers 0"]),
]


@pytest.mark.parametrize("case, argv, words", CASES, ids=[c[0] for c in CASES])
@pytest.mark.rule("master-refused-exit-2", "master-contradicting-options", "master-negative-option")
def test_refused(tmp_path, case, argv, words):
    _files(tmp_path)
    out = tmp_path / "out"
    argv = [a.format(tmp=tmp_path, out=out) for a in argv]
    if "--output-dir" not in argv:
        argv += ["--output-dir", str(out)]
    before = sorted(p.name for p in tmp_path.iterdir())
    p = cosim(*argv, "-q", cwd=tmp_path)
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    lines = [line for line in p.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, p.stderr
    assert "Traceback" not in p.stderr and "np.float64" not in p.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    # nothing written: no output directory, nothing new beside the inputs
    assert not out.exists(), sorted(out.rglob("*"))
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert not (tmp_path / "a_file").is_dir()


@pytest.mark.rule("master-plain-numbers")
def test_numbers_printed_plainly():
    import numpy as np

    from cosim.scenario.schema import fmt

    assert fmt(np.float64(0.0338)) == "0.0338"
    assert fmt(np.int64(3)) == "3" and fmt(np.bool_(True)) == "true"
    assert fmt(0.0338) == "0.0338" and fmt("a") == "'a'"


def test_results_too_large_for_the_disk(tmp_path):
    """A small tmpfs (where this machine allows mounting one): results.csv would not fit."""
    disk = tmp_path / "small"
    disk.mkdir()
    m = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(disk)],
        capture_output=True,
        text=True,
    )
    if m.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {m.stderr.strip()}")
    try:
        out = disk / "out"
        p = cosim("run", "-d", "1", "-q", "--output-dir", out)
        assert p.returncode == 2, p.stderr
        (line,) = p.stderr.strip().splitlines()
        assert "10001 rows x 36 columns" in line and "free" in line and str(disk) in line
        assert not out.exists() and not list(disk.iterdir())
    finally:
        subprocess.run(["umount", str(disk)], capture_output=True)
