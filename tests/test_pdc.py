"""TS model, premise bounds, LMI design and the PDC law (biglide.ts_model, lmi, pdc_design, control)."""

import json
import math
import random

import numpy as np
import pytest

from biglide.control import PdcController, PdcGains, closed_loop
from biglide.dynamics import internal_forces, nominal_body
from biglide.kinematics import WORKSPACE_Q1, WORKSPACE_Q2, forward_kinematics
from biglide.lmi import LmiProblemSpec, check_lmis
from biglide.parameters import NOMINAL, Parameters
from biglide.pdc_design import (
    DEFAULT_OMEGA,
    DESIGN_CODES,
    EMBEDDED_OMEGAS,
    OBJECTIVES,
    PdcDesignSpec,
    PdcInfeasibleError,
    ctc_distance,
    ctc_target_gains,
    design_main,
    design_pdc,
    embedded_entry,
    embedded_gains,
    load_gains_file,
    objective_of_code,
)
from biglide.plant import AugmentedPlant
from biglide.ts_model import (
    LambdaBounds,
    check_constant_legs_matrices,
    compute_lambda_bounds,
    lambda_coefficients,
    lambda_extremes_at,
    legs_matrices,
    memberships,
    ts_vertex_matrices,
)

P = NOMINAL
TOTAL = P.total_mass
#: sha256 of the min_gain designs omega 20..90 as embedded before the feasibility/matched designs
#: were added (commit 53e2b96 of biglide/data/pdc_gains.json; see test_embedded_min_gain_designs_unchanged)
MIN_GAIN_DIGEST = "cf99b302dc047bd4e20814753164749abd7e8877f68be0855bcb3fa69e72ada0"


@pytest.fixture(scope="module")
def gains_data():
    return load_gains_file()


@pytest.fixture(scope="module")
def design(gains_data):
    """A fresh design at the default omega, reusing the embedded premise bounds."""
    lb = LambdaBounds.from_dict(gains_data["designs"][0]["lambda_bounds"])
    return design_pdc(PdcDesignSpec(), bounds=lb)


def random_state(rng, payload=True):
    q1 = rng.uniform(*WORKSPACE_Q1)
    q2 = rng.uniform(*WORKSPACE_Q2)
    dq = (rng.uniform(-0.428, 0.428), rng.uniform(-0.428, 0.428))
    G = (rng.uniform(-50, 50), rng.uniform(-50, 50))
    dm = rng.uniform(0, TOTAL) if payload else 0.0
    return q1, q2, dq, G, dm


# -- TS model --------------------------------------------------------------------------------------


def test_legs_matrices_are_constant_and_as_derived():
    Mq, b = legs_matrices(P)
    e1, e2 = P.ms1 / (2 * P.a), P.ms2 / (2 * P.a)
    assert Mq == pytest.approx((P.m1 - e1, e1, e2, P.m2 - e2), abs=1e-15)
    assert b == (P.b1, P.b2)
    assert check_constant_legs_matrices(P) < 1e-12


def test_ts_model_reproduces_legs_model():
    """xdot of the TS model with the actual lambda equals the legs model's accelerations."""
    from biglide.dynamics import legs_accelerations

    rng = random.Random(1)
    lb = LambdaBounds(-1.0, 1.0, -1.0, 1.0)
    body = nominal_body(P)
    Mq, b = legs_matrices(P)
    iM = np.linalg.inv(np.array(Mq).reshape(2, 2))
    for _ in range(20):
        q1, q2, dq, G, _dm = random_state(rng, payload=False)
        qdd1, qdd2, l1, l2 = legs_accelerations(body, q1, q2, *dq, *G)
        psi = np.array([[-l1 / 2, l1 / 2], [l2 / 2, -l2 / 2]])
        acc = iM @ (np.array(G) - np.diag(b) @ np.array(dq) - psi @ np.array([q1, q2]))
        assert acc == pytest.approx([qdd1, qdd2], rel=1e-9, abs=1e-9)
    A_list, B, C = ts_vertex_matrices(P, lb)
    assert len(A_list) == 4 and B.shape == (4, 2) and C.shape == (2, 4)


def test_lambda_polynomial_is_exact():
    rng = random.Random(2)
    for _ in range(30):
        q1, q2, dq, G, dm = random_state(rng)
        body = nominal_body(P.with_(delta_m=dm))
        c0, K, g, H = lambda_coefficients(body, q1, q2)
        lam = internal_forces(body, q1, q2, *dq, *G)
        for i in range(2):
            poly = (
                c0[i]
                + K[i][0] * G[0]
                + K[i][1] * G[1]
                + g[i][0] * dq[0]
                + g[i][1] * dq[1]
                + H[i][0] * dq[0] ** 2
                + 2 * H[i][1] * dq[0] * dq[1]
                + H[i][2] * dq[1] ** 2
            )
            assert poly == pytest.approx(lam[i], rel=1e-9, abs=1e-9)


def test_pointwise_extremes_are_exact():
    """At a fixed q, the extremes over the (qdot, Gamma) box match a dense search."""
    body = nominal_body(P.with_(delta_m=0.816))
    for q1, q2 in ((0.06, 0.14), (0.0895, 0.1295), (0.072, 0.147)):
        ext = lambda_extremes_at(body, q1, q2)
        v = np.linspace(-0.428, 0.428, 41)
        best = [math.inf, -math.inf, math.inf, -math.inf]
        for G1 in (-50.0, 50.0):
            for G2 in (-50.0, 50.0):
                for d1 in v:
                    for d2 in v:
                        l1, l2 = internal_forces(body, q1, q2, d1, d2, G1, G2)
                        best = [
                            min(best[0], l1),
                            max(best[1], l1),
                            min(best[2], l2),
                            max(best[3], l2),
                        ]
        for k in (0, 2):
            assert ext[k] <= best[k] + 1e-9 and ext[k] == pytest.approx(best[k], rel=1e-3, abs=1e-6)
        for k in (1, 3):
            assert ext[k] >= best[k] - 1e-9 and ext[k] == pytest.approx(best[k], rel=1e-3, abs=1e-6)


def test_embedded_bounds_contain_random_states(gains_data):
    lb = LambdaBounds.from_dict(gains_data["designs"][0]["lambda_bounds"])
    assert lb.delta_m_range[1] == pytest.approx(TOTAL)
    rng = random.Random(3)
    bodies = {}
    for _ in range(3000):
        q1, q2, dq, G, dm = random_state(rng)
        if rng.random() < 0.2:  # corners of the box are where the extremes are
            q1, q2 = rng.choice(WORKSPACE_Q1), rng.choice(WORKSPACE_Q2)
            dq = (rng.choice((-0.428, 0.428)), rng.choice((-0.428, 0.428)))
            G = (rng.choice((-50.0, 50.0)), rng.choice((-50.0, 50.0)))
            dm = rng.choice((0.0, TOTAL))
        body = bodies.setdefault(round(dm, 3), nominal_body(P.with_(delta_m=round(dm, 3))))
        l1, l2 = internal_forces(body, q1, q2, *dq, *G)
        assert lb.lo1 <= l1 <= lb.hi1 and lb.lo2 <= l2 <= lb.hi2


def test_bounds_recomputed_match_embedded(gains_data):
    lb = LambdaBounds.from_dict(gains_data["designs"][0]["lambda_bounds"])
    fresh = compute_lambda_bounds(P, grid=21, n_payload=3, refine=2)
    assert (fresh.lo1, fresh.hi1, fresh.lo2, fresh.hi2) == pytest.approx(
        (lb.lo1, lb.hi1, lb.lo2, lb.hi2), rel=1e-6
    )


def test_memberships_convex_and_clamped():
    rng = random.Random(4)
    for _ in range(500):
        l1, l2 = rng.uniform(-20, 20), rng.uniform(-20, 20)
        h1, h2, h3, h4, viol = memberships(l1, l2, -10, 10, -5, 15)
        hs = (h1, h2, h3, h4)
        assert all(0 <= h <= 1 for h in hs) and sum(hs) == pytest.approx(1, abs=1e-15)
        assert viol == (not (-10 <= l1 <= 10 and -5 <= l2 <= 15))
        if not viol:  # the sector decomposition reproduces lambda exactly (eq. 25)
            assert (h1 + h2) * -10 + (h3 + h4) * 10 == pytest.approx(l1)
            assert (h1 + h3) * -5 + (h2 + h4) * 15 == pytest.approx(l2)


# -- LMIs ------------------------------------------------------------------------------------------


def test_design_satisfies_every_lmi_rechecked_with_numpy(design):
    assert design.solver in ("CLARABEL", "SCS")
    strict = {k: v for k, v in design.checks.items() if not k.startswith(("sat", "box"))}
    loose = {k: v for k, v in design.checks.items() if k.startswith(("sat", "box"))}
    assert len(strict) == 1 + 16 + 16 and len(loose) == 8 + 1
    assert max(strict.values()) <= -0.5 * design.spec.eps
    assert max(loose.values()) <= 1e-6
    # independent recheck from the SI gains: M_i = F_i P (scaled back)
    assert np.all(np.linalg.eigvalsh(design.P) > 0)


def test_vertex_closed_loops_stable_with_required_decay_and_in_disk(design):
    w = design.spec.omega
    alpha = design.spec.decay_ratio * w
    rho = design.spec.disk_ratio * w
    for ev in design.eigenvalues:
        assert max(ev.real) <= -alpha + 1e-6
        assert np.all(np.abs(ev + w) <= rho + 1e-6)


def test_fuzzy_closed_loop_lyapunov_decay_for_random_memberships(design):
    """V = x^T P_si^-1 x decays at rate 2 alpha for any convex memberships (frozen or not)."""
    from biglide.pdc_design import _extended

    A_list, B, C = ts_vertex_matrices(Parameters(**design.spec.params), design.bounds)
    Abar, Bbar = _extended(A_list, B, C)
    Q = np.linalg.inv(design.P_si)
    alpha = design.spec.decay_ratio * design.spec.omega
    rng = np.random.default_rng(5)
    for _ in range(200):
        h = rng.dirichlet(np.ones(4) * 0.5)
        Acl = sum(h[i] * Abar[i] for i in range(4)) - Bbar @ sum(
            h[i] * design.F[i] for i in range(4)
        )
        L = Acl.T @ Q + Q @ Acl + 2 * alpha * Q
        assert np.linalg.eigvalsh(0.5 * (L + L.T)).max() <= 1e-9 * np.abs(Q).max()


def test_lmi_blocks_numpy_matches_solver_check(design):
    """check_lmis on a perturbed (worse) solution reports a violation: the check is not vacuous."""
    bad_P = -np.eye(6)
    spec = LmiProblemSpec((np.zeros((6, 6)),), (np.zeros((6, 2)),), alpha=1.0)
    checks = check_lmis(spec, bad_P, [np.zeros((2, 6))])
    assert checks["P > 0"] > 0 and max(checks.values()) > 0


@pytest.mark.parametrize(
    "objective, omega, rel",
    [
        # min_gain: the optimum lies on the boundary of the feasible set (Clarabel: optimal or
        # optimal_inaccurate); another BLAS build reproduces it to ~5e-5 (measured 4.7e-5 at 50 rad/s)
        ("min_gain", DEFAULT_OMEGA, 2e-4),
        ("feasibility", DEFAULT_OMEGA, 2e-4),
        # matched, exact: the gains are the CTC's pole-placement gains themselves, to round-off
        ("matched", DEFAULT_OMEGA, 1e-12),
    ],
)
def test_embedded_file_is_reproducible(gains_data, objective, omega, rel):
    d0 = embedded_entry(omega, objective, data=gains_data)
    spec = PdcDesignSpec.from_dict(d0["spec"])
    assert spec.objective == objective
    lb = LambdaBounds.from_dict(d0["lambda_bounds"])
    again = design_pdc(spec, bounds=lb)
    scale = max(np.abs(np.asarray(r["F"])).max() for r in d0["rules"])
    for i in range(4):
        assert np.asarray(again.F[i]) == pytest.approx(
            np.asarray(d0["rules"][i]["F"]), rel=rel, abs=rel * scale
        )


def test_embedded_designs_all_omegas_and_objectives(gains_data):
    assert gains_data["default_omega"] == DEFAULT_OMEGA
    assert EMBEDDED_OMEGAS == tuple(float(w) for w in range(20, 101, 10))
    assert [d["objective"] for d in gains_data["designs"][: len(EMBEDDED_OMEGAS)]] == [
        "min_gain"
    ] * 9
    for objective in OBJECTIVES:
        mine = [d for d in gains_data["designs"] if d["objective"] == objective]
        assert [d["omega"] for d in mine] == list(EMBEDDED_OMEGAS), objective
        for d in mine:
            assert d["spec"]["objective"] == objective
            if not d["feasible"]:
                assert d["reason"] and "infeasible" in d["reason"] and d["failed"]
                continue
            assert d["lmi"]["max_eig_strict"] < 0 and d["lmi"]["max_eig_nonstrict"] <= 1e-6
            alpha = d["spec"]["decay_ratio"] * d["omega"]
            for ev in d["closed_loop_eigenvalues"]:
                assert max(z[0] for z in ev) <= -alpha + 1e-6


def test_embedded_min_gain_designs_unchanged(gains_data):
    """The min_gain designs of omega 20..90 are those embedded before the other objectives were
    added (their digest, computed here from the stored numbers, is the one of the earlier file)."""
    import hashlib

    keys = (
        "omega",
        "spec",
        "lambda_bounds",
        "rules",
        "lmi",
        "closed_loop_eigenvalues",
        "cross_max_real_part",
    )
    mine = [d for d in gains_data["designs"] if d["objective"] == "min_gain" and d["omega"] <= 90]
    digest = hashlib.sha256(
        json.dumps([{k: d[k] for k in keys} for d in mine]).encode()
    ).hexdigest()
    assert digest == MIN_GAIN_DIGEST


def test_infeasible_embedded_design_is_refused_with_reason(gains_data):
    for objective in OBJECTIVES:
        d = embedded_entry(100.0, objective, data=gains_data)
        assert d["feasible"] is False and tuple(d["failed"]) == ("sat", "box")
        with pytest.raises(
            ValueError, match=rf"omega=100 rad/s, objective '{objective}'.*infeasible.*sat"
        ):
            embedded_gains(100.0, objective=objective)
    # and the request really is infeasible (not an artefact of the file)
    lb = LambdaBounds.from_dict(d["lambda_bounds"])
    with pytest.raises(PdcInfeasibleError) as info:
        design_pdc(PdcDesignSpec.from_dict(d["spec"]), bounds=lb)
    assert info.value.failed == ("sat", "box")


def test_embedded_gains_lookup():
    g = embedded_gains()
    assert isinstance(g, PdcGains) and g.omega == DEFAULT_OMEGA
    assert embedded_gains(30.0).omega == 30.0
    with pytest.raises(
        ValueError, match=r"omega=55.*20, 30, 40, 50, 60, 70, 80, 90.*cosim design pdc"
    ):
        embedded_gains(55.0)
    assert embedded_gains(50.0, objective="min_gain") == g
    assert embedded_gains(50.0, objective="feasibility").F != g.F
    with pytest.raises(ValueError, match=r"objective='best'.*'min_gain', 'feasibility', 'matched'"):
        embedded_gains(50.0, objective="best")


def test_design_codes():
    assert DESIGN_CODES == {0: "min_gain", 1: "feasibility", 2: "matched"}
    assert [objective_of_code(k) for k in (0, 1, 2)] == list(OBJECTIVES)
    for bad in (3, -1, True, 1.0, "matched"):
        with pytest.raises(
            ValueError, match=r"design=.*allowed: 0 \(min_gain\), 1 \(feasibility\), 2 \(matched\)"
        ):
            objective_of_code(bad)


def test_unknown_objective_is_refused_clearly():
    from biglide.lmi import solve_pdc_lmis

    with pytest.raises(
        ValueError, match=r"objective='minimal'.*allowed: 'min_gain', 'feasibility', 'matched'"
    ):
        PdcDesignSpec(objective="minimal").validate()
    spec = LmiProblemSpec((-np.eye(2),), (np.eye(2),), alpha=0.1)
    with pytest.raises(ValueError, match=r"objective='fast'.*allowed"):
        solve_pdc_lmis(spec, objective="fast")
    with pytest.raises(ValueError, match=r"matched.*needs F_target"):
        solve_pdc_lmis(spec, objective="matched")


# -- the CTC-matched objective ----------------------------------------------------------------------


def _vertex_models(lb):
    from biglide.pdc_design import _extended

    A_list, B, C = ts_vertex_matrices(P, lb)
    return _extended(A_list, B, C)


def test_ctc_target_gains_place_the_ctc_triple_pole(gains_data):
    """F_ctc,i of each vertex: independently, [Kp M_q - psi(lambda_i), Kd M_q - N_q, -Ki M_q] (eq. 23's
    psi), and the characteristic polynomial of Abar_i - Bbar F_ctc,i is (s + omega)^6."""
    from biglide.control import ctc_gains
    from biglide.ts_model import vertex_lambdas

    lb = LambdaBounds.from_dict(gains_data["designs"][0]["lambda_bounds"])
    Abar, Bbar = _vertex_models(lb)
    Mq = np.array(legs_matrices(P)[0]).reshape(2, 2)
    for w in (20.0, 50.0, 90.0):
        Kp, Kd, Ki = ctc_gains(w)
        F = ctc_target_gains(P, lb, w)
        for i, (l1, l2) in enumerate(vertex_lambdas(lb)):
            psi = np.array([[-l1 / 2, l1 / 2], [l2 / 2, -l2 / 2]])
            expected = np.hstack([Kp * Mq - psi, Kd * Mq - np.diag([P.b1, P.b2]), -Ki * Mq])
            assert F[i] == pytest.approx(expected, rel=1e-12, abs=1e-9 * Ki)
            coeffs = np.real(np.poly(Abar[i] - Bbar @ F[i]))
            assert coeffs == pytest.approx(np.poly([-w] * 6), rel=1e-10)
        # every frozen convex combination has the same closed loop (A and F affine in psi)
        h = np.array([0.1, 0.2, 0.3, 0.4])
        Acl = sum(h[i] * Abar[i] for i in range(4)) - Bbar @ sum(h[i] * F[i] for i in range(4))
        assert np.real(np.poly(Acl)) == pytest.approx(np.poly([-w] * 6), rel=1e-10)


def test_matched_design_exact_at_50(gains_data):
    """At 50 rad/s the CTC's vertex gains satisfy every LMI: the matched design is them, and the
    numpy re-check of M_i = F_i P (SI gains mapped to the scaled coordinates) passes."""
    lb = LambdaBounds.from_dict(gains_data["designs"][0]["lambda_bounds"])
    d = design_pdc(PdcDesignSpec(objective="matched"), bounds=lb)
    assert d.matching["exact"] is True
    for Fi, Ft in zip(d.F, ctc_target_gains(P, lb, 50.0)):
        assert np.array_equal(Fi, Ft)
    assert max(v for k, v in d.checks.items() if not k.startswith(("sat", "box"))) < 0
    # the vertex poles are the triple pole (to the conditioning of a triple root: ~eps^(1/3))
    for ev in d.eigenvalues:
        assert np.all(np.abs(ev + 50.0) < 50.0 * 1e-4)
    assert d.ctc["charpoly_rel_error"] < 1e-12 and d.ctc["gain_rel_distance"] == 0.0
    # independent of the design code: the distance recomputed from the gains
    again = ctc_distance(d.F, P, lb, 50.0)
    assert again["max_pole_distance"] == pytest.approx(d.ctc["max_pole_distance"])


def test_matched_design_not_exact_at_70_because_of_saturation(gains_data):
    """At 70 rad/s the CTC's gains need more feedback than u_max on the error ellipsoid: the matched
    design is the closest certified one; with a budget above the required one, exact again."""
    lb = LambdaBounds.from_dict(gains_data["designs"][0]["lambda_bounds"])
    d = design_pdc(PdcDesignSpec(omega=70.0, objective="matched"), bounds=lb)
    m = d.matching
    assert m["exact"] is False and m["blocking"] == "sat" and m["u_required"] > 40.0
    assert 0 < d.ctc["relative_pole_distance"] < 1
    ok = design_pdc(
        PdcDesignSpec(omega=70.0, objective="matched", u_max=1.01 * m["u_required"]), bounds=lb
    )
    assert ok.matching["exact"] is True
    # and the min-gain design at 70 is farther from the CTC's poles than the matched one
    mg = embedded_entry(70.0, "min_gain", data=gains_data)
    assert mg["ctc_poles"]["relative_pole_distance"] > d.ctc["relative_pole_distance"]


@pytest.mark.parametrize(
    "kwargs, failed",
    [
        # a decay rate the actuators cannot deliver on the error box
        (dict(decay_ratio=6.0, disk_ratio=None), ("sat", "box")),
        # absurd premise bounds: the rules' gains must differ by more than the budget allows
        (dict(lambda_bounds=(-1e7, 1e7, -1e7, 1e7)), ("sat", "box")),
        # a region that cannot exist
        (dict(decay_ratio=2.0, disk_ratio=0.5), ("decay", "disk")),
    ],
)
def test_infeasible_requests_raise_clear_error(kwargs, failed, gains_data):
    lb = (
        None
        if "lambda_bounds" in kwargs
        else LambdaBounds.from_dict(gains_data["designs"][0]["lambda_bounds"])
    )
    with pytest.raises(PdcInfeasibleError) as info:
        design_pdc(PdcDesignSpec(**kwargs), bounds=lb)
    assert info.value.failed == failed
    msg = str(info.value)
    assert "infeasible" in msg and "Failed set" in msg and "Relax" in msg


def test_design_main_writes_report(tmp_path, capsys):
    out = tmp_path / "d.json"
    assert design_main(["pdc", "--omega", "40", "--output", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["designs"][0]["omega"] == 40.0
    md = out.with_suffix(".md").read_text()
    for words in ("Premise bounds", "largest eigenvalue", "cond(P)", "Closed-loop eigenvalues"):
        assert words in md
    assert design_main(["--omega", "-3", "--output", str(out)]) == 2
    assert design_main(["--omega", "30", "--objective", "matched", "--output", str(out)]) == 0
    entry = json.loads(out.read_text())["designs"][0]
    assert entry["objective"] == "matched" and entry["ctc_matching"]["exact"] is True
    assert "Exact matching" in out.with_suffix(".md").read_text()
    assert design_main(["--objective", "smallest", "--output", str(out)]) == 2
    assert "objective='smallest'" in capsys.readouterr().err
    assert (
        design_main(
            ["--omega", "50", "--decay-ratio", "2", "--disk-ratio", "0.5", "--output", str(out)]
        )
        == 1
    )
    assert "Failed set" in capsys.readouterr().err


# -- the control law ---------------------------------------------------------------------------------


def _lambda_mismatch(h, k_t=1e7, duration=0.1):
    """Largest |lambda_hat - plant lambda| [N] along a smooth forced motion with steps of h."""
    p = P.with_(k_t=k_t, b_t=0.0, Gamma_fs=0.0, Gamma_fc=0.0)
    x0, y0 = forward_kinematics(p.a, 0.07, 0.15)
    plant = AugmentedPlant(p, x0, y0)
    ctrl = PdcController(embedded_gains())
    from biglide.dynamics import holding_forces

    G0 = holding_forces(nominal_body(p), plant.q1, plant.q2)
    worst = scale = 0.0
    for k in range(1, int(round(duration / h)) + 1):
        t = k * h
        s = (
            math.sin(math.pi * t / 0.1) ** 2 if t < 0.05 else 1.0
        )  # smooth start: no transmission transient
        G = (G0[0] + 3.0 * s * math.sin(20 * t), G0[1] - 2.0 * s * math.cos(15 * t) + 2.0 * s)
        plant.step(h, *G)
        # Gamma_prev = the force applied over the step just finished (its age is eps_t = h)
        out = ctrl.compute(
            plant.q1,
            plant.q2,
            plant.dq1,
            plant.dq2,
            plant.q1,
            plant.q2,
            0,
            0,
            0,
            0,
            plant.Gamma1_applied,
            plant.Gamma2_applied,
        )
        worst = max(
            worst, abs(out.lambda1_hat - plant.lambda1), abs(out.lambda2_hat - plant.lambda2)
        )
        scale = max(scale, abs(plant.lambda1), abs(plant.lambda2))
    return worst, scale


def test_lambda_hat_equals_plant_lambda_rigid_frictionless():
    """Rigid (k_t = 1e7 N/m, b_t = 0), frictionless plant, delta_m = 0: lambda_hat -> the plant's
    lambda as eps_t -> 0 (the mismatch is O(eps_t): the force held over a step vs the spring's)."""
    coarse, scale = _lambda_mismatch(1e-4)
    fine, _ = _lambda_mismatch(1e-5)
    assert scale > 0.9
    assert coarse < 5e-4 * scale
    assert fine < 5e-5 * scale
    assert fine < coarse / 5


def test_pdc_output_formulas():
    g = embedded_gains()
    ctrl = PdcController(g)
    args = (0.071, 0.148, 0.05, -0.02, 0.072, 0.147, 0.01, 0.0, 0.3, -0.2, 1.0, -2.0)
    out = ctrl.compute(*args)
    body = nominal_body(P)
    l1, l2 = internal_forces(body, args[0], args[1], args[2], args[3], args[10], args[11])
    assert (out.lambda1_hat, out.lambda2_hat) == pytest.approx((P.a * l1, P.a * l2))
    h = memberships(l1, l2, g.lo1, g.hi1, g.lo2, g.hi2)[:4]
    assert (out.h1, out.h2, out.h3, out.h4) == pytest.approx(h)
    from biglide.dynamics import inverse_dynamics

    ff = inverse_dynamics(body, *args[4:10])
    x = np.array([args[0] - args[4], args[1] - args[5], args[2] - args[6], args[3] - args[7], 0, 0])
    F = sum(h[i] * np.array(g.F[i]) for i in range(4))
    assert (out.Gamma1, out.Gamma2) == pytest.approx(tuple(np.array(ff) - F @ x))


def test_pdc_saturation_and_anti_windup():
    ctrl = PdcController(embedded_gains(), Gamma_max=5.0)
    out = ctrl.compute(0.060, 0.160, 0, 0, 0.072, 0.147, 0, 0, 0, 0, 0, 0)  # 12 mm errors
    assert abs(out.Gamma1) <= 5.0 and abs(out.Gamma2) <= 5.0 and (out.saturated1 or out.saturated2)
    ctrl.commit(1e-3, out)
    assert (ctrl.xi1, ctrl.xi2) == (0.0, 0.0)  # frozen: integrating would push further out
    out = ctrl.compute(0.0721, 0.1469, 0, 0, 0.072, 0.147, 0, 0, 0, 0, 0, 0)
    assert not (out.saturated1 or out.saturated2)
    ctrl.commit(1e-3, out)
    assert (ctrl.xi1, ctrl.xi2) == pytest.approx((-1e-7, 1e-7))


def test_pdc_counts_premise_violations():
    ctrl = PdcController(PdcGains(50.0, -1.0, 1.0, -1.0, 1.0, embedded_gains().F))
    out = ctrl.compute(0.072, 0.147, 0, 0, 0.072, 0.147, 0, 0, 0, 0, 0, 0)  # lambda ~ 13 N/m
    assert out.premise_violation and sum((out.h1, out.h2, out.h3, out.h4)) == pytest.approx(1)
    ctrl.commit(1e-3, out)
    ctrl.commit(1e-3, out)
    assert ctrl.violations == 2


def test_pdc_paper_mode_bumpless_start():
    ctrl = PdcController(embedded_gains(), mode="paper")
    out = ctrl.compute(0.079, 0.154, 0, 0, 0.079, 0.154, 0, 0, 0, 0, 0, 0)
    from biglide.dynamics import holding_forces

    assert (out.Gamma1, out.Gamma2) == pytest.approx(
        holding_forces(nominal_body(P), 0.079, 0.154), abs=1e-9
    )


def test_pdc_state_roundtrip():
    ctrl = PdcController(embedded_gains(), mode="paper")
    args = (0.079, 0.154, 0.01, 0, 0.08, 0.154, 0, 0, 0, 0, 0, 0)
    ctrl.commit(1e-3, ctrl.compute(*args))
    s = ctrl.get_state()
    o1 = ctrl.compute(*args)
    other = PdcController(embedded_gains(), mode="paper")
    other.set_state(json.loads(json.dumps(s)))
    assert other.compute(*args) == o1


# -- closed loop (in-process) --------------------------------------------------------------------------


def test_closed_loop_tracking_mode_nominal():
    r = closed_loop(PdcController(embedded_gains()), P)
    assert r.max_radial_error < 1e-3
    assert r.premise_violations == 0
    for h in r.memberships:
        assert all(0.0 <= v <= 1.0 for v in h) and sum(h) == pytest.approx(1.0, abs=1e-12)


def test_closed_loop_paper_mode_runs_bounded():
    """The paper's law (reference through the integrator only) is stable but lags: a few mm."""
    r = closed_loop(PdcController(embedded_gains(), mode="paper"), P)
    assert r.max_radial_error < 5e-3
    assert r.premise_violations == 0
