#!/usr/bin/env bash
# Creates (or refreshes) the project's virtual environment in .venv and installs the project
# with its test and docs extras. Idempotent: a second call only re-checks the installed packages.
# One line per phase on stderr, with the elapsed time; pip's full output goes to
# .venv/setup.log and is printed only if the installation fails.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
start=$SECONDS
say() { echo "setup: $* ($((SECONDS - start)) s)" >&2; }
if [ ! -x .venv/bin/python ]; then
  say "creating the environment .venv with $("$PY" --version 2>&1)"
  "$PY" -m venv .venv
fi
log=.venv/setup.log
say "installing the project, its test and docs packages (pip; full log in $log)"
if ! { .venv/bin/python -m pip install --quiet --upgrade pip &&
       .venv/bin/python -m pip install --quiet -e ".[test,docs]"; } >"$log" 2>&1; then
  cat "$log" >&2
  echo "scripts/setup.sh: installing the project into .venv failed (log above, and in $log)" >&2
  exit 1
fi
say "environment ready"
