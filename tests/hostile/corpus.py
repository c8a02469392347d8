"""The hostile corpus's runner: a case is an input prepared in a fresh directory, a ``cosim``
command, the exit status and message it must give, and the files that must and must not
exist afterwards. Each ``test_*.py`` module beside this one holds a table of :class:`Case`
and parametrises :func:`check` over it.

Every case is run in a subprocess (``python -m cosim``), as a user runs it, and also
asserts what every refusal and failure promises: no Python traceback on stderr.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
PAPER = REPO / "scenarios" / "paper.toml"


@dataclass
class Case:
    """One hostile case.

    ``argv`` and the paths in ``exists`` / ``absent`` may hold ``{tmp}`` (the case's own
    directory) and ``{repo}``; ``prepare(tmp)`` writes the input (and may return extra
    placeholders as a dict). ``pattern`` is a regular expression searched in stderr + stdout.
    ``after(tmp, proc)`` makes further checks (a FIFO left intact, a marker never written).
    """

    id: str
    argv: list[str]
    code: int
    pattern: str = ""
    prepare: Callable[[Path], dict | None] | None = None
    exists: list[str] = field(default_factory=list)
    absent: list[str] = field(default_factory=list)
    after: Callable[[Path, subprocess.CompletedProcess], None] | None = None
    timeout: float = 300.0
    env: dict | None = None


def cosim(
    *args, cwd=None, timeout: float = 300.0, env: dict | None = None
) -> subprocess.CompletedProcess:
    """``python -m cosim ARGS`` in a subprocess, as a user runs it."""
    full = dict(os.environ, PYTHONPATH=str(REPO), **(env or {}))
    return subprocess.run(
        [sys.executable, "-m", "cosim", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=full,
        stdin=subprocess.DEVNULL,
    )


def ensure_paper_fmus() -> None:
    """Build the paper's FMUs (``cosim build``, into build/fmus) if they are not there: on a
    clean checkout the tests that need them build them rather than skip."""
    if not (REPO / "build" / "fmus" / "BiglidePlant.fmu").exists():
        p = cosim("build", timeout=1800)
        assert p.returncode == 0, p.stderr[-3000:]


def _fill(text: str, subs: dict) -> str:
    for k, v in subs.items():
        text = text.replace("{" + k + "}", str(v))
    return text


def check(case: Case, tmp: Path) -> subprocess.CompletedProcess:
    """Run ``case`` in ``tmp`` and assert everything it promises."""
    subs = {"tmp": tmp, "repo": REPO}
    if case.prepare is not None:
        subs.update(case.prepare(tmp) or {})
    argv = [_fill(a, subs) for a in case.argv]
    p = cosim(*argv, cwd=tmp, timeout=case.timeout, env=case.env)
    said = p.stderr + p.stdout
    assert "Traceback" not in said, f"{case.id}: a traceback:\n{said[-3000:]}"
    assert p.returncode == case.code, (
        f"{case.id}: exit {p.returncode}, expected {case.code}\n{said[-3000:]}"
    )
    if case.pattern:
        assert re.search(case.pattern, said), (
            f"{case.id}: {case.pattern!r} not in the output:\n{said[-3000:]}"
        )
    for f in case.exists:
        assert Path(_fill(f, subs)).exists(), f"{case.id}: {f} should exist"
    for f in case.absent:
        assert not os.path.lexists(_fill(f, subs)), f"{case.id}: {f} should not exist"
    if case.after is not None:
        case.after(tmp, p)
    return p
