#!/usr/bin/env bash
# The README's main command: installs what is missing, builds, and runs the main job on the
# default config, sized to the machine: with a CUDA GPU the paper's protocol on the device,
# without one the same protocol on the CPU (the baselines are cheap enough); then writes the
# report. Until the trainer lands, the job evaluates the baselines RS, RSEC and GS.
#   scripts/main_job.sh [--quick]    --quick: 10 episodes per map
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh
scripts/build.sh
BUILD=${BUILD:-build}
device=cpu
if command -v nvidia-smi >/dev/null 2>&1 && python3 -c 'import torch,sys; sys.exit(0 if torch.cuda.is_available() else 1)' 2>/dev/null; then
  device=cuda
fi
episodes=100
[ "${1:-}" = --quick ] && episodes=10
out=${REPORT_DIR:-docs/results}
mkdir -p "$out"
report="$out/report_${device}.md"
{
  echo "# galopp report ($(date -u +%Y-%m-%d), commit $(git rev-parse --short HEAD 2>/dev/null || echo unknown), device $device)"
  echo
  echo "Paper protocol: $episodes episodes x 1000 steps, 2 anchors + 2 auxiliaries, l = 7, rho = 20,"
  echo "decentralized maps, connected spawn, seed 0 (the same episodes for every policy)."
  echo "R_avg is the mean episode return (closer to 0 is better); std is the population std."
  echo
} > "$report"
for map in open_room two_room four_room; do
  echo "main_job: evaluating baselines on $map ($device)"
  "$BUILD/galopp" eval --device "$device" --episodes "$episodes" --set map=$map \
      --json "$out/baselines_${map}_${device}.json" > "$out/.table_$map.txt"
  { echo "## $map"; echo; cat "$out/.table_$map.txt"; echo; } >> "$report"
  rm -f "$out/.table_$map.txt"
done
cat "$report"
echo "main_job: wrote $report"
