#!/usr/bin/env bash
# Sets up the environment and runs the paper's scenario; results go to out/paper/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/cosim run --output-dir out/paper "$@"
