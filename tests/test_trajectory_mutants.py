"""The reference trajectory's edges that mutation testing found unstated (docs/mutation.md):
every refusal of CircleTrajectory with its exact message and attributes, the bounds the
refusals state (closed box, closed speed bound, the least period and approach they name),
the sampling of peak_joint_speed, the cache of checked parameter sets and its bound, the
approach segment's part in the workspace check, and TrajectoryClock's once-per-time evaluation
and state."""

import math
import re

import pytest

from biglide import trajectory as trj
from biglide.kinematics import WORKSPACE_Q1, WORKSPACE_Q2, inverse_kinematics
from biglide.trajectory import QDOT_LIMIT, CircleTrajectory, TrajectoryClock, TrajectoryError

NAN, INF = float("nan"), float("inf")
R = trj.DEFAULT_RADIUS


@pytest.fixture(autouse=True)
def no_set_checked_yet(monkeypatch):
    """Each test starts with an empty cache of checked parameter sets, so that its
    constructions run the checks whatever ran before in the process."""
    monkeypatch.setattr(trj, "_VALID", set())


def test_error_message_with_and_without_a_reason():
    """'trajectory parameter F=V: [WHY; ]allowed: A', and field, value, allowed kept as given."""
    e = TrajectoryError("radius", 0.02, "radius > 0 m", "too big")
    assert str(e) == "trajectory parameter radius=0.02: too big; allowed: radius > 0 m"
    assert (e.field, e.value, e.allowed) == ("radius", 0.02, "radius > 0 m")
    e = TrajectoryError("profile", 3, "5 (quintic) or 7 (septic)")
    assert str(e) == "trajectory parameter profile=3: allowed: 5 (quintic) or 7 (septic)"
    assert (e.field, e.value, e.allowed) == ("profile", 3, "5 (quintic) or 7 (septic)")


FINITE = "a finite real number"
# (keyword, value refused, allowed): every refusal made before the path is sampled
REFUSALS = [
    ("a", NAN, FINITE),
    ("a", 0.0, "a > 0 m (leg length)"),
    ("a", -0.07, "a > 0 m (leg length)"),
    ("xc", INF, FINITE),
    ("yc", NAN, FINITE),
    ("radius", NAN, FINITE),
    ("radius", True, FINITE),  # a bool is not a number here, though it is an int
    ("radius", "0.007", FINITE),
    ("radius", 0.0, "radius > 0 m"),
    ("period", -INF, FINITE),
    ("period", 0.0, "period > 0 s"),
    (
        "period",
        1e-151,
        "period >= 1e-150 s (and long enough for the joint speed limit, checked next)",
    ),
    ("t_start", INF, FINITE),
    ("t_start", -0.1, "t_start >= 0 s"),
    ("t_approach", NAN, FINITE),
    ("t_approach", -0.1, "t_approach >= 0 s"),
    (
        "t_approach",
        1e-151,
        "0 (no approach) or t_approach >= 1e-150 s (and long enough for the joint speed limit)",
    ),
    ("phase0", INF, FINITE),
    ("qdot_limit", NAN, FINITE),
    ("qdot_limit", 0.0, "qdot_limit > 0 m/s"),
    ("qdot_limit", -1.0, "qdot_limit > 0 m/s"),
    ("direction", 0, "1 (counter-clockwise) or -1 (clockwise)"),
    ("direction", -2, "1 (counter-clockwise) or -1 (clockwise)"),
    ("direction", True, "1 (counter-clockwise) or -1 (clockwise)"),
    ("profile", 6, "5 (quintic) or 7 (septic)"),
    ("profile", True, "5 (quintic) or 7 (septic)"),
]


@pytest.mark.parametrize("field, value, allowed", REFUSALS)
def test_refusal_names_the_field_the_value_and_what_is_allowed(field, value, allowed):
    with pytest.raises(TrajectoryError) as err:
        CircleTrajectory(**{field: value})
    assert str(err.value) == f"trajectory parameter {field}={value!r}: allowed: {allowed}"
    assert err.value.field == field and err.value.allowed == allowed
    assert err.value.value is value  # the value as given, not a converted copy


def test_clockwise_is_accepted_and_runs_the_other_way():
    """direction -1 is allowed: the circle mirrored in its horizontal diameter."""
    ccw, cw = CircleTrajectory(), CircleTrajectory(direction=-1)
    for t in (0.1, 0.25, 0.4):
        p, q = ccw.evaluate(t), cw.evaluate(t)
        assert q.x_ref == pytest.approx(p.x_ref, abs=1e-15)
        assert q.y_ref - cw.yc == pytest.approx(-(p.y_ref - ccw.yc), abs=1e-15)


def test_the_smallest_period_is_only_the_first_bound():
    """1e-150 s passes the underflow guard, then the joint speed bound refuses it, naming the
    least period, which does not depend on the period tried (speeds scale as 1 / period)."""
    with pytest.raises(TrajectoryError) as tiny:
        CircleTrajectory(period=1e-150)
    with pytest.raises(TrajectoryError) as short:
        CircleTrajectory(period=0.2)
    assert tiny.value.field == "period" and tiny.value.value == 1e-150
    assert tiny.value.allowed == short.value.allowed
    assert tiny.value.allowed.endswith(" s for radius 0.007 m (profile 5)")


def _approach_message(t_approach):
    """The refusal of a too fast approach along +x, from its closed form: dq1 = dq2 = dx =
    R s'(tau) / T_a, whose peak s'(1/2) = 15/8 is on the check's 400-interval grid."""
    peak = R * 1.875 / t_approach
    return (
        f"trajectory parameter t_approach={t_approach!r}: the approach segment's peak joint "
        f"speed {peak:.6g} m/s exceeds |dq| <= {QDOT_LIMIT} m/s; allowed: t_approach >= "
        f"{1.875 * R / QDOT_LIMIT:.6g} s, or 0 (no approach)"
    )


@pytest.mark.parametrize("t_approach", [0.01, 1e-150])
def test_too_fast_approach_states_its_peak_and_the_least_duration(t_approach):
    with pytest.raises(TrajectoryError) as err:
        CircleTrajectory(t_approach=t_approach, period=3.0)
    assert str(err.value) == _approach_message(t_approach)
    assert err.value.field == "t_approach" and err.value.value == t_approach


def test_the_least_period_named_is_enough():
    """The refusal of a too short period names a least period: a little above it is accepted,
    a little below refused; the peak it names is the default's peak times 0.5 / 0.2."""
    with pytest.raises(TrajectoryError) as err:
        CircleTrajectory(period=0.2)
    assert err.value.value == 0.2
    tmin = float(re.search(r"period >= (\S+) s", err.value.allowed).group(1))
    peak = CircleTrajectory().peak_joint_speed() * 0.5 / 0.2
    assert f"the peak joint speed {peak:.6g} m/s exceeds" in str(err.value)
    assert tmin == pytest.approx(0.2 * peak / QDOT_LIMIT, rel=1e-5)
    CircleTrajectory(period=tmin * (1 + 1e-5))
    with pytest.raises(TrajectoryError):
        CircleTrajectory(period=tmin * (1 - 1e-4))


def test_speed_bound_is_closed():
    """|dq| <= qdot_limit: a limit equal to the sampled peak is accepted, one ulp less not."""
    peak = CircleTrajectory().peak_joint_speed()
    CircleTrajectory(qdot_limit=peak)
    with pytest.raises(TrajectoryError) as err:
        CircleTrajectory(qdot_limit=math.nextafter(peak, 0.0))
    assert err.value.field == "period"
    # the approach's bound too (400 intervals; a slow revolution that stays far below it)
    kw = dict(period=3.0, t_approach=0.05)
    tr = CircleTrajectory(**kw)
    pa = max(
        max(abs(p.dq1_ref), abs(p.dq2_ref))
        for p in (tr.evaluate(0.05 * i / 400) for i in range(401))
    )
    CircleTrajectory(qdot_limit=pa, **kw)
    with pytest.raises(TrajectoryError) as err:
        CircleTrajectory(qdot_limit=math.nextafter(pa, 0.0), **kw)
    assert err.value.field == "t_approach"


def _centre_allowed():
    cx, cy = trj.default_centre()
    return (
        f"a centre inside the workspace box q1 in {list(WORKSPACE_Q1)} m, q2 in "
        f"{list(WORKSPACE_Q2)} m (default: the workspace centre ({cx:.6g}, {cy:.6g}) m)"
    )


@pytest.mark.parametrize("xc, name", [(0.3, "q2"), (0.0, "q1")])
def test_centre_outside_the_box_names_the_coordinate(xc, name):
    """The centre beyond the box's right (q2 too large, more than q1) and left end (q1 too
    small): the message names the coordinate, its value from the inverse kinematics, the
    box and the default centre."""
    yc = trj.default_centre()[1]
    q = dict(zip(("q1", "q2"), inverse_kinematics(trj.NOMINAL.a, xc, yc)))[name]
    lo, hi = dict(q1=WORKSPACE_Q1, q2=WORKSPACE_Q2)[name]
    with pytest.raises(TrajectoryError) as err:
        CircleTrajectory(xc=xc)
    assert err.value.field == "xc, yc" and err.value.value == (xc, yc)
    assert err.value.allowed == _centre_allowed()
    assert str(err.value) == (
        f"trajectory parameter xc, yc={(xc, yc)!r}: the centre is outside the workspace box: "
        f"{name} reaches {q:.6g} m at (x, y) = ({xc:.6g}, {yc:.6g}) m; the box is {name} in "
        f"[{lo}, {hi}] m; allowed: {err.value.allowed}"
    )


def test_the_box_is_closed_for_the_centre():
    """A centre exactly on q1's lower bound is inside (the box is closed): the centre passes,
    and the circle about it is refused by its radius, whose bound is then 0."""
    a, lo = trj.NOMINAL.a, WORKSPACE_Q1[0]

    def on_bound(y):  # an x whose q1 = x - C(y) is the bound exactly, if one exists for y
        x0 = lo + math.sqrt(a * a - y * y)
        for x in (x0, math.nextafter(x0, 1.0), math.nextafter(x0, 0.0)):
            if inverse_kinematics(a, x, y)[0] == lo:
                return x
        return None

    y = 0.05  # C(y) = 49 mm: q2 = q1 + 2 C(y) = 152.5 mm, inside q2's range
    while on_bound(y) is None:  # a few ulps of y away at most
        y = math.nextafter(y, 1.0)
    x = on_bound(y)
    with pytest.raises(TrajectoryError) as err:
        CircleTrajectory(xc=x, yc=y, radius=1e-4)
    assert err.value.field == "radius"
    assert err.value.allowed.startswith("0 < radius <= 0 m for the centre")


def _limit_radius():
    with pytest.raises(TrajectoryError) as err:
        CircleTrajectory(radius=0.02)
    return float(re.search(r"radius <= (\S+) m", err.value.allowed).group(1))


def test_too_large_radius_names_the_largest_that_fits():
    """The refusal names the circle's worst point and the largest radius for this centre:
    just below it is accepted, just above it refused."""
    with pytest.raises(TrajectoryError) as err:
        CircleTrajectory(radius=0.02)
    assert err.value.value == 0.02
    assert str(err.value).startswith(
        "trajectory parameter radius=0.02: the circle leaves the workspace box: the path "
        "leaves the reachable set ("
    )
    r = _limit_radius()
    assert err.value.allowed == f"0 < radius <= {r:.6g} m for the centre (0.1095, 0.059108) m"
    CircleTrajectory(radius=r * (1 - 1e-5))
    with pytest.raises(TrajectoryError) as err:
        CircleTrajectory(radius=r * (1 + 1e-4))
    assert re.search(
        r"q1 reaches \S+ m at \(x, y\) = \(\S+, \S+\) m; the box is q1 in", str(err.value)
    )


def test_an_approach_ends_on_the_circle():
    """The approach runs from the centre to the circle's start point, no farther: a circle
    just inside the box is accepted with an approach towards its binding point, and with
    one straight up (where a path through x = xc + r / cos(phase0) would leave reach)."""
    r = _limit_radius()
    with pytest.raises(TrajectoryError) as err:
        CircleTrajectory(radius=r * (1 + 1e-4))
    x, y = (
        float(v) for v in re.search(r"at \(x, y\) = \((\S+), (\S+)\) m", str(err.value)).groups()
    )
    xc, yc = trj.default_centre()
    binding = math.atan2(y - yc, x - xc)
    for phase0 in (binding, math.pi / 2):
        tr = CircleTrajectory(radius=r * (1 - 1e-5), t_approach=0.3, phase0=phase0)
        p = tr.evaluate(tr.t0)
        assert math.hypot(p.x_ref - xc, p.y_ref - yc) == pytest.approx(tr.radius, rel=1e-12)


def _sampled_peak(tr, n):
    """max |dq_i| over n + 1 equally spaced times of each segment, ends included."""
    times = [tr.t0 + tr.period * i / n for i in range(n + 1)]
    if tr.t_approach > 0.0:
        times += [tr.t_start + tr.t_approach * i / n for i in range(n + 1)]
    return max(max(abs(tr.evaluate(t).dq1_ref), abs(tr.evaluate(t).dq2_ref)) for t in times)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(),
        dict(t_start=0.1, t_approach=0.25),
        dict(period=3.0, t_approach=0.05),  # the approach is the faster segment
        # n = 2, 3: the approach's grid continued one step would land inside the revolution
        # (at tau = 0.4, 0.27), faster there than at any of the revolution's own samples
        dict(t_approach=0.4),
    ],
)
@pytest.mark.parametrize("n", [2, 3, 5, 7])
def test_peak_joint_speed_samples_each_segment_ends_included(kwargs, n):
    tr = CircleTrajectory(**kwargs)
    assert tr.peak_joint_speed(n) == pytest.approx(_sampled_peak(tr, n), rel=1e-12)


def test_peak_joint_speed_reads_both_joints():
    """On 3 intervals of the default revolution the peak is the right slider's (q2)."""
    tr = CircleTrajectory()
    ts = [tr.period * i / 3 for i in range(4)]
    dq2 = max(abs(tr.evaluate(t).dq2_ref) for t in ts)
    assert dq2 > max(abs(tr.evaluate(t).dq1_ref) for t in ts)
    assert tr.peak_joint_speed(3) == pytest.approx(dq2, rel=1e-12)


def test_peak_joint_speed_includes_the_approach():
    tr = CircleTrajectory(period=3.0, t_approach=0.05)
    approach = R * 1.875 / 0.05  # radial along +x: dq1 = dq2 = dx, peak at tau = 1/2
    assert tr.peak_joint_speed(4) == pytest.approx(approach, rel=1e-12)


def test_a_checked_set_is_not_checked_again(monkeypatch):
    """The checks run once per parameter set and process (the FMU instantiates many)."""
    kw = dict(radius=0.00612345)
    CircleTrajectory(**kw)

    def fail(self):
        raise AssertionError("checked twice")

    monkeypatch.setattr(CircleTrajectory, "_validate", fail)
    CircleTrajectory(**kw)
    with pytest.raises(AssertionError, match="checked twice"):
        CircleTrajectory(radius=0.00612346)


def test_the_cache_of_checked_sets_holds_at_most_256(monkeypatch):
    monkeypatch.setattr(trj, "_VALID", {("not", "a", "set", i) for i in range(255)})
    CircleTrajectory(radius=0.0061)
    assert len(trj._VALID) == 256
    CircleTrajectory(radius=0.0062)
    assert 1 <= len(trj._VALID) <= 256


class _Counting:
    """A trajectory that counts its evaluations."""

    def __init__(self):
        self.inner, self.calls = CircleTrajectory(), []

    def evaluate(self, t):
        self.calls.append(t)
        return self.inner.evaluate(t)


@pytest.mark.parametrize("t0", [0.0, 0.2])
def test_clock_evaluates_once_per_time(t0):
    tr = _Counting()
    clock = TrajectoryClock(tr, t0)
    assert clock.point() == tr.inner.evaluate(t0)
    assert clock.point() == tr.inner.evaluate(t0)
    assert tr.calls == [t0]
    clock.t = 0.3
    assert clock.row() == list(tr.inner.evaluate(0.3))
    assert clock.row() == list(tr.inner.evaluate(0.3))
    assert tr.calls == [t0, 0.3]
    clock.t = t0
    assert clock.point() == tr.inner.evaluate(t0)
    assert tr.calls == [t0, 0.3, t0]


def test_clock_state_is_the_time():
    tr = CircleTrajectory()
    clock = TrajectoryClock(tr, 1)
    assert clock.trajectory is tr and clock.get_state() == (1.0,)
    assert isinstance(clock.t, float)
    clock.set_state((0.25, "ignored"))
    assert clock.t == 0.25 and isinstance(clock.t, float)
    assert clock.point() == tr.evaluate(0.25)
    other = TrajectoryClock(tr, 0.0)
    other.set_state(clock.get_state())
    assert other.row() == clock.row()
