"""The model compiled into the FMUs (cosim/build/fmucompile.py) against the same model as Python.

The FMUs ship ``biglide``'s hot modules as extension modules built by Cython from the same
source, next to that source; an interpreter with another extension suffix, or an FMU built
with ``compile="off"``, runs the ``.py`` files (with :mod:`biglide.cython_shim` where Cython is
not installed). Both must give the same trajectories bit for bit: the C compiler is told not to
contract floating point and Cython keeps Python's semantics for ``/`` and ``**``.

The two kinds of FMUs bundle the same ``biglide`` tree, hence the same build-unique package
name, so each run is its own process (a process imports that package once).
"""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import fmus
from cosim.build import fmucompile
from cosim.build.fmubuild import read_build_info

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(
    fmucompile.cython_version() is None or fmucompile.toolchain() is None,
    reason="no Cython or no C compiler: the FMUs ship pure Python",
)

_RUN = r"""
import json, sys
from pathlib import Path
import numpy as np
if {hide_cython}:
    sys.modules["cython"] = None  # an interpreter without Cython: biglide.cython_shim
from cosim import scenario as sc
import cosim
s = sc.load({scenario!r})
for k, v in {options!r}:
    s = sc.apply_option(s, k, v)
sc.set_times(s, None, {duration!r})
for f in s.fmus.values():
    f.path = Path({fmu_dir!r}) / f.path.name
sc.validate(s)
r = cosim.run(s)
np.save({out!r}, np.column_stack([r.time, r.values]))
import re
# the bundled packages' modules, by their names in the sources (the build-unique suffix dropped)
loaded = {{re.sub(r"_[0-9a-f]{{12}}[.]", ".", n, count=1): getattr(m, "__file__", "")
          for n, m in sys.modules.items() if n.startswith("biglide_") and "." in n}}
print(json.dumps({{"status": r.status, "rows": len(r.time), "names": list(r.names),
                  "modules": loaded, "cython": sys.modules.get("cython") is not None}}))
"""


def _run(fmu_dir: Path, out: Path, options, duration: float, hide_cython: bool = False) -> dict:
    code = _RUN.format(
        scenario=str(ROOT / "scenarios" / "paper.toml"),
        options=list(options),
        duration=duration,
        fmu_dir=str(fmu_dir),
        out=str(out),
        hide_cython=hide_cython,
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def pure_fmus(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("pure_fmus")
    fmus.build_all(out, compile="off")
    return out


def test_fmus_carry_compiled_modules_beside_their_source(project_fmus):
    suffix = fmucompile.extension_suffix()
    for name, path in project_fmus.items():
        info = read_build_info(path)
        assert info["compiled"]["status"] == "compiled", (name, info["compiled"])
        assert info["compiled"]["modules"] == sorted(fmus.COMPILED_MODULES)
        listing = set(zipfile.ZipFile(path).namelist())
        for module in fmus.COMPILED_MODULES:
            top, stem = module.split(".", 1)
            package = info["module_names"][top]  # the FMU's renamed package
            stem = stem.replace(".", "/")
            assert f"resources/{package}/{stem}.py" in listing, (name, module)
            assert f"resources/{package}/{stem}{suffix}" in listing, (name, module)


@pytest.mark.rule("fmus-compile-modes")
def test_compile_off_ships_the_source_only(pure_fmus):
    for path in sorted(pure_fmus.glob("*.fmu")):
        assert read_build_info(path)["compiled"] == {"status": "off"}
        assert not [
            n for n in zipfile.ZipFile(path).namelist() if n.endswith(fmucompile.extension_suffix())
        ]


@pytest.mark.parametrize(
    "options",
    [
        [("controller", "pdc")],
        [("controller", "ctc")],
        [("controller", "pdc"), ("payload", 1.632), ("eps", 1e-3)],
        [("controller", "ctc"), ("payload", 0.816)],
    ],
    ids=["pdc", "ctc", "pdc-payload-1ms", "ctc-payload"],
)
@pytest.mark.rule("fmus-compiled-identical")
def test_compiled_and_pure_trajectories_are_identical(project_fmus, pure_fmus, tmp_path, options):
    compiled_dir = next(iter(project_fmus.values())).parent
    a = _run(compiled_dir, tmp_path / "compiled.npy", options, 0.5)
    b = _run(pure_fmus, tmp_path / "pure.npy", options, 0.5, hide_cython=True)
    # the runs did use the two paths
    suffix = fmucompile.extension_suffix()
    compiled = {n: f.endswith(suffix) for n, f in a["modules"].items()}
    pure = {n: f.endswith(".py") for n, f in b["modules"].items()}
    for module in fmus.COMPILED_MODULES:
        assert compiled[module], (module, a["modules"])
        assert pure[module], (module, b["modules"])
    assert not b["cython"]
    assert a["status"] == b["status"] and a["rows"] == b["rows"] > 100
    x, y = np.load(tmp_path / "compiled.npy"), np.load(tmp_path / "pure.npy")
    assert x.shape == y.shape
    # bit for bit, every recorded variable at every row (NaN-free: the runs are ok or diverged
    # by the stop condition, not by a NaN)
    assert np.array_equal(x.view(np.uint64), y.view(np.uint64)), (
        f"first difference at row {np.argwhere(x != y)[0].tolist()}: {a['names']}"
    )


@pytest.mark.rule("fmus-compile-modes")
def test_without_cython_auto_ships_the_source_with_a_warning_and_on_refuses(tmp_path, monkeypatch):
    from cosim.build.fmubuild import BuildError

    monkeypatch.setattr(fmucompile, "cython_version", lambda: None)
    with pytest.warns(
        RuntimeWarning, match="ships its model as pure Python.*Cython is not installed"
    ):
        (path,) = fmus.build_all(tmp_path / "auto", names=["BiglidePlant"], compile="auto")
    assert read_build_info(path)["compiled"]["status"].startswith(
        "not compiled: Cython is not installed"
    )
    assert not [
        n for n in zipfile.ZipFile(path).namelist() if n.endswith(fmucompile.extension_suffix())
    ]
    with pytest.raises(BuildError, match="compile='on'.*Cython is not installed"):
        fmus.build_all(tmp_path / "on", names=["BiglidePlant"], compile="on")


@pytest.mark.rule("fmus-compile-modes")
def test_an_unknown_compile_mode_is_refused(tmp_path):
    from cosim.build.fmubuild import BuildError

    with pytest.raises(BuildError, match="compile='fast': expected one of auto, on, off"):
        fmus.build_all(tmp_path, names=["BiglidePlant"], compile="fast")


_CAPI = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
import importlib
pkg = sys.argv[2]
dyn = importlib.import_module(pkg + ".dynamics")
control = importlib.import_module(pkg + ".control")
design = importlib.import_module(pkg + ".pdc_design")
out = {"dynamics": dyn.__file__, "capi": sorted(getattr(dyn, "__pyx_capi__", {}))}
body = dyn.nominal_body(importlib.import_module(pkg + ".parameters").NOMINAL)
out["qdd"] = list(dyn.joint_accelerations(body, -0.03, 0.03, 0.0, 0.0, 1.0, -1.0))
ctrl = control.PdcController(design.embedded_gains())
try:  # sliders in the wrong order: the C call chain law -> internal_forces -> _geometry raises
    ctrl.compute(0.03, -0.03, 0.0, 0.0, 0.03, -0.03, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    out["error"] = None
except dyn.KinematicsError as e:
    out["error"] = str(e)
print(json.dumps(out))
"""


@pytest.mark.rule("fmus-compiled-errors")
def test_compiled_modules_call_each_other_as_c_and_keep_python_errors(project_fmus, tmp_path):
    """The .pxd declarations make the calls between the compiled modules C calls (the module
    exports them through its C API); a KinematicsError raised three C calls deep still reaches
    the Python caller with its message."""
    path = project_fmus["BiglidePlant"]
    with zipfile.ZipFile(path) as zf:
        zf.extractall(tmp_path)
    package = read_build_info(path)["module_names"]["biglide"]
    proc = subprocess.run(
        [sys.executable, "-c", _CAPI, str(tmp_path / "resources"), package],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout)
    assert out["dynamics"].endswith(fmucompile.extension_suffix())
    assert {"_geometry", "joint_accelerations", "inverse_dynamics", "internal_forces"} <= set(
        out["capi"]
    )
    from biglide.dynamics import joint_accelerations, nominal_body
    from biglide.parameters import NOMINAL

    assert out["qdd"] == list(
        joint_accelerations(nominal_body(NOMINAL), -0.03, 0.03, 0.0, 0.0, 1.0, -1.0)
    )
    assert out["error"] is not None and "q2 - q1 must lie in (0, 2a)" in out["error"]


@pytest.mark.rule("fmus-compile-cache")
def test_a_changed_declaration_file_is_a_new_cache_entry():
    """The cache key of a compiled module covers the .pxd files (a C call into another module
    depends on that module's declarations)."""
    src = b"import cython\n"
    a = fmucompile._digest("p.m", src, {"p.d": b"cpdef double f(double x)\n"}, "cc", "inc")
    b = fmucompile._digest("p.m", src, {"p.d": b"cpdef double f(double y)\n"}, "cc", "inc")
    c = fmucompile._digest("p.m", src, {}, "cc", "inc")
    assert len({a, b, c}) == 3


_VECTORS = r"""
import importlib, json, sys
sys.path.insert(0, sys.argv[1])
pkg = sys.argv[2]
dyn = importlib.import_module(pkg + ".dynamics")
plant_mod = importlib.import_module(pkg + ".plant")
control = importlib.import_module(pkg + ".control")
design = importlib.import_module(pkg + ".pdc_design")
P = importlib.import_module(pkg + ".parameters").NOMINAL
x0, y0 = importlib.import_module(pkg + ".kinematics").workspace_centre(P.a)
plant = plant_mod.AugmentedPlant(P, x0, y0)
plant.step(1e-3, 1.0, -1.0)
body = dyn.linkage_body(P)
ddq, lam = dyn.forward_dynamics(body, plant.q, plant.dq, [1.0, -1.0])
cmd = control.PdcController(design.embedded_gains()).command(plant.q, plant.dq, plant.q, [0, 0], [0, 0],
                                                              plant.Gamma_applied)
print(json.dumps({"plant": plant_mod.__file__, "dynamics": dyn.__file__, "control": control.__file__,
                  "X": plant.X.tolist(), "lambda_": plant.lambda_.tolist(),
                  "M_J": dyn.mass_matrix(body, plant.q).tolist(), "ddq": ddq.tolist(), "lam": lam.tolist(),
                  "Gamma": cmd.Gamma.tolist(), "h": cmd.h.tolist()}))
"""


def test_the_vector_api_compiled_is_the_pure_one(project_fmus, tmp_path):
    """The vector API (biglide.dynamics.mass_matrix, forward_dynamics; the plant's q, X,
    lambda_; PdcController.command) from the compiled modules gives the pure modules' floats."""
    path = project_fmus["BiglidePlant"]
    with zipfile.ZipFile(path) as zf:
        zf.extractall(tmp_path)
    package = read_build_info(path)["module_names"]["biglide"]
    proc = subprocess.run(
        [sys.executable, "-c", _VECTORS, str(tmp_path / "resources"), package],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout)
    for module in ("plant", "dynamics", "control"):
        assert out.pop(module).endswith(fmucompile.extension_suffix()), module
    from biglide.control import PdcController
    from biglide.dynamics import forward_dynamics, linkage_body, mass_matrix
    from biglide.kinematics import workspace_centre
    from biglide.parameters import NOMINAL
    from biglide.pdc_design import embedded_gains
    from biglide.plant import AugmentedPlant

    plant = AugmentedPlant(NOMINAL, *workspace_centre(NOMINAL.a))
    plant.step(1e-3, 1.0, -1.0)
    body = linkage_body(NOMINAL)
    ddq, lam = forward_dynamics(body, plant.q, plant.dq, [1.0, -1.0])
    cmd = PdcController(embedded_gains()).command(
        plant.q, plant.dq, plant.q, [0, 0], [0, 0], plant.Gamma_applied
    )
    assert out == {
        "X": plant.X.tolist(),
        "lambda_": plant.lambda_.tolist(),
        "M_J": mass_matrix(body, plant.q).tolist(),
        "ddq": ddq.tolist(),
        "lam": lam.tolist(),
        "Gamma": cmd.Gamma.tolist(),
        "h": cmd.h.tolist(),
    }
