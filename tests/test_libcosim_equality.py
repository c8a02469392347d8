"""OSP libcosim (libcosimpy) runs our FMUs and gets our answers.

Each system runs in our master (Jacobi, fixed step) and in libcosim twice: loaded from the SSP
that ``cosim export-ssp`` writes (libcosim's SSP loader, its fixed-step algorithm, osp
annotations), and built through libcosim's API (slaves, initial values, connections). Every
recorded variable at every communication point must agree to 1e-12.

Why not bit for bit: libcosim keeps time in integer nanoseconds and passes each step size as
the difference of two converted time points, ``to_double(t + h) - to_double(t)``, which is
not exactly 1e-3 (e.g. 0.0010000000000000009 at t = 0.032 s); the plant integrates with that h.
The differences seen are ~1e-17 (tiny FMUs) to ~1e-13 (plant internal forces, in N); in the
closed loop with the CTC controller ~1e-16 m on positions and ~2e-12 N on the commands (1e-13
relative): the tolerance is 1e-12 relative to the variable's scale, max(1, max |value|).

The closed loop with the PDC has an algebraic loop at initialisation (Gamma1 depends directly
on Gamma1_prev = the plant's saturated Gamma1): libcosim iterates it a fixed number of times
(one per FMU), our master until the values stop changing; the initial command differs by
~2e-7 N, an initial-condition difference the controller damps (< 1e-12 after ~0.5 s).

The closed loops run each importer in a fresh process (``importers.run_isolated``): FMUs that
share an interpreter share the bundled ``biglide`` package, imported from the first FMU's
directory, which the first importer deletes after its run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim import scenario
from cosim.ssp import importers, write as ssp_write
from tests.test_ssp_export import REPO_SCENARIOS, TOL, fmus, max_abs_diff, system  # noqa: F401

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def _compare(ours, theirs) -> float:
    assert ours.ok, ours.message
    assert theirs.names == ours.names
    assert len(theirs.time) == len(ours.time)
    assert max_abs_diff(theirs.time, ours.time) < 1e-15
    return max_abs_diff(theirs.values, ours.values)


@pytest.mark.parametrize("how", ["ssp", "api"])
@pytest.mark.parametrize("name", ["chain", "plant_open", "plant_loop"])
def test_libcosim_equals_ours(tmp_path, fmus, name, how):  # noqa: F811
    s = system(name, tmp_path, fmus)
    ours = cosim.run(s)
    target = ssp_write.export(s, tmp_path / f"{name}.ssp") if how == "ssp" else s
    theirs = importers.run_libcosim(target, ours.names)
    diff = _compare(ours, theirs)
    assert diff <= TOL, f"libcosim ({how}) vs ours: max |difference| = {diff:.3g}"
    if name.startswith("plant"):
        assert np.ptp(ours["plant.q1"]) > 1e-3  # the plant really moves


def test_libcosim_multirate_equals_ours(tmp_path, fmus):  # noqa: F811
    """A slower instance (osp:StepSizeHint in the SSP = libcosim's decimation factor) gives
    the same values as our multi-rate Jacobi, held between its steps in both."""
    s = system("plant_loop", tmp_path, fmus)
    s.fmus["fb"].step = 2e-3
    scenario.validate(s)
    ours = cosim.run(s)
    theirs = importers.run_libcosim(ssp_write.export(s, tmp_path / "mr.ssp"), ours.names)
    diff = _compare(ours, theirs)
    assert diff <= TOL, f"libcosim multi-rate vs ours: max |difference| = {diff:.3g}"


def test_paper_scenario_in_libcosim(tmp_path):
    """The paper's system (scenarios/paper.toml: trajectory, PDC controller, plant) exported
    with the Jacobi algorithm, the same FMUs and steps (0.1 ms), 0.5 s: every recorded value
    equals ours to 1e-12 (scaled; reached: 7e-13), the end effector's position to 1e-15 m."""
    from cosim.scenario.prepare import build_missing

    paper = REPO_SCENARIOS / "paper.toml"
    if not paper.exists():
        pytest.skip("scenarios/paper.toml does not exist yet")
    s = scenario.load(paper)
    scenario.set_algorithm(s, "jacobi")
    build_missing(s)
    if scenario.missing_fmus(s):
        pytest.skip(f"FMUs not built: {scenario.missing_fmus(s)}")
    scenario.validate(s)
    ssp = ssp_write.export(s, tmp_path / "paper.ssp")
    ours = importers.run_isolated("cosim", ssp, s.record)
    theirs = importers.run_isolated("libcosim", ssp, s.record)
    assert len(ours.time) == len(theirs.time) == s.n_steps + 1
    assert max_abs_diff(ours.time, theirs.time) < 1e-15
    d = np.abs(theirs.values - ours.values)
    scale = np.maximum(1.0, np.nanmax(np.abs(ours.values), axis=0))
    worst = dict(zip(s.record, (d / scale).max(axis=0)))
    assert (d / scale).max() <= TOL, worst
    positions = [k for k, n in enumerate(s.record) if n in ("plant.x", "plant.y")]
    assert d[:, positions].max() <= 1e-15


def _scaled_diff(ours, theirs) -> np.ndarray:
    """max |difference| per variable / max(1, max |our value|)"""
    d = np.nanmax(np.abs(theirs.values - ours.values), axis=0)
    return d / np.maximum(1.0, np.nanmax(np.abs(ours.values), axis=0))


def _closed_loop(tmp_path, fmus, name):  # noqa: F811
    s = system(name, tmp_path, fmus)
    ssp = ssp_write.export(s, tmp_path / f"{name}.ssp")
    ours = importers.run_isolated("cosim", ssp, s.record)
    theirs = importers.run_isolated("libcosim", ssp, s.record)
    assert len(ours.time) == len(theirs.time) == 1001
    assert max_abs_diff(ours.time, theirs.time) < 1e-15
    return s, ours, theirs


def test_closed_loop_ctc_in_libcosim(tmp_path, fmus):  # noqa: F811
    s, ours, theirs = _closed_loop(tmp_path, fmus, "closed_loop_ctc")
    scaled = _scaled_diff(ours, theirs)
    assert scaled.max() <= TOL, dict(zip(s.record, scaled))
    positions = [k for k, n in enumerate(s.record) if n.split(".")[1] in ("x", "y", "q1", "q2")]
    assert max_abs_diff(ours.values[:, positions], theirs.values[:, positions]) <= TOL
    assert np.ptp(ours["plant.x"]) > 5e-3  # it tracks the circle


def test_closed_loop_pdc_in_libcosim(tmp_path, fmus):  # noqa: F811
    """Equal to 1e-12 once the initial algebraic loop's difference has died out; at t = 0
    the commands differ by the initialisation iterations only (see the module docstring)."""
    s, ours, theirs = _closed_loop(tmp_path, fmus, "closed_loop_pdc")
    d = np.abs(theirs.values - ours.values)
    g = [s.record.index("controller.Gamma1"), s.record.index("controller.Gamma2")]
    # the initialisation iterations: 0 since the controllers' start values are the plant's initial
    # state (libcosim's fixed number of sweeps starts at the fixed point); was ~2e-7 N before
    assert d[0, g].max() < 1e-6
    late = ours.time >= 0.5
    scale = np.maximum(1.0, np.nanmax(np.abs(ours.values), axis=0))
    assert (d[late] / scale).max() <= TOL
    assert (d / scale).max() < 1e-6


REUSE_HOST = r"""
import json, sys
sys.path.insert(0, {root!r})
from cosim.ssp import importers
rows = []
for _ in range(2):
    r = importers.run_libcosim({ssp!r}, ["plant.x", "controller.Gamma1"])
    rows.append([len(r.time), float(r.values[-1, 0]), float(r.values[-1, 1])])
print(json.dumps(rows))
"""


def test_two_pdc_executions_in_one_libcosim_process(tmp_path):
    """libcosim deletes an execution's unzipped FMUs when it is destroyed, while the bundled
    `biglide` package stays imported (from there) in the one embedded interpreter: the PDC must
    read its gains from its own instance's resources, so a second execution in the same process
    runs and gives the same answer."""
    import json
    import subprocess
    import sys

    from cosim.scenario.prepare import build_missing

    paper = REPO_SCENARIOS / "paper.toml"
    s = scenario.load(paper)
    scenario.set_times(s, 0.0, 0.05)
    scenario.set_algorithm(s, "jacobi")
    build_missing(s)
    scenario.validate(s)
    ssp = ssp_write.export(s, tmp_path / "paper.ssp")
    root = str(Path(__file__).resolve().parents[1])
    proc = subprocess.run(
        [sys.executable, "-c", REUSE_HOST.format(root=root, ssp=str(ssp))],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    first, second = json.loads(proc.stdout.strip().splitlines()[-1])
    assert first == second and first[0] > 1
