"""Fixtures for the project's FMUs built with the native FMI shim (``fmus/native/biglide_fmi2.c``)
whatever ``fmus.DEFAULT_BINARY`` is (import them: ``from tests.conftest_native import ...``).

* ``native_fmus`` (session): ``{model name: path}``, built once per session with
  ``build_all(..., binary="native")`` (skipped without a C compiler / Python headers).
* ``native_plant_fmu`` (session): its ``BiglidePlant.fmu``.
* ``any_plant_fmu``: parametrised over the plant FMU of the default build and the native one
  (the same one twice is not run: the native case is skipped when the default is native).
* :func:`binary_of`: ``"native"`` or ``"pythonfmu"``, from the FMU's build record; and the
  FMI status a fault returns with that binary (:func:`error_status`).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.conftest_fmus import plant_fmu, project_fmus  # noqa: F401 (fixtures)

_NATIVE: dict[str, Path] = {}

DISCARD, ERROR = 2, 3


def binary_of(fmu: Path) -> str:
    from cosim.build.fmubuild import read_build_info

    return (read_build_info(fmu) or {}).get("binary", "pythonfmu")


def error_status(fmu: Path) -> int:
    """What fmi2DoStep returns for a fault that latches the instance (fault_code 2 or 3)."""
    return ERROR if binary_of(fmu) == "native" else DISCARD


@pytest.fixture(scope="session")
def native_fmus(tmp_path_factory) -> dict[str, Path]:
    from cosim.build.fmubuild import native_toolchain

    if native_toolchain() is None:
        pytest.skip("no C compiler or Python headers: the native FMI shim cannot be built")
    if not _NATIVE:
        from fmus import build_all

        out = tmp_path_factory.mktemp("native_fmus")
        _NATIVE.update({p.stem: p for p in build_all(out, binary="native")})
    return _NATIVE


@pytest.fixture(scope="session")
def native_plant_fmu(native_fmus) -> Path:
    return native_fmus["BiglidePlant"]


@pytest.fixture(params=["default-build", "native-build"])
def any_plant_fmu(request, plant_fmu) -> Path:  # noqa: F811
    if request.param == "default-build":
        return plant_fmu
    if binary_of(plant_fmu) == "native":
        pytest.skip("the default build is the native one already")
    return request.getfixturevalue("native_plant_fmu")
