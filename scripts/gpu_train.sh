#!/usr/bin/env bash
# The paper's open_room training run on the GPU machine, then the evaluation against RS,
# RSEC and GS (100 episodes x 1000 steps, the same seeds), in one device-tool call.
#   TOTAL=<env-steps> TIME_LIMIT=<s> [RESUME_DIR=<dir with checkpoint.pt>] \
#     scripts/gpu_train.sh [--set key=value ...]
# Builds first (a no-op on a warm machine). Everything the run wrote (progress.csv,
# metrics.jsonl, eval.json, policy.pt, checkpoint.pt, config.yaml, the log) comes back as
# $OUT/train_run.tar.gz, so a later call on a fresh machine can resume from it.
set -uo pipefail
cd "$(dirname "$0")/.."
. scripts/gpu_env.sh  # TORCH_CUDA_ARCH_LIST, GALOPP_COMMIT from .galopp_commit
OUT=${OUT:-/tmp/galopp_gpu_train}
BUILD=${BUILD:-build-gpu}
RUN=/tmp/galopp_open_room
mkdir -p "$OUT" "$RUN"
t0=$(date +%s)
if ! { cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release -DGALOPP_CUDA=ON > "$OUT/build.log" 2>&1 &&
       cmake --build "$BUILD" -j 16 >> "$OUT/build.log" 2>&1; }; then
  tail -30 "$OUT/build.log"; exit 1
fi
echo "build: $(( $(date +%s) - t0 )) s"
resume=()
if [ -n "${RESUME_DIR:-}" ] && [ -f "$RESUME_DIR/checkpoint.pt" ]; then
  cp "$RESUME_DIR"/{checkpoint.pt,progress.csv,metrics.jsonl} "$RUN/" 2>/dev/null
  resume=(--resume)
fi
"$BUILD/galopp" train --config configs/open_room.yaml --set device=cuda --set num_envs=${E:-4096} \
  --set minibatches=${MINIBATCHES:-8} --set total_env_steps=${TOTAL:-30000000} --set run_dir="$RUN" \
  --time-limit ${TIME_LIMIT:-0} "${resume[@]}" "$@" > "$RUN/train.log" 2>&1
echo "train: rc=$? in $(( $(date +%s) - t0 )) s"
grep -vE '^\s*train \[|\r' "$RUN/train.log" | tail -14
tail -2 "$RUN/progress.csv"
tar -czf "$OUT/train_run.tar.gz" -C "$RUN" .
