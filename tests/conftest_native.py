"""Fixtures for the project's FMUs and their one binary, the native one (``fmus/native/``).

* ``native_fmus`` (session): ``{model name: path}``, the session's build (``project_fmus``),
  checked to be the native binary (skipped without a C compiler / Python headers).
* ``native_plant_fmu`` / ``any_plant_fmu`` (session): its ``BiglidePlant.fmu`` (the second name
  is the one older tests use).
* :func:`binary_of`: the binary recorded in the FMU's build record; :func:`error_status`: the
  FMI status a fault that latches the instance returns (fmi2Error).
"""

from __future__ import annotations

from pathlib import Path

import pytest

DISCARD, ERROR = 2, 3


def binary_of(fmu: Path) -> str:
    from cosim.build.fmubuild import read_build_info

    return (read_build_info(fmu) or {}).get("binary", "pythonfmu")


def error_status(fmu: Path) -> int:
    """What fmi2DoStep returns for a fault that latches the instance (fault_code 2 or 3)."""
    assert binary_of(fmu) == "native", fmu
    return ERROR


@pytest.fixture(scope="session")
def native_fmus(project_fmus) -> dict[str, Path]:  # noqa: F811
    from cosim.build.fmubuild import native_toolchain

    if native_toolchain() is None:
        pytest.skip("no C compiler or Python headers: the native binary cannot be built")
    assert {binary_of(p) for p in project_fmus.values()} == {"native"}
    return project_fmus


@pytest.fixture(scope="session")
def native_plant_fmu(native_fmus) -> Path:
    return native_fmus["BiglidePlant"]


@pytest.fixture(scope="session")
def any_plant_fmu(native_plant_fmu) -> Path:
    return native_plant_fmu
