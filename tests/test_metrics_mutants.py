"""The tracking metrics (biglide.metrics) against a direct computation from their definitions
in the module's docstring: the trapezoidal integrals and maxima, to the bit whether a run is
read in one piece or in chunks; the workspace box and its excursion; the membership spread;
the stop condition and its message; the post-processing hook over a recorded run (found
lacking by mutation testing, docs/mutation.md)."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import pytest

from biglide import metrics
from biglide.kinematics import WORKSPACE_Q1, WORKSPACE_Q2
from biglide.parameters import MODEL_NAMES, NOMINAL
from biglide.plant import STROKE_MARGIN
from biglide.trajectory import DEFAULT_CENTRE, DEFAULT_RADIUS

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def trapz(t, f):
    total = 0.0
    for i in range(len(t) - 1):
        total += 0.5 * (t[i + 1] - t[i]) * (f[i + 1] + f[i])
    return total


# -- the running integral --------------------------------------------------------------------


def test_running_integral_and_extremes_in_chunks_equal_the_whole_sequence():
    t = [0.0, 0.1, 0.25, 0.3, 0.7, 1.0]
    f = [2.0, -1.0, 5.0, 5.0, -3.0, 0.5]
    whole = metrics._Running()
    whole.add(t, f)
    assert whole.integral == trapz(t, f)
    assert (whole.hi, whole.lo) == (5.0, -3.0)
    for cut in range(1, len(t)):
        r = metrics._Running()
        r.add(t[:cut], f[:cut])
        r.add([], [])  # an empty chunk changes nothing
        r.add(t[cut:], f[cut:])
        assert (r.integral, r.hi, r.lo) == (whole.integral, 5.0, -3.0), cut
    # one sample: no area, the sample is both extremes
    r = metrics._Running()
    r.add([1.0], [-4.0])
    assert (r.integral, r.hi, r.lo) == (0.0, -4.0, -4.0)
    r = metrics._Running()
    r.add([], [])
    assert (r.integral, r.hi, r.lo) == (0.0, None, None)


def test_running_extremes_of_a_signal_that_only_falls_or_only_rises():
    r = metrics._Running()
    r.add([0.0, 1.0, 2.0], [3.0, 2.0, 1.0])
    assert (r.hi, r.lo) == (3.0, 1.0)
    r.add([3.0], [7.0])
    assert (r.hi, r.lo, r.integral) == (7.0, 1.0, 2.5 + 1.5 + 4.0)


def signals(n=9):
    t = [0.05 * i for i in range(n)]
    xc, yc = 0.11, 0.06
    x = [xc + (0.02 + 0.001 * i) * math.cos(i) for i in range(n)]
    y = [yc + (0.02 + 0.001 * i) * math.sin(i) for i in range(n)]
    xr = [xc + 0.02 * math.cos(i + 0.1) for i in range(n)]
    yr = [yc + 0.02 * math.sin(i + 0.1) for i in range(n)]
    G1 = [1.0 + i for i in range(n)]
    G2 = [-2.0 * i for i in range(n)]
    return t, x, y, xr, yr, G1, G2, xc, yc


def test_circle_metrics_are_the_trapezoidal_integrals_and_maxima():
    t, x, y, xr, yr, G1, G2, xc, yc = signals()
    m = metrics.circle_metrics(t, x, y, xr, yr, G1, G2, xc, yc, 0.02)
    radial = [abs(math.hypot(x[i] - xc, y[i] - yc) - 0.02) for i in range(len(t))]
    track = [math.hypot(x[i] - xr[i], y[i] - yr[i]) for i in range(len(t))]
    power = [G1[i] ** 2 + G2[i] ** 2 for i in range(len(t))]
    assert m == {
        "IAE": trapz(t, radial),
        "IAE_tracking": trapz(t, track),
        "ISV": trapz(t, power),
        "max_radial_error": max(radial),
        "max_tracking_error": max(track),
    }
    acc = metrics._CircleMetrics(xc, yc, 0.02)
    for a, b in ((0, 4), (4, 5), (5, 9)):
        acc.add(*(s[a:b] for s in (t, x, y, xr, yr, G1, G2)))
    assert acc.n == 9 and acc.result() == m
    empty = metrics._CircleMetrics(xc, yc, 0.02).result()
    assert empty == dict.fromkeys(m, 0.0)


# -- the workspace ------------------------------------------------------------------------------


def test_workspace_metrics_measure_the_excursion_out_of_the_box():
    lo1, hi1 = WORKSPACE_Q1
    lo2, hi2 = WORKSPACE_Q2
    inside = metrics.workspace_metrics([lo1, hi1], [lo2, hi2], True)
    assert inside == {"inside_workspace": True, "workspace_excursion": 0.0}
    assert metrics.workspace_metrics([lo1], [lo2], False)["inside_workspace"] is False
    out = metrics.workspace_metrics([lo1 - 0.002, hi1 + 0.001], [lo2, hi2 + 0.003], True)
    assert out["inside_workspace"] is False
    assert out["workspace_excursion"] == pytest.approx(0.003, abs=1e-15)
    # the excursion found so far is kept, and counts
    assert metrics.workspace_metrics([], [], True, 0.004) == {
        "inside_workspace": False,
        "workspace_excursion": 0.004,
    }
    assert metrics.workspace_metrics([lo1], [], True, 0.0)["inside_workspace"] is True
    assert metrics._excursion([1.0, 2.0], 0.0, 3.0) == 0.0
    assert metrics._excursion([1.0, 2.0], 0.0, 3.0, 0.5) == 0.5
    assert metrics._excursion([-1.0, 5.0], 0.0, 3.0) == 2.0


def test_left_workspace_stops_at_the_rails_widened_box():
    m = STROKE_MARGIN - metrics.DIVERGENCE_MARGIN
    box = {
        "plant.q1": (WORKSPACE_Q1[0] - m, WORKSPACE_Q1[1] + m),
        "plant.q2": (WORKSPACE_Q2[0] - m, WORKSPACE_Q2[1] + m),
    }
    assert metrics.left_workspace.box() == box
    (a, b), (c, d) = box.values()
    for q1, q2 in ((a, c), (b, d), (a, d)):  # the box itself is inside
        assert metrics.left_workspace(0.5, {"plant.q1": q1, "plant.q2": q2}) is None
    msg = metrics.left_workspace(0.25, {"plant.q1": a - 1e-4, "plant.q2": c})
    assert msg == (
        f"diverged: plant.q1 = {a - 1e-4:.6g} m at t = 0.25 s is outside [{a:.4f}, {b:.4f}] m "
        "(the workspace box widened by 9 mm): the robot is lost"
    )
    msg = metrics.left_workspace(1.5, {"plant.q1": a, "plant.q2": d + 2e-4})
    assert msg.startswith(f"diverged: plant.q2 = {d + 2e-4:.6g} m at t = 1.5 s is outside")
    assert metrics.left_workspace.failure_status("plant: WorkspaceError: q1") == "diverged"
    assert metrics.left_workspace.failure_status("plant: fmi2Error") is None


def test_membership_spread_is_the_largest_range_of_a_rule():
    assert metrics.membership_spread([[0.1, 0.5, 0.3], [0.9, 0.2], [0.4]]) == pytest.approx(0.7)
    assert metrics.membership_spread([[], [0.25, 0.5]]) == 0.25
    assert metrics.membership_spread([[], []]) is None
    assert metrics.membership_spread([]) is None


# -- the scenario's side ------------------------------------------------------------------------


def test_reached_stop_reads_the_status_and_the_stop_times():
    ok = SimpleNamespace(status="ok", stop_time=2.0)
    assert metrics._reached_stop(ok, SimpleNamespace(stop_time=2.0)) is True
    assert metrics._reached_stop(ok, SimpleNamespace(stop_time=2.0 + 1e-9)) is True
    assert metrics._reached_stop(ok, SimpleNamespace(stop_time=2.0 + 3e-9)) is False
    assert metrics._reached_stop(ok, SimpleNamespace(stop_time=1.5)) is False
    small = SimpleNamespace(status="ok", stop_time=0.0)
    assert metrics._reached_stop(small, SimpleNamespace(stop_time=0.9e-9)) is True
    assert metrics._reached_stop(small, SimpleNamespace(stop_time=1.1e-9)) is False
    bad = SimpleNamespace(status="diverged", stop_time=2.0)
    assert metrics._reached_stop(bad, SimpleNamespace(stop_time=2.0)) is False
    assert metrics._reached_stop(SimpleNamespace(), None) is True  # nothing says otherwise
    assert metrics._reached_stop(SimpleNamespace(status="error"), None) is False
    assert metrics._reached_stop(SimpleNamespace(stop_time=1.0), SimpleNamespace()) is True


def test_the_circle_is_the_trajectory_instances_or_the_default():
    default = (*DEFAULT_CENTRE, DEFAULT_RADIUS)
    assert metrics._circle_of(None) == default
    assert metrics._circle_of(SimpleNamespace()) == default
    assert metrics._circle_of(SimpleNamespace(fmus={})) == default
    traj = SimpleNamespace(parameters={"xc": 0.1, "radius": 0.01})
    s = SimpleNamespace(fmus={"trajectory": traj})
    assert metrics._circle_of(s) == (0.1, DEFAULT_CENTRE[1], 0.01)
    traj.parameters = {"yc": 0.07}
    assert metrics._circle_of(s) == (DEFAULT_CENTRE[0], 0.07, DEFAULT_RADIUS)


def scenario(name="paper.toml"):
    from cosim.scenario import load

    return load(SCENARIOS / name)


def test_model_report_names_what_the_controller_believes_differently():
    s = scenario()
    r = metrics.model_report(s)
    assert r["controller_model"] == {n: NOMINAL.as_dict()[n] for n in MODEL_NAMES}
    assert r["model_mismatch"] == {}
    s.fmus["controller"].parameters.update(m1=0.9, g=9.7)
    s.fmus["plant"].parameters.update(delta_m=0.5)  # the payload is no mismatch
    r = metrics.model_report(s)
    assert r["controller_model"]["m1"] == 0.9 and r["controller_model"]["g"] == 9.7
    assert r["model_mismatch"] == {
        "m1": {"plant": NOMINAL.m1, "controller": 0.9},
        "g": {"plant": NOMINAL.g, "controller": 9.7},
    }
    kind, params, model, ctrl = metrics._plant_and_controller(s)
    assert kind == "pdc" and params.delta_m == 0.5 and model.m1 == 0.9
    assert ctrl is s.fmus["controller"]
    # values the controller refuses: no model; values the plant refuses: no pair
    s.fmus["controller"].parameters.update(m1=-1.0)
    assert metrics._plant_and_controller(s)[2] is None
    assert metrics.model_report(s) == {"controller_model": None, "model_mismatch": None}
    s.fmus["controller"].parameters.update(m1=0.9)
    s.fmus["plant"].parameters.update(k_t=-1.0)
    assert metrics._plant_and_controller(s) is None
    c = scenario("paper_ctc.toml")
    assert metrics._plant_and_controller(c)[0] == "ctc"
    c.fmus["controller"].path = Path("SomeOtherController.fmu")
    assert metrics._plant_and_controller(c) is None
    del c.fmus["controller"]
    assert metrics._plant_and_controller(c) is None
    assert metrics.model_report(None) == {"controller_model": None, "model_mismatch": None}


def test_stability_margin_reads_omega_and_design_or_their_defaults():
    from biglide.stability import closed_loop_margin

    c = scenario("paper_ctc.toml")
    c.fmus["controller"].parameters.pop("omega", None)
    centre = DEFAULT_CENTRE
    assert metrics.stability_margin(c, centre) == closed_loop_margin("ctc", 50.0)["alpha"]
    s = scenario()
    s.fmus["controller"].parameters.pop("design", None)
    s.fmus["controller"].parameters.update(omega=30.0)
    want = closed_loop_margin("pdc", 30.0, design="min_gain")["alpha"]
    assert metrics.stability_margin(s, centre) == want
    s.fmus["controller"].parameters.update(m1=-1.0)  # no model: no margin
    assert metrics.stability_margin(s, centre) is None


# -- the hook -------------------------------------------------------------------------------------


class Result:
    """A recorded run: ``names``, ``time``, ``result[name]``; with ``chunk`` given, read
    through ``chunks(columns)`` that many rows at a time."""

    def __init__(self, columns, status="ok", stop_time=None, chunk=None, scenario=None):
        self.columns = columns
        self.names = list(columns)
        self.time = columns["time"]
        self.status = status
        if stop_time is not None:
            self.stop_time = stop_time
        if scenario is not None:
            self.scenario = scenario
        if chunk is not None:
            self.chunks = self._chunks
        self.chunk = chunk

    def __getitem__(self, name):
        return self.columns[name]

    def _chunks(self, columns):
        n = len(self.time)
        for a in range(0, n, self.chunk):
            yield (
                self.time[a : a + self.chunk],
                {c: self.columns[c][a : a + self.chunk] for c in columns},
            )


def recorded(n=9, q=True, grades=4, applied=False):
    t, x, y, xr, yr, G1, G2, xc, yc = signals(n)
    cols = {
        "time": t,
        "plant.x": x,
        "plant.y": y,
        "trajectory.x_ref": xr,
        "trajectory.y_ref": yr,
    }
    if applied:
        cols.update({"plant.Gamma1_applied": G1, "plant.Gamma2_applied": G2})
    else:
        cols.update({"controller.Gamma1": G1, "controller.Gamma2": G2})
    if q:
        cols["plant.q1"] = [0.06 + 0.001 * i for i in range(n)]
        cols["plant.q2"] = [0.15 - 0.005 * i for i in range(n)]
    for k in range(grades):
        cols[f"controller.h{k + 1}"] = [0.25 + 0.05 * k * math.sin(i) for i in range(n)]
    return cols, (xc, yc)


def test_the_hook_measures_a_recorded_run_the_same_in_one_piece_or_in_chunks():
    cols, (xc, yc) = recorded()
    s = scenario()
    s.fmus["trajectory"].parameters.update(xc=xc, yc=yc, radius=0.02)
    whole = metrics.hook(Result(cols, stop_time=s.stop_time), scenario=s)
    want = metrics.circle_metrics(
        cols["time"],
        cols["plant.x"],
        cols["plant.y"],
        cols["trajectory.x_ref"],
        cols["trajectory.y_ref"],
        cols["controller.Gamma1"],
        cols["controller.Gamma2"],
        xc,
        yc,
        0.02,
    )
    assert {k: whole[k] for k in want} == want
    assert whole["circle"] == {"xc": xc, "yc": yc, "radius": 0.02}
    # q2 falls to 0.11 m, 0.0195 m below the box
    assert whole["inside_workspace"] is False
    assert whole["workspace_excursion"] == pytest.approx(WORKSPACE_Q2[0] - 0.11, abs=1e-15)
    spread = max(max(cols[h]) - min(cols[h]) for h in metrics.MEMBERSHIPS)
    assert whole["membership_spread"] == spread
    assert whole["stability_margin"] == metrics.stability_margin(s, (xc, yc))
    assert whole["controller_model"] is not None and whole["model_mismatch"] == {}
    assert whole["units"] == metrics.UNITS and whole["units"] is not metrics.UNITS
    assert whole["summary"] == metrics.summary_line(whole, s)
    for chunk in (1, 2, 4, 100):
        assert metrics.hook(Result(cols, stop_time=s.stop_time, chunk=chunk), scenario=s) == whole
    # the scenario the result carries, when none is given
    assert metrics.hook(Result(cols, stop_time=s.stop_time, scenario=s)) == whole


def test_the_hook_without_joints_or_grades_or_commanded_forces():
    cols, _ = recorded(q=False, grades=3, applied=True)
    m = metrics.hook(Result(cols))
    assert m["inside_workspace"] is None and m["workspace_excursion"] is None
    assert m["membership_spread"] is None  # three of the four rules recorded
    assert m["circle"] == {
        "xc": DEFAULT_CENTRE[0],
        "yc": DEFAULT_CENTRE[1],
        "radius": DEFAULT_RADIUS,
    }
    assert m["ISV"] == trapz(
        cols["time"],
        [a * a + b * b for a, b in zip(cols["plant.Gamma1_applied"], cols["plant.Gamma2_applied"])],
    )
    assert m["stability_margin"] is None and m["controller_model"] is None
    # the joints inside the box, the run reached its stop: inside
    cols, _ = recorded(grades=0)
    cols["plant.q2"] = [0.15] * len(cols["time"])
    m = metrics.hook(Result(cols))
    assert m["inside_workspace"] is True and m["workspace_excursion"] == 0.0
    assert metrics.hook(Result(cols, status="diverged"))["inside_workspace"] is False
    # the larger excursion of the two joints
    cols["plant.q1"] = [WORKSPACE_Q1[1] + 0.004] * len(cols["time"])
    cols["plant.q2"] = [WORKSPACE_Q2[1] + 0.002] * len(cols["time"])
    assert metrics.hook(Result(cols))["workspace_excursion"] == pytest.approx(0.004, abs=1e-15)
    cols["plant.q1"], cols["plant.q2"] = (
        cols["plant.q2"],
        [WORKSPACE_Q1[0] - 0.001] * len(cols["time"]),
    )
    assert metrics.hook(Result(cols))["workspace_excursion"] == pytest.approx(
        WORKSPACE_Q2[1] + 0.002 - WORKSPACE_Q1[1], abs=1e-15
    )


def test_the_hook_names_a_column_that_was_not_recorded():
    cols, _ = recorded()
    del cols["controller.Gamma2"]
    with pytest.raises(KeyError) as e:
        metrics.hook(Result(cols))
    assert e.value.args[0] == (
        "none of the columns ('controller.Gamma2', 'plant.Gamma2_applied') was recorded; "
        "add them to [record]"
    )
    cols, _ = recorded()
    del cols["plant.y"]
    with pytest.raises(KeyError, match=r"\('plant.y',\) was recorded"):
        metrics.hook(Result(cols))
