"""The docs and the README read as a user's guide, not as a lab notebook.

No path of one machine (a temporary folder, a home, a work folder), no dated entry (a
calendar date, a clock time of a measurement) and no account of how the work went ("today",
"the other engineers'", ...) in ``docs/**/*.md`` and ``README.md``. docs/performance.md is
the measurement page (its dated history lives in ``benchmarks/results/``) and is not scanned
here. What must stay is in :data:`ALLOWED`, each entry with its reason.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: pages not scanned, with the reason
SKIPPED = {
    "docs/performance.md": "the measurement page: dates and machines of each benchmark",
}

#: (kind, pattern): what a user's guide does not say
PATTERNS = (
    ("machine path", re.compile(r"(?<![\w.])/(?:tmp|work|home|root|Users|var/folders)/")),
    ("machine path", re.compile(r"~/")),
    ("dated entry", re.compile(r"\b20\d\d-[01]\d-[0-3]\d\b")),
    ("dated entry", re.compile(r"\b(?:on|since|until) [01]\d-[0-3]\d\b")),
    ("dated entry", re.compile(r"\b(?:at|from) [0-2]\d:[0-5]\d\b|\b[0-2]\d:[0-5]\d UTC\b")),
    (
        "work history",
        re.compile(
            r"\b(?:today|yesterday|tonight|this morning|last week|now (?:faster|slower) than|"
            r"(?:the )?other engineers|(?:earlier|previous|last) sessions?|the speed issue|"
            r"the lead\b|the lead's|the brief's)",
            re.IGNORECASE,
        ),
    ),
)

#: (page, kind, text the match lies in): kept on purpose, with the reason
ALLOWED = (
    # the cache folder's default is the same on every machine: a user's own home
    ("docs/fmus.md", "machine path", "~/.cache/biglide-cosim"),
    ("docs/master.md", "machine path", "~/.cache/biglide-cosim"),
    # pyenv's default root, where the C binary looks for a Python
    ("docs/using-the-fmus.md", "machine path", "~/.pyenv"),
    # the mutation report's table (written by scripts/mutation_report.py): when each module ran
    ("docs/mutation.md", "dated entry", "| `"),
)


def pages(root: Path = ROOT) -> list[Path]:
    """The Markdown pages scanned: ``README.md`` and ``docs/**/*.md`` but :data:`SKIPPED`."""
    found = [root / "README.md", *sorted((root / "docs").rglob("*.md"))]
    return [p for p in found if p.relative_to(root).as_posix() not in SKIPPED]


def findings(root: Path = ROOT) -> list[str]:
    """Every match of :data:`PATTERNS` not in :data:`ALLOWED`, as ``page:line: kind: text``."""
    out = []
    for page in pages(root):
        rel = page.relative_to(root).as_posix()
        for n, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
            for kind, pat in PATTERNS:
                for m in pat.finditer(line):
                    if any(
                        rel == p and kind == k and text in line and _covers(line, m, text)
                        for p, k, text in ALLOWED
                    ):
                        continue
                    out.append(f"{rel}:{n}: {kind}: {line.strip()[:100]}")
    return out


def _covers(line: str, m: re.Match, text: str) -> bool:
    """Whether ``text`` in ``line`` holds the match ``m`` (a table row's marker holds it all)."""
    if text == "| `":
        return line.startswith("| `")
    start = line.find(text)
    while start >= 0:
        if start <= m.start() and m.end() <= start + len(text):
            return True
        start = line.find(text, start + 1)
    return False


def test_no_machine_path_date_or_work_history_in_the_docs():
    found = findings()
    assert not found, (
        "the docs speak to a user, of the project only; rewrite (or, if it must stay, add to "
        "ALLOWED with the reason):\n" + "\n".join(found)
    )


@pytest.mark.parametrize(
    ("line", "kind"),
    [
        ("results in /tmp/me-x/results.csv", "machine path"),
        ("see /work/main/docs", "machine path"),
        ("(2026-12-14, 2-core VM)", "dated entry"),
        ("measured on 12-17", "dated entry"),
        ("(measured at 20:56, loop tolerance 1e-8)", "dated entry"),
        ("it is now faster than before", "work history"),
        ("the other engineers' test suites were running", "work history"),
        ("Today the sweep takes 30 s", "work history"),
        ("reported to the lead", "work history"),
        ("(The brief's worry -- M_q^-1)", "work history"),
    ],
)
def test_each_kind_is_found(tmp_path, line, kind):
    (tmp_path / "docs").mkdir()
    (tmp_path / "README.md").write_text("# x\n", encoding="utf-8")
    (tmp_path / "docs" / "page.md").write_text(f"text\n{line}\n", encoding="utf-8")
    found = findings(tmp_path)
    assert len(found) == 1 and f": {kind}: " in found[0], found


def test_what_is_allowed_and_ordinary_text_is_not_found(tmp_path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "README.md").write_text("a pytest session; x[10:12]; eqs. 28-30\n")
    (tmp_path / "docs" / "fmus.md").write_text("default `~/.cache/biglide-cosim/compiled`\n")
    (tmp_path / "docs" / "mutation.md").write_text("| `biglide.metrics` | 709 | 2026-12-24 |\n")
    (tmp_path / "docs" / "performance.md").write_text("(2026-12-14, other engineers)\n")
    assert findings(tmp_path) == []
