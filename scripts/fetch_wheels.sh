#!/usr/bin/env bash
# Downloads the Python wheels the GPU machine lacks (gymnasium, PettingZoo, torchrl, tensordict,
# tensorboard and their dependencies) into .whl/ (ignored by git), for the device tool to carry:
# scripts/gpu_check.sh installs them under /tmp/site before the pytest stage.
set -euo pipefail
cd "$(dirname "$0")/.."
grep -qx '/.whl/' .git/info/exclude 2>/dev/null || echo /.whl/ >> .git/info/exclude
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
  --platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
  --platform any -d .whl gymnasium==1.4.0 pettingzoo==1.28.0 farama-notifications==0.0.6 \
  torchrl==0.15.0 tensordict==0.15.7 pyvers==0.2.3 hoptorch==0.1.4 cloudpickle==2.1.0 \
  tensorboard==2.21.0 tensorboard-data-server==0.7.2 absl-py==2.5.1 grpcio==1.86.0 markdown==3.11.4 \
  protobuf==7.37.0 werkzeug==3.1.8 markupsafe==3.0.3
# The TorchRL stage of scripts/gpu_dist_check.sh needs five of them (4.4 MB): with the tracked
# tree at ~50 MB, all of .whl (19 MB) passes the device tool's 64 MiB, so carry this instead
# (WHL=.whl_torchrl scripts/gpu_dist_check.sh, carry: [".whl_torchrl"]).
grep -qx '/.whl_torchrl/' .git/info/exclude 2>/dev/null || echo /.whl_torchrl/ >> .git/info/exclude
mkdir -p .whl_torchrl
cp .whl/torchrl-* .whl/tensordict-* .whl/pyvers-* .whl/hoptorch-* .whl/cloudpickle-* .whl_torchrl/
ls .whl .whl_torchrl
