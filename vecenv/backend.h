// The backend interface: one per device kind, chosen at run time by VecEnv. Backends see
// raw pointers only (EnvDims, EnvPtrs); validation happens before a call reaches them.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "kernels/baselines.h"

namespace galopp {

class Backend {
 public:
  virtual ~Backend() = default;
  // Explicit reset of every environment, or of those with mask[e] != 0 when mask (device
  // memory, [E] uint8) is given (episode counters already advanced by the caller).
  virtual void reset(const EnvDims& d, const EnvPtrs& p, const uint8_t* mask, void* stream) = 0;
  // One step of every environment with p.actions. The CPU backend requires valid actions
  // (checked by VecEnv); the CUDA backend skips environments with an invalid action and
  // records the first in its error word.
  virtual void step(const EnvDims& d, const EnvPtrs& p, void* stream) = 0;
  // Baseline actions into out [E, N].
  virtual void baseline(Baseline kind, const EnvDims& d, const EnvPtrs& p, int32_t* out, void* stream) = 0;
  // Gumbel noise for sampling a learned policy into out [E, N, 5] (kernels: policy_noise).
  virtual void policy_noise(const EnvDims& d, const EnvPtrs& p, float* out, void* stream) = 0;
  virtual int num_threads() const { return 1; }
};

std::unique_ptr<Backend> make_cpu_backend(int num_threads);
// Defined in vecenv/cuda_backend.cpp, over the CUDA kernels' entry points
// (kernels/cuda/launch.h), when the CUDA backend is built; error_word is device memory
// [4] int32: flag, env, agent, value.
// The step kernel is chosen by name from cuda_step_variants() (environment variable
// GALOPP_CUDA_STEP; default the first); every variant gives the same results.
std::unique_ptr<Backend> make_cuda_backend(int32_t* error_word);
std::vector<std::string> cuda_step_variants();

}  // namespace galopp
