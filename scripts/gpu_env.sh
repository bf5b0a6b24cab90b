# Sourced by the device scripts (scripts/gpu_*.sh), from the repository root, after their cd:
#   . scripts/gpu_env.sh
# - TORCH_CUDA_ARCH_LIST=9.0: LibTorch's CMake takes the CUDA arch from it (it ignores
#   CMAKE_CUDA_ARCHITECTURES); the H100 and H200 are sm_90.
# - GALOPP_COMMIT, the commit every result file records, from the tree's .galopp_commit
#   (`git rev-parse HEAD > .galopp_commit` before a device call; the whole hash) unless it is
#   set: the device's copy of the tree has no .git of its own, or a stale one, so neither
#   galopp's git_commit() nor scripts/source_commit.sh could read it there.
export TORCH_CUDA_ARCH_LIST=9.0
if [ -z "${GALOPP_COMMIT:-}" ] && [ -f .galopp_commit ]; then
  GALOPP_COMMIT=$(cat .galopp_commit)
  export GALOPP_COMMIT
fi
