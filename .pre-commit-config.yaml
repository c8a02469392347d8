# Checks run before each commit: `.venv/bin/pre-commit install` once (pre-commit itself is not a
# project dependency: `pip install pre-commit`). The hooks are local and call the tools of the
# project's environment (.venv, made by scripts/setup.sh), so their versions are the ones
# pyproject.toml pins and no hook repository is downloaded. .ci/run runs the same checks.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format --check
        entry: .venv/bin/ruff format --check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy
        # the whole configured set (pyproject.toml, [tool.mypy] files), not only the staged
        # files: a change in one module can break the types of another
        entry: .venv/bin/mypy
        language: system
        types: [python]
        pass_filenames: false
