"""The doc-command markers: read as they are meant, well formed in every page, and no command
block of the docs left unmarked.

A command block (```sh, ```bash, ```console, ```shell, or a block with no language whose
lines start like a command) either runs in tests/test_doc_commands.py (``<!-- doc-test -->``)
or says why not (``<!-- doc-test: skip reason="..." -->``): a command a user is told to run
and no test runs is how the docs drifted from the code.
"""

from __future__ import annotations

import pytest

from tests.doc_commands import (
    REPO,
    SHELL_LANGS,
    MarkerError,
    all_blocks,
    blocks_of,
    commands,
    looks_like_command,
    marked_blocks,
    output_matches,
    pages,
    parse_marker,
    stray_markers,
)

PAGE = """\
Text.

<!-- doc-test -->
```sh
cosim run --no-plots   # the paper's scenario
cosim check \\
    --eps 1e-3
```

<!-- doc-test: output -->
```text
ok
```

<!-- doc-test: skip reason="a cluster" -->
```sh
cosim sweep studies/eps.toml --scheduler tcp://h:1
```

```toml
[simulation]
```

```sh
cosim info
```
"""


def test_a_page_s_blocks_markers_and_outputs():
    blocks = blocks_of(PAGE, "p.md")
    assert [(b.line, b.lang) for b in blocks] == [
        (4, "sh"),
        (11, "text"),
        (16, "sh"),
        (20, "toml"),
        (24, "sh"),
    ]
    run, out, skip, toml, bare = blocks
    assert run.marker == {} and run.output is out and out.is_output
    assert run.commands() == ["cosim run --no-plots", "cosim check --eps 1e-3"]
    assert skip.skipped and skip.marker["reason"] == "a cluster" and skip.output is None
    assert toml.marker is None and bare.marker is None
    assert [b.id for b in marked_blocks_of(PAGE)] == ["p.md:4", "p.md:16"]


def marked_blocks_of(text):
    return [b for b in blocks_of(text, "p.md") if b.marker is not None and not b.is_output]


@pytest.mark.parametrize(
    "line, opts",
    [
        ("<!-- doc-test -->", {}),
        ("<!-- doc-test: exit=2 -->", {"exit": "2"}),
        (
            '<!-- doc-test: skip reason="needs a Dask cluster" -->',
            {"skip": "", "reason": "needs a Dask cluster"},
        ),
        ('<!-- doc-test: removes="paper/" -->', {"removes": "paper/"}),
        ('<!-- doc-test: exit=1 needs="cc unzip" -->', {"exit": "1", "needs": "cc unzip"}),
        ("<!-- doc-test: output -->", {"output": ""}),
        ("<!-- another comment -->", None),
        ("text", None),
    ],
)
def test_markers_are_read(line, opts):
    assert parse_marker(line) == opts


@pytest.mark.parametrize(
    "line, words",
    [
        ("<!-- doc-test: skip -->", "needs its reason"),
        ('<!-- doc-test: skip reason="" -->', "needs its reason"),
        ("<!-- doc-test: exits=2 -->", "unknown option 'exits'"),
        ("<!-- doc-test: exit=two -->", "allowed: an exit status"),
    ],
)
def test_a_bad_marker_is_refused_naming_it(line, words):
    with pytest.raises(MarkerError, match=words):
        parse_marker(line)


def test_comments_prompts_and_continuations():
    assert commands(
        [
            "# a comment line",
            "cosim run   # trailing",
            "echo 'a # kept' \\",
            "   more",
            "",
            "GUID=$(sed -n 's/x#y/z/p' f)",
        ]
    ) == ["cosim run", "echo 'a # kept' more", "GUID=$(sed -n 's/x#y/z/p' f)"]


def test_in_a_transcript_only_the_prompted_lines_run():
    assert commands(["$ cosim check --eps 1e-3 \\", "    --json", "schedule: ...", "$ ls out"]) == [
        "cosim check --eps 1e-3 --json",
        "ls out",
    ]


@pytest.mark.parametrize(
    "expected, printed, same",
    [
        (["a", "b"], ["a  ", "b", ""], True),
        (["a", "...", "z"], ["a", "1", "2", "z"], True),
        (["a", "...", "z"], ["a", "z"], True),
        (["a", "..."], ["a"], True),
        (["a", "b"], ["a", "c"], False),
        (["a"], ["a", "b"], False),
        (["a", "...", "z"], ["a", "1", "y"], False),
    ],
)
def test_output_is_compared_line_by_line(expected, printed, same):
    assert (output_matches(expected, printed) == "") is same


def test_a_block_keeps_its_lines_indents():
    page = "```text\n  two\n    four\n```\n\n- item\n\n  ```text\n    two\n  ```\n"
    top, item = blocks_of(page, "p.md")
    assert top.lines == ["  two", "    four"] and item.lines == ["  two"]


def test_a_marker_away_from_its_block_is_seen():
    page = "<!-- doc-test -->\n\n```sh\ncosim run\n```\n<!-- doc-test -->\n```sh\ncosim info\n```\n"
    assert stray_markers(page, "p.md") == ["p.md:1"]


def test_every_marker_of_the_docs_is_well_formed():
    bad = [f"{b.id}: {e}" for b in all_blocks() for e in b.errors]
    for page in pages():
        rel = page.relative_to(REPO).as_posix()
        bad += [
            f"{w}: a marker not right before a fence" for w in stray_markers(page.read_text(), rel)
        ]
    assert not bad, "markers that cannot be read:\n  " + "\n  ".join(bad)
    marked = marked_blocks()
    assert len(marked) >= 20, f"only {len(marked)} marked blocks"
    for b in marked:
        assert b.lang in SHELL_LANGS, f"{b.id}: a marked block is ```sh (or bash), not ```{b.lang}"


def test_no_command_block_is_left_unmarked():
    """A block of shell commands (by its language, or a block with no language whose lines
    start with cosim, .venv/bin/, python, bash, scripts/, env/bin/) carries a marker."""
    unmarked = [
        b
        for b in all_blocks()
        if b.marker is None and (b.lang in SHELL_LANGS or (b.lang == "" and looks_like_command(b)))
    ]
    assert not unmarked, (
        "command blocks with no doc-test marker: mark each <!-- doc-test --> (run), "
        '<!-- doc-test: skip reason="..." --> (not run, and why), or give a block that is no '
        "command (a synopsis, a listing) the language it is (```text):\n  "
        + "\n  ".join(f"{b.id} ```{b.lang}: {b.lines[0] if b.lines else ''}" for b in unmarked)
    )


def test_the_listing_sees_an_unmarked_command_block():
    page = "```\ncosim run\n```\n\n```text\ncosim run [SYSTEM]\n```\n"
    bare, text = blocks_of(page, "p.md")
    assert looks_like_command(bare) and bare.marker is None
    assert text.lang == "text"
