#!/usr/bin/env bash
# The README's test command: installs what is missing, builds, runs every test (C++ with
# ctest, Python with pytest). GPU tests skip without a GPU (run scripts/gpu.sh test there).
# Each step prints its seconds.
set -euo pipefail
cd "$(dirname "$0")/.."
step() { local t0=$SECONDS; "$@"; echo "test.sh: $1 took $(( SECONDS - t0 )) s"; }
step scripts/install_deps.sh
step scripts/build.sh
BUILD=${BUILD:-build}
# One OpenMP thread per test process (unless set): with one process per core, more threads
# spin against each other (a clean-clone run here took 795 s without it, with
# Invariant.GroundTruthIsTheMaxOfAgentMapsOverLongRuns at 154 s instead of 26 s). Tests that
# need threads set them themselves.
run_ctest() { (cd "$BUILD" && OMP_NUM_THREADS=${OMP_NUM_THREADS:-1} ctest --output-on-failure -j "$(nproc)"); }
step run_ctest
run_pytest() { PYTHONPATH="$BUILD/python:python" python3 -m pytest -q python/tests; }
if [ -d python/tests ] && ls "$BUILD"/python/galopp/_galopp*.so >/dev/null 2>&1; then
  step run_pytest
fi
echo "test.sh: all tests passed"
