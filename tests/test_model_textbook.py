"""The model reads as the paper: C declarations in the ``.pxd`` files, one mass matrix, and a
vector-valued public API (q, X, lambda, Gamma, M_q) over the scalar kernels.

The vector API is checked against the scalar kernels bit for bit: it is a view of the same
arithmetic, not a second implementation.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import numpy as np
import pytest

from biglide.control import CtcController, PdcController
from biglide.dynamics import (
    forward_dynamics,
    inverse_dynamics,
    joint_accelerations,
    joint_forces,
    joint_mass_matrix,
    linkage_body,
    mass_matrix,
    nominal_body,
)
from biglide.kinematics import workspace_centre
from biglide.parameters import Parameters
from biglide.pdc_design import embedded_gains
from biglide.plant import AugmentedPlant

MODEL = Path(__file__).resolve().parents[1] / "biglide"
#: the modules compiled with a declaration file beside them
DECLARED = sorted(p.with_suffix(".py") for p in MODEL.glob("*.pxd"))
Q = (0.072, 0.147)
DQ = (0.11, -0.07)


def _cython_uses(path: Path) -> list[str]:
    """``cython.X`` in a module, X other than ``compiled``, except in the decorators of the
    methods of a plain Python class: a .pxd declares only extension types' methods (Cython's
    "augmenting .pxd"), so those ``@cython.locals`` can live nowhere else."""
    tree = ast.parse(path.read_text())
    allowed: set[int] = set()
    extension = set(re.findall(r"^cdef class (\w+)", path.with_suffix(".pxd").read_text(), re.M))
    for cls in ast.walk(tree):
        if isinstance(cls, ast.ClassDef) and cls.name not in extension:
            for f in cls.body:
                if isinstance(f, ast.FunctionDef):
                    allowed.update(id(n) for d in f.decorator_list for n in ast.walk(d))
    return sorted(
        {
            f"cython.{n.attr} (line {n.lineno})"
            for n in ast.walk(tree)
            if isinstance(n, ast.Attribute)
            and isinstance(n.value, ast.Name)
            and n.value.id == "cython"
            and n.attr != "compiled"
            and id(n) not in allowed
        }
    )


@pytest.mark.parametrize("path", DECLARED, ids=lambda p: p.name)
def test_c_declarations_live_in_the_pxd(path):
    """Every C type of a compiled module that Cython can take from its .pxd is there: the .py
    names no Cython type (only ``cython.compiled``, to pick C's libm functions)."""
    assert _cython_uses(path) == [], f"{path.name} still declares C types"


def test_the_plant_reads_its_parameters_under_their_own_names():
    """No copies under private abbreviations (``_k``, ``_bt``, ``_ma``, ...): the equations
    read ``k_t``, ``b_t``, ``m_a`` as the paper writes them."""
    text = (MODEL / "plant.py").read_text()
    found = sorted(set(re.findall(r"self\._(?:k|bt|ma|b1|b2|fs|fc|vs|Gmax)\b", text)))
    assert found == []
    p = Parameters(
        k_t=2.0e5, b_t=60.0, Gamma_fs=1.5, Gamma_fc=1.0, v_s=0.02, b1=3.0, b2=4.0, Gamma_max=50.0
    )
    plant = AugmentedPlant(p, *workspace_centre(p.a))
    got = {
        n: getattr(plant, n)
        for n in ("k_t", "b_t", "m_a", "b1", "b2", "Gamma_fs", "Gamma_fc", "v_s", "Gamma_max")
    }
    assert got == {n: getattr(p, n) for n in got}


def test_the_mass_matrix_is_written_once():
    """M_J's entries are written in one place (joint_mass_matrix's helper), not inline in each
    kernel."""
    text = (MODEL / "dynamics.py").read_text()
    assert len(re.findall(r"\brrD = ", text)) == 1


@pytest.mark.parametrize(
    "body",
    [nominal_body(Parameters()), linkage_body(Parameters(delta_m=0.816))],
    ids=["nominal", "linkage"],
)
def test_vector_dynamics_is_the_scalar_kernel(body):
    M = mass_matrix(body, np.array(Q))
    assert M.shape == (2, 2) and M[0, 1] == M[1, 0]
    assert (M[0, 0], M[0, 1], M[1, 1]) == tuple(joint_mass_matrix(body, *Q))
    Gamma = np.array([3.0, -2.0])
    ddq, lam = forward_dynamics(body, np.array(Q), np.array(DQ), Gamma)
    assert ddq.shape == lam.shape == (2,)
    assert (*ddq, *lam) == joint_accelerations(body, *Q, *DQ, *Gamma)
    G = joint_forces(body, Q, DQ, ddq)  # sequences are accepted too
    assert G.shape == (2,)
    assert tuple(G) == inverse_dynamics(body, *Q, *DQ, *ddq)


def test_vector_dynamics_refuses_a_wrong_shape():
    with pytest.raises(ValueError, match=r"q: expected shape \(2,\) \[m\], got \(3,\)"):
        mass_matrix(nominal_body(Parameters()), np.zeros(3))


def test_the_plant_state_as_vectors():
    plant = AugmentedPlant(Parameters(), *workspace_centre(Parameters().a))
    plant.step(1e-3, 1.0, -1.0)
    for name, scalars in (
        ("q", ("q1", "q2")),
        ("dq", ("dq1", "dq2")),
        ("qa", ("qa1", "qa2")),
        ("dqa", ("dqa1", "dqa2")),
        ("X", ("x", "y")),
        ("dX", ("dx", "dy")),
        ("lambda_", ("lambda1", "lambda2")),
        ("Gamma_applied", ("Gamma1_applied", "Gamma2_applied")),
    ):
        v = getattr(plant, name)
        assert isinstance(v, np.ndarray) and v.shape == (2,), name
        assert tuple(v) == tuple(getattr(plant, s) for s in scalars), name


def test_the_controllers_take_vectors():
    q, dq = np.array(Q), np.array(DQ)
    q_ref, dq_ref, ddq_ref = q + 1e-3, np.zeros(2), np.array([0.1, -0.1])
    Gamma_prev = np.array([0.5, -0.4])
    pdc = PdcController(embedded_gains())
    cmd = pdc.command(q, dq, q_ref, dq_ref, ddq_ref, Gamma_prev)
    out = pdc.compute(*q, *dq, *q_ref, *dq_ref, *ddq_ref, *Gamma_prev)
    assert cmd.Gamma.shape == cmd.lambda_hat.shape == (2,) and cmd.h.shape == (4,)
    assert tuple(cmd.Gamma) == (out.Gamma1, out.Gamma2)
    assert tuple(cmd.lambda_hat) == (out.lambda1_hat, out.lambda2_hat)
    assert tuple(cmd.h) == (out.h1, out.h2, out.h3, out.h4)
    assert cmd.output == out
    ctc = CtcController(40.0)
    cmd = ctc.command(q, dq, q_ref, dq_ref, ddq_ref)
    out = ctc.compute(*q, *dq, *q_ref, *dq_ref, *ddq_ref)
    assert tuple(cmd.Gamma) == (out.Gamma1, out.Gamma2) and cmd.output == out


def test_a_controller_refuses_a_wrong_shape():
    with pytest.raises(ValueError, match=r"q_ref: expected shape \(2,\) \[m\], got \(2, 1\)"):
        CtcController(40.0).command(
            np.array(Q), np.zeros(2), np.zeros((2, 1)), np.zeros(2), np.zeros(2)
        )
