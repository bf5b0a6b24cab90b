#!/usr/bin/env bash
# Runs on the GPU machine (see docs/GPU.md): builds against the machine's LibTorch, runs the
# GPU tests (CPU-vs-CUDA differential, graph capture, device errors), compute-sanitizer
# memcheck and racecheck on a short run, and the env-step benchmark; prints a short table
# last. Logs and results go to $OUT (the device tool's output folder) when set.
#   scripts/gpu_check.sh [quick|all]  quick: 500 steps per differential variant;
#                                     all: one call of at most ~9 minutes doing everything,
#                                     each stage under its own time limit (GPU time is scarce)
set -uo pipefail
cd "$(dirname "$0")/.."
# Everything is written under $WORK; $OUT (at most 8 files come back from the device tool)
# receives the summary, the results files and one archive of all logs at the end.
FINAL_OUT=${OUT:-/tmp/galopp_gpu_check}
OUT=/tmp/galopp_gpu_work
rm -rf "$OUT"; mkdir -p "$OUT" "$FINAL_OUT"
finish() {
  tar -czf "$FINAL_OUT/gpu_check_logs.tar.gz" -C "$OUT" --exclude='*.pt' . 2>/dev/null
  cp "$OUT/summary.txt" "$FINAL_OUT/" 2>/dev/null
  cp "$OUT"/env_step_cuda_*.json "$OUT"/soak.json "$OUT"/python_overhead_cuda_*.json "$FINAL_OUT/" 2>/dev/null
  cp "$OUT/train/progress.csv" "$FINAL_OUT/train_progress.csv" 2>/dev/null
}
trap finish EXIT
export TORCH_CUDA_ARCH_LIST=9.0
# The device copy of the tree has no .git: pass the commit along (scripts/gpu_check.sh is
# started from a checkout whose HEAD is recorded in the tree's .galopp_commit when present).
[ -z "${GALOPP_COMMIT:-}" ] && [ -f .galopp_commit ] && export GALOPP_COMMIT=$(cat .galopp_commit)
BUILD=${BUILD:-build-gpu}
steps=10000
mode=${1:-full}
[ "$mode" = quick ] && steps=500
[ "$mode" = all ] && steps=${GALOPP_DIFF_STEPS:-1500}
limit() { if [ "$mode" = all ]; then echo "timeout $1"; fi; }
status() { printf '%-34s %s\n' "$1" "$2" >> "$OUT/summary.txt"; }
: > "$OUT/summary.txt"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$OUT/gpu.txt"

t0=$(date +%s)
if cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release -DGALOPP_CUDA=ON > "$OUT/cmake.log" 2>&1 &&
   cmake --build "$BUILD" -j 16 > "$OUT/build.log" 2>&1; then
  status build "ok ($(( $(date +%s) - t0 )) s)"
else
  status build FAILED; tail -40 "$OUT/cmake.log" "$OUT/build.log" | grep -v '^\[' | tail -40; cat "$OUT/summary.txt"; exit 1
fi

# CPU tests on this machine too (same suite as CI, without the OpenCV oracle).
[ "${SKIP_CPU_TESTS:-0}" = 1 ] || (cd "$BUILD" && ctest -E 'Differential|Cuda\.' -j 8 --output-on-failure > "$OUT/ctest_cpu.log" 2>&1)
status "ctest (CPU tests)" "$(grep -E 'tests passed|tests failed' "$OUT/ctest_cpu.log" | tail -1)"

t0=$(date +%s)
GALOPP_DIFF_STEPS=$steps $(limit 110) "$BUILD/tests/test_vecenv" --gtest_filter='Cuda.*:*Differential*' > "$OUT/gpu_tests.log" 2>&1
rc=$?
status "GPU tests ($steps steps/variant)" "$( [ $rc = 0 ] && echo ok || echo FAILED) $(grep -cE '^\[       OK' "$OUT/gpu_tests.log") ok, $(grep -cE '^\[  FAILED  \].*\(' "$OUT/gpu_tests.log") failed ($(( $(date +%s) - t0 )) s)"
grep -E 'FAILED|Failure|first difference' "$OUT/gpu_tests.log" | head -20

for tool in memcheck racecheck; do
  GALOPP_DIFF_STEPS=40 $(limit 45) compute-sanitizer --tool $tool --error-exitcode 9 \
    "$BUILD/tests/test_vecenv" --gtest_filter='Cuda.Invalid*:*Differential*paper_gs:*Differential*N5_K2*:*Differential*random_maps_rsec*' \
    > "$OUT/sanitizer_$tool.log" 2>&1
  status "compute-sanitizer $tool" "rc=$? $(grep -E 'ERROR SUMMARY|RACECHECK SUMMARY' "$OUT/sanitizer_$tool.log" | tail -1)"
done

$(limit 70) "$BUILD/galopp" bench --device cuda --envs 256,1024,4096,16384,65536 --seconds 1.5 --out "$OUT" > "$OUT/bench_cuda.txt" 2>&1
status "bench --device cuda" "rc=$?"
[ "${SKIP_CPU_TESTS:-0}" = 1 ] || $(limit 30) "$BUILD/galopp" bench --device cpu --envs 1024 --threads 1,16 --seconds 1 --out "$OUT" > "$OUT/bench_cpu.txt" 2>&1
if [ "$mode" = all ]; then
  mkdir -p "$OUT/train"
  [ "${SKIP_TRAIN:-0}" = 1 ] || timeout 70 "$BUILD/galopp" train --config configs/open_room.yaml --set device=cuda --set num_envs=4096 \
    --set total_env_steps=2457600 --set minibatches=8 --set profile=true --set run_dir="$OUT/train" --no-eval --quiet \
    > "$OUT/train.log" 2>&1
  status "train (open_room, E=4096)" "rc=$? $(tail -1 "$OUT/train/progress.csv" | cut -d, -f1-3)"
  timeout ${SOAK_S:-70} "$BUILD/galopp" soak --device cuda --envs 65536 --env-steps 1000000000 --check-every 1000 \
    --json "$OUT/soak.json" > "$OUT/soak.log" 2>&1
  status "soak (E=65536, 1e9 env-steps)" "rc=$? $(grep -E 'env_steps\"|violations|free_bytes_m' "$OUT/soak.json" 2>/dev/null | tr -d ' \n')"
  PYTHONPATH="$BUILD/python" timeout 35 python3 bench/python_overhead.py --device cuda --envs 4096 --seconds 2 \
    --cli "$BUILD/galopp" > "$OUT/python_overhead.txt" 2>&1
  status "python step overhead (E=4096)" "rc=$? $(grep -E 'step\(actions\)' "$OUT/python_overhead.txt" | tr -s ' ')"
  cp bench/results/python_overhead_cuda_*.json "$OUT/" 2>/dev/null
  echo; echo "== train progress (update, env_steps, sps, ..., env_s, inference_s, learn_s) =="; tail -3 "$OUT/train/progress.csv"
fi

echo; echo "== bench (CPU of the GPU machine) =="; tail -4 "$OUT/bench_cpu.txt"
echo; echo "== bench (CUDA) =="; grep -v '^wrote' "$OUT/bench_cuda.txt" | tail -9
echo; echo "== summary =="; cat "$OUT/summary.txt"
