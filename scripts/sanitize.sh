#!/usr/bin/env bash
# The whole C++ test suite under AddressSanitizer + UndefinedBehaviorSanitizer (CPU build;
# LibTorch itself is not instrumented). Part of CI (.ci/run).
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD=${BUILD:-build-asan}
gen=(); command -v ninja >/dev/null && gen=(-G Ninja)
# -O1 -g1 (line tables: enough for the sanitizers' stack traces): the torch-heavy files compile
# in about half the time of -O2 -g (mappo.cpp 140 s against 266 s on the 2-core machine); the
# build was still 1,259 s of this script's 2,001 s there (2026-12-21).
[ -f "$BUILD/CMakeCache.txt" ] || cmake -S . -B "$BUILD" "${gen[@]}" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" -DCMAKE_C_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" \
    -DGALOPP_SANITIZE=address,undefined -DGALOPP_CUDA=OFF -DGALOPP_BUILD_PYTHON=OFF
cmake --build "$BUILD" -j "$(nproc)"
# detect_leaks=0: LibTorch keeps global allocations alive until exit.
export ASAN_OPTIONS=detect_leaks=0:abort_on_error=1:halt_on_error=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
# The flights against galopp-cfsim (label hw_e2e) run in the regular suite only: their
# watchdogs are wall-clock bounds, which the sanitizers' slowdown would trip. So does the
# label learning (tests/test_properties.cmake): Trainer.ShortRunBeatsRandomSearch, a learning
# check of 75 updates (156-636 s in the regular suite here, far longer instrumented: a CI run
# was cut at its 90 minutes with this test the only one left). The code it runs is the code the short Trainer.* tests run, and those run here.
(cd "$BUILD" && OMP_NUM_THREADS=${OMP_NUM_THREADS:-1} ctest --output-on-failure --stop-on-failure -j "$(nproc)" --timeout 1800 -LE 'hw_e2e|learning')
echo "sanitize.sh: C++ suite clean under address,undefined"
