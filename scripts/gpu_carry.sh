#!/usr/bin/env bash
# CUDA binaries built on this machine (no GPU, nvcc 13.0 and the torch 2.11+cu130 wheel), carried
# to the device so that a call too short for the device-side build (~90 s) still runs GPU tests:
#   scripts/gpu_carry.sh build [TARGETS]       # here: build-carry/ (CUDA on, OpenCV and libusb off,
#                                              # Debian's libyaml-cpp copied into build-carry/lib)
#   scripts/gpu_carry.sh run CMD [ARGS...]     # there: CMD with the device's torch, NCCL and CUDA
#                                              # libraries and the carried ones on LD_LIBRARY_PATH
# The device call names the carried paths, e.g. (docs/STATUS.md, "The next GPU call"):
#   run(command="bash scripts/gpu_carry.sh run build-carry/tests/test_train --gtest_filter='TrainerCuda.*'",
#       carry=["build-carry/tests/test_train", "build-carry/lib"])
# The binaries' RUNPATH names this machine's wheel; LD_LIBRARY_PATH is searched before it. Maps are
# found through GALOPP_MAPS_DIR (the compiled-in source path is this machine's).
set -euo pipefail
cd "$(dirname "$0")/.."
case "${1:-}" in
  build)
    targets=${2:-test_train}
    TORCH_CUDA_ARCH_LIST=9.0 cmake -S . -B build-carry -G Ninja -DCMAKE_BUILD_TYPE=Release -DGALOPP_CUDA=ON \
      -DGALOPP_BUILD_TESTS=ON -DGALOPP_BUILD_PYTHON=OFF -DCMAKE_DISABLE_FIND_PACKAGE_OpenCV=ON -DGALOPP_LIBUSB=OFF \
      -DCMAKE_PREFIX_PATH="$(python3 -c 'import torch;print(torch.utils.cmake_prefix_path)')" > /tmp/gpu_carry_cmake.log
    TORCH_CUDA_ARCH_LIST=9.0 cmake --build build-carry -j "$(nproc)" --target $targets
    mkdir -p build-carry/lib
    cp -L "$(ldconfig -p | awk '/libyaml-cpp\.so\.0\.7 /{print $NF; exit}')" build-carry/lib/
    du -sh build-carry/lib $(for t in $targets; do find build-carry -name "$t" -type f -perm -u+x; done)
    ;;
  run)
    shift
    torch_lib=$(python3 -c 'import os, torch; print(os.path.join(os.path.dirname(torch.__file__), "lib"))')
    nccl_lib=$(python3 -c 'import os, nvidia.nccl as n; print(os.path.join(list(n.__path__)[0], "lib"))' 2>/dev/null || true)
    export LD_LIBRARY_PATH="$PWD/build-carry/lib:$torch_lib${nccl_lib:+:$nccl_lib}:/usr/local/cuda/lib64${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
    export GALOPP_MAPS_DIR=${GALOPP_MAPS_DIR:-$PWD/maps} OMP_NUM_THREADS=${OMP_NUM_THREADS:-4}
    nvidia-smi --query-gpu=name --format=csv,noheader || true
    exec "$@"
    ;;
  *) echo "usage: $0 build [TARGETS] | run CMD [ARGS...]"; exit 2 ;;
esac
