"""Every rule docs/master.md and docs/fmus.md state has a test that names it.

A rule is a behaviour a user may rely on, written in the docs with an id after it,
``[rule: ID]``; a test names it with ``@pytest.mark.rule("ID")`` (tests/plugins/rules.py) or
``[rule: ID]`` in its docstring. A rule that no test names is a promise nothing checks (the
mutations that survived the whole suite were of that kind); an id that tests name and the docs
do not hold is a test whose rule was renamed or dropped.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.plugins.rules import RULE_DOCS, doc_rules, naming_tests

HOW = (
    "name each rule in a test that states it: @pytest.mark.rule({ids}) on the test (or "
    "[rule: ID] in its docstring); a test that fails when the rule is broken (see it fail "
    "first, e.g. with a monkeypatch that breaks the rule)"
)


def untested(root: Path | None = None) -> dict[str, list[str]]:
    """``{rule id: its places in the docs}`` of the rules no test names."""
    kw = {} if root is None else {"root": root}
    rules = doc_rules(**kw)
    named = naming_tests(**kw)
    return {i: where for i, where in sorted(rules.items()) if not named.get(i)}


def unknown(root: Path | None = None) -> dict[str, set[str]]:
    """``{id: the tests naming it}`` of the ids tests name that the docs do not hold."""
    kw = {} if root is None else {"root": root}
    rules = doc_rules(**kw)
    return {i: t for i, t in sorted(naming_tests(**kw).items()) if i not in rules}


def test_the_docs_state_their_rules_with_ids():
    rules = doc_rules()
    for doc in RULE_DOCS:
        assert any(w.startswith(doc + ":") for where in rules.values() for w in where), (
            f"{doc} has no [rule: ID]"
        )
    assert len(rules) >= 40


def test_every_documented_rule_has_a_test():
    missing = untested()
    assert not missing, (
        f"{len(missing)} documented rule(s) without a test:\n  "
        + "\n  ".join(f"{i} ({', '.join(w)})" for i, w in missing.items())
        + "\n"
        + HOW.format(ids=", ".join(repr(i) for i in missing))
    )


def test_every_rule_a_test_names_is_in_the_docs():
    stale = unknown()
    assert not stale, "tests name rules the docs do not hold (renamed or removed?):\n  " + (
        "\n  ".join(f"{i}: {', '.join(sorted(t))}" for i, t in stale.items())
    )


def test_each_id_is_written_once():
    twice = {i: w for i, w in doc_rules().items() if len(w) > 1}
    assert not twice, f"a rule id must name one rule: {twice}"


def _tree(tmp_path: Path, master: str, tests: str) -> Path:
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "master.md").write_text(master)
    (tmp_path / "docs" / "fmus.md").write_text("no rule here\n")
    (tmp_path / "docs" / "sweep.md").write_text("none here either\n")
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "test_x.py").write_text(tests)
    return tmp_path


@pytest.mark.parametrize(
    "tests, left",
    [
        ("", ["a-b", "c"]),
        ("@pytest.mark.rule('a-b')\ndef test_one(): pass\n", ["c"]),
        # a marker with two ids, and a docstring naming the other
        ("@pytest.mark.rule('a-b', 'c')\ndef test_one(): pass\n", []),
        ('def test_one():\n    """States [rule: c]."""\n', ["a-b"]),
        # a class's marker reaches its tests; the module's pytestmark reaches every test
        ("@pytest.mark.rule('c')\nclass TestK:\n    def test_k(self): pass\n", ["a-b"]),
        ("pytestmark = [pytest.mark.rule('a-b')]\ndef test_one(): pass\n", ["c"]),
        # the id in a comment, a helper that is not a test: not a test naming it
        ("# rule('a-b')\n@pytest.mark.rule('a-b')\ndef helper(): pass\n", ["a-b", "c"]),
    ],
)
def test_the_check_finds_the_rules_without_a_test(tmp_path, tests, left):
    root = _tree(tmp_path, "One. [rule: a-b]\n\n| x | y [rule: c] |\n", tests)
    assert list(untested(root)) == left


def test_the_check_finds_a_stale_id(tmp_path):
    root = _tree(tmp_path, "One. [rule: a-b]\n", "@pytest.mark.rule('a-c')\ndef test_x(): pass\n")
    assert list(unknown(root)) == ["a-c"]
    assert list(untested(root)) == ["a-b"]
