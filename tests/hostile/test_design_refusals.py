"""``cosim design pdc|ctc`` refuses bad input before any LMI is solved: exit 2, a message naming
the option, the value and what is allowed, nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.hostile.corpus import Case, check

OUT = "{tmp}/d.ssv"
REPORT = "{tmp}/d.md"

CASES = [
    Case(
        "plant-unknown-name",
        ["design", "pdc", "--set", "plant.k_t=1", "--output", OUT],
        2,
        r"--set 'plant\.k_t=1': allowed: plant\.NAME=VALUE with NAME one of plant\.a, plant\.m",
        absent=[OUT, REPORT],
    ),
    Case(
        "plant-not-a-number",
        ["design", "pdc", "--set", "plant.a=long", "--output", OUT],
        2,
        r"--set 'plant\.a=long': 'long' is not a number",
        absent=[OUT, REPORT],
    ),
    Case(
        "plant-not-plant",
        ["design", "pdc", "--set", "a=0.07", "--output", OUT],
        2,
        r"--set 'a=0\.07': allowed: plant\.NAME=VALUE",
        absent=[OUT, REPORT],
    ),
    Case(
        "plant-out-of-range",
        ["design", "pdc", "--set", "plant.a=-0.07", "--output", OUT],
        2,
        r"parameter a=-0\.07 m: allowed range",
        absent=[OUT, REPORT],
    ),
    Case(
        "plant-twice",
        ["design", "pdc", "--set", "plant.a=0.07", "--set", "plant.a=0.08", "--output", OUT],
        2,
        r"plant\.a given twice",
        absent=[OUT, REPORT],
    ),
    Case(
        "payload-twice",
        ["design", "pdc", "--delta-m-max", "1", "--set", "plant.delta_m_max=1", "--output", OUT],
        2,
        r"--delta-m-max and --set plant\.delta_m_max",
        absent=[OUT, REPORT],
    ),
    Case(
        "ssv-two-omegas",
        ["design", "pdc", "--omega", "40", "--omega", "50", "--output", OUT],
        2,
        r"a parameter set holds one design; allowed: one --omega, or a \.json output",
        absent=[OUT, REPORT],
    ),
    Case(
        "embedded-with-set",
        ["design", "pdc", "--embedded", "--set", "plant.a=0.07"],
        2,
        r"--embedded with --set",
    ),
    Case(
        "ctc-json-output",
        ["design", "ctc", "--omega", "50", "--output", "{tmp}/c.json"],
        2,
        r"--output '.*c\.json': allowed: a path ending in \.ssv",
        absent=["{tmp}/c.json", "{tmp}/c.md"],
    ),
    Case(
        "ctc-bad-omega",
        ["design", "ctc", "--omega", "-5", "--output", OUT],
        2,
        r"--omega -5\.0: allowed: a finite frequency > 0 rad/s",
        absent=[OUT, REPORT],
    ),
    Case(
        "ctc-plant-payload",
        ["design", "ctc", "--set", "plant.delta_m_max=1", "--output", OUT],
        2,
        r"NAME one of plant\.a, .*plant\.b2$",
        absent=[OUT, REPORT],
    ),
    Case(
        "ctc-writes",
        ["design", "ctc", "--omega", "65", "--set", "plant.a=0.0735", "--output", OUT],
        0,
        r"wrote .*d\.ssv and .*d\.md",
        exists=[OUT, REPORT],
        absent=["{tmp}/d.ssv.tmp"],
    ),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_design_refusals(case: Case, tmp_path: Path):
    check(case, tmp_path)
