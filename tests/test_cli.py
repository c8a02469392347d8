"""The ``cosim`` command line, run in a subprocess: exit status, files written, messages."""

from __future__ import annotations

import json
from functools import partial

import pytest

from cosim.app import cli
from cosim.observer.results import read_csv
from tests.hostile.corpus import cosim as run_cli

SCENARIO = """
[simulation]
stop_time = 0.01
base_step = 0.001
algorithm = "gauss-seidel"
[fmus.clock]
path = "{CosimTestClock}"
[fmus.lag]
path = "{CosimTestLag}"
step = 0.002
parameters = { a = 3.0, b = 2.0 }
[[connections]]
from = "clock.t"
to = "lag.u"
[record]
variables = ["clock.t", "lag.x", "lag.u"]
"""

FAULTY = """
[simulation]
stop_time = 0.01
base_step = 0.001
[fmus.clock]
path = "{CosimTestClock}"
[fmus.f]
path = "{CosimTestFaulty}"
parameters = { fail_at = 0.005, mode = MODE }
[record]
variables = ["clock.t", "f.y"]
"""


cosim = partial(run_cli, timeout=120)


def test_help():
    p = cosim("--help")
    assert p.returncode == 0
    for command in ("run", "inspect", "build", "check", "sweep", "table1", "export-ssp"):
        assert command in p.stdout
    p = cosim("run", "--help")
    assert p.returncode == 0
    for option in (
        "--eps",
        "--payload",
        "--controller",
        "--master",
        "--set",
        "--duration",
        "--output-dir",
        "--no-plots",
        "--begin-time",
    ):
        assert option in p.stdout


def test_run_writes_results_and_metrics(write_scenario, tmp_path):
    out = tmp_path / "out"
    p = cosim("run", write_scenario(SCENARIO), "--output-dir", out)
    assert p.returncode == 0, p.stderr
    header = (out / "results.csv").read_text().splitlines()[0]
    assert header == "time,clock.t,lag.x,lag.u"
    data = read_csv(out / "results.csv")
    assert data["time"].tolist() == pytest.approx([k * 1e-3 for k in range(11)])
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "ok" and metrics["steps"] == 10
    assert metrics["stop_time"] == 0.01 and metrics["wall_time_s"] > 0


@pytest.mark.rule("master-identical-bytes")
def test_determinism_identical_bytes(write_scenario, tmp_path):
    path = write_scenario(SCENARIO)
    for name in ("a", "b"):
        assert cosim("run", path, "--output-dir", tmp_path / name).returncode == 0
    a = (tmp_path / "a" / "results.csv").read_bytes()
    assert a == (tmp_path / "b" / "results.csv").read_bytes()
    assert len(a.splitlines()) == 12


def test_overrides_from_the_command_line(write_scenario, tmp_path):
    out = tmp_path / "o"
    p = cosim(
        "run",
        write_scenario(SCENARIO),
        "--output-dir",
        out,
        "-d",
        "0.004",
        "--master",
        "jacobi",
        "--set",
        "lag.x0=5",
    )
    assert p.returncode == 0, p.stderr
    data = read_csv(out / "results.csv")
    assert data["time"][-1] == pytest.approx(0.004)
    assert data["lag.x"][0] == 5.0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["algorithm"] == "jacobi"


# --------------------------------------------------------------------------------------
# bad input: exit 2 and a message naming the problem


def bad(write_scenario, tmp_path, text, *fragments, extra=()):
    p = cosim("run", write_scenario(text), "--output-dir", tmp_path / "out", *extra)
    assert p.returncode == 2, (p.returncode, p.stderr)
    for fragment in fragments:
        assert fragment in p.stderr, p.stderr
    assert not (tmp_path / "out" / "results.csv").exists()


def test_bad_unknown_key(write_scenario, tmp_path):
    bad(
        write_scenario,
        tmp_path,
        SCENARIO.replace("base_step", "base_stp"),
        "unknown key 'base_stp'",
        "did you mean 'base_step'?",
    )


def test_bad_wrong_type(write_scenario, tmp_path):
    bad(
        write_scenario,
        tmp_path,
        SCENARIO.replace("step = 0.002", 'step = "2ms"'),
        "fmus.lag.step",
        "'2ms' is a string",
    )


def test_bad_non_positive_step(write_scenario, tmp_path):
    bad(
        write_scenario,
        tmp_path,
        SCENARIO.replace("step = 0.002", "step = 0"),
        "fmus.lag.step",
        "must be a positive number",
    )


def test_bad_step_not_multiple(write_scenario, tmp_path):
    bad(
        write_scenario,
        tmp_path,
        SCENARIO.replace("step = 0.002", "step = 0.0017"),
        "fmus.lag.step",
        "not an integer multiple of base_step",
    )


def test_bad_unknown_variable(write_scenario, tmp_path):
    bad(
        write_scenario,
        tmp_path,
        SCENARIO.replace('"lag.x",', '"lag.xx",'),
        "record.variables[1]",
        "has no variable 'xx'",
        "did you mean 'x'?",
    )


def test_bad_unconnected_input(write_scenario, tmp_path):
    text = SCENARIO.replace('[[connections]]\nfrom = "clock.t"\nto = "lag.u"\n', "")
    bad(write_scenario, tmp_path, text, "input lag.u is not connected")


def test_bad_missing_fmu(write_scenario, tmp_path):
    bad(
        write_scenario,
        tmp_path,
        SCENARIO.replace("{CosimTestLag}", "Missing.fmu"),
        "fmus.lag.path",
        "FMU file not found",
        "Missing.fmu",
    )


def test_bad_corrupt_fmu(write_scenario, tmp_path):
    (tmp_path / "Broken.fmu").write_bytes(b"PK\x03\x04 truncated")
    bad(
        write_scenario,
        tmp_path,
        SCENARIO.replace("{CosimTestLag}", "Broken.fmu"),
        "fmus.lag.path",
        "corrupt or not an FMU",
    )


def test_bad_unwritable_output_dir(write_scenario, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    p = cosim("run", write_scenario(SCENARIO), "--output-dir", blocker / "out")
    assert p.returncode == 2
    assert "output directory" in p.stderr and "not writable" in p.stderr


def test_bad_set_override(write_scenario, tmp_path):
    bad(
        write_scenario,
        tmp_path,
        SCENARIO,
        "has no variable 'aa'",
        "did you mean 'a'?",
        extra=("--set", "lag.aa=1"),
    )


def test_bad_undefined_preset(write_scenario, tmp_path):
    bad(
        write_scenario,
        tmp_path,
        SCENARIO,
        "does not define [options.payload]",
        extra=("--payload", "1.0"),
    )


def test_bad_missing_scenario(tmp_path):
    p = cosim("run", tmp_path / "nothing.toml")
    assert p.returncode == 2 and "scenario file not found" in p.stderr


# --------------------------------------------------------------------------------------
# faults: exit 1, partial results kept


@pytest.mark.rule("master-fault-keeps-rows")
def test_fault_mid_run_keeps_partial_results(write_scenario, tmp_path):
    out = tmp_path / "out"
    p = cosim("run", write_scenario(FAULTY.replace("MODE", "0")), "--output-dir", out)
    assert p.returncode == 1, p.stderr
    assert "diverged in f at t = 0.005" in p.stderr
    assert "deliberate failure" in p.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "diverged" and metrics["failed_instance"] == "f"
    assert metrics["stop_time"] == 0.005 and metrics["steps"] == 5
    data = read_csv(out / "results.csv")
    assert data["time"].tolist() == pytest.approx([0, 0.001, 0.002, 0.003, 0.004, 0.005])
    assert data["time"][-1] == 0.005
    assert "deliberate failure" in (out / "fmu_messages.log").read_text()


@pytest.mark.rule("master-fault-fatal")
def test_fatal_fmu_is_not_called_again(write_scenario, tmp_path):
    # an exception escaping the Python FMU makes it return fmi2Fatal: the master must stop
    # calling it (no terminate, no freeInstance) and exit cleanly with status "error"
    out = tmp_path / "out"
    p = cosim("run", write_scenario(FAULTY.replace("MODE", "2")), "--output-dir", out)
    assert p.returncode == 1, (p.returncode, p.stderr)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "error" and metrics["failed_instance"] == "f"
    assert "Fatal" in metrics["message"]
    assert read_csv(out / "results.csv")["time"][-1] == 0.005


# --------------------------------------------------------------------------------------
# presets, hooks, building, inspect, check


PRESETS = (
    SCENARIO
    + """
[options.eps]
step = ["lag"]
[options.payload]
set = ["lag.b"]
[options.controller]
variants = { slow = { fmus = { clock = { step = 0.005 } } }, file = "alt.toml" }
"""
)


def test_presets(write_scenario, tmp_path):
    path = write_scenario(PRESETS)
    write_scenario(SCENARIO.replace("0.01", "0.003"), name="alt.toml")
    out = tmp_path / "o"
    p = cosim("check", path, "--eps", "0.005", "--payload", "7", "--json")
    assert p.returncode == 0, p.stderr
    info = json.loads(p.stdout)
    steps = {e["instance"]: e["step"] for e in info["instances"]}
    assert steps == {"clock": 0.001, "lag": 0.005}
    assert info["delays"][0]["min_s"] == pytest.approx(0.004)  # clock first, lag slower
    p = cosim("check", path, "--controller", "slow", "--json")
    assert {e["instance"]: e["step"] for e in json.loads(p.stdout)["instances"]}["clock"] == 0.005
    p = cosim("run", path, "--controller", "file", "--output-dir", out)
    assert p.returncode == 0, p.stderr
    assert read_csv(out / "results.csv")["time"][-1] == pytest.approx(0.003)
    p = cosim("run", path, "--eps", "0.0025", "--output-dir", out)
    assert p.returncode == 2 and "--eps 0.0025" in p.stderr


HOOKS = """
import json
from pathlib import Path

def metrics(result, output_dir, plots=True):
    x = result["lag.x"]
    return {"final_x": float(x[-1]), "rows": len(x), "plots_flag": plots}

def plot(result, output_dir):
    Path(output_dir, "plot.txt").write_text("a plot")

def broken(result, output_dir):
    raise RuntimeError("hook bug")
"""


def test_postprocess_hooks(write_scenario, tmp_path):
    (tmp_path / "post.py").write_text(HOOKS)
    path = write_scenario(
        SCENARIO + '[postprocess]\nhooks = ["post.py:metrics"]\nplots = ["post.py:plot"]\n'
    )
    out = tmp_path / "o"
    assert cosim("run", path, "--output-dir", out).returncode == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["rows"] == 11 and metrics["plots_flag"] is True
    assert metrics["status"] == "ok" and (out / "plot.txt").exists()
    out2 = tmp_path / "o2"
    assert cosim("run", path, "--output-dir", out2, "--no-plots").returncode == 0
    assert not (out2 / "plot.txt").exists()
    assert json.loads((out2 / "metrics.json").read_text())["plots_flag"] is False


@pytest.mark.rule("master-hook-fails")
def test_failing_hook_exits_1(write_scenario, tmp_path):
    (tmp_path / "post.py").write_text(HOOKS)
    path = write_scenario(SCENARIO + '[postprocess]\nhooks = ["post.py:broken"]\n')
    out = tmp_path / "o"
    p = cosim("run", path, "--output-dir", out)
    assert p.returncode == 1 and "hook bug" in p.stderr
    assert (out / "results.csv").exists()
    assert "hook bug" in json.loads((out / "metrics.json").read_text())["postprocess_errors"][0]


def test_build_hook_builds_missing_fmus(write_scenario, tmp_path, test_fmus):
    (tmp_path / "builder.py").write_text(
        "import shutil\nfrom pathlib import Path\n"
        f"SRC = {str(test_fmus['CosimTestLag'])!r}\n"
        "def build(output_dir):\n"
        "    Path(output_dir).mkdir(parents=True, exist_ok=True)\n"
        "    return [shutil.copy(SRC, Path(output_dir) / 'Lag.fmu')]\n"
    )
    text = (
        SCENARIO.replace("{CosimTestLag}", "built/Lag.fmu")
        + '[build]\nhook = "builder.py:build"\noutput_dir = "built"\n'
    )
    path = write_scenario(text)
    p = cosim("run", path, "--output-dir", tmp_path / "o", "--no-build")
    assert p.returncode == 2 and "FMU file not found" in p.stderr
    p = cosim("run", path, "--output-dir", tmp_path / "o")
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "built" / "Lag.fmu").exists()


def test_inspect(test_fmus):
    p = cosim("inspect", test_fmus["CosimTestLag"])
    assert p.returncode == 0, p.stderr
    for fragment in (
        "Variables",
        "causality",
        "parameter",
        "canHandleVariableCommunicationStepSize",
        "x <- all inputs",
        "exp(-a h)",
    ):
        assert fragment in p.stdout
    info = json.loads(cosim("inspect", test_fmus["CosimTestProbe"], "--json").stdout)
    names = {v["name"]: v for v in info["variables"]}
    assert names["u"]["causality"] == "input" and names["lag"]["causality"] == "output"
    assert cosim("inspect", "/nonexistent.fmu").returncode == 2


def test_check_shows_delays(write_scenario):
    p = cosim("check", write_scenario(SCENARIO), "--master", "jacobi")
    assert p.returncode == 0, p.stderr
    assert "clock.t -> lag.u: delay 0.002 s" in p.stdout


def test_unavailable_plugin_command(monkeypatch, capsys):
    monkeypatch.setitem(cli.PLUGIN_COMMANDS, "zz-test", ("no_such_module_xyz:main", "test"))
    assert cli.main(["zz-test", "--anything"]) == 2
    assert "not available yet" in capsys.readouterr().err


def test_plugin_command_receives_its_arguments(monkeypatch, tmp_path):
    (tmp_path / "plug_mod_xyz.py").write_text(
        "seen = []\ndef main(argv):\n    seen.append(argv)\n    return 3\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(cli.PLUGIN_COMMANDS, "zz-plug", ("plug_mod_xyz:main", "test"))
    assert cli.main(["zz-plug", "A", "--output-dir", "D"]) == 3
    import plug_mod_xyz

    assert plug_mod_xyz.seen == [["A", "--output-dir", "D"]]


@pytest.mark.rule("fmus-binary-refused")
def test_build_chooses_the_binary(tmp_path):
    """`cosim build --binary`: the FMUs have one binary, the native one (``auto`` names it too);
    the choice is recorded in each FMU; pythonfmu's binary is refused before any work."""
    from cosim.build.fmubuild import read_build_info

    out = tmp_path / "native"
    p = cosim("build", "--binary", "native", "--output-dir", out)
    assert p.returncode == 0, p.stderr
    fmus = sorted(out.glob("*.fmu"))
    assert len(fmus) == 4
    assert {read_build_info(f)["binary"] for f in fmus} == {"native"}
    for binary in ("java", "pythonfmu"):
        p = cosim("build", "--binary", binary, "--output-dir", tmp_path / "x")
        assert p.returncode == 2 and "invalid choice" in p.stderr
        assert not (tmp_path / "x").exists()
