"""A finished study grows: values added to its grid run only the new runs (run ids are the
hashes of their values, so a run whose values are unchanged is the same run), the finished
ones are kept row for row; a changed base is a different study, refused until ``--force``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.hostile.corpus import cosim, ensure_paper_fmus

REPO = Path(__file__).resolve().parents[1]


def _journal(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines() if line]


@pytest.mark.rule("sweep-grows")
def test_the_smoke_study_grows_by_two_payloads(tmp_path):
    ensure_paper_fmus()
    text = (REPO / "studies" / "smoke.toml").read_text()
    scenario = (REPO / "scenarios" / "paper.toml").as_posix()
    text = text.replace('"../scenarios/paper.toml"', json.dumps(scenario))
    study = tmp_path / "smoke.toml"
    study.write_text(text)
    out = tmp_path / "out"
    cmd = ("sweep", study, "--output-dir", out, "--serial", "-q", "--no-plots")

    first = cosim(*cmd)
    assert first.returncode == 0, first.stderr
    rows = _journal(out)
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows)

    grid = '"options.payload" = [0.0, 1.632]'
    assert grid in text
    study.write_text(text.replace(grid, '"options.payload" = [0.0, 0.816, 1.632, 2.0]'))
    second = cosim(*cmd)
    assert second.returncode == 0, second.stderr
    assert "the study grew by 4 run(s)" in second.stderr
    grown = _journal(out)
    assert grown[:4] == rows  # the finished runs untouched, not rerun
    new = grown[4:]
    assert len(new) == 4 and {r["run_id"] for r in new}.isdisjoint(r["run_id"] for r in rows)
    payloads = sorted({r["options.payload"] for r in new})
    assert payloads == [0.816, 2.0]

    # and again: nothing to run
    third = cosim(*cmd)
    assert third.returncode == 0 and _journal(out) == grown

    # a changed base value is a different study: refused, saying which value changed and that
    # --force starts afresh; nothing of the finished runs is touched
    base = '"simulation.duration" = 0.1'
    assert base in text
    study.write_text(
        text.replace(grid, '"options.payload" = [0.0, 0.816, 1.632, 2.0]').replace(
            base, '"simulation.duration" = 0.2'
        )
    )
    fourth = cosim(*cmd)
    assert fourth.returncode == 2
    assert "simulation.duration: 0.1 -> 0.2" in fourth.stderr, fourth.stderr
    assert "--force" in fourth.stderr
    assert _journal(out) == grown
