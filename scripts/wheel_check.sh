#!/usr/bin/env bash
# CI: the README's pip install works in a fresh virtual environment. Builds the wheel with
# scikit-build-core (CPU backend, to keep CI short), installs it into a new venv that sees
# this machine's torch (--system-site-packages: torch==2.11.0 is a multi-GB download), and
# imports galopp from the venv outside the source tree, stepping an env and running a
# baseline evaluation.
set -euo pipefail
cd "$(dirname "$0")/.."
V=${VENV:-/tmp/galopp_wheel_venv}
rm -rf "$V"
python3 -m venv --system-site-packages "$V"
t0=$(date +%s)
"$V/bin/python" -m pip install -q --no-build-isolation --no-deps -C cmake.define.GALOPP_CUDA=OFF \
  -C build-dir=build/wheel_check .
echo "wheel_check: built and installed in $(( $(date +%s) - t0 )) s"
cd /tmp
"$V/bin/python" - "$V" <<'PY'
import os, sys
import torch
import galopp
venv = os.path.realpath(sys.argv[1])
assert os.path.realpath(galopp.__file__).startswith(venv), f"galopp imported from {galopp.__file__}, not the venv"
cfg = galopp.EnvConfig(map="small_room", num_agents=2, num_anchors=1, sensing_range=5, episode_length=20)
env = galopp.VecEnv(cfg, 4, seed=0)
env.reset()
env.step(torch.zeros(4, 2, dtype=torch.int32))
m = galopp.evaluate(cfg, "gs", episodes=2)
print(f"wheel_check: galopp {galopp.__file__}; GS episode return on small_room {m['episode_return'][0]:.1f}")
PY
echo "wheel_check: ok"
