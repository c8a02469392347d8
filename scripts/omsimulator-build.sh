#!/usr/bin/env bash
# Build OpenModelica's OMSimulator (FMI/SSP co-simulation, solves algebraic loops with KINSOL or a
# fixed point) from its git repositories or local mirrors of them, for the cross-checks of the
# exported SSPs (tests/test_ssp_omsimulator_ecos.py; docs/using-the-fmus.md, "OMSimulator").
#
# usage: omsimulator-build.sh            prints the path of the OMSimulator executable when done
# env:
#   MIRROR=DIR   folder holding the bare git mirrors OpenModelica+OMSimulator/repo and
#                OpenModelica+OMSimulator-3rdParty/repo; unset: the repositories are cloned from
#                github.com/OpenModelica (OMSimulator, OMSimulator-3rdParty)
#   CACHE=DIR    build cache (default ${XDG_CACHE_HOME:-~/.cache}/omsimulator); delete it to rebuild
# Builds revision acb56d9d (v3.0.0.post114), the newest that pins the 3rdParty commit 1168b8e2
# (later revisions need libzip and SUNDIALS 7 submodules): the version the cross-checks measured.
# About 2.5 min on 2 idle cores; then: COSIM_OMSIMULATOR=<the printed path>.
# What a run needs to know (measured with this build):
#   * the CLI refuses an SSP whose root <ssd:System> lacks OMSimulator's own annotation
#     <ssc:Annotation type="org.openmodelica"><oms:Annotations><oms:SimulationInformation>
#     <oms:FixedStepMaster description="oms-ma" stepSize="..." relativeTolerance="..."/> ...
#     ("[NewSystem] internal error", then an abort); its Python API (OMSimulatorPython3, needs lxml)
#     runs it but needs setFixedStepSize;
#   * the CLI's stop time is --stopTime (default 1 s, not the SSD's DefaultExperiment); --stepSize is
#     ignored for .ssp files; --algLoopSolver=kinsol|fixedpoint, --tolerance (default 1e-4);
#   * its CSV has two rows per communication point (before and after the input update): use the last.
set -euo pipefail
if [ -n "${MIRROR:-}" ]; then
  OMS_GIT=$MIRROR/OpenModelica+OMSimulator/repo
  TP_GIT=$MIRROR/OpenModelica+OMSimulator-3rdParty/repo
  for g in "$OMS_GIT" "$TP_GIT"; do [ -d "$g" ] || { echo "omsimulator-build.sh: missing mirror $g" >&2; exit 2; }; done
else
  OMS_GIT=https://github.com/OpenModelica/OMSimulator.git
  TP_GIT=https://github.com/OpenModelica/OMSimulator-3rdParty.git
fi
CACHE=${CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/omsimulator}
OMS_REV=acb56d9d
TP_REV=1168b8e255c1d57563a5f90ae31df2ba62f3c676
EXE=$CACHE/install/bin/OMSimulator
if [ -x "$EXE" ]; then echo "$EXE"; exit 0; fi
rm -rf "$CACHE/src" "$CACHE/build"; mkdir -p "$CACHE"
git clone -q --no-checkout "$OMS_GIT" "$CACHE/src"
cd "$CACHE/src"
# three test-resource blobs are absent from some mirrors, and no test needs them: leave them out
git sparse-checkout set --no-cone '/*' \
  '!/testsuite/references/PI_Controller.mat' '!/testsuite/tests/references/PI_Controller.mat' \
  '!/testsuite/resources/AircraftVehicleDemonstrator.eCS_Generic_Export/binaries/' \
  '!/testsuite/tests/resources/AircraftVehicleDemonstrator.eCS_Generic_Export/binaries/'
git checkout -q -f "$OMS_REV" 2>/dev/null || git checkout -q -f "$OMS_REV"
rm -rf 3rdParty; git clone -q "$TP_GIT" 3rdParty; git -C 3rdParty checkout -q "$TP_REV"
cmake -S . -B "$CACHE/build" -DCMAKE_INSTALL_PREFIX="$CACHE/install" -DCMAKE_BUILD_TYPE=Release >"$CACHE/configure.log" 2>&1 \
  || { tail -20 "$CACHE/configure.log" >&2; exit 1; }
cmake --build "$CACHE/build" --target install -j "$(nproc)" >"$CACHE/build.log" 2>&1 || { tail -30 "$CACHE/build.log" >&2; exit 1; }
# the CLI looks for the SSP schemas beside itself
ln -sfn ../lib/x86_64-linux-gnu/OMSimulator/schema "$CACHE/install/bin/schema" 2>/dev/null || true
"$EXE" --version >&2
echo "$EXE"
