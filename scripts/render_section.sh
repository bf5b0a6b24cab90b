#!/usr/bin/env bash
# The report's render: evaluation episode 0 (env seed 0) of a run's argmax policy drawn by
# python/galopp/render.py into OUT/NAME, and the report's section about it on stdout.
#   scripts/render_section.sh RUN_DIR OUT NAME BUILD [NOTE]
# BUILD holds the Python module (BUILD/python/galopp/_galopp*.so); exit 1 without it or when the
# render fails. NOTE: a sentence added to the section (e.g. where the render was made).
# Used by scripts/main_job.sh and scripts/unpack_device.py --render.
set -euo pipefail
cd "$(dirname "$0")/.."
run_dir=$1 out=$2 name=$3 build=$4 note=${5:-}
ls "$build"/python/galopp/_galopp*.so > /dev/null 2>&1 || exit 1
PYTHONPATH="$build/python:python" python3 -m galopp.render --run-dir "$run_dir" --every 5 \
  --out "$out/$name" --quiet > /dev/null
last=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['files'][-3])" "$out/$name/episode.json")
echo "Render of evaluation episode 0 (env seed 0) of the argmax policy: anchors red stars,"
echo "auxiliaries dark-blue triangles (hollow: unlocalized), links red, obstacles black,"
echo "staleness as the colour map; [the episode]($name/episode.gif).${note:+ $note}"
echo
echo "![last frame]($name/${last}) ![trajectories]($name/trajectory.png)"
echo
