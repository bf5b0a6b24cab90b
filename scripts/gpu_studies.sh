#!/usr/bin/env bash
# The paper's studies on the GPU machine, one device-tool call at a time (docs/STUDIES.md):
#   scripts/gpu_studies.sh [STUDY,STUDY,...|all] [experiments.py args, e.g. --seeds 1]
# builds the CUDA binary if this machine has none (a warm machine keeps build-gpu/), starts
# the CUDA MPS daemon as scripts/gpu_sweep.sh does, then trains at most MAX_RUNS (default 8)
# runs of the named studies, MAX_RUNS at a time, into RESULTS (default docs/results/studies,
# which travels with the working tree, so a fresh machine resumes where the last call
# stopped), and tars RESULTS to $OUT/studies.tar.gz: everything but checkpoints and weights,
# except the baselines study's policy.pt, which the trajectories study renders.
# STUDIES_LIMIT (seconds, default 530) bounds the experiments so the call stays under ~9 minutes
# (experiments.py --deadline starts no run it expects to end after STUDIES_LIMIT - 25 s):
# one wave of 8 runs of 30M env-steps of 4 agents takes ~362 s on an H100 (664k env-steps/s
# aggregate; MAX_RUNS=11: 517 s, 638k) and ~317 s on an H200 (757k); a run of 5 agents costs
# 1.12 of one of 4, of 2 agents 0.76 (experiments.py's AGENT_COST_OFFSET).
# Unpack the archive here with: tar -xzf <files_at>/studies.tar.gz -C docs/results, or with
# scripts/unpack_device.py, which also leaves the weights and per-update metrics out.
set -uo pipefail
cd "$(dirname "$0")/.."
. scripts/gpu_env.sh  # TORCH_CUDA_ARCH_LIST, GALOPP_COMMIT from .galopp_commit
OUT=${OUT:-/tmp/galopp_studies_out}
BUILD=${BUILD:-build-gpu}
RESULTS=${RESULTS:-docs/results/studies}
MAX_RUNS=${MAX_RUNS:-8}
mkdir -p "$OUT" "$RESULTS"
studies=${1:-all}
[ $# -gt 0 ] && shift
[ "$studies" = all ] && studies=baselines,comm_range,sensing_range,map_sharing,obstacle_density,team
t0=$(date +%s)
# The build and the MPS daemon as scripts/gpu_sweep.sh sets them up (its state in /tmp/mps_state).
# REUSE_BUILD=1 (scripts/gpu_first_call.sh, whose build of this tree came first in the same call)
# starts only the daemon: no reconfigure, and $OUT/build.log is not overwritten.
if [ "${REUSE_BUILD:-0}" = 1 ] && [ -x "$BUILD/galopp" ]; then
  OUT="$OUT" BUILD="$BUILD" bash scripts/gpu_sweep.sh mps
else
  OUT="$OUT" BUILD="$BUILD" bash scripts/gpu_sweep.sh build || exit 1
fi
if [ "$(cat /tmp/mps_state 2>/dev/null)" = on ]; then
  export CUDA_MPS_PIPE_DIRECTORY=/tmp/mps_pipe CUDA_MPS_LOG_DIRECTORY=/tmp/mps_log
fi
t1=$(date +%s)
# --deadline: no run starts that is expected to end after STUDIES_LIMIT - 25 s, so the call ends by
# itself with its tables and calls.jsonl line; the timeout stays as the backstop.
limit=${STUDIES_LIMIT:-530}
PYTHONUNBUFFERED=1 timeout "$limit" python3 scripts/experiments.py --only "$studies" \
  --binary "$BUILD/galopp" --out "$RESULTS" --set device=cuda --parallel "$MAX_RUNS" --max-runs "$MAX_RUNS" \
  --deadline $(( limit > 60 ? limit - 25 : limit )) "$@" \
  > "$OUT/experiments.log" 2>&1
rc=$?
echo "experiments --only $studies: rc=$rc in $(( $(date +%s) - t1 )) s (call so far $(( $(date +%s) - t0 )) s)"
grep -v '^|' "$OUT/experiments.log" | tail -50
# Checkpoints and weights stay behind, but for the policies of the baselines study's rows
# (their run dirs may be another study's: a shared configuration is trained once).
python3 - "$RESULTS" > "$OUT/files.txt" <<'PY'
import json, sys
from pathlib import Path
res = Path(sys.argv[1])
for f in sorted(res.rglob("*")):
    if f.is_file() and f.suffix != ".pt":
        print(res.name / f.relative_to(res))
rows = res / "baselines" / "results.jsonl"
for line in (rows.read_text().splitlines() if rows.exists() else []):
    run = Path(*Path(json.loads(line)["run_dir"]).parts[-3:])
    if (res / run / "policy.pt").exists():
        print(res.name / run / "policy.pt")
PY
(cd "$RESULTS/.." && sort -u "$OUT/files.txt" | tar -czf "$OUT/studies.tar.gz" -T -)
ls -la "$OUT/studies.tar.gz"
exit $rc
