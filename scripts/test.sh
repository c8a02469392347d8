#!/usr/bin/env bash
# Sets up the environment and runs the whole test suite. Extra arguments go to pytest (for
# example `-m fast`, the unit tier; docs/contributing.md). The 25 slowest tests are printed
# at the end, so that a test that grows slow is seen where the suite runs (CI).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/python -m pytest --durations=25 "$@"
