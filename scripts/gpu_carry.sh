#!/usr/bin/env bash
# CUDA binaries built on this machine (no GPU, nvcc 13.0 and the torch 2.11+cu130 wheel), carried
# to the device, so that a call skips the device-side build (~90 s of a short call):
#   scripts/gpu_carry.sh build [TARGETS]   # here: build-carry/ (CUDA on, OpenCV and libusb off);
#                                          # the binaries, Debian's libyaml-cpp and the sources'
#                                          # hash into build-carry/out, the one folder to carry
#   scripts/gpu_carry.sh check             # there (or here): the carried binaries are of these sources
#   scripts/gpu_carry.sh hash              # the sources' hash that check compares
#   scripts/gpu_carry.sh run CMD [ARGS...] # there: check, then CMD with the device's torch, NCCL and
#                                          # CUDA libraries and the carried ones on LD_LIBRARY_PATH
#   scripts/gpu_carry.sh env               # those exports, for eval (CARRY=1 scripts/gpu_first_call.sh)
# A device call (docs/STATUS.md, "The next GPU call"):
#   run(command="bash scripts/gpu_carry.sh run build-carry/out/tests/test_train --gtest_filter='TrainerCuda.*'",
#       carry=["build-carry/out"])
# The binaries' RUNPATH names this machine's wheel; LD_LIBRARY_PATH is searched before it. Maps are
# found through GALOPP_MAPS_DIR (the compiled-in source path is this machine's). No Python
# extension travels (this machine's Python is 3.11, the device's 3.12).
set -euo pipefail
cd "$(dirname "$0")/.."
OUTDIR=build-carry/out
# The C++/CUDA sources and build files, as the device's copy of the tree has them (no .git there).
source_hash() {
  find CMakeLists.txt kernels vecenv train apps tests hw bindings -type f \( -name '*.cpp' -o -name '*.h' \
    -o -name '*.cu' -o -name '*.cuh' -o -name 'CMakeLists.txt' -o -name '*.cmake' \) | LC_ALL=C sort |
    xargs sha1sum | sha1sum | cut -c1-40
}
check() {
  local want have
  want=$(cat "$OUTDIR/SOURCES" 2>/dev/null || echo none)
  have=$(source_hash)
  if [ "$want" != "$have" ]; then
    echo "gpu_carry: the carried binaries ($OUTDIR/SOURCES $want) are not of these sources ($have):" \
         "rebuild them with scripts/gpu_carry.sh build" >&2
    return 1
  fi
}
carry_env() {
  local torch_lib nccl_lib
  torch_lib=$(python3 -c 'import os, torch; print(os.path.join(os.path.dirname(torch.__file__), "lib"))')
  nccl_lib=$(python3 -c 'import os, nvidia.nccl as n; print(os.path.join(list(n.__path__)[0], "lib"))' 2>/dev/null || true)
  # The wheel's CUDA runtime (nvidia/cu13/lib) before the toolkit's, as torch's own libraries load it.
  export LD_LIBRARY_PATH="$PWD/$OUTDIR/lib:$torch_lib:$torch_lib/../../nvidia/cu13/lib${nccl_lib:+:$nccl_lib}:/usr/local/cuda/lib64${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
  export GALOPP_MAPS_DIR=${GALOPP_MAPS_DIR:-$PWD/maps}
}
case "${1:-}" in
  build)
    targets=${2:-galopp test_train}  # CARRY=1 scripts/gpu_first_call.sh needs both
    TORCH_CUDA_ARCH_LIST=9.0 cmake -S . -B build-carry -G Ninja -DCMAKE_BUILD_TYPE=Release -DGALOPP_CUDA=ON \
      -DGALOPP_BUILD_TESTS=ON -DGALOPP_BUILD_PYTHON=OFF -DCMAKE_DISABLE_FIND_PACKAGE_OpenCV=ON -DGALOPP_LIBUSB=OFF \
      -DCMAKE_PREFIX_PATH="$(python3 -c 'import torch;print(torch.utils.cmake_prefix_path)')" > /tmp/gpu_carry_cmake.log
    hash=$(source_hash)
    TORCH_CUDA_ARCH_LIST=9.0 cmake --build build-carry -j "$(nproc)" --target $targets
    rm -rf "$OUTDIR"; mkdir -p "$OUTDIR/lib" "$OUTDIR/tests"
    for t in $targets; do
      f=$(find build-carry -path "$OUTDIR" -prune -o -name "$t" -type f -perm -u+x -print | head -1)
      case "$f" in */tests/*) cp "$f" "$OUTDIR/tests/" ;; *) cp "$f" "$OUTDIR/" ;; esac
    done
    cp -L "$(ldconfig -p | awk '/libyaml-cpp\.so\.0\.7 /{print $NF; exit}')" "$OUTDIR/lib/"
    # Sources edited during the build: the binaries may be of neither version.
    [ "$(source_hash)" = "$hash" ] || { echo "gpu_carry: the sources changed during the build: build again" >&2; exit 1; }
    echo "$hash" > "$OUTDIR/SOURCES"
    du -sh "$OUTDIR"
    ;;
  check) check && echo "gpu_carry: $OUTDIR is of these sources" ;;
  hash) source_hash ;;
  env)  # the environment the carried binaries run in, as shell exports (eval "$(gpu_carry.sh env)")
    carry_env
    echo "export LD_LIBRARY_PATH='$LD_LIBRARY_PATH' GALOPP_MAPS_DIR='$GALOPP_MAPS_DIR'"
    ;;
  run)
    shift
    check
    carry_env
    export OMP_NUM_THREADS=${OMP_NUM_THREADS:-4}
    nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null || true
    exec "$@"
    ;;
  *) echo "usage: $0 build [TARGETS] | check | hash | env | run CMD [ARGS...]"; exit 2 ;;
esac
