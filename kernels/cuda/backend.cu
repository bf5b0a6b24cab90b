// CUDA backend: the shared rules of kernels/env_core.h run by one thread block per
// environment. Everything runs on the caller's stream: no allocation, no host-device copy,
// no synchronisation, so a step (and a loop of baseline + step) can be captured in a graph.
#include <cub/block/block_reduce.cuh>
#include <cuda_runtime.h>

#include <stdexcept>
#include <string>

#include "kernels/baselines.h"
#include "vecenv/backend.h"

namespace galopp {
namespace {

constexpr int kThreads = 128;  // per environment block

// Per-thread partial sums of the cell phase: reward, fresh cells, lowest penalty.
struct Partials {
  double reward, fresh;
  float min_penalty;
};
struct CombinePartials {
  __device__ Partials operator()(const Partials& a, const Partials& b) const {
    return {a.reward + b.reward, a.fresh + b.fresh, fminf(a.min_penalty, b.min_penalty)};
  }
};
using BlockReducer = cub::BlockReduce<Partials, kThreads>;

// Threads of the block owning one environment. Phases stride their items over the block's
// threads; sync() is __syncthreads(); reduce() is CUB's block reduction.
struct BlockPar {
  typename BlockReducer::TempStorage* reduce_storage;  // shared

  template <class F>
  GALOPP_HD void loop(int n, F&& f) const {
#ifdef __CUDA_ARCH__
    for (int i = threadIdx.x; i < n; i += blockDim.x) f(i);
#endif
  }
  template <class F>
  GALOPP_HD void loop2(int n_outer, int n_inner, F&& f) const {
#ifdef __CUDA_ARCH__
    for (int k = threadIdx.x; k < n_outer * n_inner; k += blockDim.x) f(k / n_inner, k % n_inner);
#endif
  }
  GALOPP_HD void sync() const {
#ifdef __CUDA_ARCH__
    __syncthreads();
#endif
  }
  GALOPP_HD bool leader() const {
#ifdef __CUDA_ARCH__
    return threadIdx.x == 0;
#else
    return true;
#endif
  }
  GALOPP_HD void reduce(EnvScratch& s, double a, double b, float c) const {
#ifdef __CUDA_ARCH__
    const Partials total = BlockReducer(*reduce_storage).Reduce(Partials{a, b, c}, CombinePartials{});
    if (threadIdx.x == 0) {  // the block aggregate is valid in thread 0
      s.reward = total.reward;
      s.fresh_cells = total.fresh;
      s.min_penalty = total.min_penalty;
    }
#endif
  }
  static constexpr bool kSerialReduce = false;
};

// Mapping: block per environment (grid = E), kThreads threads striding over agents, cells
// and observation pixels; the env's scratch in shared memory.
__global__ void __launch_bounds__(kThreads) reset_kernel(EnvDims d, EnvPtrs p) {
  __shared__ EnvScratch s;
  __shared__ typename BlockReducer::TempStorage reduce_storage;
  reset_env(BlockPar{&reduce_storage}, EnvView{d, p, static_cast<int>(blockIdx.x)}, s, true);
}

// Mapping: as reset_kernel. An env with an invalid action is not stepped; the first one
// found is recorded in error_word [flag, env, agent, value].
__global__ void __launch_bounds__(kThreads) step_kernel(EnvDims d, EnvPtrs p, int32_t* error_word) {
  __shared__ EnvScratch s;
  __shared__ typename BlockReducer::TempStorage reduce_storage;
  const int e = static_cast<int>(blockIdx.x);
  const bool ok = step_env(BlockPar{&reduce_storage}, EnvView{d, p, e}, s);
  if (!ok && threadIdx.x == 0 && atomicCAS(error_word, 0, 1) == 0) {
    error_word[1] = e;
    error_word[2] = s.bad_action;
    error_word[3] = p.actions[static_cast<int64_t>(e) * d.num_agents + s.bad_action];
  }
}

// Mapping: thread per (env, agent) for RS and GS.
__global__ void agent_baseline_kernel(Baseline kind, EnvDims d, EnvPtrs p, int32_t* out) {
  const int64_t k = static_cast<int64_t>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (k >= static_cast<int64_t>(d.num_envs) * d.num_agents) return;
  const int e = static_cast<int>(k / d.num_agents), i = static_cast<int>(k % d.num_agents);
  const EnvView v{d, p, e};
  out[k] = kind == kBaselineRS ? rs_action(v, i) : gs_action(v, i);
}

// Mapping: thread per env for RSEC (agents decide in sequence).
__global__ void env_baseline_kernel(Baseline kind, EnvDims d, EnvPtrs p, int32_t* out) {
  const int e = static_cast<int>(blockIdx.x * blockDim.x + threadIdx.x);
  if (e >= d.num_envs) return;
  baseline_actions(kind, EnvView{d, p, e}, out + static_cast<int64_t>(e) * d.num_agents);
}

// Mapping: thread per (env, agent, action) noise value.
__global__ void policy_noise_kernel(EnvDims d, EnvPtrs p, float* out) {
  const int per_env = d.num_agents * kNumActions;
  const int64_t k = static_cast<int64_t>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (k >= static_cast<int64_t>(d.num_envs) * per_env) return;
  out[k] = policy_noise(EnvView{d, p, static_cast<int>(k / per_env)}, static_cast<int>(k % per_env));
}

void check_launch(const char* what) {
  const cudaError_t err = cudaGetLastError();
  if (err != cudaSuccess) throw std::runtime_error(std::string(what) + ": " + cudaGetErrorString(err));
}

class CudaBackend final : public Backend {
 public:
  explicit CudaBackend(int32_t* error_word) : error_word_(error_word) {}

  void reset(const EnvDims& d, const EnvPtrs& p, void* stream) override {
    reset_kernel<<<d.num_envs, kThreads, 0, static_cast<cudaStream_t>(stream)>>>(d, p);
    check_launch("reset_kernel");
  }

  void step(const EnvDims& d, const EnvPtrs& p, void* stream) override {
    step_kernel<<<d.num_envs, kThreads, 0, static_cast<cudaStream_t>(stream)>>>(d, p, error_word_);
    check_launch("step_kernel");
  }

  void baseline(Baseline kind, const EnvDims& d, const EnvPtrs& p, int32_t* out, void* stream) override {
    const auto s = static_cast<cudaStream_t>(stream);
    if (kind == kBaselineRSEC) {
      env_baseline_kernel<<<(d.num_envs + 127) / 128, 128, 0, s>>>(kind, d, p, out);
    } else {
      const int64_t n = static_cast<int64_t>(d.num_envs) * d.num_agents;
      agent_baseline_kernel<<<static_cast<unsigned>((n + 127) / 128), 128, 0, s>>>(kind, d, p, out);
    }
    check_launch("baseline kernel");
  }

  void policy_noise(const EnvDims& d, const EnvPtrs& p, float* out, void* stream) override {
    const int64_t n = static_cast<int64_t>(d.num_envs) * d.num_agents * kNumActions;
    policy_noise_kernel<<<static_cast<unsigned>((n + 255) / 256), 256, 0, static_cast<cudaStream_t>(stream)>>>(d, p, out);
    check_launch("policy_noise_kernel");
  }

 private:
  int32_t* error_word_;
};

}  // namespace

std::unique_ptr<Backend> make_cuda_backend(int32_t* error_word) {
  return std::make_unique<CudaBackend>(error_word);
}

}  // namespace galopp
