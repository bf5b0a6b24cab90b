#!/usr/bin/env bash
# Builds the libFuzzer targets with clang (address + undefined sanitizers) and runs each
# for RUNS executions (default 1,000,000) from the seed corpus. A crash leaves its input in
# tests/fuzz/crashes/; turn it into a regression test (tests/test_config_maps.cpp).
#   tests/fuzz/run.sh [RUNS]
set -euo pipefail
cd "$(dirname "$0")/../.."
RUNS=${1:-1000000}
OUT=${FUZZ_BUILD:-build-fuzz}
mkdir -p "$OUT" tests/fuzz/crashes
flags=(-std=c++17 -O1 -g -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -I.)
core=(vecenv/config.cpp vecenv/config_keys.cpp vecenv/maps.cpp)
for t in ascii_map pgm_map config; do
  clang++ "${flags[@]}" tests/fuzz/fuzz_$t.cpp "${core[@]}" -lyaml-cpp -o "$OUT/fuzz_$t"
done
status=0
for t in ascii_map:ascii pgm_map:pgm config:config; do
  bin=${t%%:*}; corpus=${t##*:}
  work="$OUT/corpus_$corpus"; mkdir -p "$work"; cp -n tests/fuzz/corpus/$corpus/* "$work"/ 2>/dev/null || true
  echo "== fuzz_$bin: $RUNS runs"
  if ! "$OUT/fuzz_$bin" -runs="$RUNS" -max_len=4096 -timeout=10 -artifact_prefix=tests/fuzz/crashes/ "$work" 2>&1 | tail -3; then
    status=1
  fi
done
exit $status
