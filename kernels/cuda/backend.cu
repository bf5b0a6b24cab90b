// The CUDA kernels: the shared rules of kernels/env_core.h run by one thread block per
// environment, behind the entry points of kernels/cuda/launch.h. Everything runs on the
// caller's stream: no allocation, no host-device copy, no synchronisation, so a step (and a
// loop of baseline + step) can be captured in a graph.
#include <cuda_runtime.h>
#include <cub/block/block_reduce.cuh>

#include <cstdlib>
#include <stdexcept>
#include <string>

#include "kernels/baselines.h"
#include "kernels/cuda/launch.h"

namespace galopp {
namespace {

constexpr int kThreads = 128;  // per environment block (reset; the default step)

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

// Threads of the block owning one environment. Phases stride their items over the block's
// threads; sync() is __syncthreads(); reduce() is CUB's block reduction; image() is the
// block's shared-memory staging of the observation images (nullptr when not staged).
template <int Threads>
struct BlockPar {
  using Reducer = cub::BlockReduce<Partials, Threads>;
  typename Reducer::TempStorage* reduce_storage;  // shared
  float* staged = nullptr;                        // shared [N, C], or nullptr

  template <class F>
  GALOPP_HD void loop(int n, F&& f) const {
#ifdef __CUDA_ARCH__
    for (int i = threadIdx.x; i < n; i += Threads) f(i);
#endif
  }
  template <class F>
  GALOPP_HD void loop2(int n_outer, int n_inner, F&& f) const {
#ifdef __CUDA_ARCH__
    for (int k = threadIdx.x; k < n_outer * n_inner; k += Threads) f(k / n_inner, k % n_inner);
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
    const Partials total = Reducer(*reduce_storage).Reduce(Partials{a, b, c}, CombinePartials{});
    if (threadIdx.x == 0) {  // the block aggregate is valid in thread 0
      s.reward = total.reward;
      s.fresh_cells = total.fresh;
      s.min_penalty = total.min_penalty;
    }
#endif
  }
  GALOPP_HD float* image() const { return staged; }
  static constexpr bool kSerialReduce = false;
};

// Lanes of the warp owning one environment (the warp-per-env kernels): phases stride their
// items over the 32 lanes; sync() is __syncwarp() (which also orders the warp's shared-memory
// accesses); reduce() shuffles down the warp; the leader is lane 0.
struct WarpPar {
  float* staged = nullptr;  // shared [N, C] of this warp's env, or nullptr
  int lane = 0;

  template <class F>
  GALOPP_HD void loop(int n, F&& f) const {
    for (int i = lane; i < n; i += 32) f(i);
  }
  template <class F>
  GALOPP_HD void loop2(int n_outer, int n_inner, F&& f) const {
    for (int k = lane; k < n_outer * n_inner; k += 32) f(k / n_inner, k % n_inner);
  }
  GALOPP_HD void sync() const {
#ifdef __CUDA_ARCH__
    __syncwarp();
#endif
  }
  GALOPP_HD bool leader() const { return lane == 0; }
  GALOPP_HD void reduce(EnvScratch& s, double a, double b, float c) const {
#ifdef __CUDA_ARCH__
    for (int off = 16; off > 0; off >>= 1) {
      a += __shfl_down_sync(0xffffffffu, a, off);
      b += __shfl_down_sync(0xffffffffu, b, off);
      c = fminf(c, __shfl_down_sync(0xffffffffu, c, off));
    }
    if (lane == 0) {
      s.reward = a;
      s.fresh_cells = b;
      s.min_penalty = c;
    }
#endif
  }
  GALOPP_HD float* image() const { return staged; }
  static constexpr bool kSerialReduce = false;
};

// Mapping: block per environment (grid = E), kThreads threads striding over agents, cells
// and observation pixels; the env's scratch in shared memory.
__global__ void __launch_bounds__(kThreads) reset_kernel(EnvDims d, EnvPtrs p, const uint8_t* mask) {
  __shared__ EnvScratch s;
  __shared__ typename BlockPar<kThreads>::Reducer::TempStorage reduce_storage;
  if (mask != nullptr && mask[blockIdx.x] == 0) return;  // the whole block leaves: no barrier is skipped
  reset_env(BlockPar<kThreads>{&reduce_storage}, EnvView{d, p, static_cast<int>(blockIdx.x)}, s, true);
}

// Mapping: block of Threads per environment (grid = E); cells, then observation pixels,
// strided over the threads; serial graph and statistics phases on thread 0. Staged: the
// cell phase also writes every agent's observation image [N, C] (staleness, or -1 on
// obstacles) into dynamic shared memory, so the observation pass reads neither the maps
// nor the obstacles from global memory again. MinBlocks > 0 caps the registers so that
// many blocks fit on an SM. An env with an invalid action is not stepped; the first one
// found is recorded in error_word [flag, env, agent, value].
template <int Threads, int MinBlocks, bool Staged>
__global__ void __launch_bounds__(Threads, MinBlocks) step_kernel(EnvDims d, EnvPtrs p, int32_t* error_word) {
  __shared__ EnvScratch s;
  __shared__ typename BlockPar<Threads>::Reducer::TempStorage reduce_storage;
  extern __shared__ float staged_images[];
  const int e = static_cast<int>(blockIdx.x);
  const bool ok = step_env(BlockPar<Threads>{&reduce_storage, Staged ? staged_images : nullptr}, EnvView{d, p, e}, s);
  if (!ok && threadIdx.x == 0 && atomicCAS(error_word, 0, 1) == 0) {
    error_word[1] = e;
    error_word[2] = s.bad_action;
    error_word[3] = p.actions[static_cast<int64_t>(e) * d.num_agents + s.bad_action];
  }
}

// Mapping: warp per environment, Warps environments per block (grid = ceil(E / Warps)); cells,
// then observation pixels, strided over the warp's 32 lanes; serial phases on lane 0, so a
// serial phase idles one warp, not a block, and no phase waits on a block barrier. Staged:
// each warp's env has its own [N, C] images in the block's dynamic shared memory. A warp past
// the last env leaves at once (it shares no barrier with the others).
template <int Warps, int MinBlocks, bool Staged>
__global__ void __launch_bounds__(32 * Warps, MinBlocks) warp_step_kernel(EnvDims d, EnvPtrs p, int32_t* error_word) {
  __shared__ EnvScratch scratch[Warps];
  extern __shared__ float staged_images[];
  const int warp = static_cast<int>(threadIdx.x) / 32;
  const int e = static_cast<int>(blockIdx.x) * Warps + warp;
  if (e >= d.num_envs) return;
  EnvScratch& s = scratch[warp];
  WarpPar par;
  par.lane = static_cast<int>(threadIdx.x) % 32;
  par.staged = Staged ? staged_images + static_cast<int64_t>(warp) * d.num_agents * d.cells() : nullptr;
  const bool ok = step_env(par, EnvView{d, p, e}, s);
  if (!ok && par.lane == 0 && atomicCAS(error_word, 0, 1) == 0) {
    error_word[1] = e;
    error_word[2] = s.bad_action;
    error_word[3] = p.actions[static_cast<int64_t>(e) * d.num_agents + s.bad_action];
  }
}

using StepKernel = void (*)(EnvDims, EnvPtrs, int32_t*);

// The step kernels to choose from (by name; the first is the default, the fastest measured:
// docs/PERF.md). The fallback below needs a global-memory kernel with the default's threads
// and register cap.
struct StepVariant {
  const char* name;
  StepKernel kernel;
  int threads;
  bool staged;
  int min_blocks;
  int envs_per_block = 1;  // 1: a block per env; > 1: a warp per env
};
const StepVariant kStepVariants[] = {
    {"staged128b10", step_kernel<128, 10, true>, 128, true, 10},
    {"global128b10", step_kernel<128, 10, false>, 128, false, 10},
    {"warp4staged", warp_step_kernel<4, 8, true>, 128, true, 8, 4},
    {"warp4global", warp_step_kernel<4, 8, false>, 128, false, 8, 4},
};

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

// Bytes of one env's observation images [N, C] (float) staged in shared memory.
int64_t image_bytes(const EnvDims& d) {
  return static_cast<int64_t>(d.num_agents) * d.cells() * static_cast<int64_t>(sizeof(float));
}

// The static shared memory of a staged block beside its images (scratch, reduction storage).
constexpr int kStaticSmem = 4096;
static_assert(4 * sizeof(EnvScratch) <= kStaticSmem, "the warp kernels keep 4 envs' scratch beside their images");

// The variant that steps envs of these dimensions: a staged one falls back to global memory
// when the images do not fit in a block's shared memory, and also when fewer than
// stage_min_blocks (8) such blocks fit on a multiprocessor: there the images' shared memory,
// not the work, bounds the envs an SM steps at once. Staged wherever they fit, images of 115 KB
// (one block per SM: 30 x 30 with N = 32, 60 x 60 with N = 8, 120 x 120 with N = 2) stepped at
// 2.7-3.9% of the copy bandwidth on an H200, 5-6x slower than in global memory; 8 blocks is the
// smallest bound that keeps no such point (docs/results/perf/env_scaling).
const StepVariant& step_variant(const CudaStepKernel& k, const EnvDims& d) {
  const StepVariant& chosen = kStepVariants[k.index];
  const int64_t images = image_bytes(d) * chosen.envs_per_block, staged_block = images + kStaticSmem;
  const bool fits = images <= k.max_dynamic_smem && staged_block * k.stage_min_blocks <= k.smem_per_sm;
  if (!chosen.staged || fits) return chosen;
  for (const auto& v : kStepVariants) {
    if (!v.staged && v.threads == chosen.threads && v.min_blocks == chosen.min_blocks &&
        v.envs_per_block == chosen.envs_per_block)
      return v;
  }
  for (const auto& v : kStepVariants) {
    if (!v.staged) return v;
  }
  return chosen;
}

}  // namespace

std::vector<std::string> cuda_step_kernel_names() {
  std::vector<std::string> names;
  for (const auto& v : kStepVariants) names.push_back(v.name);
  return names;
}

CudaStepKernel choose_cuda_step_kernel(const std::string& name) {
  CudaStepKernel k;
  k.index = -1;
  for (int i = 0; i < static_cast<int>(sizeof kStepVariants / sizeof kStepVariants[0]); ++i) {
    if (name == kStepVariants[i].name) k.index = i;
  }
  if (k.index < 0) {
    std::string names;
    for (const auto& v : kStepVariants) names += std::string(names.empty() ? "" : ", ") + v.name;
    throw std::invalid_argument("step kernel '" + name + "': expected one of " + names);
  }
  int device = 0;
  cudaGetDevice(&device);
  cudaDeviceGetAttribute(&k.max_dynamic_smem, cudaDevAttrMaxSharedMemoryPerBlockOptin, device);
  cudaDeviceGetAttribute(&k.smem_per_sm, cudaDevAttrMaxSharedMemoryPerMultiprocessor, device);
  k.max_dynamic_smem -= kStaticSmem;  // leave room for the static shared memory
  if (const char* b = std::getenv("GALOPP_CUDA_STAGE_MIN_BLOCKS"); b && *b) {
    k.stage_min_blocks = std::atoi(b);
    if (k.stage_min_blocks < 1 || k.stage_min_blocks > 64) {
      throw std::invalid_argument(std::string("GALOPP_CUDA_STAGE_MIN_BLOCKS=") + b + ": expected an integer in 1..64");
    }
  }
  for (const auto& v : kStepVariants) {
    if (v.staged) cudaFuncSetAttribute(v.kernel, cudaFuncAttributeMaxDynamicSharedMemorySize, k.max_dynamic_smem);
  }
  check_launch("step kernel attributes");
  return k;
}

void launch_reset(const EnvDims& d, const EnvPtrs& p, const uint8_t* mask, void* stream) {
  reset_kernel<<<d.num_envs, kThreads, 0, static_cast<cudaStream_t>(stream)>>>(d, p, mask);
  check_launch("reset_kernel");
}

void launch_step(const CudaStepKernel& kernel, const EnvDims& d, const EnvPtrs& p, int32_t* error_word, void* stream) {
  const StepVariant& v = step_variant(kernel, d);
  const size_t smem = v.staged ? static_cast<size_t>(image_bytes(d) * v.envs_per_block) : 0;
  const unsigned blocks = static_cast<unsigned>((d.num_envs + v.envs_per_block - 1) / v.envs_per_block);
  v.kernel<<<blocks, v.threads, smem, static_cast<cudaStream_t>(stream)>>>(d, p, error_word);
  check_launch("step_kernel");
}

void launch_baseline(Baseline kind, const EnvDims& d, const EnvPtrs& p, int32_t* out, void* stream) {
  const auto s = static_cast<cudaStream_t>(stream);
  if (kind == kBaselineRSEC) {
    env_baseline_kernel<<<(d.num_envs + 127) / 128, 128, 0, s>>>(kind, d, p, out);
  } else {
    const int64_t n = static_cast<int64_t>(d.num_envs) * d.num_agents;
    agent_baseline_kernel<<<static_cast<unsigned>((n + 127) / 128), 128, 0, s>>>(kind, d, p, out);
  }
  check_launch("baseline kernel");
}

void launch_policy_noise(const EnvDims& d, const EnvPtrs& p, float* out, void* stream) {
  const int64_t n = static_cast<int64_t>(d.num_envs) * d.num_agents * kNumActions;
  policy_noise_kernel<<<static_cast<unsigned>((n + 255) / 256), 256, 0, static_cast<cudaStream_t>(stream)>>>(d, p, out);
  check_launch("policy_noise_kernel");
}

}  // namespace galopp
