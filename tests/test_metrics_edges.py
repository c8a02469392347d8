"""The tracking metrics (biglide.metrics) at their edges: a run read only through its chunks,
an excursion in an early chunk, a run stopped short of its scenario's stop time, one joint
recorded, the stop-time tolerance itself, signed zeros in the maxima, the margin at another
centre, and the headline line's rounding, payload and duration (found lacking by mutation
testing, docs/mutation.md)."""

from __future__ import annotations

import math

import pytest

from biglide import metrics
from biglide.kinematics import WORKSPACE_Q2
from biglide.stability import closed_loop_margin
from tests.test_metrics_mutants import Result, recorded, scenario


class Streamed(Result):
    """A streamed run: its rows only through ``chunks`` (not held in memory)."""

    def __getitem__(self, name):
        raise AssertionError(f"the hook read the column {name} whole")


def test_the_hook_reads_a_streamed_run_through_its_chunks_only():
    cols, _ = recorded()
    s = scenario()
    whole = metrics.hook(Result(cols, stop_time=s.stop_time), scenario=s)
    streamed = Streamed(cols, stop_time=s.stop_time, chunk=3)
    assert metrics.hook(streamed, scenario=s) == whole


def test_an_excursion_in_an_early_chunk_is_kept():
    cols, _ = recorded(grades=0)
    n = len(cols["time"])
    cols["plant.q2"] = [WORKSPACE_Q2[0] - 0.003] + [0.15] * (n - 1)
    cols["plant.q1"] = [0.06] * n
    for chunk in (1, 2, 5):
        m = metrics.hook(Result(cols, chunk=chunk))
        assert m["workspace_excursion"] == pytest.approx(0.003, abs=1e-15), chunk
        assert m["inside_workspace"] is False


def test_a_run_that_stopped_short_of_the_scenarios_stop_time_was_not_inside():
    cols, _ = recorded(grades=0)
    cols["plant.q2"] = [0.15] * len(cols["time"])
    s = scenario()
    assert metrics.hook(Result(cols, stop_time=s.stop_time), scenario=s)["inside_workspace"]
    short = metrics.hook(Result(cols, stop_time=s.stop_time / 2), scenario=s)
    assert short["inside_workspace"] is False


def test_one_joint_recorded_is_no_workspace_measure():
    cols, _ = recorded(grades=0)
    del cols["plant.q2"]
    m = metrics.hook(Result(cols))
    assert m["inside_workspace"] is None and m["workspace_excursion"] is None


def test_the_stop_time_tolerance_itself_is_reached():
    class R:
        status, stop_time = "ok", 1e-9

    class S:
        stop_time = 0.0

    assert abs(R.stop_time - S.stop_time) == 1e-9 * max(1.0, abs(S.stop_time))
    assert metrics._reached_stop(R, S) is True


def test_the_maxima_keep_the_first_of_equal_values_as_max_and_min_do():
    for f in ([0.0, -0.0], [-0.0, 0.0]):
        r = metrics._Running()
        r.add([0.0, 1.0], f)
        assert math.copysign(1.0, r.hi) == math.copysign(1.0, max(f)), f
        assert math.copysign(1.0, r.lo) == math.copysign(1.0, min(f)), f


def test_the_margin_is_taken_at_the_centre_given():
    c = scenario("paper_ctc.toml")
    centre = (0.1095, 0.06)
    want = closed_loop_margin("ctc", 50.0, centre=centre)["alpha"]
    assert want != closed_loop_margin("ctc", 50.0)["alpha"]
    assert metrics.stability_margin(c, centre) == want


def test_the_summary_line_rounds_scales_and_finds_the_cell():
    m = {"IAE": 1.2344995e-6, "ISV": 9.788, "max_radial_error": 0.000288}
    line = metrics.summary_line(m, None)
    assert line == "IAE 1.234 um*s, ISV 9.788 N^2*s, max radial error 0.288 mm"
    s = scenario()
    s.fmus["plant"].parameters.pop("delta_m", None)  # no payload set: 0 kg, a cell
    assert "the paper's Table 1 (TS, 0 kg)" in metrics.summary_line(m, s)
    # a run from 0.25 s to 0.75 s lasts one period: a cell
    s.start_time, s.stop_time = 0.25, 0.75
    assert "the paper's Table 1 (TS, 0 kg)" in metrics.summary_line(m, s)
    # a controller and no plant: no cell, and no failure
    del s.fmus["plant"]
    assert metrics.summary_line(m, s) == line
