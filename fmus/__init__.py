"""The project's FMUs: one catalogue entry per FMU, and :func:`build_all` (``cosim build``).

Adding an FMU is one entry in :data:`CATALOGUE`: the script (under ``fmus/<kind>/``, module name
unique among our FMUs), the model name (= the script's class name = the FMU's file name), the
outputs with direct feedthrough and the inputs they depend on, and any extra resource files
(data, gains) to embed besides the two packages every FMU bundles: ``biglide`` (the model) and
``biglide_fmu_support`` (the adapter, from ``fmus/support/``). Entries whose script does not
exist yet are skipped by :func:`build_all` (the FMUs arrive one by one).
"""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

__all__ = [
    "FmuEntry",
    "CATALOGUE",
    "build_all",
    "entry",
    "common_resources",
    "load_class",
    "COMPILED_MODULES",
    "FMU_DIR",
    "SUPPORT_PACKAGE",
    "DEFAULT_BINARY",
    "BINARY_ENV",
]

#: This directory (the scripts live in its sub-directories).
FMU_DIR = Path(__file__).resolve().parent
#: The shared adapter package bundled into every FMU.
SUPPORT_PACKAGE = FMU_DIR / "support" / "biglide_fmu_support"


#: The FMUs' binary: the project's native one (fmus/native/), the only one the adapter runs under
#: (docs/fmus.md, "The FMUs' binary"); building it needs a C compiler and the Python headers.
DEFAULT_BINARY = "native"
#: The values ``build_all(binary=...)`` and ``$BIGLIDE_FMU_BINARY`` accept: ``"auto"`` is kept
#: as a name of the same (it chose the native binary wherever it could be built).
BINARIES = ("native", "auto")
#: Environment variable overriding :data:`DEFAULT_BINARY` (``cosim build`` honours it too).
BINARY_ENV = "BIGLIDE_FMU_BINARY"
#: Integer variables that are codes, counters or modes, never negative: UInt32 in the FMI 3.0
#: FMUs (the other Integers, the friction modes and the circle's direction, are Int32).
UNSIGNED_INTEGERS = (
    "fault_code",
    "premise_violation",
    "premise_violations",
    "saturated",
    "mode",
    "profile",
    "design",
)
#: The model's modules that carry Cython declarations: shipped compiled as well as in source
#: (cosim/build/fmucompile.py; ``$BIGLIDE_FMU_COMPILE`` = auto | on | off, default auto).
COMPILED_MODULES = (
    "biglide.kinematics",
    "biglide.dynamics",
    "biglide.plant",
    "biglide.ts_model",
    "biglide.control",
    "biglide.trajectory",
    "biglide_fmu_support.adapter",
    "biglide_fmu_support.controller",
)
#: Where ``build_all`` writes each FMI version's FMUs by default (docs/interface.md).
DEFAULT_OUTPUT = {2: "build/fmus", 3: "build/fmus3"}


@dataclass(frozen=True)
class FmuEntry:
    """One FMU of the catalogue (paths relative to ``fmus/``)."""

    model_name: str
    script: str
    output_dependencies: Mapping[str, Sequence[str]] = field(default_factory=dict)
    extra_resources: Sequence[str] = ()
    description: str = ""

    @property
    def script_path(self) -> Path:
        return FMU_DIR / self.script

    def available(self) -> bool:
        return self.script_path.is_file()


_STATE_IN = ("q1", "q2", "dq1", "dq2")
_REF_IN = ("q1_ref", "q2_ref", "dq1_ref", "dq2_ref", "ddq1_ref", "ddq2_ref")
_PREV_IN = ("Gamma1_prev", "Gamma2_prev")
#: Direct feedthrough of the controllers: the force command depends on every input; the PDC's
#: lambda_hat and memberships on the measured state and Gamma_prev (eq. 17), and on the
#: reference positions: a q_ref off the rails gives the safe output, those of the start point
#: (biglide_fmu_support.controller), whatever the state.
_CTC_DEPS = {k: _STATE_IN + _REF_IN for k in ("Gamma1", "Gamma2", "saturated")}
_PDC_DEPS = {
    **{k: _STATE_IN + _REF_IN + _PREV_IN for k in ("Gamma1", "Gamma2", "saturated")},
    **{
        k: _STATE_IN + _REF_IN[:2] + _PREV_IN
        for k in ("lambda1_hat", "lambda2_hat", "h1", "h2", "h3", "h4", "premise_violation")
    },
}

CATALOGUE: tuple[FmuEntry, ...] = (
    FmuEntry(
        "BiglidePlant",
        "plant/biglide_plant_fmu.py",
        output_dependencies={"Gamma1_applied": ("Gamma1",), "Gamma2_applied": ("Gamma2",)},
        description="augmented plant of Appendix 2",
    ),
    FmuEntry(
        "BiglidePdcController",
        "pdc_controller/biglide_pdc_controller_fmu.py",
        output_dependencies=_PDC_DEPS,
        description="Takagi-Sugeno PDC with integral action",
    ),
    FmuEntry(
        "BiglideCtcController",
        "ctc_controller/biglide_ctc_controller_fmu.py",
        output_dependencies=_CTC_DEPS,
        description="computed torque control with PID action",
    ),
    FmuEntry(
        "BiglideTrajectory",
        "trajectory/biglide_trajectory_fmu.py",
        output_dependencies={},
        description="circular reference trajectory",
    ),
)


def entry(model_name: str) -> FmuEntry:
    """The catalogue entry of ``model_name`` (KeyError if unknown)."""
    for e in CATALOGUE:
        if e.model_name == model_name:
            return e
    raise KeyError(
        f"unknown FMU {model_name!r}; known: {', '.join(e.model_name for e in CATALOGUE)}"
    )


def common_resources() -> tuple[Path, ...]:
    """The packages every FMU bundles: the model package ``biglide`` and the adapter package."""
    import biglide

    return (Path(biglide.__file__).resolve().parent, SUPPORT_PACKAGE)


def _spec(
    e: FmuEntry, binary: str = DEFAULT_BINARY, fmi_version: int = 2, compile: str | None = None
):
    from cosim import config
    from cosim.build.fmubuild import FmuSpec
    from cosim.build.fmucompile import COMPILE_ENV

    extra = tuple((FMU_DIR / r).resolve() for r in e.extra_resources)
    return FmuSpec(
        model_name=e.model_name,
        script=e.script_path,
        resources=common_resources() + extra,
        output_dependencies={k: tuple(v) for k, v in e.output_dependencies.items()},
        description=e.description,
        binary=binary,
        fmi_version=fmi_version,
        unsigned_integers=UNSIGNED_INTEGERS,
        compiled_modules=COMPILED_MODULES,
        compile=compile or config.value(COMPILE_ENV) or "auto",
        version=config.__version__,
    )


def build_all(
    output_dir: str | Path | None = None,
    names: Sequence[str] | None = None,
    force: bool = False,
    binary: str | None = None,
    fmi_version: int = 2,
    compile: str | None = None,
) -> list[Path]:
    """Build the catalogue's FMUs into ``output_dir``; return their paths (in catalogue order).

    ``names``: only these (KeyError for an unknown name, FileNotFoundError if its script is
    missing); by default every entry whose script exists. Builds are cached by content digest
    (see :func:`cosim.build.fmubuild.build_fmu`): an up-to-date FMU is not rebuilt unless ``force``.
    Every FMU of one call bundles the same ``biglide`` tree (checked). ``binary``: the FMUs'
    binary, one of :data:`BINARIES` (the native one; default ``$BIGLIDE_FMU_BINARY`` or
    :data:`DEFAULT_BINARY`; ValueError otherwise); see docs/fmus.md. ``fmi_version``: 2, or 3 for FMI 3.0
    co-simulation FMUs of the same adapters (native binary; default directory build/fmus3).
    ``compile``: ship the model's hot modules compiled with Cython too (``"auto"``, ``"on"``,
    ``"off"``; default ``$BIGLIDE_FMU_COMPILE`` or ``"auto"``; cosim/build/fmucompile.py).
    """
    from cosim.build.fmubuild import BuildError, build_fmu, read_build_info

    if names is None:
        chosen = [e for e in CATALOGUE if e.available()]
    else:
        chosen = [entry(n) for n in names]
        for e in chosen:
            if not e.available():
                raise FileNotFoundError(
                    f"{e.model_name}: script {e.script_path} does not exist yet"
                )
    if binary is None:
        from cosim import config

        binary = config.value(BINARY_ENV) or DEFAULT_BINARY
    if binary not in BINARIES:
        raise ValueError(
            f"binary={binary!r}: the project's FMUs have one binary, the native one "
            f"(allowed: {', '.join(map(repr, BINARIES))}; pythonfmu's binary is not "
            f"supported: docs/fmus.md)"
        )
    binary = "native"  # "auto" too: without a compiler the build fails, it does not fall back
    if output_dir is None:
        output_dir = DEFAULT_OUTPUT.get(fmi_version, "build/fmus")
    paths = [
        build_fmu(_spec(e, binary, fmi_version, compile), output_dir, force=force) for e in chosen
    ]
    bundles = {}
    for p in paths:
        info = read_build_info(p) or {}
        bundles[p.name] = (info.get("bundled") or {}).get("biglide")
    if len(set(bundles.values())) > 1:
        raise BuildError(f"the FMUs bundle different biglide trees: {bundles}")
    return paths


def load_class(model_name: str):
    """Import an FMU's class in this process (for in-process runs and benchmarks, not for FMI).

    The script is imported under its own module name with the adapter package importable.
    """
    e = entry(model_name)
    support_parent = str(SUPPORT_PACKAGE.parent)
    if support_parent not in sys.path:
        sys.path.append(support_parent)
    name = e.script_path.stem
    module = sys.modules.get(name)
    if module is None:
        spec = importlib.util.spec_from_file_location(name, e.script_path)
        if spec is None or spec.loader is None:
            raise ImportError(f"cannot load the FMU script {e.script_path}")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[name]
            raise
    return getattr(module, model_name)
