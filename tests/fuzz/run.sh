#!/usr/bin/env bash
# Builds the libFuzzer targets with clang (address + undefined sanitizers) and runs each
# for RUNS executions (default 1,000,000) from the seed corpus. The PNG target links OpenCV
# (pkg-config opencv4; skipped, saying so, without it): only galopp's code is instrumented,
# OpenCV's decoder runs as the distribution built it. A crash leaves its input in
# tests/fuzz/crashes/; turn it into a regression test (tests/test_config_maps.cpp).
#   tests/fuzz/run.sh [RUNS]          (FUZZ_ONLY=png_map: that target alone)
set -euo pipefail
cd "$(dirname "$0")/../.."
RUNS=${1:-1000000}
OUT=${FUZZ_BUILD:-build-fuzz}
mkdir -p "$OUT" tests/fuzz/crashes
flags=(-std=c++17 -O1 -g -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -I.)
core=(vecenv/config.cpp common/config_keys.cpp vecenv/maps.cpp)
targets=(ascii_map:ascii pgm_map:pgm config:config)
for t in "${targets[@]}"; do
  bin=${t%%:*}
  clang++ "${flags[@]}" tests/fuzz/fuzz_$bin.cpp "${core[@]}" -lyaml-cpp -o "$OUT/fuzz_$bin"
done
if pkg-config --exists opencv4; then
  # shellcheck disable=SC2046
  clang++ "${flags[@]}" -DGALOPP_HAVE_OPENCV $(pkg-config --cflags opencv4) tests/fuzz/fuzz_png_map.cpp "${core[@]}" \
    -lyaml-cpp -lopencv_imgcodecs -lopencv_core -o "$OUT/fuzz_png_map"
  targets+=(png_map:png)
else
  echo "== fuzz_png_map: skipped (no opencv4 for pkg-config: PNG maps need OpenCV)"
fi
status=0
for t in "${targets[@]}"; do
  bin=${t%%:*}; corpus=${t##*:}
  [[ -n ${FUZZ_ONLY:-} && $bin != "$FUZZ_ONLY" ]] && continue
  work="$OUT/corpus_$corpus"; mkdir -p "$work"; cp -n tests/fuzz/corpus/$corpus/* "$work"/ 2>/dev/null || true
  echo "== fuzz_$bin: $RUNS runs"
  if ! "$OUT/fuzz_$bin" -runs="$RUNS" -max_len=4096 -timeout=10 -artifact_prefix=tests/fuzz/crashes/ "$work" 2>&1 | tail -3; then
    status=1
  fi
done
exit $status
