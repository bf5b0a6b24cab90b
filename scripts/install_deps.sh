#!/usr/bin/env bash
# Installs what galopp needs and is missing: Debian packages (compiler libraries) and the
# PyPI wheel torch==2.11.0 (LibTorch for C++), the Python test tools, torchrl and tensorboard
# (pinned, below) and scikit-build-core
# (the build backend that `pip install --no-build-isolation .` needs installed). Idempotent.
set -euo pipefail
debs=(cmake ninja-build g++ libopencv-dev libeigen3-dev libgtest-dev libgmock-dev libyaml-cpp-dev
      libcli11-dev nlohmann-json3-dev pybind11-dev libusb-1.0-0-dev)
missing=()
for p in "${debs[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  echo "install_deps: apt-get install ${missing[*]}"
  SUDO=""; [ "$(id -u)" != 0 ] && SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}"
fi
py_missing=()
python3 -c 'import torch, sys; sys.exit(0 if torch.__version__.startswith("2.11.0") else 1)' 2>/dev/null || py_missing+=("torch==2.11.0")
for m in numpy pytest yaml matplotlib gymnasium pettingzoo scikit_build_core; do
  case $m in yaml) pkg=pyyaml ;; scikit_build_core) pkg="scikit-build-core>=0.8" ;; *) pkg=$m ;; esac
  python3 -c "import $m" 2>/dev/null || py_missing+=("$pkg")
done
# Pinned: the TorchRL front end (python/galopp/torchrl_env.py) and the TensorBoard follower of
# galopp train (python/galopp/tensorboard.py). torchrl 0.15.0 is the release made for torch 2.11
# (it requires torch>=2.11.0a0 and tensordict 0.15.x), so installing it leaves torch==2.11.0 as is.
# cflib (Bitcraze's Crazyflie client) is the real client of the simulated drones' test
# (python/tests/test_cfsim_cflib.py); libusb-1.0-0-dev above builds the Crazyradio transport.
for spec in torchrl==0.15.0 tensordict==0.15.7 tensorboard==2.21.0 cflib==0.1.34; do
  python3 -c "import importlib.metadata as m, sys; sys.exit(m.version('${spec%%==*}') != '${spec##*==}')" 2>/dev/null ||
    py_missing+=("$spec")
done
if [ ${#py_missing[@]} -gt 0 ]; then
  echo "install_deps: pip install ${py_missing[*]}"
  python3 -m pip install -q "${py_missing[@]}"
fi
