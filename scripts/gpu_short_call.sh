#!/usr/bin/env bash
# A device call for a short lease (docs/STATUS.md, "The next GPU call", under ~400 s left): with the
# binaries carried in build-carry/out (scripts/gpu_carry.sh; the call names
# carry=["build-carry/out"]),
#   1. the trainer's CUDA tests of the graphed marks and steps (TrainerCuda.*, GraphedSteps.*),
#   2. item 2's question on this card: open_room's learning phase with the default
#      (cuda_graph: rollout) against cuda_graph: all with adam: fused, STOP env-steps each
#      (default 4,096,000: 40 updates at 4096 envs x 25 steps), no marks, no evaluation; the
#      runs' progress.csv (learn_s per update) under $OUT.
# Each stage has its own time limit, so a slow start still returns the tests' log.
# CONFIG, STOP and DEVICE (default cuda) are for the CPU check of this script.
set -uo pipefail
cd "$(dirname "$0")/.."
. scripts/gpu_env.sh  # TORCH_CUDA_ARCH_LIST, GALOPP_COMMIT from .galopp_commit
O=${OUT:?OUT must name the folder that comes back}
CONFIG=${CONFIG:-configs/open_room.yaml}
STOP=${STOP:-4096000}
DEVICE=${DEVICE:-cuda}
B=build-carry/out
RUNS=$(mktemp -d "${TMPDIR:-/tmp}/short_call.XXXXXX")  # the runs' dirs (policies stay there)
bash scripts/gpu_carry.sh check || exit 1
eval "$(bash scripts/gpu_carry.sh env)" || exit 1
command -v nvidia-smi > /dev/null 2>&1 && nvidia-smi --query-gpu=name,memory.total --format=csv > "$O/gpu.txt"
echo "== tests" | tee "$O/summary.txt"
timeout "${TEST_LIMIT:-90}" "$B/tests/test_train" --gtest_filter='TrainerCuda.*:GraphedSteps.*' \
  > "$O/test_train_cuda.log" 2>&1
echo "test_train rc=$? $(grep -E '^\[  (PASSED|SKIPPED) +\] [0-9]+ test|^\[  FAILED  \] [A-Z]' "$O/test_train_cuda.log" | sort -u | tr '\n' ' ')" \
  | tee -a "$O/summary.txt"
for v in "def|" "cga|--set cuda_graph=all --set adam=fused"; do
  name=${v%%|*} sets=${v#*|}
  t=$SECONDS
  # shellcheck disable=SC2086
  timeout "${TRAIN_LIMIT:-60}" "$B/galopp" train --config "$CONFIG" --quiet --no-eval --stop-after "$STOP" \
    --set device="$DEVICE" --set eval_every=0 --set keep_best=false --set run_dir="$RUNS/$name" $sets \
    > "$O/train_$name.log" 2>&1
  rc=$? s=$(( SECONDS - t ))
  cp "$RUNS/$name/progress.csv" "$O/progress_$name.csv" 2>/dev/null
  # Mean learn_s over updates 4 on (the first runs eagerly as warm-up, and graphs are captured then).
  m=$(awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i == "learn_s") c = i; next }
               $1 >= 4 { s += $c; n++ } END { if (n) printf "%.4f s over %d updates", s / n, n }' \
      "$O/progress_$name.csv" 2>/dev/null)
  echo "$name rc=$rc ${s} s learn_s mean ${m:-none}" | tee -a "$O/summary.txt"
done
