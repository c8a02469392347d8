#!/usr/bin/env bash
# The package as a user installs it: builds the sdist and the wheel (python -m build: the wheel
# from the sdist), installs the wheel into a fresh virtual environment in a temporary directory
# outside the checkout, and there runs what a user runs first:
#   cosim --version, cosim info;
#   cosim run --output-dir out (the default scenario, its FMUs built on first use into the
#     user's cache): exit 0, engine.loop == "c", the paper's metrics;
#   cosim init proj, cosim build --output-dir proj/build/fmus, cosim sweep on the copied
#     smoke study (4 short runs).
# One line per phase on stderr with the elapsed time; a failing phase prints its log. Needs
# .venv (scripts/setup.sh: it has `build`). Keeps the directory with KEEP=1.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
start=$SECONDS
say() { echo "check-wheel: $* ($((SECONDS - start)) s)" >&2; }
work=$(mktemp -d "${TMPDIR:-/tmp}/cosim-wheel.XXXXXX")
if [ "${KEEP:-0}" = 1 ]; then say "keeping $work"; else trap 'rm -rf "$work"' EXIT; fi
phase() {  # phase NAME COMMAND...: run it with its output in $work/NAME.log
  local name=$1; shift
  if ! "$@" >"$work/$name.log" 2>&1; then
    cat "$work/$name.log" >&2
    echo "scripts/check-wheel.sh: $name failed (log above)" >&2
    exit 1
  fi
}

say "building the sdist and the wheel"
phase build .venv/bin/python -m build --outdir "$work/dist" .
wheel=$(ls "$work"/dist/*.whl)
say "installing $(basename "$wheel") into a fresh environment with $("$PY" --version 2>&1)"
phase venv "$PY" -m venv "$work/venv"
# --no-compile: the bytecode of the dependencies is written when first imported, not at once
phase install "$work/venv/bin/python" -m pip install --quiet --no-compile "$wheel"

# A user's folder, far from the checkout: nothing of the repository is on the path. The
# user cache is fresh (the default scenario's working copy and FMUs are made there), except
# the compiled model modules, kept by content digest: shared with the checkout's builds so
# that the check stays within minutes (the suite compiles the same modules).
mkdir "$work/user"
cd "$work/user"
export XDG_CACHE_HOME="$work/cache"
export BIGLIDE_COMPILE_CACHE="${BIGLIDE_COMPILE_CACHE:-$HOME/.cache/biglide-cosim/compiled}"
unset PYTHONPATH COSIM_LOOP COSIM_FLOAT_TEXT BIGLIDE_PROJECT_CACHE
cosim=$work/venv/bin/cosim
phase version "$cosim" --version
phase where "$work/venv/bin/python" -c "
import cosim, fmus, biglide, sys
for m in (cosim, fmus, biglide):
    assert m.__file__.startswith(sys.prefix), f'{m.__name__} from {m.__file__}, not the venv'
"
phase info "$cosim" info
say "cosim run (the default scenario; its FMUs built on first use)"
phase run "$cosim" run --output-dir out --no-plots -q
phase metrics "$work/venv/bin/python" - <<'PYEOF'
import json
m = json.load(open("out/metrics.json"))
e = m["engine"]
assert m["status"] == "ok", m["status"]
assert e["loop"] == "c", e
assert e["formatter"] == "c" and e["fmus_compiled"] and e["native_binary"], e
# the paper's scenario as the checkout runs it (docs/reproduction.md)
for key, want in (("IAE", 3.7264670720557e-05), ("ISV", 9.787693483062043),
                  ("max_radial_error", 0.00028796003334279584)):
    assert abs(m[key] - want) <= 1e-9 * abs(want), (key, m[key], want)
print("ok", {k: m[k] for k in ("IAE", "ISV", "max_radial_error")}, e["loop"])
PYEOF
cat "$work/metrics.log" >&2
say "cosim init, cosim build --output-dir, cosim sweep on the copied smoke study"
phase init "$cosim" init proj
phase build-fmus "$cosim" build --output-dir proj/build/fmus
[ "$(ls proj/build/fmus/*.fmu | wc -l)" -eq 4 ] || { echo "check-wheel: cosim build wrote $(ls proj/build/fmus)" >&2; exit 1; }
phase sweep "$cosim" sweep proj/studies/smoke.toml --output-dir sweep
grep -q "4 runs: 4 ok" "$work/sweep.log" || { cat "$work/sweep.log" >&2; exit 1; }
say "the installed package works"
