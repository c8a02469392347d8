"""The documentation site's generated references and its table of contents.

* ``docs/reference/cli.md`` is a regeneration from the argument parsers
  (``python -m cosim.app.cli_doc``), and every command, option, default and choice of the
  parsers is in it; a plug-in command without a parser in the generator is refused by name;
* ``docs/reference/scenario-format.md`` and ``study-format.md`` are regenerations from the key
  tables the readers check files against (``python -m cosim.app.formats_doc``), and a key the
  reader accepts is in them;
* the toctrees of ``docs/index.md`` list every page of ``docs/`` exactly once, so that a new
  page cannot be left out of the site (the strict Sphinx build of ``scripts/docs.sh``, in
  ``.ci/run``, checks the links).
"""

from __future__ import annotations

import argparse
import re
import tomllib
from pathlib import Path

import pytest

from cosim.app import cli, cli_doc, formats_doc

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"


def test_the_cli_reference_is_a_regeneration_of_the_parsers():
    text = cli_doc.DOC.read_text(encoding="utf-8")
    assert cli_doc.page(text) == text, (
        "docs/reference/cli.md differs from the command's parsers: run "
        f"`{cli_doc.COMMAND}` and commit the page"
    )


def test_every_command_and_option_of_the_parsers_is_in_the_cli_reference():
    rendered = cli_doc.render()
    commands = cli_doc.command_parsers()
    names = {name for name, _, _ in commands}
    # every command of `cosim --help`, the plug-in ones (their own parsers) included
    assert set(cli.PLUGIN_COMMANDS) <= {n.split()[0] for n in names}
    assert {"run", "check", "inspect", "build", "init", "info", "design pdc"} <= names
    for name, _, parser in commands:
        assert f"## `cosim {name}`" in rendered
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            for flag in action.option_strings:
                assert f"`{flag}" in rendered, f"cosim {name} {flag} missing from the reference"
            for choice in action.choices or ():
                assert f"`{choice}`" in rendered, f"cosim {name}: choice {choice!r} missing"
    assert "| `--output-dir DIR` | `out/run` |  | where to write the results" in rendered


def test_an_option_added_to_a_parser_makes_the_cli_reference_stale(monkeypatch):
    build = cli.build_parser

    def with_new_option():
        parser = build()
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        sub.choices["run"].add_argument(
            "--brand-new", choices=("a", "b"), default="a", help="a new option"
        )
        return parser

    monkeypatch.setattr(cli, "build_parser", with_new_option)
    text = cli_doc.DOC.read_text(encoding="utf-8")
    regenerated = cli_doc.page(text)
    assert regenerated != text
    assert "| `--brand-new` | `a` | `a`, `b` | a new option |" in regenerated


def test_a_plugin_command_without_a_parser_in_the_generator_is_refused(monkeypatch):
    monkeypatch.delitem(cli_doc.PLUGIN_PARSERS, "table1")
    with pytest.raises(KeyError, match="'table1' has no parser in cosim.app.cli_doc"):
        cli_doc.command_parsers()


def test_the_cli_reference_names_no_path_of_the_machine():
    text = cli_doc.DOC.read_text(encoding="utf-8")
    assert str(REPO) not in text
    assert not re.search(r"(?<![\w.])/(home|tmp|root|work|usr)/", text)


def test_the_check_mode_says_the_page_is_stale_and_the_command(tmp_path, capsys):
    doc = tmp_path / "cli.md"
    doc.write_text(f"# x\n\n{cli_doc.BEGIN}\nold\n{cli_doc.END}\n", encoding="utf-8")
    assert cli_doc.main(["--doc", str(doc), "--check"]) == 1
    assert f"run `{cli_doc.COMMAND}`" in capsys.readouterr().err
    assert "old" in doc.read_text()  # --check writes nothing
    assert cli_doc.main(["--doc", str(doc)]) == 0
    assert cli_doc.main(["--doc", str(doc), "--check"]) == 0
    assert doc.read_text().startswith("# x\n\n")


@pytest.mark.parametrize("name", sorted(formats_doc.PAGES))
def test_the_format_references_are_regenerations_of_the_readers_key_tables(name):
    doc = formats_doc.PAGES[name]
    text = doc.read_text(encoding="utf-8")
    assert formats_doc.page(name, text) == text, (
        f"{doc.relative_to(REPO)} differs from the readers' key tables: run "
        f"`{formats_doc.COMMAND}` and commit the page"
    )


def test_a_key_the_scenario_reader_accepts_is_in_the_reference(monkeypatch):
    from cosim.scenario import schema

    text = formats_doc.render("scenario-keys")
    for key in schema.SIM_KEYS + schema.FMU_KEYS + schema.TOP_KEYS:
        assert f"`{key}`" in text
    monkeypatch.setattr(schema, "SIM_KEYS", (*schema.SIM_KEYS, "new_field"))
    assert "`new_field`" in formats_doc.render("scenario-keys")


def test_a_key_the_study_reader_accepts_is_in_the_reference(monkeypatch):
    from cosim.sweep import study

    text = formats_doc.render("study-keys")
    for key in study._STUDY_KEYS + study.SIM_FIELDS + tuple(study.SIGNAL_METRICS):
        assert f"`{key}`" in text
    monkeypatch.setattr(study, "_PLOTS_KEYS", (*study._PLOTS_KEYS, "new_plot_key"))
    assert "`new_plot_key`" in formats_doc.render("study-keys")


_TOCTREE = re.compile(r"^```\{toctree\}\n(?P<body>.*?)^```", re.S | re.M)


def toctree_entries(index: str) -> tuple[list[str], list[str]]:
    """The pages the toctrees of ``index`` list (relative to docs/, without ``.md``), and
    their captions."""
    entries: list[str] = []
    captions: list[str] = []
    for m in _TOCTREE.finditer(index):
        for line in m.group("body").splitlines():
            line = line.strip()
            if line.startswith(":caption:"):
                captions.append(line.removeprefix(":caption:").strip())
            elif line and not line.startswith(":"):
                entries.append(line.removesuffix(".md"))
    return entries, captions


def test_the_index_lists_every_page_of_the_docs_exactly_once():
    entries, captions = toctree_entries((DOCS / "index.md").read_text(encoding="utf-8"))
    assert captions == [
        "Tutorial",
        "How-to guides",
        "Reference",
        "Explanation",
        "For contributors",
    ]
    pages = sorted(
        p.relative_to(DOCS).with_suffix("").as_posix()
        for p in DOCS.rglob("*.md")
        if p != DOCS / "index.md"
    )
    twice = sorted({e for e in entries if entries.count(e) > 1})
    assert not twice, f"docs/index.md lists these pages more than once: {twice}"
    missing = sorted(set(pages) - set(entries))
    assert not missing, f"pages of docs/ in no toctree of docs/index.md (add them): {missing}"
    unknown = sorted(set(entries) - set(pages))
    assert not unknown, f"docs/index.md lists pages that do not exist: {unknown}"


def test_the_toctree_reader_sees_a_page_left_out():
    index = "```{toctree}\n:caption: A\n:maxdepth: 1\n\nmodel\nhowto/x.md\n```\n"
    assert toctree_entries(index) == (["model", "howto/x"], ["A"])


def test_ci_builds_the_site_after_the_lint_and_before_the_tests_with_the_docs_extra():
    ci = (REPO / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    steps = [line.split("#")[0].strip() for line in ci]
    lint, docs = steps.index("bash scripts/lint.sh"), steps.index("bash scripts/docs.sh")
    assert lint < docs < steps.index("bash scripts/test.sh -q")
    script = (REPO / "scripts" / "docs.sh").read_text(encoding="utf-8")
    assert "sphinx-build -W --keep-going" in script and "docs build/docs" in script
    extras = tomllib.loads((REPO / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]
    names = {re.split(r"[<>=;\[ ]", r, maxsplit=1)[0] for r in extras["docs"]}
    assert {"sphinx", "myst-parser", "numpydoc", "furo"} <= names
    setup = (REPO / "scripts" / "setup.sh").read_text(encoding="utf-8")
    assert 'pip install --quiet -e ".[test,docs]"' in setup
