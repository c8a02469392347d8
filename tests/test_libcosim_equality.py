"""OSP libcosim (libcosimpy) runs our FMUs and gets our answers.

Each system runs in our master (Jacobi, fixed step) and in libcosim twice: loaded from the SSP
that ``cosim export-ssp`` writes (libcosim's SSP loader, its fixed-step algorithm, osp
annotations), and built through libcosim's API (slaves, initial values, connections). Every
recorded variable at every communication point must agree to 1e-12.

Why not bit for bit: libcosim keeps time in integer nanoseconds and passes each step size as
the difference of two converted time points, ``to_double(t + h) - to_double(t)``, which is
not exactly 1e-3 (e.g. 0.0010000000000000009 at t = 0.032 s); the plant integrates with that h.
The differences seen are ~1e-17 (tiny FMUs) to ~1e-13 (plant internal forces, in N).
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim import master, scenario
from cosim import ssp_export as se
from tests.conftest_fmus import plant_fmu, project_fmus  # noqa: F401 (fixtures)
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
    ours = master.run(s)
    target = se.export(s, tmp_path / f"{name}.ssp") if how == "ssp" else s
    theirs = se.run_libcosim(target, ours.names)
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
    ours = master.run(s)
    theirs = se.run_libcosim(se.export(s, tmp_path / "mr.ssp"), ours.names)
    diff = _compare(ours, theirs)
    assert diff <= TOL, f"libcosim multi-rate vs ours: max |difference| = {diff:.3g}"


def test_paper_scenario_in_libcosim(tmp_path):
    """The paper's system (scenarios/paper.toml: trajectory, controller, plant), Jacobi, the
    same FMUs and steps, 0.5 s."""
    from cosim import cli

    paper = REPO_SCENARIOS / "paper.toml"
    if not paper.exists():
        pytest.skip("scenarios/paper.toml does not exist yet")
    s = scenario.load(paper)
    scenario.set_algorithm(s, "jacobi")
    scenario.set_times(s, duration=0.5)
    cli.build_missing(s)
    if scenario.missing_fmus(s):
        pytest.skip(f"FMUs not built: {scenario.missing_fmus(s)}")
    scenario.validate(s)
    ours = master.run(s)
    theirs = se.run_libcosim(se.export(s, tmp_path / "paper.ssp"), ours.names)
    diff = _compare(ours, theirs)
    assert diff <= TOL, f"paper scenario, libcosim vs ours: max |difference| = {diff:.3g}"
