"""Shared fixtures: tiny test FMUs built once per session from tests/fmus_src/*.py."""

from __future__ import annotations

from pathlib import Path

import pytest

SRC = Path(__file__).parent / "fmus_src"


@pytest.fixture(scope="session")
def test_fmus(tmp_path_factory) -> dict[str, Path]:
    """``{model name: path of the built .fmu}`` for every script in tests/fmus_src.

    Each script has a unique module name: pythonfmu caches script modules process-wide."""
    from pythonfmu import FmuBuilder

    dest = tmp_path_factory.mktemp("fmus")
    out = {}
    for script in sorted(SRC.glob("*.py")):
        fmu = Path(FmuBuilder.build_FMU(script, dest=dest))
        out[fmu.stem] = fmu
    return out
