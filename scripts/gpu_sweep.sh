#!/usr/bin/env bash
# Sweeps on the GPU machine in one device-tool call (docs/TRAINING.md, "Sweeps"):
#   scripts/gpu_sweep.sh build                      # configure + build the galopp binary only, then mps
#   scripts/gpu_sweep.sh mps                        # start the MPS daemon for the trainers (MPS=1)
#   scripts/gpu_sweep.sh run NAME [sweep.py args]   # one sweep into /tmp/sweeps/NAME; its
#                                                   # summary, results and logs into $OUT
#   scripts/gpu_sweep.sh solo MAP [SEEDS] [LIMIT]   # configs/MAP.yaml alone on the card (no MPS, SEEDS e.g. 1,2,3),
#                                                   # one seed at a time: time to quality (sweep solo_MAP)
# Several trainers share the GPU as processes; with MPS=1 (default) the script starts the
# CUDA MPS daemon first so that their kernels run concurrently, and falls back to plain
# time-slicing when MPS does not start. SWEEP_LIMIT (seconds, default 540) bounds a sweep.
set -uo pipefail
cd "$(dirname "$0")/.."
. scripts/gpu_env.sh  # TORCH_CUDA_ARCH_LIST, GALOPP_COMMIT from .galopp_commit
OUT=${OUT:-/tmp/galopp_sweep_out}
BUILD=${BUILD:-build-gpu}
mkdir -p "$OUT"
case "${1:-}" in
  build)
    t0=$(date +%s)
    nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
    if ! { cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release -DGALOPP_CUDA=ON -DGALOPP_BUILD_TESTS=OFF \
             -DGALOPP_BUILD_PYTHON=OFF > "$OUT/build.log" 2>&1 &&
           cmake --build "$BUILD" --target galopp -j 16 >> "$OUT/build.log" 2>&1; }; then
      tail -30 "$OUT/build.log"; exit 1
    fi
    echo "build: $(( $(date +%s) - t0 )) s"
    "$0" mps
    ;;
  mps)  # start the MPS daemon (MPS=1, the default) and check it with $BUILD/galopp
    if [ "${MPS:-1}" = 1 ] && command -v nvidia-cuda-mps-control >/dev/null; then
      export CUDA_MPS_PIPE_DIRECTORY=/tmp/mps_pipe CUDA_MPS_LOG_DIRECTORY=/tmp/mps_log
      mkdir -p "$CUDA_MPS_PIPE_DIRECTORY" "$CUDA_MPS_LOG_DIRECTORY"
      # A warm machine may still run the daemon of an earlier call: keep it.
      pgrep -x nvidia-cuda-mps >/dev/null || nvidia-cuda-mps-control -d 2>/dev/null
      if "$BUILD/galopp" bench --device cuda --envs 64 --seconds 0.2 --out /tmp >/dev/null 2>&1; then
        echo "mps: on"; echo on > /tmp/mps_state
      else
        echo quit | nvidia-cuda-mps-control 2>/dev/null; echo "mps: off (did not start)"; echo off > /tmp/mps_state
      fi
    fi
    ;;
  run)
    name=$2; shift 2
    if [ "${MPS:-1}" = 1 ] && [ "$(cat /tmp/mps_state 2>/dev/null)" = on ]; then
      export CUDA_MPS_PIPE_DIRECTORY=/tmp/mps_pipe CUDA_MPS_LOG_DIRECTORY=/tmp/mps_log
    fi
    dir=/tmp/sweeps/$name
    mkdir -p /tmp/sweeps
    t0=$(date +%s)
    PYTHONUNBUFFERED=1 timeout "${SWEEP_LIMIT:-540}" python3 scripts/sweep.py --binary "$BUILD/galopp" --out "$dir" \
      --set device=cuda "$@" > "$dir.log" 2>&1
    echo "sweep $name: rc=$? in $(( $(date +%s) - t0 )) s (mps $(cat /tmp/mps_state 2>/dev/null || echo off))"
    grep -v '^|' "$dir.log" | tail -40
    cat "$dir/summary.md" 2>/dev/null | head -60
    # Everything but the weights comes back; KEEP_POLICIES=1 adds the policies in a second archive.
    tar -czf "$OUT/sweep_$name.tar.gz" -C /tmp/sweeps --exclude='*.pt' "$name" "$name.log"
    if [ "${KEEP_POLICIES:-0}" = 1 ]; then
      (cd /tmp/sweeps && find "$name" -name policy.pt | tar -czf "$OUT/policies_$name.tar.gz" -T -)
    fi
    ;;
  solo)  # the map config as it ships, nothing else on the GPU, its policies kept
    map=$2 seeds=${3:-1}
    MPS=0 KEEP_POLICIES=1 SWEEP_LIMIT=${4:-${SWEEP_LIMIT:-540}} "$0" run "solo_$map" --config "configs/$map.yaml" \
      --seeds "$seeds" --parallel 1 --variant "def="
    ;;
  *) echo "usage: $0 build | mps | run NAME [sweep.py args] | solo MAP [SEEDS] [LIMIT]"; exit 2 ;;
esac
