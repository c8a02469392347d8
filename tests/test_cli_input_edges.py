"""Command-line and scenario values at the edges: refused with exit 2 before anything is
written (no output directory), naming the option or field; a stop condition's own failure
keeps the rows. Each case was a defect (a traceback, a silently wrapped integer, a directory
left behind, "valid" from `cosim check` for a scenario `cosim run` refuses)."""

from __future__ import annotations

import json

import pytest

from tests.test_cli import FAULTY, SCENARIO, cosim

HOOKS = """
def raises(time, values):
    raise KeyError("lag.nothing")

def never(time, values):
    return None

never.box = {"lag.x": (-1e9, 1e9), "lag.missing": (0.0, 1.0)}
"""


def refused(p, out, *fragments):
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr, p.stderr
    for f in fragments:
        assert f in p.stderr, p.stderr
    assert not out.exists(), sorted(out.iterdir())


@pytest.mark.parametrize("command", ["run", "check"])
@pytest.mark.parametrize(
    "option, value, fragment",
    [
        ("--duration", "inf", "--duration inf: must be a finite"),
        ("--duration", "nan", "--duration nan"),
        ("--begin-time", "inf", "--begin-time inf: must be a finite"),
        ("--begin-time", "1e20", "--begin-time 1e+20: the run's length"),
    ],
)
def test_non_finite_times_are_refused_by_option(
    write_scenario, tmp_path, command, option, value, fragment
):
    out = tmp_path / "out"
    extra = ["--output-dir", out] if command == "run" else []
    refused(cosim(command, write_scenario(SCENARIO), option, value, *extra), out, fragment)


def test_an_empty_output_dir_is_refused(write_scenario, tmp_path):
    p = cosim("run", write_scenario(SCENARIO), "--output-dir", "", cwd=tmp_path)
    refused(p, tmp_path / "out", "--output-dir '': empty")
    assert not (tmp_path / "results.csv").exists()


@pytest.mark.parametrize(
    "extra, fragment",
    [
        (["--real-time", "0"], "real time factor 0.0"),
        (["--real-time", "nan"], "real time factor nan: must be positive and finite"),
        (["--real-time", "1", "--step-control", "adaptive"], 'step_control = "adaptive"'),
    ],
)
def test_run_options_refused_by_the_run_leave_no_directory(
    write_scenario, tmp_path, extra, fragment
):
    out = tmp_path / "out"
    refused(cosim("run", write_scenario(SCENARIO), "--output-dir", out, *extra), out, fragment)


def test_an_integer_beyond_32_bits_is_refused_not_wrapped(write_scenario, tmp_path):
    # 2**32 + 1 used to reach the FMU as 1
    out = tmp_path / "out"
    p = cosim("run", write_scenario(FAULTY.replace("MODE", str(2**32 + 1))), "--output-dir", out)
    refused(p, out, f"mode = {2**32 + 1}", "32 bits", "[-2147483648, 2147483647]")


@pytest.mark.rule("master-record-requirements")
def test_a_stop_condition_on_variables_not_recorded_is_refused(write_scenario, tmp_path):
    (tmp_path / "hooks.py").write_text(HOOKS)
    text = SCENARIO.replace("algorithm =", 'stop_condition = "hooks.py:never"\nalgorithm =')
    out = tmp_path / "out"
    for command, extra in (("run", ["--output-dir", out]), ("check", [])):
        refused(
            cosim(command, write_scenario(text), *extra),
            out,
            "stop_condition = 'hooks.py:never' tests lag.missing",
            "[record]",
        )


@pytest.mark.rule("master-stop-condition-raises")
def test_a_stop_condition_that_raises_ends_the_run_as_an_error_with_its_rows(
    write_scenario, tmp_path
):
    (tmp_path / "hooks.py").write_text(HOOKS)
    text = SCENARIO.replace("algorithm =", 'stop_condition = "hooks.py:raises"\nalgorithm =')
    out = tmp_path / "out"
    p = cosim("run", write_scenario(text), "--output-dir", out)
    assert p.returncode == 1, p.stderr
    assert "Traceback" not in p.stderr and "the stop condition raised KeyError" in p.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "error"
    assert (out / "results.csv").read_text().count("\n") >= 2  # header and the row it saw


@pytest.mark.rule("reader-check-as-run")
def test_check_refuses_what_run_refuses(write_scenario, tmp_path):
    # a time resolution coarser than the step: run refused it, check said "valid"
    p = cosim("check", write_scenario(SCENARIO), "--duration", "1e12")
    assert p.returncode == 2 and "below the resolution of the time" in p.stderr, p.stderr


def test_a_bad_memory_bound_in_the_environment_is_refused(write_scenario, tmp_path):
    import os
    import subprocess
    import sys

    out = tmp_path / "out"
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "cosim",
            "run",
            str(write_scenario(SCENARIO)),
            "--output-dir",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "COSIM_MAX_RESULT_BYTES": "abc"},
    )
    refused(p, out, "COSIM_MAX_RESULT_BYTES='abc'")


def test_sweep_refuses_an_empty_output_dir(write_scenario, tmp_path, capsys):
    from cosim.app import sweep as sweep_cli

    write_scenario(SCENARIO, "x.toml")
    study = tmp_path / "s.toml"
    study.write_text('[study]\nscenario = "x.toml"\nname = "edge"\n[grid]\n"lag.a" = [3.0]\n')
    assert sweep_cli.main([str(study), "--output-dir", "", "--serial", "-q"]) == 2
    assert "--output-dir '': empty" in capsys.readouterr().err
    assert not (tmp_path / "out").exists() and not (tmp_path / "runs.jsonl").exists()


@pytest.mark.parametrize(
    "setting, culprit, fragment",
    [
        ("trajectory.period=0.0", "trajectory", "period=0.0"),
        ("plant.m1=0.9", "plant", "m1=0.9"),  # (inf is refused before any FMU is loaded)
    ],
)
def test_an_initialization_failure_names_the_instance_whose_parameters_are_bad(
    tmp_path, setting, culprit, fragment
):
    """The controller's getters fail on the NaN those outputs read as; the message used to
    name the controller's input (q1_ref=nan), not the parameter."""
    from pathlib import Path

    paper = Path(__file__).resolve().parents[1] / "scenarios" / "paper.toml"
    out = tmp_path / "out"
    p = cosim("run", paper, "--set", setting, "-d", "0.01", "--output-dir", out)
    refused(p, out, f"{culprit}: initialization failed", fragment)


@pytest.mark.rule("master-contradicting-options")
def test_contradicting_set_options_are_refused(write_scenario, tmp_path):
    from pathlib import Path

    out = tmp_path / "out"
    p = cosim(
        "run", write_scenario(SCENARIO), "--set", "lag.a=1", "--set", "lag.a=2", "--output-dir", out
    )
    refused(p, out, "--set lag.a=1 and --set lag.a=2: contradicting values")
    paper = Path(__file__).resolve().parents[1] / "scenarios" / "paper.toml"
    p = cosim("run", paper, "--payload", "0.5", "--set", "plant.delta_m=1", "--output-dir", out)
    refused(p, out, "--payload 0.5 and --set plant.delta_m=1: both set plant.delta_m")
    p = cosim(
        "run", write_scenario(SCENARIO), "--set", "lag.a=1", "--set", "lag.a=1", "--output-dir", out
    )
    assert p.returncode == 0, p.stderr  # the same value twice says the same thing


@pytest.mark.parametrize(
    "env, args, fragment",
    [
        ({"COSIM_LOOP": "bogus"}, ["run", "SCENARIO"], "COSIM_LOOP='bogus': allowed are 'c'"),
        ({"BIGLIDE_FMU_BINARY": "bogus"}, ["build"], "BIGLIDE_FMU_BINARY='bogus': allowed"),
        (
            {"BIGLIDE_FMU_BINARY": "pythonfmu"},
            ["build"],
            "BIGLIDE_FMU_BINARY='pythonfmu': allowed are 'native', 'auto'",
        ),
        ({}, ["build", "--output-dir", "AFILE"], "is not writable: it is a file"),
    ],
)
def test_bad_environment_and_build_targets_are_bad_input(
    write_scenario, tmp_path, env, args, fragment
):
    import os
    import subprocess
    import sys

    (tmp_path / "afile").write_text("")
    args = [
        str(write_scenario(SCENARIO))
        if a == "SCENARIO"
        else str(tmp_path / "afile")
        if a == "AFILE"
        else a
        for a in args
    ]
    out = tmp_path / "out"
    if args[0] == "run":
        args += ["--output-dir", str(out)]
    elif "--output-dir" not in args:
        args += ["--output-dir", str(out)]
    p = subprocess.run(
        [sys.executable, "-m", "cosim", *args],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, **env},
    )
    refused(p, out, fragment)


def test_export_ssp_file_mode_name_and_replacement(write_scenario, tmp_path):
    import os
    import stat

    scenario = write_scenario(SCENARIO)
    out = tmp_path / "sys.ssp"
    p = cosim("export-ssp", scenario, "--output", out, "--name", "", "-q")
    assert p.returncode == 2 and "--name '': empty" in p.stderr and not out.exists(), p.stderr
    old = os.umask(0o022)
    try:
        p = cosim("export-ssp", scenario, "--output", out, "-q")
    finally:
        os.umask(old)
    assert p.returncode == 0, p.stderr
    assert stat.S_IMODE(out.stat().st_mode) == 0o644  # was mkstemp's 0600
    assert "replaced" not in p.stderr
    p = cosim("export-ssp", scenario, "--output", out, "-q")
    assert p.returncode == 0 and f"replaced the existing {out}" in p.stderr, p.stderr


def test_a_variable_recorded_twice_is_refused(write_scenario, tmp_path):
    text = SCENARIO.replace(
        'variables = ["clock.t", "lag.x", "lag.u"]',
        'variables = ["clock.t", "lag.x", "lag.u", "lag.x"]',
    )
    out = tmp_path / "out"
    refused(
        cosim("run", write_scenario(text), "--output-dir", out),
        out,
        "record.variables",
        "'lag.x' listed twice",
    )


def test_a_missing_variant_file_is_named_where_it_is_declared(write_scenario, tmp_path):
    text = SCENARIO + '\n[options.model]\nvariants = { other = "nope.toml" }\n'
    out = tmp_path / "out"
    refused(
        cosim("run", write_scenario(text), "-o", "model=other", "--output-dir", out),
        out,
        "options.model.variants.other = 'nope.toml'",
        "not found",
    )


@pytest.mark.rule("master-stale-outputs")
def test_a_run_into_an_earlier_runs_directory_leaves_none_of_its_files(write_scenario, tmp_path):
    """An earlier run's results.parquet beside this run's results.csv would pass for this
    run's; files that are not a run's stay."""
    scenario = write_scenario(SCENARIO)
    out = tmp_path / "out"
    assert cosim("run", scenario, "--output-dir", out, "--format", "parquet").returncode == 0
    assert (out / "results.parquet").exists()
    (out / "notes.txt").write_text("mine")
    p = cosim("run", scenario, "--output-dir", out)
    assert p.returncode == 0, p.stderr
    files = json.loads((out / "metrics.json").read_text())["files"]
    assert "results.csv" in files and "results.parquet" not in files
    assert sorted(f.name for f in out.iterdir()) == sorted([*files, "notes.txt"])
