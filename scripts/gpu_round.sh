#!/usr/bin/env bash
# One device-tool call that does the GPU checks and a learning sweep at the same time
# (docs/GPU.md): scripts/gpu_dist_check.sh's NCCL stage alone (it times updates), then the
# sweep's trainings beside its test and pytest stages. Everything comes back under $OUT.
#   GALOPP_COMMIT=<hash> scripts/gpu_round.sh NAME CONFIG SEEDS VARIANT...
#   e.g. scripts/gpu_round.sh tr9 configs/two_room.yaml 1,2,3 "kb=keep_best=true" "pa=popart=true ..."
# Knobs: SWEEP_LIMIT (seconds for the sweep, default 330), PARALLEL (trainings at a time,
# default 3), MARKS (eval_every, default 5000000), SKIP_CHECKS=1 (the sweep alone).
set -uo pipefail
cd "$(dirname "$0")/.."
. scripts/gpu_env.sh  # TORCH_CUDA_ARCH_LIST, GALOPP_COMMIT from .galopp_commit
name=$1 config=$2 seeds=$3; shift 3
variants=()
for v in "$@"; do variants+=(--variant "$v"); done
O=${OUT:-/tmp/galopp_round}
mkdir -p "$O/d1" "$O/d2"
export TARGETS=${TARGETS:-"galopp _galopp test_train test_vecenv"} NCCL_STEPS=${NCCL_STEPS:-1024000} DIFF_STEPS=${DIFF_STEPS:-200}
if [ "${SKIP_CHECKS:-0}" = 1 ]; then
  OUT=$O/d1 STAGES=none bash scripts/gpu_dist_check.sh > "$O/d1.txt" 2>&1  # the build alone
else
  OUT=$O/d1 STAGES=nccl bash scripts/gpu_dist_check.sh > "$O/d1.txt" 2>&1
fi
# After the timed NCCL stage, the trainers and the checks share the GPU through MPS when it
# starts (gpu_sweep.sh mps), else by time-slicing.
BUILD=build-dist bash scripts/gpu_sweep.sh mps
if [ "$(cat /tmp/mps_state 2>/dev/null)" = on ]; then
  export CUDA_MPS_PIPE_DIRECTORY=/tmp/mps_pipe CUDA_MPS_LOG_DIRECTORY=/tmp/mps_log
fi
SWEEP_LIMIT=${SWEEP_LIMIT:-330} BUILD=build-dist OUT=$O bash scripts/gpu_sweep.sh run "$name" --config "$config" \
  --seeds "$seeds" --parallel "${PARALLEL:-3}" --set eval_every="${MARKS:-5000000}" --set eval_mark_episodes=50 \
  "${variants[@]}" > "$O/$name.txt" 2>&1 &
if [ "${SKIP_CHECKS:-0}" != 1 ]; then
  OUT=$O/d2 STAGES=tests,pytest bash scripts/gpu_dist_check.sh > "$O/d2.txt" 2>&1
fi
wait
cat "$O/d1.txt" "$O/d2.txt" 2>/dev/null | grep -v '^frame'
grep -v '^\[' "$O/$name.txt" | tail -30
