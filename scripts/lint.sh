#!/usr/bin/env bash
# The project's written rules, checked: ruff (lint and format) over the repository and mypy over
# cosim/ and biglide/, all with their configuration in pyproject.toml. Exits non-zero on any
# finding. `.venv/bin/ruff format .` applies the format.
set -euo pipefail
cd "$(dirname "$0")/.."
.venv/bin/ruff check .
.venv/bin/ruff format --check .
.venv/bin/mypy
