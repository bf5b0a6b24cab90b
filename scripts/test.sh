#!/usr/bin/env bash
# The README's test command: installs what is missing, builds, runs every test (C++ with
# ctest, Python with pytest). GPU tests skip without a GPU (run scripts/gpu_check.sh there).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh
scripts/build.sh
BUILD=${BUILD:-build}
(cd "$BUILD" && ctest --output-on-failure -j "$(nproc)")
if [ -d python/tests ] && ls "$BUILD"/python/galopp/_galopp*.so >/dev/null 2>&1; then
  PYTHONPATH="$BUILD/python:python" python3 -m pytest -q python/tests
fi
echo "test.sh: all tests passed"
