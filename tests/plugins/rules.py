"""The documented rules: ``@pytest.mark.rule("ID", ...)`` names the rules a test states.

docs/master.md and docs/fmus.md give each behaviour a user may rely on an id, written after it
as ``[rule: ID]``; a test that states the rule carries the marker with that id (or writes ``[rule: ID]``
in its docstring). ``tests/test_doc_rules.py`` finds every id in the two docs and fails
naming the rules that no test names, and the ids that tests name but the docs do not hold.

The ids are read from the sources as text (:func:`doc_rules`, :func:`naming_tests`), so
that the check runs in the fast tier without importing the FMU tests.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

__all__ = ["RULE_RE", "RULE_DOCS", "doc_rules", "naming_tests"]

ROOT = Path(__file__).resolve().parent.parent.parent
#: the documents whose rules must each have a test
RULE_DOCS = ("docs/master.md", "docs/fmus.md", "docs/sweep.md")
#: a rule's id as the docs write it: ``[rule: master-faults-keep-rows]``
RULE_RE = re.compile(r"\[rule: ([a-z0-9]+(?:-[a-z0-9]+)*)\]")
_ID_RE = re.compile(r"^[a-z0-9]+(?:-[a-z0-9]+)*$")


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        "rule(*ids): the documented rules ([rule: ID] in docs/master.md, docs/fmus.md) the test "
        "states (tests/test_doc_rules.py)",
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    # a misspelt id would leave its rule untested while looking tested: refuse it at collection
    errors = []
    for item in items:
        for mark in item.iter_markers("rule"):
            if not mark.args or not all(isinstance(a, str) and _ID_RE.match(a) for a in mark.args):
                errors.append(f"{item.nodeid}: rule{mark.args!r}: expected one or more ids a-z0-9-")
    if errors:
        raise pytest.UsageError("rule markers:\n  " + "\n  ".join(sorted(set(errors))))


def doc_rules(root: Path = ROOT) -> dict[str, list[str]]:
    """``{rule id: ["docs/x.md:LINE", ...]}`` for every ``[rule: ID]`` in :data:`RULE_DOCS`."""
    found: dict[str, list[str]] = {}
    for doc in RULE_DOCS:
        for n, line in enumerate((root / doc).read_text(encoding="utf-8").splitlines(), 1):
            for m in RULE_RE.finditer(line):
                found.setdefault(m.group(1), []).append(f"{doc}:{n}")
    return found


def _marker_ids(node: ast.expr) -> list[str]:
    """The ids of ``pytest.mark.rule("a", "b")`` (or ``mark.rule(...)``) in ``node``."""
    ids = []
    for call in ast.walk(node):
        if (
            isinstance(call, ast.Call)
            and isinstance(call.func, ast.Attribute)
            and call.func.attr == "rule"
            and isinstance(call.func.value, ast.Attribute)
            and call.func.value.attr == "mark"
        ):
            ids += [a.value for a in call.args if isinstance(a, ast.Constant)]
    return ids


def naming_tests(root: Path = ROOT) -> dict[str, set[str]]:
    """``{rule id: {"tests/file.py::test", ...}}``: the tests under tests/ that name each id,
    by a ``rule`` marker (on the test, its class, or the module's ``pytestmark``) or as
    ``[rule: ID]`` in the test's docstring."""
    named: dict[str, set[str]] = {}
    for path in sorted((root / "tests").rglob("test_*.py")):
        rel = path.relative_to(root).as_posix()
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=rel)
        module_ids = [
            i
            for node in tree.body
            if isinstance(node, ast.Assign)
            and any(isinstance(t, ast.Name) and t.id == "pytestmark" for t in node.targets)
            for i in _marker_ids(node.value)
        ]
        for where, node, outer in _tests(tree):
            ids = set(module_ids) | set(outer)
            for deco in node.decorator_list:
                ids.update(_marker_ids(deco))
            ids.update(RULE_RE.findall(ast.get_docstring(node) or ""))
            for i in ids:
                named.setdefault(i, set()).add(f"{rel}::{where}")
    return named


def _tests(tree: ast.Module):
    """``(name, function node, ids of the enclosing class's markers)`` of every test."""
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name.startswith(
            "test"
        ):
            yield node.name, node, []
        elif isinstance(node, ast.ClassDef) and node.name.startswith("Test"):
            outer = [i for d in node.decorator_list for i in _marker_ids(d)]
            for sub in node.body:
                if isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef)) and sub.name.startswith(
                    "test"
                ):
                    yield f"{node.name}::{sub.name}", sub, outer
