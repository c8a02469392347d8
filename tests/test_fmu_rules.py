"""Rules of docs/fmus.md that no other test states on every machine, each in a subprocess.

* a host that already runs CPython gets ``NULL`` from ``fmi2Instantiate`` and one message
  when the FMU has no runtime for that version (the other test of it needs a second CPython
  installed, and skips without one): here the FMU's only runtime is relabelled as another
  version's.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from tests.conftest_fmus import extracted
from tests.test_portable_fmus import OTHER_HOST


@pytest.mark.rule("fmus-host-python-version")
def test_a_host_whose_python_has_no_runtime_in_the_fmu_is_refused(plant_fmu, tmp_path):
    from fmpy import read_model_description

    own = f"{sys.version_info.major}.{sys.version_info.minor}"
    # a minor version no build carries: the FMU then holds runtimes for it only
    other = f"{sys.version_info.major}.{sys.version_info.minor + 20}"
    directory = tmp_path / "plant"
    shutil.copytree(extracted(plant_fmu), directory)
    binaries = directory / "binaries" / "linux64"
    runtimes = sorted(binaries.glob("biglide_pyrt_cp*.so"))  # one per CPython the build found
    assert runtimes
    for extra in runtimes[1:]:
        extra.unlink()
    runtimes[0].rename(binaries / f"biglide_pyrt_cp{other.replace('.', '')}.so")
    guid = read_model_description(str(plant_fmu)).guid
    proc = subprocess.run(
        [sys.executable, "-c", OTHER_HOST, str(directory), guid],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert not report["component"]
    ((status, text),) = report["messages"]  # one message, fmi2Error
    assert status == 3, text
    assert f"this process already runs CPython {own}" in text
    assert f"runtimes for CPython {other} only" in text
