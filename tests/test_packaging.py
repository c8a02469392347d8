"""The package's completeness and its one version, read from the sources (no build, no
subprocess): every data file of the packages is package data, the scenarios and studies are
shipped, the version is written in one place, an installed package finds its files through
the package and runs its default scenario from a working copy in the user's cache, and
``cosim init`` copies without overwriting.
"""

from __future__ import annotations

import argparse
import ast
import re
import tomllib
from pathlib import Path

import pytest

import cosim
from cosim import config
from cosim.app import info, robot
from cosim.app.exit_status import Fail

REPO = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())
#: where a version could be typed: the sources, the build files, the FMUs' scripts
SOURCE_SUFFIXES = {".py", ".toml", ".c", ".h", ".pxd", ".cfg", ".in", ".sh", ".json"}
#: what is not the project's source: the environment, build output, caches and mutmut's copies
SKIPPED_DIRS = {
    ".git",
    ".venv",
    "build",
    "__pycache__",
    ".mypy_cache",
    ".ruff_cache",
    "out",
    "mutants",
}


def _tree_files():
    for f in sorted(REPO.rglob("*")):
        rel = f.relative_to(REPO)
        if f.is_file() and not SKIPPED_DIRS & set(rel.parts):
            yield rel


# -- one version -------------------------------------------------------------------------------


def test_the_version_is_written_once():
    """``cosim.config.__version__`` is the only copy: pyproject reads it (dynamic), the FMU
    scripts leave it to the builder, and no other source holds the literal."""
    version = config.__version__
    assert re.fullmatch(r"\d+\.\d+\.\d+", version)
    assert cosim.__version__ == config.VERSION == version
    assert "version" not in PYPROJECT["project"]
    assert "version" in PYPROJECT["project"]["dynamic"]
    dynamic = PYPROJECT["tool"]["setuptools"]["dynamic"]["version"]
    assert dynamic == {"attr": "cosim.config.__version__"}
    literal = re.compile(rf"""["']{re.escape(version)}["']""")
    assignment = re.compile(r"""^\s*(__version__|version|VERSION)\s*=\s*["']\d+\.\d+""", re.M)
    strays = []
    for rel in _tree_files():
        if rel.suffix not in SOURCE_SUFFIXES or rel.parts[0] == "tests":
            continue
        text = (REPO / rel).read_text(errors="replace")
        if rel.as_posix() == "cosim/config.py":
            assert len(literal.findall(text)) == 1, "cosim/config.py: the version once"
            continue
        if literal.search(text) or assignment.search(text):
            strays.append(rel.as_posix())
    assert not strays, f"a copy of the version (write it in cosim/config.py only): {strays}"


def test_the_changelog_starts_at_this_version():
    text = (REPO / "CHANGELOG.md").read_text()
    assert "Keep a Changelog" in text
    assert "## [Unreleased]" in text
    assert f"## [{config.__version__}]" in text


def test_the_fmu_builds_write_the_version():
    """The FMU specs carry the version the builder writes into each modelDescription."""
    import fmus

    spec = fmus._spec(fmus.CATALOGUE[0])
    assert spec.version == config.__version__


def test_version_text_names_what_matters():
    text = info.version_text()
    assert text.splitlines()[0] == f"biglide-cosim {config.__version__}"
    for name in ("Python 3.", "fmpy ", "numpy ", "pythonfmu ", "FMI 2.0 and 3.0"):
        assert name in text, name


# -- a complete package ------------------------------------------------------------------------


def _package_data_patterns() -> list[str]:
    data = PYPROJECT["tool"]["setuptools"]["package-data"]
    return [f"{pkg}/{pattern}" for pkg, patterns in data.items() for pattern in patterns]


def test_every_data_file_of_the_packages_is_package_data():
    """Every file of biglide/, cosim/, fmus/ that is not Python (the C sources of the loop, the
    formatter and the native binary, the .pxd declarations, the gains) is in the wheel."""
    patterns = _package_data_patterns()
    missing = []
    for rel in _tree_files():
        if rel.parts[0] not in ("biglide", "cosim", "fmus") or rel.suffix == ".py":
            continue
        if not any(rel.match(p) and len(rel.parts) == len(Path(p).parts) for p in patterns):
            missing.append(rel.as_posix())
    assert not missing, f"not package data in pyproject.toml: {missing}"


def test_the_scenarios_and_studies_are_shipped():
    """setup.py copies every scenario and study (and the studies' Python helpers)."""
    text = (REPO / "setup.py").read_text()
    data = ast.literal_eval(re.search(r"^DATA = (\{.*\})$", text, re.M).group(1))
    assert set(data) == set(robot.DATA_KINDS)
    for kind, patterns in data.items():
        files = {f.name for f in (REPO / kind).iterdir() if f.is_file()}
        shipped = {f.name for p in patterns for f in (REPO / kind).glob(p)}
        assert files == shipped, f"{kind}: not shipped {sorted(files - shipped)}"
    manifest = (REPO / "MANIFEST.in").read_text().split()
    assert all(kind in manifest for kind in robot.DATA_KINDS)  # the sdist holds them too


# -- an installed package's files --------------------------------------------------------------


def test_a_checkout_reads_its_own_folders():
    assert robot.in_checkout()
    assert robot.project_files("scenarios") == REPO / "scenarios"
    assert robot.default_scenario() == REPO / "scenarios" / "paper.toml"
    assert robot.default_build_dir(3) == REPO / "build" / "fmus3"


@pytest.fixture
def installed(tmp_path, monkeypatch):
    """The package as installed: its data in the package (a copy here), the cache fresh."""
    data = tmp_path / "package-data"
    for kind in robot.DATA_KINDS:
        (data / kind).mkdir(parents=True)
        for f in (REPO / kind).glob("*.toml"):
            (data / kind / f.name).write_bytes(f.read_bytes())
    monkeypatch.setattr(robot, "_packaged", lambda kind: data / kind)
    monkeypatch.setenv(robot.CACHE_ENV, str(tmp_path / "cache"))
    return data


def test_an_installed_package_runs_its_scenario_from_a_working_copy(installed, tmp_path, capsys):
    """Not in the package's folder (never written): in the user's cache, a folder per
    content digest, made once and said; the build goes beside it."""
    assert not robot.in_checkout()
    assert robot.project_files("studies") == installed / "studies"
    first = robot.default_scenario()
    assert first.is_file() and first.name == "paper.toml"
    assert first.is_relative_to(tmp_path / "cache")
    assert "run from" in capsys.readouterr().err
    assert robot.default_scenario() == first  # reused, not said again
    assert capsys.readouterr().err == ""
    assert robot.default_build_dir() == first.parent.parent / "build" / "fmus"
    # a changed scenario is another working copy (never a stale one)
    paper = installed / "scenarios" / "paper.toml"
    paper.write_text(paper.read_text() + "\n# changed\n")
    second = robot.default_scenario()
    assert second != first and second.read_text().endswith("# changed\n")


def test_an_unwritable_cache_is_refused_with_the_way_out(installed, tmp_path, monkeypatch):
    from cosim.scenario import ScenarioError

    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv(robot.CACHE_ENV, str(blocker / "cache"))
    with pytest.raises(ScenarioError, match="cannot make the working copy.*cosim init DIR"):
        robot.default_scenario()


def test_a_package_without_its_data_says_so(tmp_path, monkeypatch):
    from cosim.scenario import ScenarioError

    monkeypatch.setattr(robot, "_packaged", lambda kind: tmp_path / "none" / kind)
    monkeypatch.setattr(robot, "REPO", tmp_path)
    with pytest.raises(ScenarioError, match="holds no scenarios"):
        robot.default_scenario()


def test_init_copies_and_never_overwrites(tmp_path, capsys):
    out = tmp_path / "proj"
    assert robot.cmd_init(argparse.Namespace(directory=str(out))) == 0
    copied = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert "scenarios/paper.toml" in copied and "studies/smoke.toml" in copied
    assert "studies/epsilon_cost.py" in copied
    assert (out / "scenarios" / "paper.toml").read_bytes() == (
        REPO / "scenarios" / "paper.toml"
    ).read_bytes()
    mine = out / "scenarios" / "paper.toml"
    mine.write_text("# my edits\n")
    (out / "studies" / "smoke.toml").unlink()
    with pytest.raises(Fail) as e:
        robot.cmd_init(argparse.Namespace(directory=str(out)))
    assert e.value.code == 2 and "nothing copied" in str(e.value) and "paper.toml" in str(e.value)
    assert mine.read_text() == "# my edits\n"  # kept
    assert not (out / "studies" / "smoke.toml").exists()  # nothing copied at all


def test_init_refuses_a_file_as_dir(tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    with pytest.raises(Fail, match="DIR: output directory .* is not writable: it is a file"):
        robot.cmd_init(argparse.Namespace(directory=str(f)))
