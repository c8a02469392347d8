"""Every marked command block of the docs runs, as a user runs it, and does no harm.

Each block marked ``<!-- doc-test -->`` (tests/doc_commands.py says the markers) runs in a
scratch folder of its own, holding copies of scenarios/ and studies/ and the built FMUs; it
must give the exit status its marker says (0 by default) with no traceback, print what its
marked output block shows, and keep data safe: every file the folder held before a command
still exists after it (unless the marker says ``removes=``), the checkout's ``git status`` is
unchanged, and nothing is written into the user's home. A block marked ``skip`` is reported
as skipped, with its reason.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.doc_commands import (
    Block,
    blocks_of,
    files_under,
    git_status,
    marked_blocks,
    output_matches,
    scratch,
    script,
)
from tests.hostile.corpus import REPO, cosim, ensure_paper_fmus

BLOCKS = marked_blocks()

#: wall time of each block run, seconds (printed at the end with -s: the doc commands' cost)
TIMES: dict[str, float] = {}
#: each block's commands and their wall times, seconds
COMMAND_TIMES: dict[str, list[tuple[str, float]]] = {}


def _command_times(cmds: list[str], snaps) -> list[tuple[str, float]]:
    """``(command, seconds)`` of each command that ran (from the times the script wrote)."""
    stamps = []
    for n in range(len(cmds) + 1):
        f = snaps / f"{n}.time"
        if not f.exists():
            break
        stamps.append(float(f.read_text()))
    return [(cmds[n], b - a) for n, (a, b) in enumerate(zip(stamps, stamps[1:]))]


def _ensure_fmi3_fmus() -> None:
    """The FMI 3.0 FMUs, built once (build/fmus3) for the blocks that use them."""
    if not (REPO / "build" / "fmus3" / "BiglidePlant.fmu").exists():
        p = cosim("build", "--fmi-version", "3", timeout=1800)
        assert p.returncode == 0, p.stderr[-3000:]


def _listing(snaps, n: int) -> set[str]:
    """The files of the scratch folder after command ``n`` (0: before the block)."""
    return set((snaps / str(n)).read_text().splitlines())


def _allowed(path: str, removes: str) -> bool:
    """True when ``path`` is under one of the (comma- or space-separated) ``removes=``
    paths, relative to the scratch folder or to any folder in it."""
    for item in removes.replace(",", " ").split():
        if path.startswith(item) or f"/{item}" in f"/{path}":
            return True
    return False


def _check_removals(block: Block, cmds: list[str], snaps) -> None:
    """Every file the scratch folder held before the block is there after each command
    (a command may replace what an earlier command of the block wrote: a run's output
    folder is that run's)."""
    removes = (block.marker or {}).get("removes", "")
    before = _listing(snaps, 0)
    for n in range(1, len(cmds) + 1):
        if not (snaps / str(n)).exists():
            break
        gone = sorted(f for f in before - _listing(snaps, n) if not _allowed(f, removes))
        assert not gone, (
            f"{block.id}: command {n} ({cmds[n - 1]!r}) removed files that existed before the "
            f"block (a documented command must not destroy data; if the page says it removes "
            f'them, mark the block removes="..."): {gone[:20]}'
        )


@pytest.fixture(scope="module", autouse=True)
def _print_times():
    """The wall time of every block run, printed after the module (seen with ``-s``)."""
    yield
    for k, v in sorted(TIMES.items(), key=lambda kv: -kv[1]):
        print(f"doc block {k}: {v:.1f} s")
        for cmd, t in COMMAND_TIMES.get(k, []):
            print(f"    {t:6.1f} s  {cmd}")


def run_block(block: Block, tmp_path) -> subprocess.CompletedProcess:
    """Run ``block`` in a scratch folder under ``tmp_path`` and assert what every marked
    block promises (exit status, no traceback, no file lost, nothing written outside its
    folder, its output); AssertionError names the block and what broke."""
    marker = block.marker or {}
    cmds = block.commands()
    assert cmds, f"{block.id}: a marked block with no command"
    work, env = scratch(tmp_path)
    snaps = tmp_path / "snaps"
    snaps.mkdir()
    status = git_status()
    started = time.perf_counter()
    p = subprocess.run(
        ["bash", "-c", script(cmds, snaps, work)],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
        stdin=subprocess.DEVNULL,
    )
    if block.page != "page.md":  # the guard's own test blocks are not the docs' cost
        TIMES[block.id] = time.perf_counter() - started
        COMMAND_TIMES[block.id] = _command_times(cmds, snaps)
    said = f"stdout:\n{p.stdout[-3000:]}\nstderr:\n{p.stderr[-3000:]}"
    expected = int(marker.get("exit", 0))
    assert p.returncode == expected, (
        f"{block.id}: exit {p.returncode}, the page says {expected}\n{said}"
    )
    assert "Traceback" not in p.stderr + p.stdout, f"{block.id}: a traceback\n{said}"
    _check_removals(block, cmds, snaps)
    assert git_status() == status, (
        f"{block.id}: the checkout changed (git status), a doc command wrote outside its "
        f"folder:\n{git_status()}"
    )
    home = sorted(files_under(tmp_path / "home"))
    assert not home, f"{block.id}: files written into the user's home: {home[:20]}"
    if block.output is not None:
        diff = output_matches(block.output.lines, p.stdout.splitlines())
        assert not diff, f"{block.id}: the output shown at {block.output.id} differs: {diff}"
    return p


@pytest.mark.parametrize("block", BLOCKS, ids=[b.id for b in BLOCKS])
def test_marked_block_runs(block: Block, tmp_path):
    marker = block.marker or {}
    if "skip" in marker:
        pytest.skip(f"{block.id}: {marker['reason']}")
    for program in marker.get("needs", "").replace(",", " ").split():
        if shutil.which(program) is None:
            pytest.skip(f"{block.id}: needs {program}, not found on PATH")
    ensure_paper_fmus()
    if any("fmi-version 3" in c or "fmus3" in c for c in block.commands()):
        _ensure_fmi3_fmus()
    run_block(block, tmp_path)


@pytest.mark.parametrize(
    "page, words",
    [
        ("<!-- doc-test -->\n```sh\nrm -r out/paper\n```\n", "command 1 .*removed files"),
        ("<!-- doc-test -->\n```sh\ntrue\nfalse\ntrue\n```\n", "exit 199"),
        ("<!-- doc-test: exit=2 -->\n```sh\ntrue\n```\n", "exit 0, the page says 2"),
        ("<!-- doc-test -->\n```sh\ntouch ~/.somerc\n```\n", "into the user's home"),
        (
            "<!-- doc-test -->\n```sh\ncosim --version\n```\n\n<!-- doc-test: output -->\n"
            "```text\nnot this\n```\n",
            "output shown at page.md:7 differs",
        ),
        (
            "<!-- doc-test -->\n```sh\npython -c 'raise SystemExit(__import__(\"x_no_such\"))'\n"
            "```\n",
            "exit 1",
        ),
    ],
)
def test_a_harmful_or_wrong_block_fails(page, words, tmp_path):
    blocks = blocks_of(page, "page.md")
    with pytest.raises(AssertionError, match=words):
        run_block(blocks[0], tmp_path)


def test_a_block_that_says_what_it_removes_passes(tmp_path):
    page = '<!-- doc-test: removes="out/paper/" -->\n```sh\nrm -r out/paper\ncosim --version\n```\n'
    p = run_block(blocks_of(page, "page.md")[0], tmp_path)
    assert "cosim" in p.stdout


def test_the_fmucontainer_form_that_removed_the_quick_start_s_results_is_caught(tmp_path):
    """``cd out && fmucontainer -container paper.ssp`` (the page's earlier form) removes
    ``out/paper/``, the quick start's results, as its scratch folder: the guard sees it."""
    if not (Path(sys.executable).parent / "fmucontainer").exists():
        pytest.skip("fmucontainer (fmu-manipulation-toolbox) is not installed")
    ensure_paper_fmus()
    page = (
        "<!-- doc-test -->\n```bash\n"
        ".venv/bin/cosim export-ssp scenarios/paper.toml --master jacobi --output out/paper.ssp\n"
        "cd out && ../.venv/bin/fmucontainer -container paper.ssp\n```\n"
    )
    with pytest.raises(AssertionError, match=r"command 2 .*removed files.*out/paper/results.csv"):
        run_block(blocks_of(page, "page.md")[0], tmp_path)
