#!/usr/bin/env bash
# The first device-tool call of a session (docs/STATUS.md, "The next GPU call"), in one script
# so the call's command stays short and a successful start is used to the end:
#   1. the build (scripts/gpu_dist_check.sh STAGES=none: build-dist; CARRY=1 skips it and runs the
#      binaries carried in build-carry/out (built here by `scripts/gpu_carry.sh build`; the call
#      names carry=["build-carry/out"]) when they are of this tree and load, else builds; no
#      Python extension with them, so the report has no render, and no NCCL checks),
#   2. the main job on the GPU (scripts/main_job.sh; the report under $OUT/report),
#   3. the NCCL group of one (STAGES=nccl) and the trainer's CUDA tests, when 150 s are left
#      (SKIP_CHECKS=1 leaves them out: they passed on an H100 in the thirtieth session;
#      EARLY_TESTS=1 runs the CUDA tests right after the build instead, before the main job),
#   4. with the seconds left of CALL_LIMIT (default 570), studies 1-5 of seed STUDY_SEED
#      (default 2; scripts/gpu_studies.sh, resumable, so a cut-off wave is trained again later),
#      or with TAIL=solo each map of SOLO_MAPS alone on the card (scripts/gpu_sweep.sh solo).
# The device tool returns at most 8 files, so what comes back under $OUT is packed:
# report.tar.gz (report/), main_cuda_run.tar.gz, studies.tar.gz, dist_check_logs.tar.gz and
# logs.tar.gz (summary.txt, files.txt and every *.log, packed on exit).
set -uo pipefail
cd "$(dirname "$0")/.."
. scripts/gpu_env.sh  # TORCH_CUDA_ARCH_LIST, GALOPP_COMMIT from .galopp_commit
O=${OUT:?OUT must name the folder that comes back}
t0=$(date +%s)
pack_logs() {
  cd "$O" || return; shopt -s nullglob; local f=(*.log *.txt)
  [ "${#f[@]}" -gt 0 ] && tar -czf logs.tar.gz "${f[@]}" && rm -f "${f[@]}"
}
trap pack_logs EXIT
# Seconds left of CALL_LIMIT, at least 1 (timeout 0 would mean no limit).
since() { echo $(( $(date +%s) - t0 )); }
left() { local l=$(( ${CALL_LIMIT:-570} - $(since) )); echo $(( l > 0 ? l : 1 )); }
B=build-dist
# CARRY=1: the carried binaries when they are of this tree and load here (every symbol bound at
# start, LD_BIND_NOW; with a GPU, one short CUDA bench), else the build below, in the environment
# from before.
carry_ok() {
  bash scripts/gpu_carry.sh check > "$O/carry.log" 2>&1 || return 1
  local exports; exports=$(bash scripts/gpu_carry.sh env 2>> "$O/carry.log") || return 1
  eval "$exports"
  LD_BIND_NOW=1 build-carry/out/galopp --help >> "$O/carry.log" 2>&1 &&
    LD_BIND_NOW=1 build-carry/out/tests/test_train --gtest_list_tests >> "$O/carry.log" 2>&1 || return 1
  if command -v nvidia-smi > /dev/null 2>&1; then
    build-carry/out/galopp bench --device cuda --envs 64 --seconds 0.2 --out /tmp >> "$O/carry.log" 2>&1 || return 1
  fi
}
if [ "${CARRY:-0}" = 1 ]; then
  saved_ld=${LD_LIBRARY_PATH-__unset__} saved_maps=${GALOPP_MAPS_DIR-__unset__}
  if carry_ok; then
    B=build-carry/out
    echo "carried binaries: $B/galopp $B/tests/test_train (no build)"
  else
    echo "CARRY=1: the carried binaries are not of this tree or do not run here, building:"
    tail -3 "$O/carry.log"
    if [ "$saved_ld" = __unset__ ]; then unset LD_LIBRARY_PATH; else export LD_LIBRARY_PATH=$saved_ld; fi
    if [ "$saved_maps" = __unset__ ]; then unset GALOPP_MAPS_DIR; else export GALOPP_MAPS_DIR=$saved_maps; fi
    export CARRY=0
  fi
fi
# The build alone first (STAGES=none), so the main job, the call's first purpose, runs early.
# BUILD_TARGETS="galopp _galopp" leaves test_train out, for a call too short for step 3.
if [ "$B" = build-dist ]; then
  TARGETS="${BUILD_TARGETS:-galopp _galopp test_train}" STAGES=none OUT=/tmp/gpu_first_call_build bash scripts/gpu_dist_check.sh > "$O/build.log" 2>&1
  echo "build done at $(since) s"
fi
# EARLY_TESTS=1: the trainer's CUDA tests before the main job (a change to what the main job runs
# on the GPU, e.g. the graphed evaluations, is checked first); needs test_train in BUILD_TARGETS.
trainer_tests() {
  OMP_NUM_THREADS=4 timeout 80 $B/tests/test_train --gtest_filter='TrainerCuda.*' > "$O/trainer_cuda.log" 2>&1
  local rc=$?
  tail -3 "$O/trainer_cuda.log"
  return $rc
}
if [ "${EARLY_TESTS:-0}" = 1 ]; then
  # A failed CUDA test keeps the main job off the graphed evaluations (eval_cuda_graph=false).
  trainer_tests || { export GALOPP_TRAIN_SET="eval_cuda_graph=false"; echo "trainer tests failed: main job with $GALOPP_TRAIN_SET"; }
  echo "trainer tests done at $(since) s"
fi
mkdir -p "$O/report"
TARGETS="galopp _galopp" GALOPP_SKIP_INSTALL=1 GALOPP_SKIP_BUILD=${CARRY:-0} BUILD=$B REPORT_DIR=$O/report \
  timeout "$(left)" bash scripts/main_job.sh > "$O/main_job.log" 2>&1
echo "main job rc=$? done at $(since) s"
tail -5 "$O/main_job.log"
grep -h "without CUDA graphs" "$O/main_job.log"  # the graphed evaluations' fallback, if it happened
tar -czf "$O/main_cuda_run.tar.gz" --exclude=checkpoint.pt runs/main_cuda 2>/dev/null
tar -czf "$O/report.tar.gz" -C "$O" report && rm -rf "$O/report"
# (CARRY=1 has no build-dist for them: the NCCL checks are left out, the trainer's tests run.)
if [ "${CARRY:-0}" = 1 ] && [ "${EARLY_TESTS:-0}" != 1 ] && [ "$(left)" -gt 100 ]; then
  trainer_tests
elif [ "${SKIP_CHECKS:-0}" != 1 ] && [ "${CARRY:-0}" != 1 ] && [ "$(left)" -gt 150 ]; then
  TARGETS="galopp _galopp test_train" STAGES=nccl OUT=$O timeout "$(( $(left) - 60 ))" \
    bash scripts/gpu_dist_check.sh > "$O/dist.log" 2>&1
  cat "$O/summary.txt"
  echo "checks done at $(since) s"
  [ "${EARLY_TESTS:-0}" = 1 ] || trainer_tests
fi
L=$(( $(left) - 25 ))
if [ "${TAIL:-studies}" = solo ]; then
  # TAIL=solo: each of SOLO_MAPS (default two_room four_room) alone on the card, seed 1
  # (issue 15's target 3; scripts/gpu_sweep.sh solo), while ~170 s are left for one.
  for m in ${SOLO_MAPS:-two_room four_room}; do
    L=$(( $(left) - 15 ))
    if [ "$L" -lt 170 ]; then echo "no time left for solo $m ($L s)"; continue; fi
    OUT=$O BUILD=$B bash scripts/gpu_sweep.sh solo "$m" 1 "$L" | tail -4
    echo "solo $m done at $(since) s"
  done
elif [ "$L" -gt 90 ]; then
  OUT=$O BUILD=$B REUSE_BUILD=1 STUDIES_LIMIT=$L bash scripts/gpu_studies.sh \
    comm_range,sensing_range,map_sharing,obstacle_density,team \
    --seeds "${STUDY_SEED:-2}" --set total_env_steps=10000000 --max-runs 29 | tail -15
else
  echo "no time left for the studies ($L s)"
fi
echo "call done at $(since) s"
