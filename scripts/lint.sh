#!/usr/bin/env bash
# The project's written rules, checked: ruff (lint) over the repository and mypy over cosim/ and
# biglide/, both with their configuration in pyproject.toml. Exits non-zero on any finding.
# `ruff format --check` joins them once the tree has been formatted.
set -euo pipefail
cd "$(dirname "$0")/.."
.venv/bin/ruff check .
.venv/bin/mypy
