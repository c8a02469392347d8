"""Preparing a scenario is a library function with keyword arguments
(:func:`cosim.scenario.prepare.prepare`, also ``cosim.prepare``): the command line maps its
options onto it, and a script gets the same scenario without building an argparse namespace.
"""

from __future__ import annotations

from pathlib import Path

import pytest

import cosim
from cosim import scenario as sc
from cosim.app import cli

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "scenarios" / "paper.toml"


def _fields(s):
    """What the edits change: the times, the algorithm, the steps, the parameters, the FMUs."""
    return (
        s.start_time,
        s.stop_time,
        s.base_step,
        s.algorithm,
        s.record_interval,
        {n: (f.path, f.step, dict(f.parameters), dict(f.inputs)) for n, f in s.fmus.items()},
        list(s.order),
        s.coupling.as_dict(),
        s.build_fmi_version,
    )


@pytest.mark.parametrize(
    "argv, kwargs",
    [
        (["--eps", "1e-3", "-d", "0.5"], {"eps": 1e-3, "duration": 0.5}),
        (
            ["--controller", "ctc", "--payload", "0.7", "--master", "jacobi"],
            {"controller": "ctc", "payload": 0.7, "algorithm": "jacobi"},
        ),
        (
            ["-o", "preview=off", "--set", "plant.delta_m=0.25", "-b", "0.1"],
            {"options": ["preview=off"], "sets": ["plant.delta_m=0.25"], "begin_time": 0.1},
        ),
        (
            ["--coupling", "iterate", "--record-interval", "0.01"],
            {"coupling": "iterate", "record_interval": 0.01},
        ),
    ],
)
def test_the_library_prepares_what_the_command_line_prepares(argv, kwargs):
    args = cli.build_parser().parse_args(["run", str(PAPER), "--no-build", *argv])
    ours = cosim.prepare(PAPER, build=False, **kwargs)
    assert _fields(ours) == _fields(cli.prepare(args, build=False))
    assert _fields(ours) != _fields(cosim.prepare(PAPER, build=False))  # the edits took effect


def test_the_library_refuses_as_the_command_line_does():
    with pytest.raises(
        sc.ScenarioError,
        match=r"--eps 0.001 and -o eps=0.002: the same option "
        r"given twice",
    ):
        cosim.prepare(PAPER, eps=1e-3, options=["eps=0.002"], build=False)
    with pytest.raises(sc.ScenarioError, match=r"--option 'eps': expected NAME=VALUE"):
        cosim.prepare(PAPER, options=["eps"], build=False)
    with pytest.raises(sc.ScenarioError, match=r"--input x.csv: allowed only with an FMU"):
        cosim.prepare(PAPER, input_file="x.csv", build=False)


def test_the_arguments_are_keywords():
    """Only the system is positional: a script names what it edits."""
    with pytest.raises(TypeError):
        cosim.prepare(PAPER, None, ["eps=1e-3"])  # type: ignore[misc]


def test_check_refuses_what_the_fmus_refuse_at_initialization():
    """``cosim.check``: what ``cosim check`` refuses, as a ScenarioError; nothing stepped."""
    cosim.check(cosim.prepare(PAPER, duration=0.01))
    with pytest.raises(sc.ScenarioError, match=r"^plant: initialization failed"):
        cosim.check(cosim.prepare(PAPER, duration=0.01, sets=["plant.x0=5"]))
