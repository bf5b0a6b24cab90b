// The CUDA kernels' entry points (kernels/cuda/backend.cu) in plain C++, for vecenv's CUDA
// backend. Each launches on `stream` (a cudaStream_t) and returns: no allocation, no
// host-device copy, no synchronisation, so the launches can be captured in a CUDA graph.
// Validation happens before a call reaches them.
#pragma once

#include <string>
#include <vector>

#include "kernels/baselines.h"

namespace galopp {

// The step kernels by name, the default first (measurements: docs/PERF.md). Every one
// gives the same results.
std::vector<std::string> cuda_step_kernel_names();

// A step kernel chosen for the current device.
struct CudaStepKernel {
  int index = 0;             // into cuda_step_kernel_names()
  int max_dynamic_smem = 0;  // bytes of dynamic shared memory a block may stage images in
  int smem_per_sm = 0;       // bytes of shared memory of one multiprocessor
  // A staged kernel is used only where this many of its blocks fit on one multiprocessor
  // (GALOPP_CUDA_STAGE_MIN_BLOCKS; 1: wherever the images fit in a block's shared memory).
  int stage_min_blocks = 8;
};
// The step kernel `name` (one of cuda_step_kernel_names(); std::invalid_argument naming
// them otherwise), with the staged kernels' shared-memory limit set on the current device.
CudaStepKernel choose_cuda_step_kernel(const std::string& name);

// Explicit reset of every environment, or of those with mask[e] != 0 when mask (device,
// [E] uint8) is not null (episode counters already advanced by the caller).
void launch_reset(const EnvDims& d, const EnvPtrs& p, const uint8_t* mask, void* stream);
// One step of every environment with p.actions. An env with an invalid action is not
// stepped; the first one found is recorded in error_word (device memory [4] int32: flag,
// env, agent, value). A staged kernel runs its global-memory twin when the images do not
// fit in shared memory.
void launch_step(const CudaStepKernel& kernel, const EnvDims& d, const EnvPtrs& p, int32_t* error_word, void* stream);
// Baseline actions into out [E, N].
void launch_baseline(Baseline kind, const EnvDims& d, const EnvPtrs& p, int32_t* out, void* stream);
// Gumbel noise for sampling a learned policy into out [E, N, 5].
void launch_policy_noise(const EnvDims& d, const EnvPtrs& p, float* out, void* stream);

}  // namespace galopp
