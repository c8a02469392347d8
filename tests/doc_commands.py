"""The marked command blocks of the docs: parsing the markers, running a block in a scratch
folder of its own, and what a block may and may not do to files.

The markers (an HTML comment on the line right before a fenced block, unseen in the page):

* ``<!-- doc-test -->`` before a ```sh block: every command line of the block is run, in one
  shell (a ``cd`` carries over), in a scratch folder that holds copies of the project's
  ``scenarios/`` and ``studies/`` and finds the built FMUs; each line must exit 0. Options,
  after ``doc-test:``: ``exit=N`` (the status the last line must give), ``skip
  reason="..."`` (documented but not run, and why), ``removes="DIR/"`` (the block removes
  what that path names, on purpose: said in the page), ``needs="cc unzip"`` (programs the
  block needs: skipped, saying so, where one is not on PATH).
* ``<!-- doc-test: output -->`` before a ```text block after a marked block: that block's
  stdout, compared line by line after stripping trailing spaces; a line ``...`` matches any
  number of lines.

``cosim`` and ``.venv/bin/cosim`` both mean this environment's ``cosim``
(``sys.executable``'s folder); comments (``# ...``) are stripped; in a transcript (lines
with a ``$`` prompt) only the prompted lines run.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

#: languages of a fenced block that holds shell commands
SHELL_LANGS = ("sh", "bash", "console", "shell")

#: the words a line of a command block starts with when it is a command a user runs
COMMAND_WORDS = re.compile(r"^(\$\s+)?(cosim|\.venv/bin/|python|bash|scripts/|env/bin/)")

_FENCE = re.compile(r"^(?P<indent>\s*)(?P<fence>`{3,}|~{3,})(?P<lang>[^\s`]*)")
_MARKER = re.compile(r"^\s*<!--\s*doc-test(?::(?P<opts>.*?))?\s*-->\s*$")
_OPTION = re.compile(r'\s*(?P<key>[a-z]+)(?:=(?:"(?P<quoted>[^"]*)"|(?P<bare>\S+)))?')
_OPTIONS = {"exit", "skip", "reason", "removes", "needs", "output"}


class MarkerError(ValueError):
    """A marker that cannot be read (an unknown option, a skip without a reason)."""


@dataclass
class Block:
    """One fenced block of a page: where it is, its language and lines, and its marker."""

    page: str  # path relative to the repository
    line: int  # 1-based line of the opening fence
    lang: str
    lines: list[str]
    marker: dict[str, str] | None = None  # the marker's options; None: no marker
    output: Block | None = None  # the ```text block marked as this block's output
    errors: list[str] = field(default_factory=list)

    @property
    def id(self) -> str:
        """``page:line``, the block's test id."""
        return f"{self.page}:{self.line}"

    @property
    def skipped(self) -> bool:
        return self.marker is not None and "skip" in self.marker

    @property
    def is_output(self) -> bool:
        return self.marker is not None and "output" in self.marker

    def commands(self) -> list[str]:
        """The block's command lines: continuations joined, comments and prompts stripped."""
        return commands(self.lines)


def parse_marker(text: str) -> dict[str, str] | None:
    """The options of the marker on the line ``text`` (``{}`` for a bare ``doc-test``), None
    when the line is no marker. Raises MarkerError for an unknown option or a skip without a
    reason."""
    m = _MARKER.match(text)
    if m is None:
        return None
    opts: dict[str, str] = {}
    rest = (m.group("opts") or "").strip()
    pos = 0
    while pos < len(rest):
        o = _OPTION.match(rest, pos)
        if o is None or o.end() == pos:
            raise MarkerError(f"cannot read the marker's options {rest[pos:]!r}")
        key = o.group("key")
        if key not in _OPTIONS:
            raise MarkerError(f"unknown option {key!r}; allowed: {', '.join(sorted(_OPTIONS))}")
        value = o.group("quoted") if o.group("quoted") is not None else o.group("bare")
        opts[key] = value or ""
        pos = o.end()
    if "skip" in opts and not opts.get("reason"):
        raise MarkerError('a skip needs its reason: <!-- doc-test: skip reason="..." -->')
    if "exit" in opts and not opts["exit"].isdigit():
        raise MarkerError(f"exit={opts['exit']!r}: allowed: an exit status, 0-255")
    return opts


def blocks_of(text: str, page: str) -> list[Block]:
    """The fenced blocks of the Markdown ``text``, each with the marker right before it and
    each marked output block tied to the command block before it."""
    lines = text.splitlines()
    found: list[Block] = []
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if m is None:
            i += 1
            continue
        fence, indent = m.group("fence"), len(m.group("indent"))
        close = re.compile(rf"^\s*{re.escape(fence[0])}{{{len(fence)},}}\s*$")
        j = i + 1
        while j < len(lines) and not close.match(lines[j]):
            j += 1
        # a fence indented in a list item: its lines lose that indent, no more
        body = [_dedent(ln, indent) for ln in lines[i + 1 : j]]
        block = Block(page, i + 1, m.group("lang").lower(), body)
        if i > 0:
            try:
                block.marker = parse_marker(lines[i - 1])
            except MarkerError as e:
                block.marker = {}
                block.errors.append(str(e))
        found.append(block)
        i = j + 1
    _tie_outputs(found)
    return found


def _dedent(line: str, indent: int) -> str:
    """``line`` without the first ``indent`` characters where they are blanks, else without
    its leading blanks (a line less indented than its fence)."""
    head = line[:indent]
    return line[indent:] if not head.strip() else line.lstrip()


def stray_markers(text: str, page: str) -> list[str]:
    """``page:line`` of each marker that is not on the line right before a fence (a blank
    line between them, or no block at all): it would mark nothing."""
    lines = text.splitlines()
    return [
        f"{page}:{n + 1}"
        for n, line in enumerate(lines)
        if "doc-test" in line
        and line.lstrip().startswith("<!--")
        and not (n + 1 < len(lines) and _FENCE.match(lines[n + 1]))
    ]


def _tie_outputs(found: list[Block]) -> None:
    last_command: Block | None = None
    for block in found:
        if block.is_output:
            if block.lang != "text":
                block.errors.append(f"an output block is a ```text block, not ```{block.lang}")
            elif last_command is None or last_command.output is not None:
                block.errors.append("an output block follows a marked command block of its own")
            else:
                last_command.output = block
        elif block.marker is not None:
            last_command = block


def pages(root: Path = REPO) -> list[Path]:
    """README.md and every page under docs/ (its subfolders included)."""
    return [root / "README.md", *sorted((root / "docs").rglob("*.md"))]


def all_blocks(root: Path = REPO) -> list[Block]:
    """Every fenced block of :func:`pages`."""
    out = []
    for p in pages(root):
        out += blocks_of(p.read_text(encoding="utf-8"), p.relative_to(root).as_posix())
    return out


def marked_blocks(root: Path = REPO) -> list[Block]:
    """The marked command blocks (run or skipped), in page order."""
    return [b for b in all_blocks(root) if b.marker is not None and not b.is_output]


def _strip_comment(line: str) -> str:
    """``line`` without its shell comment (a ``#`` at the start or after a blank, outside
    quotes)."""
    quote = ""
    for k, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (k == 0 or line[k - 1].isspace()):
            return line[:k].rstrip()
    return line.rstrip()


def commands(lines: list[str]) -> list[str]:
    """The command lines of a block's ``lines``: comments stripped, lines ending in ``\\``
    joined with the next, blank lines dropped. In a block with ``$ `` prompts (a transcript)
    only the prompted lines are commands (the others are their output), prompt stripped."""
    out: list[str] = []
    pending = ""
    prompted = any(ln.strip().startswith("$ ") for ln in lines)
    for raw in lines:
        line = raw.strip()
        if not pending and prompted:
            if not line.startswith("$ "):
                continue
            line = line[2:]
        line = _strip_comment(line)
        if line.endswith("\\"):
            pending += line[:-1].rstrip() + " "
            continue
        line = (pending + line).strip()
        pending = ""
        if line:
            out.append(line)
    if pending.strip():
        out.append(pending.strip())
    return out


def looks_like_command(block: Block) -> bool:
    """True when a line of ``block`` starts like a command a user runs (cosim, .venv/bin/,
    python, bash, scripts/, env/bin/)."""
    return any(COMMAND_WORDS.match(line.strip()) for line in block.lines)


def output_matches(expected: list[str], actual: list[str]) -> str:
    """ "" when ``actual`` (stdout's lines) matches ``expected`` (an output block's lines:
    trailing blanks stripped, ``...`` any number of lines), else what differs."""
    exp = [ln.rstrip() for ln in expected]
    act = [ln.rstrip() for ln in actual]
    while act and not act[-1]:
        act.pop()

    def match(i: int, k: int) -> bool:
        if i == len(exp):
            return k == len(act)
        if exp[i] == "...":
            return any(match(i + 1, kk) for kk in range(k, len(act) + 1))
        return k < len(act) and exp[i] == act[k] and match(i + 1, k + 1)

    if match(0, 0):
        return ""
    for n, (e, a) in enumerate(zip(exp, act, strict=False)):
        if e == "...":
            break
        if e != a:
            return f"line {n + 1}: expected {e!r}, printed {a!r}"
    return (
        "the lines differ (expected, then printed):\n" + "\n".join(exp) + "\n---\n" + "\n".join(act)
    )


def script(cmds: list[str], snaps: Path, work: Path) -> str:
    """A bash script running ``cmds`` in order in one shell: each but the last must exit 0
    (else the script says which and exits 199); the files under ``work`` are listed into
    ``snaps/N`` after each command, so that a command that removes a file is named, and the
    time is written to ``snaps/N.time`` (what each command costs)."""
    listing = f'find {shlex.quote(str(work))} -mindepth 1 -type f -printf "%P\\n" | sort'
    at = shlex.quote(str(snaps))
    out = ["set -u", f"{listing} > {at}/0", f"date +%s.%N > {at}/0.time"]
    for n, cmd in enumerate(cmds, 1):
        out.append(f"{{ {cmd}\n}}")
        out.append("rc=$?")
        out.append(f"date +%s.%N > {at}/{n}.time")
        out.append(f"{listing} > {at}/{n}")
        if n < len(cmds):
            say = shlex.quote(f"doc-test: command {n} exited ")
            out.append(f'if [ $rc -ne 0 ]; then echo {say}"$rc" >&2; exit 199; fi')
    out.append("exit $rc")
    return "\n".join(out) + "\n"


def scratch(tmp: Path) -> tuple[Path, dict[str, str]]:
    """A scratch folder under ``tmp`` for one block: copies of scenarios/ and studies/ (and
    the C host's source, tests/c_host/), the quick start's ``out/paper/``, build/fmus and build/fmus3 linked to the checkout's
    built FMUs, ``.venv`` linked to this environment; and the environment to run it with:
    this environment's bin first on PATH, HOME an empty folder of its own (so that a write
    into the user's home is seen), the user's cache kept (compiled loops, FMU builds)."""
    work = tmp / "work"
    work.mkdir()
    for name in ("scenarios", "studies"):
        shutil.copytree(REPO / name, work / name, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(REPO / "tests" / "c_host", work / "tests" / "c_host")
    # what the quick start leaves (scripts/run-paper.sh): a user's results, which no
    # documented command may remove (fmucontainer's scratch folder once did)
    (work / "out" / "paper").mkdir(parents=True)
    (work / "out" / "paper" / "results.csv").write_text("time\n0.0\n")
    (work / "build").mkdir()
    for leaf in ("fmus", "fmus3"):
        if (REPO / "build" / leaf).is_dir():
            (work / "build" / leaf).symlink_to(REPO / "build" / leaf, target_is_directory=True)
    # the whole environment, not only its bin/: `.venv/bin/python` must find its packages
    # (pyvenv.cfg beside bin/)
    (work / ".venv").symlink_to(Path(sys.executable).parent.parent, target_is_directory=True)
    home = tmp / "home"
    home.mkdir()
    real_home = Path.home()
    env = dict(os.environ)
    env.update(
        PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
        HOME=str(home),
        XDG_CACHE_HOME=os.environ.get("XDG_CACHE_HOME") or str(real_home / ".cache"),
        PYTHONDONTWRITEBYTECODE="1",
    )
    env.pop("PYTHONPATH", None)
    return work, env


def files_under(folder: Path) -> set[str]:
    """Every file (and link) under ``folder``, relative, with forward slashes."""
    found = set()
    for top, dirs, names in os.walk(folder):  # links to folders listed, not followed
        rel = Path(top).relative_to(folder)
        for name in names + [d for d in dirs if (Path(top) / d).is_symlink()]:
            found.add((rel / name).as_posix())
    return found


def git_status() -> str:
    """The checkout's ``git status --porcelain`` (untracked files included)."""
    p = subprocess.run(
        ["git", "-C", str(REPO), "status", "--porcelain", "--untracked-files=all"],
        capture_output=True,
        text=True,
        check=True,
    )
    return p.stdout
