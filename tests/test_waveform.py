"""Waveform iteration of the Jacobi macro step (cosim/algorithm/waveform.py,
``[coupling] waveform = true``), with the first-order lags of tests/test_rollback.py.

* along a chain (a -> b, no feedback) it removes Jacobi's delay: the rows equal Gauss-Seidel's
  bit for bit, and plain Jacobi's differ;
* around a feedback loop (a <-> b) the iterates converge within the tolerance (the inputs held
  over each step equal the outputs at its end); the error against the exact solution of the
  coupled linear system is smaller than Jacobi's and first order (held end-of-step inputs are
  a first-order coupling, like Gauss-Seidel's, which here is closer);
* a step that does not converge within max_iterations stops with status error, naming the
  time, the residual and the iterations; unsupported set-ups are refused before any work.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim import scenario as sc
from tests.test_rollback import stiff_fmu  # noqa: F401 (fixture)


def system(
    fmu: Path, base: float, algorithm: str, feedback: bool, coupling: str = ""
) -> sc.Scenario:
    back = '[[connections]]\nfrom = "b.x"\nto = "a.u"\n' if feedback else ""
    text = f'''
[simulation]
stop_time = 0.2
base_step = {base}
record_interval = 0.01
algorithm = "{algorithm}"
[fmus.a]
path = "{fmu.as_posix()}"
parameters = {{ x0 = 1.0, a = 10.0, b = 5.0 }}
{"" if feedback else "inputs = { u = 0.0 }"}
[fmus.b]
path = "{fmu.as_posix()}"
parameters = {{ a = 20.0, b = -20.0 }}
[[connections]]
from = "a.x"
to = "b.u"
{back}
[record]
variables = ["a.x", "b.x"]
{coupling}
'''
    s = sc.from_dict(tomllib.loads(text), fmu.parent, "waveform.toml")
    sc.validate(s)
    return s


WAVEFORM = "[coupling]\nwaveform = true\ntolerance = 1e-13\nmax_iterations = 200"


@pytest.mark.rule("master-waveform")
def test_along_a_chain_it_equals_gauss_seidel(stiff_fmu):  # noqa: F811
    gs = cosim.run(system(stiff_fmu, 0.01, "gauss-seidel", False))
    jac = cosim.run(system(stiff_fmu, 0.01, "jacobi", False))
    wf = cosim.run(system(stiff_fmu, 0.01, "jacobi", False, WAVEFORM))
    assert gs.ok and jac.ok and wf.ok, (gs.message, jac.message, wf.message)
    assert np.array_equal(wf.values, gs.values)
    assert not np.array_equal(jac.values, gs.values)
    it = wf.metrics()["waveform_iterations"]
    assert it["max"] == 2 and it["steps"] == 20  # the second guess is the end-of-step value


def _exact(t: np.ndarray) -> np.ndarray:
    """x' = A x of the loop: a' = -10 a + 5 b, b' = -20 b - 20 a, x(0) = (1, 0)."""
    A = np.array([[-10.0, 5.0], [-20.0, -20.0]])
    w, V = np.linalg.eig(A)
    c = np.linalg.solve(V, np.array([1.0, 0.0]))
    return np.real(np.array([V @ (c * np.exp(w * ti)) for ti in t]))


@pytest.mark.rule("master-waveform")
def test_around_a_loop_it_converges_and_is_first_order(stiff_fmu):  # noqa: F811
    errs = {}
    for h in (0.01, 0.005, 0.0025):
        runs = {
            name: cosim.run(system(stiff_fmu, h, alg, True, extra))
            for name, alg, extra in (
                ("gs", "gauss-seidel", ""),
                ("jacobi", "jacobi", ""),
                ("waveform", "jacobi", WAVEFORM),
            )
        }
        for name, r in runs.items():
            assert r.ok, (name, r.message)
            errs.setdefault(name, []).append(np.abs(r.values - _exact(r.time)).max())
        assert runs["waveform"].metrics()["waveform_iterations"]["max"] < 200
    for k in range(3):  # no delay on either connection: closer than Jacobi (one on both)
        assert errs["waveform"][k] < errs["jacobi"][k]
    order = [math.log2(errs["waveform"][k] / errs["waveform"][k + 1]) for k in range(2)]
    assert all(0.8 < p < 1.3 for p in order), (order, errs)


@pytest.mark.rule("master-waveform-not-converged")
def test_a_step_that_does_not_converge_stops_the_run(stiff_fmu):  # noqa: F811
    capped = "[coupling]\nwaveform = true\ntolerance = 1e-14\nmax_iterations = 2"
    r = cosim.run(system(stiff_fmu, 0.01, "jacobi", True, capped))
    assert r.status == "error"
    assert "waveform iteration did not converge at t = 0.0" in r.message
    assert "after 2 iterations" in r.message and "residual" in r.message


@pytest.mark.rule("master-waveform-refused")
def test_refused_before_any_work(stiff_fmu):  # noqa: F811
    with pytest.raises(sc.ScenarioError, match="iterates Jacobi macro steps"):
        cosim.run(system(stiff_fmu, 0.01, "gauss-seidel", True, WAVEFORM))
    both = WAVEFORM + '\non_discard = "retry"'
    with pytest.raises(sc.ScenarioError, match="cannot be combined"):
        cosim.run(system(stiff_fmu, 0.01, "jacobi", True, both))


@pytest.fixture(scope="module")
def stiff_fmu3(tmp_path_factory) -> Path:
    """The same toy FMU as an FMI 3.0 FMU (the project's FMI 3.0 binary)."""
    import textwrap

    from cosim.build.fmubuild import FmuSpec, build_fmu, native_toolchain
    from tests.test_rollback import STIFF_SCRIPT

    if native_toolchain() is None:
        pytest.skip("no C compiler or Python headers")
    src = tmp_path_factory.mktemp("stiff3_src") / "cosimtest_stiff.py"
    src.write_text(textwrap.dedent(STIFF_SCRIPT))
    return build_fmu(
        FmuSpec("CosimTestStiff", src, binary="native", fmi_version=3),
        tmp_path_factory.mktemp("stiff3_fmu"),
    )


def test_waveform_and_rollback_with_fmi3_fmus(stiff_fmu, stiff_fmu3):  # noqa: F811
    """The FMU-state calls behind waveform iteration and step rejection work with FMI 3.0 FMUs
    (fmi3GetFMUState/fmi3SetFMUState): the same rows as with the FMI 2.0 build."""
    from tests.test_rollback import RETRY, scenario as rollback_scenario

    for fmu_pair in ((stiff_fmu, stiff_fmu3),):
        r2 = cosim.run(system(fmu_pair[0], 0.01, "jacobi", True, WAVEFORM))
        r3 = cosim.run(system(fmu_pair[1], 0.01, "jacobi", True, WAVEFORM))
        assert r2.ok and r3.ok, (r2.message, r3.message)
        assert np.array_equal(r2.values, r3.values)
        q2 = cosim.run(rollback_scenario(fmu_pair[0], 0.01, h_max=0.004, coupling=RETRY))
        q3 = cosim.run(rollback_scenario(fmu_pair[1], 0.01, h_max=0.004, coupling=RETRY))
        assert q2.ok and q3.ok, (q2.message, q3.message)
        assert np.array_equal(q2.values, q3.values)
        assert q3.metrics()["step_rejection"]["rejected_steps"] > 0
