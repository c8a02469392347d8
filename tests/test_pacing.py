"""``--real-time [FACTOR]`` (cosim/algorithm/pacing.py): a 1 s run takes at least 1 s of wall time and
reports its lag; a run that cannot keep up says so in its status message."""

from __future__ import annotations

import json
import time
import tomllib
from pathlib import Path

import pytest

import cosim
from cosim import scenario as sc


def lag_scenario(test_fmus, stop: float = 1.0, base: float = 0.01) -> sc.Scenario:
    text = f'''
[simulation]
stop_time = {stop}
base_step = {base}
[fmus.a]
path = "{test_fmus["CosimTestLag"].as_posix()}"
[fmus.a.inputs]
u = 1.0
[record]
variables = ["a.x"]
'''
    s = sc.from_dict(tomllib.loads(text), Path("."), "lag.toml")
    sc.validate(s)
    return s


@pytest.mark.rule("master-real-time")
def test_one_second_takes_one_second_and_reports_its_lag(test_fmus):
    s = lag_scenario(test_fmus)
    t0 = time.perf_counter()
    r = cosim.run(s, real_time=1.0)
    wall = time.perf_counter() - t0
    assert r.ok and r.message == ""
    assert wall >= 1.0
    rt = r.metrics()["real_time"]
    assert rt["factor"] == 1.0 and rt["kept_up"] is True
    assert 0.0 <= rt["max_lag_s"] <= 0.01 and rt["final_lag_s"] <= rt["max_lag_s"]
    assert rt["slept_s"] > 0.5
    free = cosim.run(s)
    assert (free.values == r.values).all()  # pacing changes no value


def test_factor_speeds_up(test_fmus):
    t0 = time.perf_counter()
    r = cosim.run(lag_scenario(test_fmus), real_time=4.0)
    assert r.ok and 0.25 <= time.perf_counter() - t0 < 1.0


@pytest.mark.rule("master-real-time")
def test_could_not_keep_up_is_said(test_fmus):
    r = cosim.run(lag_scenario(test_fmus, stop=0.5, base=1e-4), real_time=1000.0)
    assert r.ok
    rt = r.metrics()["real_time"]
    assert rt["kept_up"] is False and rt["max_lag_s"] > 0.01
    assert r.message.startswith("real time x1000: could not keep up (lag max ")


def test_bad_factor(test_fmus):
    with pytest.raises(sc.ScenarioError, match="must be positive"):
        cosim.run(lag_scenario(test_fmus), real_time=0.0)


def test_cli_real_time(test_fmus, tmp_path, capsys):
    from cosim.app.cli import main

    s = lag_scenario(test_fmus, stop=0.3)
    path = tmp_path / "lag.toml"
    path.write_text(f'''
[simulation]
stop_time = 0.3
base_step = 0.01
[fmus.a]
path = "{test_fmus["CosimTestLag"].as_posix()}"
[fmus.a.inputs]
u = 1.0
''')
    del s
    assert main(["run", str(path), "--output-dir", str(tmp_path / "o"), "-q", "--real-time"]) == 0
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert m["real_time"]["factor"] == 1.0 and m["wall_time_s"] >= 0.3
