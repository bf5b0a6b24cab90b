#!/usr/bin/env bash
# The whole C++ test suite under AddressSanitizer + UndefinedBehaviorSanitizer (CPU build;
# LibTorch itself is not instrumented). Part of CI (.ci/run).
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD=${BUILD:-build-asan}
gen=(); command -v ninja >/dev/null && gen=(-G Ninja)
[ -f "$BUILD/CMakeCache.txt" ] || cmake -S . -B "$BUILD" "${gen[@]}" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DGALOPP_SANITIZE=address,undefined -DGALOPP_CUDA=OFF -DGALOPP_BUILD_PYTHON=OFF
cmake --build "$BUILD" -j "$(nproc)"
# detect_leaks=0: LibTorch keeps global allocations alive until exit.
export ASAN_OPTIONS=detect_leaks=0:abort_on_error=1:halt_on_error=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
# The flights against galopp-cfsim (label hw_e2e) run in the regular suite only: their
# watchdogs are wall-clock bounds, which the sanitizers' slowdown would trip.
(cd "$BUILD" && ctest --output-on-failure -j "$(nproc)" --timeout 1800 -LE hw_e2e)
echo "sanitize.sh: C++ suite clean under address,undefined"
