#!/usr/bin/env bash
# Sets up the environment and runs the paper's scenario (scenarios/paper.toml: TS-PDC, no
# payload, epsilon_t = 1e-4 s); results go to out/paper/. The FMUs are built into build/fmus/
# on the first run. Extra arguments go to `cosim run`, e.g.
#   scripts/run-paper.sh --controller ctc --payload 0.816
# Table 1 of the paper (six runs): .venv/bin/cosim table1   (-> out/table1/)
set -euo pipefail
cd "$(dirname "$0")/.."
start=$SECONDS
bash scripts/setup.sh
echo "run-paper: building the FMUs (if missing or out of date) and running the paper's scenario ($((SECONDS - start)) s)" >&2
status=0
.venv/bin/cosim run --output-dir out/paper "$@" || status=$?
echo "run-paper: done ($((SECONDS - start)) s)" >&2
if [ -f out/paper/metrics.json ]; then
  echo "metrics:  out/paper/metrics.json"
  .venv/bin/python - <<'PY'
import json
m = json.load(open("out/paper/metrics.json"))
def f(k, scale=1.0, unit=""):
    v = m.get(k)
    return "-" if v is None else f"{v * scale:.4g}{unit}"
print(f"          status {m.get('status')}, t = {m.get('stop_time')} s, IAE {f('IAE', 1e6, ' um*s')}, "
      f"ISV {f('ISV', 1, ' N^2*s')}, max radial error {f('max_radial_error', 1e3, ' mm')}")
PY
  echo "results:  out/paper/results.csv (time + plant.*, controller.*, trajectory.*)"
  for f in out/paper/*.png; do [ -e "$f" ] && echo "figure:   $f"; done
  echo "FMU log:  out/paper/fmu_messages.log"
fi
exit $status
