"""cosim.build.fmubuild (generic builder + modelDescription post-processing) and fmus.build_all."""

from __future__ import annotations

import re
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

import fmus
from cosim.build.fmubuild import BuildError, FmuSpec, build_fmu, parse_unit, read_build_info
from tests.conftest_fmus import FmuRun

TOY = """
from biglide_fmu_support import FmuAdapter, inp, out, par, FAULT_CODE


class _Gain:
    def __init__(self, k):
        if k < 0:
            raise ValueError("k must be >= 0")
        self.k, self.t, self.y = k, 0.0, 0.0

    def step(self, h, u):
        self.t += h
        self.y += h * self.k * u

    def get_state(self):
        return (self.t, self.y)

    def set_state(self, s):
        self.t, self.y = s


class {name}(FmuAdapter):
    description = "toy integrator"
    VARIABLES = (inp("u", "N", "input force", 0.0),
                 out("y", "{yunit}", "integral of k u", "_model.y"),
                 out("ku", "N", "k u (feedthrough)", lambda s: s._model.k * s.u),
                 par("k", "1", "gain", 2.0),
                 FAULT_CODE)

    def _create_model(self):
        return _Gain(self.k)

    def _advance(self, t, h):
        self._model.step(h, self.u)
"""


#: A plain pythonfmu slave (no adapter): what the generic builder still builds with pythonfmu's
#: binary.
PLAIN = """
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class PlainGain(Fmi2Slave):
    description = "y = 2 u"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input, description="input", start=0.0))
        self.register_variable(Real("y", causality=Fmi2Causality.output, description="output"))

    def do_step(self, current_time, step_size):
        self.y = 2.0 * self.u
        return True
"""


def toy_spec(tmp_path: Path, name="ToyGain", yunit="N.s", deps=None) -> FmuSpec:
    script = tmp_path / f"toy_{name.lower()}_fmu.py"
    script.write_text(textwrap.dedent(TOY.format(name=name, yunit=yunit)))
    # the adapter runs under the native binary only (docs/fmus.md, "The FMUs' binary")
    return FmuSpec(
        name,
        script,
        (fmus.SUPPORT_PACKAGE,),
        deps if deps is not None else {"ku": ("u",)},
        binary="native",
    )


@pytest.mark.rule("fmus-units")
def test_parse_unit():
    assert parse_unit("N") == (1.0, {"kg": 1, "m": 1, "s": -2})
    assert parse_unit("N.s/m") == (1.0, {"kg": 1, "s": -1})
    assert parse_unit("kg.m2") == (1.0, {"kg": 1, "m": 2})
    assert parse_unit("m/s2") == (1.0, {"m": 1, "s": -2})
    assert parse_unit("1") == (1.0, {})
    assert parse_unit("J") == (1.0, {"kg": 1, "m": 2, "s": -2})
    f, e = parse_unit("mm")
    assert f == pytest.approx(1e-3) and e == {"m": 1}
    with pytest.raises(BuildError):
        parse_unit("furlong")
    with pytest.raises(BuildError):
        parse_unit("m/s/s")


def test_toy_fmu_build_validate_run(tmp_path):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    path = build_fmu(toy_spec(tmp_path), tmp_path / "out")
    assert path == tmp_path / "out" / "ToyGain.fmu"
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    deps = {u.variable.name: [d.name for d in u.dependencies] for u in md.outputs}
    assert deps == {"y": [], "ku": ["u"], "fault_code": []}
    assert {u.name for u in md.unitDefinitions} == {"N", "N.s", "1"}
    with FmuRun(path, instance_name="toy") as r:
        assert r.initialize(k=3.0) == 0
        r.set(u=2.0)
        assert r.get("ku") == [6.0]
        for _ in range(10):
            assert r.step(0.1) == 0
        assert r.get("y")[0] == pytest.approx(6.0)


@pytest.mark.rule("fmus-builder-cleans-imports")
def test_build_removes_the_modules_it_imported(tmp_path):
    spec = toy_spec(tmp_path, name="ToyClean")
    build_fmu(spec, tmp_path / "out")
    assert spec.script.stem not in sys.modules
    assert str(spec.script.parent) not in sys.path


@pytest.mark.rule("fmus-build-cache")
def test_cache_and_force(tmp_path):
    spec = toy_spec(tmp_path, name="ToyCache")
    p = build_fmu(spec, tmp_path / "out")
    info = read_build_info(p)
    mtime = p.stat().st_mtime_ns
    assert build_fmu(spec, tmp_path / "out") == p and p.stat().st_mtime_ns == mtime  # cached
    assert build_fmu(spec, tmp_path / "out", force=True) == p and p.stat().st_mtime_ns != mtime
    spec2 = FmuSpec(
        spec.model_name, spec.script, spec.resources, {}, binary="native"
    )  # other dependencies
    build_fmu(spec2, tmp_path / "out")
    assert read_build_info(p)["digest"] != info["digest"]
    assert not list((tmp_path / "out").glob("*.part"))
    assert p.stat().st_mode & 0o044 == 0o044  # readable by others (not mkstemp's 0600)


def test_build_errors(tmp_path):
    with pytest.raises(BuildError, match="not an output"):
        build_fmu(toy_spec(tmp_path, name="ToyBadDep", deps={"u": ("u",)}), tmp_path / "out")
    with pytest.raises(BuildError, match="not inputs"):
        build_fmu(toy_spec(tmp_path, name="ToyBadDep2", deps={"ku": ("k",)}), tmp_path / "out")
    with pytest.raises(BuildError, match="unknown factor"):
        build_fmu(toy_spec(tmp_path, name="ToyBadUnit", yunit="parsec"), tmp_path / "out")
    spec = toy_spec(tmp_path, name="ToyNoDesc")
    spec.script.write_text(spec.script.read_text().replace('"integral of k u"', '""'))
    with pytest.raises(BuildError, match="without a description: y"):
        build_fmu(spec, tmp_path / "out")
    with pytest.raises(BuildError, match="no script"):
        build_fmu(FmuSpec("Nope", tmp_path / "nope.py"), tmp_path / "out")


def test_build_all_catalogue(plant_fmu, tmp_path):
    assert plant_fmu.name == "BiglidePlant.fmu"
    paths = fmus.build_all(tmp_path / "all")
    names = [p.stem for p in paths]
    assert names[0] == "BiglidePlant"
    assert names == [e.model_name for e in fmus.CATALOGUE if e.available()]
    with zipfile.ZipFile(paths[0]) as zf:
        files = set(zf.namelist())
        slave_module = zf.read("resources/slavemodule.txt").decode()
    names = read_build_info(paths[0])["module_names"]
    # the packages and the script under names unique to their contents (two builds, one process)
    assert set(names) == {"biglide", "biglide_fmu_support", "biglide_plant_fmu"}
    assert all(re.fullmatch(rf"{k}_[0-9a-f]{{12}}", v) for k, v in names.items())
    assert slave_module == names["biglide_plant_fmu"]
    assert {
        f"resources/{names['biglide']}/plant.py",
        f"resources/{names['biglide_fmu_support']}/adapter.py",
        f"resources/{names['biglide_plant_fmu']}.py",
        "binaries/linux64/BiglidePlant.so",
        "resources/biglide_variables.txt",
    } <= files
    assert not [
        f for f in files if f.startswith(("resources/biglide/", "resources/biglide_fmu_support/"))
    ]
    bundled = {read_build_info(p)["bundled"]["biglide"] for p in paths}
    assert len(bundled) == 1  # every FMU bundles the same model package
    # ... under the same name: the FMUs of one build share one copy in a process
    assert len({read_build_info(p)["module_names"]["biglide"] for p in paths}) == 1
    with pytest.raises(KeyError):
        fmus.build_all(tmp_path / "x", names=["NoSuchFmu"])


def test_script_module_names_are_unique():
    stems = [Path(e.script).stem for e in fmus.CATALOGUE]
    assert len(set(stems)) == len(stems)
    assert all(s.startswith("biglide_") and s.endswith("_fmu") for s in stems)


def test_load_class_in_process():
    cls = fmus.load_class("BiglidePlant")
    plant = cls(instance_name="inproc")
    plant.setup_experiment(0.0)
    plant.enter_initialization_mode()
    plant.exit_initialization_mode()
    vr = {v.name: v.value_reference for v in plant.vars.values()}
    plant.set_real([vr["Gamma1"]], [1.0])
    assert plant.do_step(0.0, 1e-3) is True
    assert plant.get_real([vr["Gamma1_applied"]]) == [1.0]


def test_adapter_in_process_catches_everything(tmp_path):
    """The adapter class itself (no FMI): a model bug becomes a logged error, never an exception."""
    import importlib.util

    spec = toy_spec(tmp_path, name="ToyBug")
    src = spec.script.read_text().replace(
        "self.y += h * self.k * u", "self.y += h * self.k * u / (u - 1.0)"
    )
    spec.script.write_text(src)
    if str(fmus.SUPPORT_PACKAGE.parent) not in sys.path:
        sys.path.append(str(fmus.SUPPORT_PACKAGE.parent))
    mod_spec = importlib.util.spec_from_file_location("toy_bug_inproc", spec.script)
    module = importlib.util.module_from_spec(mod_spec)
    mod_spec.loader.exec_module(module)
    obj = module.ToyBug(instance_name="bug")
    vr = {v.name: v.value_reference for v in obj.vars.values()}
    obj.setup_experiment(0.0)
    obj.enter_initialization_mode()
    obj.exit_initialization_mode()
    obj.set_real([vr["u"]], [1.0])
    assert obj.do_step(0.0, 0.1) == 3  # fmi2Error: a ZeroDivisionError inside the model
    assert obj.get_integer([vr["fault_code"]]) == [2]
    (msg,) = [m.msg for m in obj.log_queue]
    assert "ZeroDivisionError" in msg and "Traceback" in msg and "u=1.0" in msg
    assert obj.do_step(0.1, 0.1) == 3  # latched
    assert obj.get_real([vr["y"], 12345])[0] == 0.0  # bad vr -> NaN, logged, no exception
    obj.set_real([vr["y"]], [3.0])  # output: refused, logged
    obj._set_fmu_state(("garbage",))  # refused, logged
    assert len(obj.log_queue) == 5
    state = obj._get_fmu_state()
    blob = obj._fmu_state_to_bytes(state)
    assert obj._fmu_state_from_bytes(blob) == state


# -- the linux64 binary: pythonfmu's or the native shim ------------------------------------------
def _linux_so(path: Path, name: str) -> bytes:
    with zipfile.ZipFile(path) as zf:
        return zf.read(f"binaries/linux64/{name}.so")


@pytest.mark.rule("fmus-binary-refused", "fmus-adapter-native-only")
def test_binary_option(tmp_path):
    import dataclasses

    import pythonfmu

    from cosim.build.fmubuild import native_toolchain

    theirs = (
        Path(pythonfmu.__file__).parent
        / "resources"
        / "binaries"
        / "linux64"
        / "libpythonfmu-export.so"
    ).read_bytes()
    spec = toy_spec(tmp_path, name="ToyBinary")
    # the adapter under pythonfmu's binary: refused before anything is built (its do_step
    # returns FMI statuses, which pythonfmu's glue would read as booleans)
    with pytest.raises(
        BuildError,
        match=r"ToyBinary: the project's adapter \(biglide_fmu_support\) runs "
        r"under the native binary only \(binary='pythonfmu'\)",
    ):
        build_fmu(dataclasses.replace(spec, binary="pythonfmu"), tmp_path / "refused")
    assert not (tmp_path / "refused").exists()
    # a plain pythonfmu script (no adapter) still gets pythonfmu's binary, FmuSpec's default
    plain = tmp_path / "plain_gain_fmu.py"
    plain.write_text(textwrap.dedent(PLAIN))
    p = build_fmu(FmuSpec("PlainGain", plain), tmp_path / "py")
    assert read_build_info(p)["binary"] == "pythonfmu" and _linux_so(p, "PlainGain") == theirs
    if native_toolchain() is None:
        pytest.skip("no C compiler / Python headers")
    n = build_fmu(dataclasses.replace(spec, binary="native"), tmp_path / "native")
    info = read_build_info(n)
    assert (
        info["binary"] == "native"
        and info["native"]["python"] == f"{sys.version_info[0]}.{sys.version_info[1]}"
    )
    assert _linux_so(n, "ToyBinary") != theirs
    with FmuRun(n, instance_name="toy") as r:  # the same behaviour through the shim
        assert r.initialize(k=3.0) == 0
        r.set(u=2.0)
        for _ in range(10):
            assert r.step(0.1) == 0
        assert r.get("y")[0] == pytest.approx(6.0) and r.get("fault_code") == [0]
        # the native binary refuses a step <= 0 itself (fmi2Error, the error state: no more
        # steps; the model never saw it, so its fault_code is still 0)
        assert r.step(-0.1) == 3
        assert r.get("fault_code") == [0] and r.step(0.1) == 3
    a = build_fmu(dataclasses.replace(spec, binary="auto"), tmp_path / "auto")
    assert read_build_info(a)["binary"] == "native"


def test_binary_option_without_a_compiler(tmp_path, monkeypatch):
    import dataclasses

    from cosim.build import fmubuild

    monkeypatch.setattr(fmubuild, "native_toolchain", lambda: None)
    spec = toy_spec(tmp_path, name="ToyNoCc")
    with pytest.raises(BuildError, match="needs a C compiler"):
        build_fmu(dataclasses.replace(spec, binary="native"), tmp_path / "out")
    with (
        pytest.warns(RuntimeWarning, match="pythonfmu's binary"),
        pytest.raises(BuildError, match="runs under the native binary only"),
    ):
        build_fmu(dataclasses.replace(spec, binary="auto"), tmp_path / "out")
    with pytest.raises(BuildError, match="expected one of"):
        build_fmu(dataclasses.replace(spec, binary="fast"), tmp_path / "out")


@pytest.mark.rule("fmus-binary-refused")
def test_build_all_binary_from_the_environment(tmp_path, monkeypatch):
    from cosim.build.fmubuild import native_toolchain

    if native_toolchain() is None:
        pytest.skip("no C compiler / Python headers")
    monkeypatch.setenv(fmus.BINARY_ENV, "native")
    (p,) = fmus.build_all(tmp_path / "env", names=["BiglideTrajectory"])
    assert read_build_info(p)["binary"] == "native"
    for bad in ("pythonfmu", "bogus"):  # one binary: the native one
        with pytest.raises(
            ValueError, match=r"binary='.*': the project's FMUs have one binary, the native one"
        ):
            fmus.build_all(tmp_path / "arg", names=["BiglideTrajectory"], binary=bad)
    assert not (tmp_path / "arg").exists()
