#!/usr/bin/env bash
# The commit the sources are at, as the result files record it (galopp's git_commit() runs this
# script): $GALOPP_COMMIT when set; else git's short HEAD, with "-dirty" when a tracked file
# outside runs/ (where the jobs write) differs from it; else the first 7 characters of
# .galopp_commit (a copy of the tree without .git: `git rev-parse HEAD > .galopp_commit` before
# copying it to another machine); else "unknown". It reads the repository it is in.
set -euo pipefail
dir="$(dirname "$0")/.."
if [ -n "${GALOPP_COMMIT:-}" ]; then
  echo "$GALOPP_COMMIT"
elif head=$(git -C "$dir" rev-parse --short HEAD 2>/dev/null); then
  changed=$(git -C "$dir" status --porcelain -uno -- . ':!runs' 2>/dev/null | head -1)
  echo "$head${changed:+-dirty}"
elif [ -f "$dir/.galopp_commit" ]; then
  cut -c1-7 "$dir/.galopp_commit"
else
  echo unknown
fi
