"""200 instantiate/free cycles of BiglidePlant.fmu in one process (a subprocess of the suite):
no crash, and the memory growth is reported and bounded."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from tests.conftest_fmus import run_isolated

SCRIPT = Path(__file__).parent / "fault_cases" / "instantiate_cycles.py"


@pytest.mark.rule("fmus-instantiate-cycles")
def test_200_instantiate_free_cycles(plant_fmu, record_property):
    proc = run_isolated(
        [sys.executable, str(SCRIPT), str(plant_fmu), "200"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, f"crashed (rc={proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    record_property("rss_growth_mb", report["growth_after_warmup_mb"])
    print(
        f"\n200 cycles: RSS {report['rss_first_mb']:.1f} -> {report['rss_last_mb']:.1f} MB, growth after "
        f"warm-up {report['growth_after_warmup_mb']:.2f} MB ({report['growth_per_cycle_kb']:.1f} kB/cycle)"
    )
    # pythonfmu re-executes the script's source at every fmi2Instantiate and the scratch namespace
    # is never freed (about 20 kB per instance here, see docs/fmus.md): bounded, not zero.
    assert report["growth_per_cycle_kb"] < 64
    assert report["growth_after_warmup_mb"] < 16
    assert report["sys_path_entries"] < 20  # the adapter removes the duplicated resources entries
