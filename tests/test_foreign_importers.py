"""Two generic importers run the exported paper system to the end: fmpy's ``simulate_ssp`` and
fmu-manipulation-toolbox's ``fmucontainer`` (a container FMU, run here with fmpy).

Both ignore the SSP's parameter values (fmpy applies no bindings; fmucontainer 2.0 reads the
SSP's components and connections only), so they run the FMUs on their own defaults, which are
the paper scenario's (tests/test_open_loop_defaults.py). Both are Jacobi schemes, compared with
``cosim run --master jacobi`` on the same FMUs:

* ``simulate_ssp`` starts every connection at 0: in the first step the controller sees q = 0
  (outside the rails: the safe command, the nominal holding force at the start point, the same
  value our controller computes from the plant's initial outputs) and the plant gets 0 N instead
  of it; the Stribeck stiction holds the plant for that step, so positions do not differ. It
  also accumulates time (``t += h``), which shifts the reference by ~1e-14 s at the end and
  runs one step more (to 0.5001 s). Bound: 1e-12 m on (x, y).
* ``fmucontainer`` (parallel mode = Jacobi) initialises the controller with its own start values
  (they equal the plant's and trajectory's initial outputs) and steps every FMU from the values
  of the previous communication point. Bound: 1e-12 m (measured 0).

Each importer runs in a subprocess (one Python interpreter per process serves all FMUs; a crash
must not take pytest with it). No network: everything runs from the session's FMUs.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
H = 1e-4
T = 0.5
BOUND = 1e-12  # m, see the module docstring


def _run(args, cwd, timeout=900) -> subprocess.CompletedProcess:
    p = subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert p.returncode == 0, (p.stdout[-3000:], p.stderr[-3000:])
    return p


@pytest.fixture(scope="module")
def system(tmp_path_factory, project_fmus):  # noqa: F811
    """The paper scenario on the session's FMUs: its SSP and our Jacobi run of it."""
    d = tmp_path_factory.mktemp("importers")
    fmu_dir = Path(next(iter(project_fmus.values()))).parent.as_posix()
    text = (REPO / "scenarios" / "paper.toml").read_text().replace("../build/fmus", fmu_dir)
    (d / "paper.toml").write_text(text)
    cosim = [sys.executable, "-m", "cosim"]
    _run(
        cosim
        + [
            "export-ssp",
            str(d / "paper.toml"),
            "--master",
            "jacobi",
            "--output",
            str(d / "paper.ssp"),
        ],
        REPO,
    )
    _run(
        cosim
        + [
            "run",
            str(d / "paper.toml"),
            "--master",
            "jacobi",
            "--no-plots",
            "-q",
            "--no-build",
            "--output-dir",
            str(d / "ours"),
        ],
        REPO,
    )
    from cosim.observer.results import read_csv

    ours = read_csv(d / "ours" / "results.csv")
    assert len(ours["time"]) == round(T / H) + 1
    return d, ours


def _xy_difference(x, y, ours, offset: int) -> np.ndarray:
    n = len(x)
    return np.hypot(
        x - ours["plant.x"][offset : offset + n], y - ours["plant.y"][offset : offset + n]
    )


def test_fmpy_simulate_ssp_runs_the_paper_system(system):
    pytest.importorskip("fmpy.ssp.simulation")
    d, ours = system
    script = textwrap.dedent(f"""
        import numpy as np
        from fmpy.ssp.simulation import simulate_ssp
        rows = simulate_ssp({str(d / "paper.ssp")!r}, stop_time={T!r}, step_size={H!r})
        np.save({str(d / "fmpy.npy")!r}, rows)
    """)
    _run([sys.executable, "-c", script], d)  # fmpy raises for any status above fmi2Warning
    rows = np.load(d / "fmpy.npy")
    # rows[k]: time t_k and the values after the step from t_k (ours at t_k+1); t accumulated
    assert rows["time"][-1] == pytest.approx(T, abs=2 * H) and len(rows) in (5000, 5001)
    n = round(T / H)
    assert np.all(np.isfinite(rows["plant.x"])) and np.all(rows["plant.fault_code"] == 0)
    # the first step: all inputs 0, the controller's safe command (= ours at t = 0)
    assert rows["controller.Gamma1"][0] == ours["controller.Gamma1"][0]
    assert rows["plant.Gamma1_applied"][0] == 0.0  # fmpy's zero start of the connection
    diff = _xy_difference(rows["plant.x"][:n], rows["plant.y"][:n], ours, 1)
    print(
        f"fmpy simulate_ssp vs cosim --master jacobi: max |dX| = {diff.max():.3g} m "
        f"at t = {rows['time'][diff.argmax()] + H:.4f} s; forces: "
        f"{np.abs(rows['controller.Gamma1'][:n] - ours['controller.Gamma1'][1 : n + 1]).max():.3g} N"
    )
    assert diff.max() <= BOUND


def test_fmucontainer_runs_the_paper_system(system, tmp_path):
    pytest.importorskip("fmu_manipulation_toolbox")
    d, ours = system
    tool = Path(sys.executable).with_name("fmucontainer")
    if not tool.exists():
        tool = shutil.which("fmucontainer")
    if tool is None:
        pytest.skip("fmucontainer (fmu-manipulation-toolbox) is not installed")
    shutil.copy(d / "paper.ssp", tmp_path / "paper.ssp")
    p = _run([str(tool), "-container", "paper.ssp"], tmp_path)
    assert "step_size=0.0001" in p.stdout + p.stderr  # from the FMUs' DefaultExperiment
    assert (tmp_path / "paper.fmu").is_file()
    script = textwrap.dedent(f"""
        import json, numpy as np
        from fmpy import simulate_fmu
        msgs = []
        def logger(env, name, status, category, message):
            msgs.append((int(status), message.decode("utf-8", "replace")))
        rows = simulate_fmu("paper.fmu", stop_time={T!r}, step_size={H!r}, output_interval={H!r},
                            logger=logger, debug_logging=False,
                            output=["biglideplant.q1", "biglideplant.q2", "biglidepdccontroller.Gamma1",
                                    "biglideplant.Gamma1_applied"])
        np.save("container.npy", rows)
        json.dump(msgs, open("messages.json", "w"))
    """)
    _run([sys.executable, "-c", script], tmp_path)  # fmpy raises for any status above fmi2Warning
    rows = np.load(tmp_path / "container.npy")
    assert len(rows) == round(T / H) + 1 and rows["time"][-1] == pytest.approx(T, abs=1e-12)
    # the container logs some of its own progress with status error ("Solver configure...."):
    # what counts is that no embedded FMU and no step failed
    errors = [
        m
        for s, m in json.loads((tmp_path / "messages.json").read_text())
        if s >= 3 and ("Biglide" in m or "fail" in m.lower() or "cannot" in m.lower())
    ]
    assert errors == []
    from biglide.kinematics import forward_kinematics
    from biglide.parameters import NOMINAL

    # the container exposes the connected variables only: (x, y) from the plant's q, which is
    # how the plant computes its x, y (checked on our run)
    xy = np.array(
        [forward_kinematics(NOMINAL.a, a, b) for a, b in zip(ours["plant.q1"], ours["plant.q2"])]
    )
    assert np.array_equal(xy[:, 0], ours["plant.x"]) and np.array_equal(xy[:, 1], ours["plant.y"])
    xy = np.array(
        [
            forward_kinematics(NOMINAL.a, a, b)
            for a, b in zip(rows["biglideplant.q1"], rows["biglideplant.q2"])
        ]
    )
    diff = _xy_difference(xy[:, 0], xy[:, 1], ours, 0)
    print(
        f"fmucontainer vs cosim --master jacobi: max |dX| = {diff.max():.3g} m; forces: "
        f"{np.abs(rows['biglidepdccontroller.Gamma1'] - ours['controller.Gamma1']).max():.3g} N"
    )
    assert diff.max() <= BOUND
