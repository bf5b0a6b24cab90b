#!/usr/bin/env bash
# Configures and builds galopp into ${BUILD:-build} (Release; CUDA backend when nvcc exists).
# TARGETS="galopp _galopp": build only those (default: everything, tests included).
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD=${BUILD:-build}
gen=(); command -v ninja >/dev/null && gen=(-G Ninja)
[ -f "$BUILD/CMakeCache.txt" ] || cmake -S . -B "$BUILD" "${gen[@]}" -DCMAKE_BUILD_TYPE=${BUILD_TYPE:-Release} ${CMAKE_ARGS:-}
cmake --build "$BUILD" -j "$(nproc)" ${TARGETS:+--target $TARGETS}
