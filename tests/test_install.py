"""What the command line says of itself: ``cosim --version``, ``cosim info`` (the
accelerations active, and why not), metrics.json's ``engine`` (the loop, the formatter, the
FMUs' compiled models and binary), the version in the FMUs' modelDescription, and the wheel's
contents (``python -m build``; the installed wheel itself runs in scripts/check-wheel.sh).
"""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from functools import partial
from pathlib import Path

import pytest

from cosim import config
from tests.hostile.corpus import REPO, cosim as run_cli, ensure_paper_fmus

cosim = partial(run_cli, cwd=REPO, timeout=600)
PAPER = REPO / "scenarios" / "paper.toml"


def test_version_prints_the_versions_that_matter():
    p = cosim("--version")
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert lines[0] == f"biglide-cosim {config.__version__}"
    for start in ("Python 3.", "fmpy ", "numpy ", "pythonfmu ", "FMI 2.0 and 3.0"):
        assert any(line.startswith(start) for line in lines), (start, lines)


def test_info_says_what_is_active_and_why_not(project_fmus):  # noqa: F811
    fmu_dir = Path(project_fmus["BiglidePlant"]).parent
    p = cosim("info", "--fmus", fmu_dir)
    assert p.returncode == 0, p.stderr
    assert "C loop: active" in p.stdout and "C number formatter: active" in p.stdout
    assert "BiglidePlant.fmu: native binary (runtimes: " in p.stdout
    assert "cp311" in p.stdout or f"cp3{sys.version_info[1]}" in p.stdout
    off = cosim(
        "info", "--fmus", fmu_dir, env={"COSIM_LOOP": "python", "COSIM_FLOAT_TEXT": "python"}
    )
    assert off.returncode == 0, off.stderr
    assert "C loop: NOT active (COSIM_LOOP=python" in off.stdout
    assert "C number formatter: NOT active (COSIM_FLOAT_TEXT=python" in off.stdout
    none = cosim("info", "--fmus", fmu_dir / "nothing-here")
    assert "none built yet" in none.stdout and "compiled models: will" in none.stdout


def _engine(tmp_path: Path, *args: str, env: dict | None = None) -> dict:
    out = tmp_path / "run"
    p = cosim("run", PAPER, "-d", "0.01", "--no-plots", "-q", "--output-dir", out, *args, env=env)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads((out / "metrics.json").read_text())["engine"]


def test_metrics_record_the_engine(tmp_path):
    """The C loop, the C formatter, the compiled models in native FMUs: recorded; a run the C
    loop cannot take, or told not to, says it ran the Python loop and why."""
    ensure_paper_fmus()
    e = _engine(tmp_path)
    assert e["loop"] == "c" and "loop_why" not in e
    assert e["formatter"] == "c"
    assert e["fmus_compiled"] is True and e["native_binary"] is True
    assert set(e["fmus"]) == {"trajectory", "controller", "plant"}
    assert e["fmus"]["plant"]["binary"] == "native" and e["fmus"]["plant"]["compiled"]
    e = _engine(tmp_path, env={"COSIM_LOOP": "python", "COSIM_FLOAT_TEXT": "python"})
    assert e["loop"] == "python" and e["loop_why"] == "COSIM_LOOP=python"
    assert e["formatter"] == "python"
    e = _engine(tmp_path, "--coupling", "iterate")
    assert e["loop"] == "python" and "iterates loops" in e["loop_why"]


def test_the_fmus_carry_the_version(project_fmus):  # noqa: F811
    from xml.etree import ElementTree as ET

    for name, path in project_fmus.items():
        with zipfile.ZipFile(path) as z:
            root = ET.fromstring(z.read("modelDescription.xml"))
        assert root.get("version") == config.__version__, name


@pytest.mark.slow
def test_the_wheel_holds_what_the_commands_need(tmp_path):
    """``python -m build --wheel``: the C sources, the .pxd files, the default scenarios and
    studies, and the version from its one source."""
    p = subprocess.run(
        [sys.executable, "-m", "build", "--wheel", "--outdir", str(tmp_path), str(REPO)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    (wheel,) = tmp_path.glob("*.whl")
    assert wheel.name.startswith(f"biglide_cosim-{config.__version__}-")
    names = set(zipfile.ZipFile(wheel).namelist())
    wanted = [
        "cosim/algorithm/native_loop.c",
        "cosim/observer/float_text.c",
        "cosim/app/data/scenarios/paper.toml",
        "cosim/app/data/scenarios/paper_ctc.toml",
        "cosim/app/data/studies/smoke.toml",
        "cosim/app/data/studies/epsilon_cost.py",
        "biglide/data/pdc_gains.json",
    ]
    wanted += [f.relative_to(REPO).as_posix() for f in (REPO / "fmus" / "native").iterdir()]
    wanted += [f.relative_to(REPO).as_posix() for f in (REPO / "biglide").glob("*.pxd")]
    assert not [w for w in wanted if w not in names]
    assert not [n for n in names if n.startswith(("tests/", "benchmarks/", "build/"))]
