"""Shared fixtures: tiny test FMUs built once per session from tests/fmus_src/*.py."""

from __future__ import annotations

from pathlib import Path

import pytest

# the shared fixtures and helpers (the project's FMUs, their binary) and the test tiers, as
# plugins: a test module names a fixture and gets it, with no import
pytest_plugins = [
    "tests.conftest_fmus",
    "tests.conftest_native",
    "tests.plugins.tiers",
    "tests.plugins.rules",
]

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


@pytest.fixture
def write_scenario(tmp_path, test_fmus):
    """``write_scenario(text, name="scenario.toml") -> Path``; ``{Model}`` placeholders in the
    text become the paths of the test FMUs (e.g. ``path = "{CosimTestClock}"``)."""

    def write(text: str, name: str = "scenario.toml") -> Path:
        for model, fmu in test_fmus.items():
            text = text.replace("{" + model + "}", fmu.as_posix())
        path = tmp_path / name
        path.write_text(text)
        return path

    return write


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """End the test process without running shared-library destructors if FMU libraries were
    loaded in it: pythonfmu 0.7.0's destructor is a use-after-free that can abort the process
    at exit, after every test passed (see cosim.exit_process)."""
    from cosim.fmi.files import fmu_libraries_loaded

    if fmu_libraries_loaded():
        import os
        import sys

        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(int(getattr(config, "_cosim_exitstatus", 0)))


def pytest_sessionfinish(session, exitstatus):
    session.config._cosim_exitstatus = exitstatus
    # the FMUs unzipped once per process by tests.conftest_fmus.extracted: removed here, since
    # pytest_unconfigure may end the process without running exit handlers
    import sys

    helpers = sys.modules.get("tests.conftest_fmus")
    if helpers is not None:
        helpers.cleanup_extracted()
