#!/usr/bin/env bash
# Downloads the Python wheels the GPU machine lacks (gymnasium, PettingZoo and their one
# missing dependency) into .whl/ (ignored by git), for the device tool to carry:
# scripts/gpu_check.sh installs them under /tmp/site before the pytest stage.
set -euo pipefail
cd "$(dirname "$0")/.."
grep -qx '/.whl/' .git/info/exclude 2>/dev/null || echo /.whl/ >> .git/info/exclude
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
  --platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
  --platform any -d .whl gymnasium==1.4.0 pettingzoo==1.28.0 farama-notifications==0.0.6
ls .whl
