"""The package structure: the model knows nothing of the master, and no import cycles.

Read from the source (every ``import`` statement, also those inside functions), not by
importing: a cycle that is broken only by a deferred import is still a cycle in the design.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("biglide", "cosim")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for pkg in PACKAGES for p in sorted((REPO / pkg).rglob("*.py"))}


def imported(name: str, path: Path, known: set[str]) -> set[str]:
    """The modules of biglide/cosim/fmus that ``name`` imports (absolute names)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            subs = {f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in known}
            # ``from pkg import sub`` imports the submodule pkg.sub when there is one; ``from .
            # import sub`` of submodules only is an import of those (as ``from .sub import x``)
            if node.module or len(subs) < len(node.names):
                out.add(target)
            out.update(subs)
    return {m for m in out if m.split(".")[0] in PACKAGES + ("fmus",)}


def graph() -> dict[str, set[str]]:
    mods = modules()
    known = set(mods)
    g = {}
    for name, path in mods.items():
        deps = set()
        for m in imported(name, path, known):
            # an import of a.b.c depends on the deepest known module of that name
            while m and m not in known and m.split(".")[0] != "fmus":
                m = m.rpartition(".")[0]
            if m and m != name:
                deps.add(m)
        g[name] = deps
    return g


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g.get(v, ()):
            if w not in g:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def test_the_graph_is_read():
    g = graph()
    assert "biglide.plant" in g["biglide.control"] or "biglide.dynamics" in g["biglide.control"]
    assert "cosim.scenario" in g["cosim.app.cli"]


def test_no_import_cycles():
    assert cycles(graph()) == []


@pytest.mark.parametrize("name", sorted(m for m in modules() if m.split(".")[0] == "biglide"))
def test_the_model_imports_neither_the_master_nor_the_fmus(name):
    bad = {m for m in graph()[name] if m.split(".")[0] in ("cosim", "fmus")}
    assert not bad, f"{name} imports {sorted(bad)}: biglide/ is the model only"


def test_a_cycle_is_found():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


#: Longer functions allowed, with the reason. cosim/build/fmubuild.py belongs to the FMU build.
LONG_FUNCTIONS_ALLOWED = {"cosim/build/fmubuild.py:build_fmu"}
MAX_FUNCTION_LINES = 80


def test_no_function_is_longer_than_80_lines():
    too_long = []
    for path in modules().values():
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                name = f"{path.relative_to(REPO).as_posix()}:{node.name}"
                if n > MAX_FUNCTION_LINES and name not in LONG_FUNCTIONS_ALLOWED:
                    too_long.append(f"{name} ({n} lines)")
    assert not too_long, "split these: " + ", ".join(too_long)
