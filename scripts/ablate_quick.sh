#!/usr/bin/env bash
# A small measured ablation of the learner on the quick preset (CPU-sized): each variant
# trains for STEPS env-steps and is evaluated (100 episodes, argmax and sampled) against
# RS, RSEC and GS on the same seeds. Writes docs/results/ablation_quick_<device>.md.
#   scripts/ablate_quick.sh [STEPS [name="--set k=v ..." ...]]
# Without variants: the first round (gamma, entropy, shared actor, lambda). OUT_MD names the
# output file (default docs/results/ablation_quick_<device>.md).
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS=${1:-300000}
BUILD=${BUILD:-build}
device=${DEVICE:-cpu}
out=${OUT_MD:-docs/results/ablation_quick_${device}.md}
declare -A variants=()
names=()
if [ $# -gt 1 ]; then
  for spec in "${@:2}"; do
    variants[${spec%%=*}]=${spec#*=}
    names+=("${spec%%=*}")
  done
else
  variants=(
    [default]=""
    [gamma_0.99]="--set gamma=0.99"
    [entropy_0.001]="--set entropy_coef=0.001"
    [shared_actor]="--set shared_actor=true"
    [lambda_1_paper_G-V]="--set gae_lambda=1.0"
  )
  names=(default gamma_0.99 entropy_0.001 shared_actor lambda_1_paper_G-V)
fi
{
  echo "# Ablation on the quick preset ($device, $STEPS env-steps each, $(date -u +%Y-%m-%d), commit $(git rev-parse --short HEAD))"
  echo
  echo "configs/quick.yaml: small_room 15 x 15, 1 anchor + 1 auxiliary, l = 5, rho = 8, T = 100, 32 envs x 50 steps per"
  echo "update, gamma $(grep -E '^\s+gamma:' configs/quick.yaml | awk '{print $2}'). R_avg over 100 evaluation episodes (seed 0); closer to 0 is better."
  echo
  echo "| variant | galopp (argmax) | galopp-sampled | RS | RSEC | GS | train s |"
  echo "|---|---|---|---|---|---|---|"
} > "$out"
for name in "${names[@]}"; do
  dir=runs/ablate_$name
  echo "ablate: $name"
  start=$(date +%s)
  # shellcheck disable=SC2086
  "$BUILD/galopp" train --config configs/quick.yaml --set total_env_steps=$STEPS --set device=$device \
      --set run_dir=$dir ${variants[$name]} --quiet > "$dir.table.txt" 2>/dev/null || { echo "ablate: $name failed"; continue; }
  secs=$(( $(date +%s) - start ))
  python3 - "$dir/eval.json" "$name" "$secs" >> "$out" <<'PY'
import json, sys
r = {x["policy"]: x["episode_return"]["mean"] for x in json.load(open(sys.argv[1]))["results"]}
print(f"| {sys.argv[2]} | {r['galopp']:.0f} | {r['galopp-sampled']:.0f} | {r['rs']:.0f} | {r['rsec']:.0f} | {r['gs']:.0f} | {sys.argv[3]} |")
PY
done
cat "$out"
