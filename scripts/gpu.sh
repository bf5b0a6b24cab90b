#!/usr/bin/env bash
# galopp on a machine with an NVIDIA GPU: the CUDA build, the GPU tests, the benchmarks and the
# trainings, each stage's log and results in one folder, packed into one archive at the end.
#
#   scripts/gpu.sh [--out DIR] [--build DIR] [--wheels DIR] STAGE [ARGS...]
#
# Stages (each builds first when BUILD has no galopp binary):
#   build               configure and build with CUDA (Release, tests and the Python extension);
#                       TORCH_CUDA_ARCH_LIST defaults to the card's compute capability (LibTorch's
#                       CMake takes the arch from it, not from CMAKE_CUDA_ARCHITECTURES); a machine
#                       without OpenCV or libusb builds without them (no PNG maps, no Crazyradio)
#   test                the GPU tests: the CPU-vs-CUDA differential (DIFF_STEPS steps per variant,
#                       default 10000), every step kernel, graph capture and the device error word,
#                       the trainer's CUDA tests, compute-sanitizer memcheck and racecheck on short
#                       runs (where it exists), and pytest with device = cuda
#   bench               env-steps/s per E and per step kernel, training throughput at each precision,
#                       the update's ops alone, the Python step overhead, the TorchRL collector
#   trainer             galopp train against a plain PyTorch trainer (bench/trainer_vs_torch.py), one
#                       traced update's kernels against the roofline (bench/update_kernels.py), a solo
#                       open_room training with the card's power and utilization (bench/gpu_power.py),
#                       and same-function variants in alternation (cuda_graph all, gemm_padding, split_k_grads,
#                       three stacked seeds)
#   train CONFIG [--set key=value ...]
#                       one training (galopp train, device cuda) into DIR/train/<config name>; a run
#                       dir with a checkpoint resumes from it
#   sweep ARGS...       python3 -m galopp.sweep --set device=cuda --out DIR/sweep ARGS (under MPS)
#   studies ARGS...     python3 -m galopp.studies --set device=cuda --out DIR/studies ARGS (under MPS),
#                       then its figures and report (DIR/studies/REPORT.md); e.g. `studies --seeds 1
#                       --deadline 3000` (docs/STUDIES.md); the same command again resumes
#   generalist [SEEDS]  the generalist (docs/GENERALIST.md): configs/generalist_rooms.yaml at SEEDS (default
#                       1,2,3) and a two_room specialist of its team (configs/open_room.yaml on two_room, seed
#                       1) trained as stacked runs of one process (DIR/generalist/runs; a run with a checkpoint
#                       resumes), then its zero-shot evaluation (galopp generalist: the shipped maps with the
#                       planner and 10 plans in DIR/generalist/maps, 100 held-out plans in DIR/generalist/plans;
#                       open_room's and four_room's specialists from docs/results/learning/runs.csv), the
#                       figure (DIR/generalist/figure.png) and a render of the first seed on a held-out plan
#   main                the README's main job (scripts/main_job.sh) with its report in DIR/main_job
#   all                 build, test, bench and main
#
# Options: --out DIR, the results folder (default runs/gpu); --build DIR, the build tree (default
# build-gpu); --wheels DIR, Python wheels to install (pip install --no-index, into DIR/.site) before
# the Python stages, for a machine without package access: download them where there is access with
#   pip download -d DIR --only-binary=:all: --no-deps gymnasium pettingzoo farama-notifications \
#       torchrl==0.15.0 tensordict==0.15.7 pyvers hoptorch cloudpickle tensorboard
# Environment: MPS=0 runs concurrent trainings without the CUDA MPS daemon (by default it is
# started for sweep and studies, so that their kernels run side by side, and stopped at the end
# if this script started it); CMAKE_ARGS adds CMake options; GALOPP_COMMIT, the commit the result
# files record (default: scripts/source_commit.sh, which reads .galopp_commit in a copy without .git).
#
# It writes DIR/summary.txt (one line per step: what ran, its exit code and seconds), DIR/logs/,
# each stage's results, and packs them into DIR/galopp_gpu_<stage>_<date>.tar.gz (checkpoints left
# out); it prints the summary last and exits non-zero if a step failed.
set -uo pipefail
cd "$(dirname "$0")/.."
usage() { sed -n '2,/^set -uo/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit "${1:-2}"; }
OUT=runs/gpu BUILD=build-gpu WHEELS=
while [ $# -gt 0 ]; do
  case "$1" in
    --out) OUT=$2; shift 2 ;;
    --build) BUILD=$2; shift 2 ;;
    --wheels) WHEELS=$2; shift 2 ;;
    -h|--help) usage 0 ;;
    -*) echo "gpu.sh: unknown option $1" >&2; usage ;;
    *) break ;;
  esac
done
STAGE=${1:-}; [ $# -gt 0 ] && shift
case "$STAGE" in build|test|bench|trainer|train|sweep|studies|generalist|main|all) ;; *) usage ;; esac
command -v nvidia-smi > /dev/null || { echo "gpu.sh: no nvidia-smi: this script is for a machine with an NVIDIA GPU" >&2; exit 1; }
mkdir -p "$OUT/logs" || exit 1
OUT=$(cd "$OUT" && pwd)
export GALOPP_COMMIT=${GALOPP_COMMIT:-$(bash scripts/source_commit.sh)}
if [ -z "${TORCH_CUDA_ARCH_LIST:-}" ]; then
  TORCH_CUDA_ARCH_LIST=$(nvidia-smi --query-gpu=compute_cap --format=csv,noheader | head -1 | tr -d ' ')
  export TORCH_CUDA_ARCH_LIST
fi
export PYTHONPATH="$PWD/$BUILD/python:$PWD/python${PYTHONPATH:+:$PYTHONPATH}"
export GALOPP_BIN="$PWD/$BUILD/galopp" GALOPP_CLI="$PWD/$BUILD/galopp"
CARD=$(nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | head -1)
T0=$SECONDS FAILED=0
: > "$OUT/summary.txt"
echo "card: $CARD; commit $GALOPP_COMMIT; arch $TORCH_CUDA_ARCH_LIST; $(date -u '+%Y-%m-%d %H:%M UTC')" | tee -a "$OUT/summary.txt"

# step NAME CMD...: CMD's output into logs/NAME.log, its exit code and seconds into the summary.
step() {
  local name=$1 t=$SECONDS rc=0; shift
  "$@" > "$OUT/logs/$name.log" 2>&1 || rc=$?
  [ "$rc" = 0 ] || FAILED=1
  printf '%-34s %s\n' "$name" "$([ "$rc" = 0 ] && echo ok || echo "FAILED (rc $rc)") $(( SECONDS - t )) s" | tee -a "$OUT/summary.txt"
  return "$rc"
}
# note TEXT: a line of results into the summary.
note() { printf '  %s\n' "$*" | tee -a "$OUT/summary.txt"; }

finish() {
  if [ "${MPS_STARTED:-0}" = 1 ]; then echo quit | nvidia-cuda-mps-control > /dev/null 2>&1; fi
  local archive="$OUT/galopp_gpu_${STAGE}_$(date -u +%Y%m%d_%H%M%S).tar.gz"
  tar -czf "$archive" -C "$OUT" --exclude='*.tar.gz' --exclude=checkpoint.pt --exclude=.site . 2>/dev/null &&
    echo "gpu.sh: packed $OUT into $archive ($(du -h "$archive" | cut -f1))"
  echo; echo "== summary ($(( SECONDS - T0 )) s)"; cat "$OUT/summary.txt"
}
trap finish EXIT

build() {
  cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release -DGALOPP_CUDA=ON -DGALOPP_BUILD_TESTS=ON \
    -DGALOPP_BUILD_PYTHON=ON ${CMAKE_ARGS:-} && cmake --build "$BUILD" -j "$(nproc)"
}
ensure_build() {
  [ -x "$BUILD/galopp" ] && return 0
  step build build || { tail -30 "$OUT/logs/build.log"; exit 1; }
}

wheels() {
  [ -n "$WHEELS" ] || return 0
  python3 -m pip install -q --no-index --no-deps --no-compile --upgrade --target "$OUT/.site" "$WHEELS"/*.whl &&
    export PYTHONPATH="$PYTHONPATH:$OUT/.site"
}

# The CUDA MPS daemon, so that concurrent trainings' kernels run side by side (else they
# time-slice the card); kept when one runs already, checked with a short CUDA bench.
mps() {
  [ "${MPS:-1}" = 1 ] && command -v nvidia-cuda-mps-control > /dev/null || return 0
  export CUDA_MPS_PIPE_DIRECTORY=${CUDA_MPS_PIPE_DIRECTORY:-/tmp/galopp_mps_pipe} \
         CUDA_MPS_LOG_DIRECTORY=${CUDA_MPS_LOG_DIRECTORY:-/tmp/galopp_mps_log}
  mkdir -p "$CUDA_MPS_PIPE_DIRECTORY" "$CUDA_MPS_LOG_DIRECTORY"
  if ! pgrep -x nvidia-cuda-mps > /dev/null; then
    nvidia-cuda-mps-control -d 2> /dev/null && MPS_STARTED=1
  fi
  if "$BUILD/galopp" bench --device cuda --envs 64 --seconds 0.2 --out /tmp > /dev/null 2>&1; then
    note "MPS on"
  else
    [ "${MPS_STARTED:-0}" = 1 ] && echo quit | nvidia-cuda-mps-control > /dev/null 2>&1
    MPS_STARTED=0
    unset CUDA_MPS_PIPE_DIRECTORY CUDA_MPS_LOG_DIRECTORY
    note "MPS did not start: the trainings time-slice the card"
  fi
}

stage_test() {
  ensure_build
  local steps=${DIFF_STEPS:-10000}
  # The CUDA tests by name (ctest runs each in its own process, several at a time; the CPU
  # reference of the differential is the slow side).
  step "GPU tests ($steps steps/variant)" env GALOPP_DIFF_STEPS="$steps" OMP_NUM_THREADS=4 \
    ctest --test-dir "$BUILD" -R 'Cuda\.|Differential|TrainerCuda\.|GraphedSteps\.|Distributed\.' \
    -j 4 --output-on-failure
  note "$(grep -E 'tests passed|tests failed' "$OUT/logs/GPU tests ($steps steps/variant).log" | tail -1)"
  if command -v compute-sanitizer > /dev/null; then
    local tool bin
    bin=$(find "$BUILD" -name test_vecenv -type f -perm -u+x | head -1)
    for tool in memcheck racecheck; do
      step "compute-sanitizer $tool" env GALOPP_DIFF_STEPS=40 GALOPP_VARIANT_STEPS=20 \
        compute-sanitizer --tool "$tool" --error-exitcode 9 "$bin" \
        --gtest_filter='Cuda.Invalid*:Cuda.EveryStep*:*Differential*paper_gs:*Differential*N5_K2*'
    done
  fi
  wheels || note "the wheels of $WHEELS did not install"
  step "pytest (cpu + cuda)" python3 -m pytest -q -rs python/tests/test_galopp.py python/tests/test_torchrl_env.py
  note "$(tail -1 "$OUT/logs/pytest (cpu + cuda).log")"
}

stage_bench() {
  ensure_build
  mkdir -p "$OUT/bench"
  step "bench env-step" "$BUILD/galopp" bench --device cuda --envs 256,1024,4096,16384,65536 --seconds 1.5 \
    --out "$OUT/bench"
  local v
  for v in $("$BUILD/galopp" bench --list-step-kernels 2> /dev/null); do
    step "bench step kernel $v" env GALOPP_CUDA_STEP="$v" "$BUILD/galopp" bench --device cuda --envs 16384,65536 \
      --seconds 1 --out "$OUT/bench/$v"
  done
  # Training throughput on open_room, E = 4096, 24 updates at each precision.
  local prec
  for prec in tf32 bf16 fp32; do
    step "train throughput $prec" "$BUILD/galopp" train --config configs/open_room.yaml --set device=cuda \
      --set num_envs=4096 --set keep_best=false --set total_env_steps=2457600 --set minibatches=8 \
      --set precision=$prec --set profile=true --set tensorboard=off --set run_dir="$OUT/bench/train_$prec" \
      --no-eval --quiet --overwrite
    note "$prec: last update $(tail -1 "$OUT/bench/train_$prec/progress.csv" 2> /dev/null | cut -d, -f1-3)"
  done
  step "bench train ops" python3 bench/train_ops.py --device cuda --tf32 --out "$OUT/bench"
  step "bench python overhead" python3 bench/python_overhead.py --device cuda --envs 4096 --seconds 2 \
    --cli "$BUILD/galopp"
  wheels || note "the wheels of $WHEELS did not install"
  step "bench torchrl collector" python3 bench/torchrl_collector.py --device cuda --envs 1024,4096 --paper --seconds 3
  cp bench/results/*_cuda_*.json "$OUT/bench/" 2> /dev/null
}

stage_train() {
  local config=${1:?train CONFIG [--set key=value ...]}; shift
  [ -f "$config" ] || { echo "gpu.sh: train $config: no such config" >&2; exit 2; }
  ensure_build
  local run="$OUT/train/$(basename "${config%.yaml}")" resume=()
  mkdir -p "$run"
  # A run cut short continues from its checkpoint; one that left no checkpoint starts over.
  if [ -f "$run/checkpoint.pt" ]; then resume=(--resume); else resume=(--overwrite); fi
  step "train $config" "$BUILD/galopp" train --config "$config" --set device=cuda --set run_dir="$run" \
    "${resume[@]}" "$@"
  note "$(grep -E '^\|' "$OUT/logs/train $config.log" | tail -6 | tr -s ' ')"
}

stage_sweep() {
  ensure_build
  mps
  step sweep python3 -m galopp.sweep --galopp "$BUILD/galopp" --out "$OUT/sweep" --set device=cuda "$@"
  note "$(grep -A 12 '^## Per variant' "$OUT/sweep/summary.md" 2> /dev/null)"
}

stage_studies() {
  ensure_build
  mps
  step studies python3 -m galopp.studies --galopp "$BUILD/galopp" --out "$OUT/studies" --set device=cuda "$@"
  note "$(grep -E '^studies: (tables|[0-9]+ runs in)' "$OUT/logs/studies.log")"
  # The figures of the studies with a table, and the report where every study has one.
  local only
  only=$(cd "$OUT/studies" && ls -d */table.json 2> /dev/null | cut -d/ -f1 | paste -sd,)
  [ -n "$only" ] || return 0
  step "studies figures" python3 -m galopp.figures studies --out "$OUT/studies" --only "$only"
  step "studies report" python3 -m galopp.report --out "$OUT/studies" --report "$OUT/studies/REPORT.md" --only "$only"
}

# Where the trainer's time goes: galopp train against the plain PyTorch trainer, one traced
# update's kernels against the roofline, a solo training of the shipped open_room config with
# the card's power and utilization.
stage_trainer() {
  ensure_build
  mkdir -p "$OUT/trainer"
  step "trainer vs plain PyTorch" python3 bench/trainer_vs_torch.py --device cuda --galopp "$BUILD/galopp" \
    --envs 4096,16384 --compile --out "$OUT/trainer"
  step "traced update" "$BUILD/galopp" train --config configs/open_room.yaml --set device=cuda \
    --set run_dir="$OUT/trainer/trace" --set total_env_steps=2048000 --set eval_every=0 --set keep_best=false \
    --set trace_update=20 --set tensorboard=off --no-eval --quiet --overwrite
  step "update kernels" python3 bench/update_kernels.py "$OUT/trainer/trace/trace_update_20.json" \
    --out "$OUT/trainer/kernels_update_20.md"
  step "solo open_room with power" python3 bench/gpu_power.py --csv "$OUT/trainer/power_solo.csv" \
    --json "$OUT/trainer/power_solo.json" -- "$BUILD/galopp" train --config configs/open_room.yaml \
    --set device=cuda --set run_dir="$OUT/trainer/solo" --set tensorboard=off --no-eval --quiet --overwrite
  note "$(grep gpu_power: "$OUT/logs/solo open_room with power.log" | tail -1)"
  # Same-function variants in alternation (40 updates each, marks off): the defaults, the
  # graphed learning phase, it with gemm_padding, with split_k_grads, and three stacked seeds (aggregate).
  local base=(--config configs/open_room.yaml --set device=cuda --set total_env_steps=4096000 --set eval_every=0
              --set keep_best=false --set tensorboard=off --no-eval --quiet --overwrite)
  local fast=(--set cuda_graph=all --set adam=fused) i=0 name
  for round in 1 2; do
    for v in defaults graph_all graph_all_padded graph_all_split_k stacked3; do
      i=$((i + 1)); name="variant $i $v"
      case $v in
        defaults) step "$name" "$BUILD/galopp" train "${base[@]}" --set run_dir="$OUT/trainer/v$i" ;;
        graph_all) step "$name" "$BUILD/galopp" train "${base[@]}" "${fast[@]}" --set run_dir="$OUT/trainer/v$i" ;;
        graph_all_padded) step "$name" "$BUILD/galopp" train "${base[@]}" "${fast[@]}" --set gemm_padding=true \
                            --set run_dir="$OUT/trainer/v$i" ;;
        graph_all_split_k) step "$name" "$BUILD/galopp" train "${base[@]}" "${fast[@]}" --set split_k_grads=true \
                             --set run_dir="$OUT/trainer/v$i" ;;
        stacked3) step "$name" "$BUILD/galopp" train "${base[@]}" "${fast[@]}" --set run_dir="$OUT/trainer/v$i" \
                    --seeds 1,2,3 ;;
      esac
      note "$v: $(python3 - "$OUT/trainer/v$i" <<'PY'
import csv, glob, sys
logs = sorted(glob.glob(sys.argv[1] + "/progress.csv") + glob.glob(sys.argv[1] + "/seed*/progress.csv"))
rates = []
for f in logs:
    rows = [r for r in csv.DictReader(open(f)) if int(r["update"]) > 5]
    rates.append(sum(float(r["sps"]) for r in rows) / max(1, len(rows)))
print(f"{len(logs)} run(s), {sum(rates):,.0f} env-steps/s aggregate (mean over updates 6-40)")
PY
)"
    done
  done
}

stage_generalist() {
  ensure_build
  local seeds=${1:-1,2,3} g="$OUT/generalist" s runs=() pols=()
  for s in ${seeds//,/ }; do
    runs+=(--run "config=configs/generalist_rooms.yaml seed=$s run_dir=$g/runs/generalist_s$s")
    pols+=(--policy "$g/runs/generalist_s$s/policy.pt")
  done
  runs+=(--run "config=configs/open_room.yaml map=two_room seed=1 run_dir=$g/runs/two_room_s1")
  step "generalist training" "$BUILD/galopp" train --config configs/generalist_rooms.yaml --set device=cuda \
    --set tensorboard=off --set checkpoint_every_episodes=1 --resume-or-start --quiet "${runs[@]}" || return
  step "generalist on the maps" python3 -m galopp.generalist --device cuda --out "$g/maps" "${pols[@]}" \
    --specialist two_room="$g/runs/two_room_s1/policy.pt" --specialist-runs open_room=docs/results/learning/runs.csv \
    --specialist-runs four_room=docs/results/learning/runs.csv --plans 10 --planner --planner-plans 10 --quiet
  step "generalist on the plans" python3 -m galopp.generalist --device cuda --out "$g/plans" "${pols[@]}" \
    --maps '' --plans 100 --quiet
  step "generalist figure" python3 -m galopp.figures generalist "$g" --out "$g/figure"
  step "generalist render" python3 -m galopp.render --run-dir "$g/runs/generalist_s${seeds%%,*}" \
    --set map="$g/plans/plans/rooms_0000.txt" --set pool_size=0 --out "$g/render"
  note "$(sed -n '/^| plans/,/^$/p' "$g/plans/summary.md" 2> /dev/null | head -4)"
}

stage_main() {
  ensure_build
  step "main job" env GALOPP_SKIP_BUILD=1 BUILD="$BUILD" REPORT_DIR="$OUT/main_job" bash scripts/main_job.sh
  note "report: $OUT/main_job/report_cuda.md"
}

case "$STAGE" in
  build) step build build || tail -30 "$OUT/logs/build.log" ;;
  test) stage_test ;;
  bench) stage_bench ;;
  train) stage_train "$@" ;;
  sweep) stage_sweep "$@" ;;
  studies) stage_studies "$@" ;;
  trainer) stage_trainer ;;
  generalist) stage_generalist "$@" ;;
  main) stage_main ;;
  all) ensure_build; stage_test; stage_bench; stage_main ;;
esac
exit "$FAILED"
