#!/usr/bin/env bash
# The README's main command: installs what is missing, builds, trains GALOPP on the default
# config sized to the machine (with a CUDA GPU: the paper's open_room setting and budget with
# the recipe that beats GS, configs/open_room.yaml; without one: the quick preset,
# configs/quick.yaml), evaluates it
# against RS, RSEC and GS on the same seeds, evaluates the baselines on the three reference
# maps with the paper's protocol, and writes the report, report_<device>.md with its JSON and
# PNG files, into REPORT_DIR (default runs/main_job; nothing in the tracked tree changes).
#   scripts/main_job.sh [--baselines-only]
set -euo pipefail
cd "$(dirname "$0")/.."
# GALOPP_SKIP_INSTALL=1: a machine that has every dependency but no package access (e.g. a GPU
# machine without apt or internet; the build skips what it lacks, such as OpenCV).
if [ "${GALOPP_SKIP_INSTALL:-0}" = 1 ]; then
  echo "main_job: GALOPP_SKIP_INSTALL=1: nothing installed"
else
  scripts/install_deps.sh
fi
# GALOPP_SKIP_BUILD=1: BUILD already holds the binaries (scripts/gpu.sh builds them first).
[ "${GALOPP_SKIP_BUILD:-0}" = 1 ] || scripts/build.sh
BUILD=${BUILD:-build}
# The sources' commit, read once before the job starts (each result file records it).
GALOPP_COMMIT=$(scripts/source_commit.sh)
export GALOPP_COMMIT
device=cpu
if command -v nvidia-smi >/dev/null 2>&1 && python3 -c 'import torch,sys; sys.exit(0 if torch.cuda.is_available() else 1)' 2>/dev/null; then
  device=cuda
fi
config=configs/quick.yaml
[ $device = cuda ] && config=configs/open_room.yaml
out=${REPORT_DIR:-runs/main_job}
mkdir -p "$out"
report="$out/report_${device}.md"
run_dir=runs/main_${device}
{
  echo "# galopp report ($(date -u +%Y-%m-%d), commit $GALOPP_COMMIT, device $device)"
  echo
} > "$report"
if [ "${1:-}" != --baselines-only ]; then
  echo "main_job: training with $config on $device (run dir $run_dir)"
  # GALOPP_TRAIN_SET="key=value ...": more train keys for this run.
  extra=()
  for kv in ${GALOPP_TRAIN_SET:-}; do extra+=(--set "$kv"); done
  [ ${#extra[@]} -gt 0 ] && echo "main_job: with ${GALOPP_TRAIN_SET}"
  "$BUILD/galopp" train --config "$config" --set device=$device --set run_dir=$run_dir --overwrite ${extra[@]+"${extra[@]}"} \
    > "$out/.train_table.txt"
  {
    echo "## GALOPP trained with $config"
    echo
    echo "Training log: $run_dir/progress.csv; policy: $run_dir/policy.pt. 'galopp' takes the most"
    echo "probable action (the paper's evaluation), 'galopp-sampled' samples from the policy."
    echo
    cat "$out/.train_table.txt"
    echo
    # keep_best (both presets): which mark the policy is, and whether it passed the guard.
    if [ -f "$run_dir/best.json" ]; then
      python3 - "$run_dir/best.json" "$config" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
tests = [t for t, on in (("no validation episode beyond 2 x GS's mean", j.get("guard")),
                         ("a worst staleness at most GS's", j.get("guard_staleness"))) if on]
guard = (f"; it passed the guard ({' and '.join(tests)})" if j.get("passed")
         else "; no mark passed the guard, so it was chosen among all marks") if tests else ""
print(f"The policy is the training's mark at {j['env_steps']:,} env-steps, chosen by keep_best ({sys.argv[2]}) "
      f"on validation episodes (env seed {j.get('validation_seed', 1)}, not the evaluation's 0): the latest mark "
      f"within the noise of the best{guard} (validation.csv in the run dir).")
print()
PY
    fi
  } >> "$report"
  cp "$run_dir/eval.json" "$out/galopp_eval_${device}.json"
  if [ -f "$run_dir/evals.csv" ]; then
    PYTHONPATH=python python3 -m galopp.figures curves "$run_dir" --out "$out/learning_curve_${device}" > /dev/null
    {
      echo "Learning curve: R_avg of the argmax and sampled policy at the evaluation marks during"
      echo "training, GS on the same episodes dotted."
      echo
      echo "![learning curve](learning_curve_${device}.png)"
      echo
    } >> "$report"
  fi
  rm -f "$out/.train_table.txt"
  # Evaluation episode 0 (env seed 0) of the trained argmax policy, drawn by galopp.render, where
  # the extension was built (BUILD/python/galopp/_galopp*.so).
  name=render_${device}
  if ls "$BUILD"/python/galopp/_galopp*.so > /dev/null 2>&1 &&
     PYTHONPATH="$BUILD/python:python" python3 -m galopp.render --run-dir "$run_dir" --every 5 \
       --out "$out/$name" --quiet > /dev/null; then
    last=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['files'][-3])" "$out/$name/episode.json")
    {
      echo "Render of evaluation episode 0 (env seed 0) of the argmax policy: anchors red stars,"
      echo "auxiliaries dark-blue triangles (hollow: unlocalized), links red, obstacles black,"
      echo "staleness as the colour map; [the episode]($name/episode.gif)."
      echo
      echo "![last frame]($name/${last}) ![trajectories]($name/trajectory.png)"
      echo
    } >> "$report"
  fi
fi
{
  echo "## Baselines on the reference maps"
  echo
  echo "Paper protocol: 100 episodes x 1000 steps, the paper's teams (open_room and four_room"
  echo "2 anchors + 2 auxiliaries, two_room 1 + 2; configs/<map>.yaml), l = 7, rho = 20,"
  echo "decentralized maps, connected spawn, seed 0 (the same episodes for every policy)."
  echo "R_avg is the mean episode return (closer to 0 is better); std is the population std."
  echo
} >> "$report"
for map in open_room two_room four_room; do
  echo "main_job: evaluating baselines on $map ($device)"
  "$BUILD/galopp" eval --device "$device" --episodes 100 --config configs/$map.yaml \
      --json "$out/baselines_${map}_${device}.json" > "$out/.table_$map.txt"
  { echo "### $map"; echo; cat "$out/.table_$map.txt"; echo; } >> "$report"
  rm -f "$out/.table_$map.txt"
done
cat "$report"
echo "main_job: wrote $report"
