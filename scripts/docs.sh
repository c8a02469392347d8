#!/usr/bin/env bash
# Builds the documentation site (Sphinx over docs/) into build/docs/, strictly: a warning (a
# broken link, a page left out of the site, a docstring that does not parse) fails the build.
# Open build/docs/index.html. Arguments are passed to sphinx-build (e.g. -E to rebuild all).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/sphinx-build ]; then
  echo "scripts/docs.sh: .venv/bin/sphinx-build not found: run bash scripts/setup.sh first" >&2
  exit 2
fi
start=$SECONDS
.venv/bin/sphinx-build -W --keep-going -q -b html "$@" docs build/docs
echo "docs: built build/docs/index.html ($((SECONDS - start)) s)" >&2
