#!/usr/bin/env bash
# Mutation testing of the model (biglide/) and the master's algorithms (cosim/algorithm/)
# against the fast tier (docs/mutation.md). Configuration: [tool.mutmut] in pyproject.toml.
#
#   bash scripts/mutation.sh                          # every configured module
#   bash scripts/mutation.sh biglide.kinematics ...   # these modules only (dotted names)
#
# mutmut writes its copies and its verdicts under mutants/ (kept between runs: a second run
# tries only the mutants whose function changed); afterwards scripts/mutation_report.py
# writes docs/mutation-results.json and the tables of docs/mutation.md from those verdicts.
# One worker, niced: the run shares the machine. MUTATION_WORKERS raises the worker count.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
  echo "scripts/mutation.sh: no .venv here: run 'bash scripts/setup.sh' first" >&2
  exit 2
fi
if ! .venv/bin/python -c "import mutmut" 2>/dev/null; then
  echo "mutation: installing mutmut into .venv" >&2
  .venv/bin/python -m pip install --quiet "mutmut>=3.3,<4"
fi
workers=${MUTATION_WORKERS:-1}
case $workers in
  '' | *[!0-9]* | 0)
    echo "scripts/mutation.sh: MUTATION_WORKERS='$workers' is not a positive whole number of worker processes" >&2
    exit 2
    ;;
esac
modules=("$@")
for m in "${modules[@]}"; do
  # a module is a dotted name of a mutated file, checked against the configured scope before
  # any work starts (mutmut itself would run nothing for an unknown pattern, and say so late)
  .venv/bin/python scripts/mutation_report.py --check-module "$m" || exit 2
done
run() { nice -n 15 .venv/bin/mutmut run --max-children "$workers" "$@"; }
patterns=()
for m in "${modules[@]}"; do patterns+=("$m.*"); done
status=0
# one mutmut run for all the modules named: its set-up (the clean run of their tests and the
# forced-failure check) is paid once
run "${patterns[@]}" || status=$?
# the report is written from whatever verdicts mutants/ holds, also after a failed or
# interrupted run: what was computed is kept, and the modules not (fully) run say so
.venv/bin/python scripts/mutation_report.py
exit "$status"
