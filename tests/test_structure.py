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
                base = base[: len(base) - (node.level - 1)]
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


#: Longer functions allowed, with the reason: cosim/build/fmubuild.py belongs to the FMU build,
#: whose two long functions write one file each, step by step.
LONG_FUNCTIONS_ALLOWED = {
    "cosim/build/fmubuild.py:build_fmu",
    "cosim/build/fmubuild.py:postprocess_model_description",
}
#: A function's length is counted in statements (the lines where a statement starts), not in
#: physical lines: `ruff format` spreads one call over as many lines as it has arguments, and
#: that should not decide whether a function must be split.
MAX_FUNCTION_STATEMENTS = 65


def statement_count(node):
    """Number of lines on which a statement of the function's body starts."""
    return len({s.lineno for s in ast.walk(node) if isinstance(s, ast.stmt) and s is not node})


def test_no_function_has_more_than_65_statements():
    too_long = []
    for path in modules().values():
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = statement_count(node)
                name = f"{path.relative_to(REPO).as_posix()}:{node.name}"
                if n > MAX_FUNCTION_STATEMENTS and name not in LONG_FUNCTIONS_ALLOWED:
                    too_long.append(f"{name} ({n} statements)")
    assert not too_long, "split these: " + ", ".join(too_long)


def test_the_statement_count_ignores_line_breaks():
    one = ast.parse("def f():\n    x = g(1, 2)\n    return x\n").body[0]
    spread = ast.parse("def f():\n    x = g(\n        1,\n        2,\n    )\n    return x\n").body[
        0
    ]
    assert statement_count(one) == statement_count(spread) == 2


# --------------------------------------------------------------------------------------
# the library and the application


def _scanned() -> dict[str, Path]:
    """The modules of biglide/, cosim/ and fmus/ (the FMUs' scripts included)."""
    out = modules()
    out.update({module_name(p): p for p in sorted((REPO / "fmus").rglob("*.py"))})
    return out


def test_nothing_outside_the_application_imports_it():
    """The master library does not know its command line: only cosim/app/ imports cosim.app
    (and cosim/__main__.py, which is ``python -m cosim``)."""
    mods = _scanned()
    known = set(mods)
    bad = []
    for name, path in mods.items():
        if name == "cosim.app" or name.startswith("cosim.app.") or name == "cosim.__main__":
            continue
        app = sorted(
            m for m in imported(name, path, known) if m == "cosim.app" or m.startswith("cosim.app.")
        )
        if app:
            bad.append(f"{name} imports {', '.join(app)}")
    assert not bad, "; ".join(bad)


def test_the_application_check_finds_an_import_of_it():
    mods = modules()
    assert "cosim.app.robot" in imported("cosim.app.cli", mods["cosim.app.cli"], set(mods))


def test_cosim_has_at_most_three_top_level_modules():
    """The code is in packages by role; the top level keeps the public API, ``python -m
    cosim`` and the configuration."""
    top = sorted(p.name for p in (REPO / "cosim").glob("*.py"))
    assert len(top) <= 3, f"cosim/ has {len(top)} top-level modules: {top}"


#: reads of the environment allowed outside cosim/config.py, with the reason
ENVIRON_ALLOWED = {
    "cosim/sweep/isolation.py": "copies the whole environment for a run's child process",
}


def _environ_reads(path: Path) -> list[int]:
    """Lines of ``path`` that read ``os.environ`` or call ``os.getenv``."""
    lines = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if (
            isinstance(node, ast.Attribute)
            and node.attr in ("environ", "getenv")
            and isinstance(node.value, ast.Name)
            and node.value.id == "os"
        ):
            lines.append(node.lineno)
    return lines


def test_the_environment_is_read_in_config_only():
    """Every environment variable is read through cosim.config, which documents it."""
    bad = []
    for path in _scanned().values():
        rel = path.relative_to(REPO).as_posix()
        if rel == "cosim/config.py" or rel in ENVIRON_ALLOWED or rel.startswith("fmus/native"):
            continue
        bad += [f"{rel}:{n}" for n in _environ_reads(path)]
    assert not bad, "read these through cosim.config: " + ", ".join(bad)


def test_every_documented_knob_is_read():
    """No stale entry in cosim.config.KNOBS: each name appears in the code that reads it."""
    from cosim import config

    text = "\n".join(p.read_text() for n, p in _scanned().items() if n != "cosim.config")
    unread = [name for name in config.KNOBS if name not in text]
    assert not unread, f"documented in cosim.config but read nowhere: {unread}"


def test_an_undocumented_knob_is_refused():
    from cosim import config

    with pytest.raises(KeyError):
        config.value("COSIM_NOT_A_KNOB")


def test_the_public_api_resolves():
    import cosim

    for name in cosim.__all__:
        assert getattr(cosim, name) is not None, name
    assert cosim.run is __import__("cosim.algorithm.execution", fromlist=["run"]).run
    with pytest.raises(AttributeError):
        cosim.no_such_name  # noqa: B018


def test_every_package_directory_is_a_tracked_package():
    """Each directory of biglide/, cosim/ and fmus/support/ holding modules has an
    ``__init__.py`` that git tracks: without it the directory is an implicit namespace
    package, which imports from a checkout but is left out of a wheel (``packages.find``)."""
    import subprocess

    tracked = set(
        subprocess.run(
            ["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True
        ).stdout.split()
    )
    dirs = {
        p.parent
        for pkg in (*PACKAGES, "fmus/support")
        for p in (REPO / pkg).rglob("*.py")
        if (p.parent / p.name).relative_to(REPO).as_posix() in tracked
    }
    missing = sorted(
        d.relative_to(REPO).as_posix()
        for d in dirs
        if (d / "__init__.py").relative_to(REPO).as_posix() not in tracked
    )
    assert not missing, f"package directories without a tracked __init__.py: {missing}"


def test_mypy_exempts_no_module_and_every_ignore_says_why():
    """mypy (configured in pyproject.toml) checks every module of biglide/ and cosim/: no
    override silences one; a ``# type: ignore`` names its error code and says why (a comment
    after it on its line, or on the line above)."""
    import re
    import tomllib

    mypy = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["mypy"]
    silenced = [o["module"] for o in mypy.get("overrides", []) if o.get("ignore_errors")]
    assert not silenced, f"mypy ignores the errors of {silenced}"
    bad = []
    for pkg in PACKAGES:
        for path in sorted((REPO / pkg).rglob("*.py")):
            lines = path.read_text().splitlines()
            for k, line in enumerate(lines):
                if "# type: ignore" not in line:
                    continue
                m = re.search(r"# type: ignore\[[\w-]+(, ?[\w-]+)*\](.*)$", line)
                said = m is not None and (
                    m.group(2).strip().startswith("#") or lines[k - 1].strip().startswith("#")
                )
                if not said:
                    bad.append(f"{path.relative_to(REPO)}:{k + 1}: {line.strip()}")
    assert not bad, "a type: ignore without its code or its reason:\n" + "\n".join(bad)
