"""SSP 1.0 input: an .ssp archive gives the same Scenario (and results) as the TOML file."""

from __future__ import annotations

import subprocess
import sys
import zipfile

import pytest

import cosim
from cosim import scenario
from cosim.observer.results import read_csv
from cosim.scenario import ScenarioError

SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="lags"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">
  <ssd:System name="lags">
    <ssd:Elements>
      <ssd:Component name="a" type="application/x-fmu-sharedlibrary" source="resources/Lag.fmu">
        <ssd:ParameterBindings>
          <ssd:ParameterBinding source="resources/a.ssv"/>
        </ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="b" type="application/x-fmu-sharedlibrary" source="resources/Lag.fmu">
        <ssd:ParameterBindings>
          <ssd:ParameterBinding prefix="b_">
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="b">
                <ssv:Parameters>
                  <ssv:Parameter name="b_a"><ssv:Real value="0.5"/></ssv:Parameter>
                  <ssv:Parameter name="b_b"><ssv:Real value="-3.0"/></ssv:Parameter>
                  <ssv:Parameter name="b_x0"><ssv:Real value="-0.25"/></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="b" startConnector="x" endElement="a" endConnector="u"/>
      <ssd:Connection startElement="a" startConnector="x" endElement="b" endConnector="u"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0.0" stopTime="0.012">
    <ssc:Annotations>
      <ssc:Annotation type="org.cosim.master">
        <cosim:Master xmlns:cosim="urn:cosim:master" algorithm="jacobi" baseStep="0.001"
                      order="b a">
          <cosim:Step component="b" value="0.003"/>
          <cosim:Record variable="a.x"/>
          <cosim:Record variable="b.x"/>
        </cosim:Master>
      </ssc:Annotation>
    </ssc:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""

SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet version="1.0" name="a"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">
  <ssv:Parameters>
    <ssv:Parameter name="a"><ssv:Real value="2.0"/></ssv:Parameter>
    <ssv:Parameter name="b"><ssv:Real value="1.5"/></ssv:Parameter>
    <ssv:Parameter name="x0"><ssv:Real value="1.0"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""

TOML = """
[simulation]
stop_time = 0.012
base_step = 0.001
algorithm = "jacobi"
order = ["b", "a"]
[fmus.a]
path = "{CosimTestLag}"
parameters = { a = 2.0, b = 1.5, x0 = 1.0 }
[fmus.b]
path = "{CosimTestLag}"
step = 0.003
parameters = { a = 0.5, b = -3.0, x0 = -0.25 }
[[connections]]
from = "b.x"
to = "a.u"
[[connections]]
from = "a.x"
to = "b.u"
[record]
variables = ["a.x", "b.x"]
"""


@pytest.fixture
def ssp_file(tmp_path, test_fmus):
    path = tmp_path / "lags.ssp"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("SystemStructure.ssd", SSD)
        z.writestr("resources/a.ssv", SSV)
        z.write(test_fmus["CosimTestLag"], "resources/Lag.fmu")
    return path


@pytest.mark.rule("master-ssp-same-scenario")
def test_ssp_reads_as_the_toml_scenario(ssp_file, write_scenario):
    s = scenario.load(ssp_file)
    assert s.algorithm == "jacobi" and s.effective_order == ["b", "a"]
    assert s.fmus["b"].parameters == {"a": 0.5, "b": -3.0, "x0": -0.25}
    assert s.fmus["a"].parameters == {"a": 2.0, "b": 1.5, "x0": 1.0}
    assert s.step_of("b") == 0.003 and s.n_steps == 12
    r_ssp = cosim.run(s)
    r_toml = cosim.run(scenario.load(write_scenario(TOML)))
    assert r_ssp.status == "ok", r_ssp.message
    assert r_ssp.names == r_toml.names
    assert r_ssp.values.tobytes() == r_toml.values.tobytes()


def test_bare_ssd(tmp_path, test_fmus):
    (tmp_path / "resources").mkdir()
    (tmp_path / "resources" / "a.ssv").write_text(SSV)
    (tmp_path / "resources" / "Lag.fmu").write_bytes(test_fmus["CosimTestLag"].read_bytes())
    (tmp_path / "sys.ssd").write_text(SSD)
    s = scenario.load(tmp_path / "sys.ssd")
    scenario.validate(s)
    assert s.record == ["a.x", "b.x"]


def test_cli_runs_an_ssp(ssp_file, tmp_path):
    out = tmp_path / "out"
    p = subprocess.run(
        [sys.executable, "-m", "cosim", "run", str(ssp_file), "--output-dir", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    assert read_csv(out / "results.csv")["time"][-1] == pytest.approx(0.012)


@pytest.mark.rule("master-ssp-unsupported")
def test_ssp_errors(tmp_path):
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(bad, "w") as z:
        z.writestr("other.txt", "x")
    with pytest.raises(ScenarioError, match="no SystemStructure.ssd"):
        scenario.load(bad)
    (tmp_path / "nested.ssd").write_text(
        SSD.replace('<ssd:Component name="a"', '<ssd:System name="a"').replace(
            '</ssd:Component>\n      <ssd:Component name="b"',
            '</ssd:System>\n      <ssd:Component name="b"',
        )
    )
    with pytest.raises(ScenarioError, match="not supported"):
        scenario.load(tmp_path / "nested.ssd")


@pytest.mark.rule("master-ssp-same-scenario")
def test_round_trip_through_export_ssp(tmp_path, write_scenario):
    """TOML -> cosim export-ssp -> this reader: the same scenario and the same results."""
    from cosim.ssp import write as ssp_write

    text = TOML.replace('variables = ["a.x", "b.x"]', 'variables = ["a.x", "b.x", "a.u"]')
    s = scenario.load(write_scenario(text))
    scenario.validate(s)
    for parameters in ("ssv", "inline"):
        path = ssp_write.export(s, tmp_path / f"rt_{parameters}.ssp", parameters=parameters)
        back = scenario.load(path)
        assert back.algorithm == s.algorithm and back.effective_order == s.effective_order
        assert back.base_step == s.base_step and back.stop_time == s.stop_time
        assert {n: back.step_of(n) for n in back.fmus} == {n: s.step_of(n) for n in s.fmus}
        assert {n: f.parameters for n, f in back.fmus.items()} == {
            n: f.parameters for n, f in s.fmus.items()
        }
        assert back.record == s.record
        r1, r2 = cosim.run(s), cosim.run(back)
        assert r1.values.tobytes() == r2.values.tobytes()
