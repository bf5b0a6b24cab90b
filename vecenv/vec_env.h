// VecEnv: E environments stepped in one call, on the CPU or a CUDA device.
//
// The contract with the learner is the list of buffers below (Madrona style): each is a
// torch tensor allocated once on the env's device and written in place by every step; the
// learner reads them directly (no copies) and hands actions in as an int32 [E, N] tensor.
#pragma once

#include <torch/torch.h>

#include <array>
#include <memory>
#include <string>

#include "kernels/baselines.h"
#include "vecenv/backend.h"
#include "vecenv/config.h"
#include "vecenv/maps.h"

namespace galopp {

enum class Buffer : int {
  kObs,             // [E, N, 2, g, g] float32: local map, mini-map (SPEC 8)
  kState,           // [E, N, 6] float32: Kalman mu_r, mu_c, S00, S01, S10, S11 (raw)
  kAdjacency,       // [E, N, N] uint8, no self loops
  kLocalized,       // [E, N] uint8
  kIsAnchor,        // [E, N] uint8
  kPosition,        // [E, N, 2] int32 true cell (row, col)
  kReward,          // [E] float32 shared team reward of the last step
  kDone,            // [E] uint8 the last step ended an episode (time limit, a truncation)
  kT,               // [E] int32 time of the last step (T on the finishing step)
  kFinalObs,        // [E, N, 2, g, g] float32 last observation of a finished episode
  kFinalState,      // [E, N, 6] float32
  kFinalAdjacency,  // [E, N, N] uint8
  kFinalLocalized,  // [E, N] uint8
  kEpisodeStats,    // [E, 6] float64 last finished episode: see galopp::Stat
  kEpisodesDone,    // [E] int32 finished episodes
  kActions,         // [E, N] int32 the action buffer step() reads by default
  kPenalty,         // [E, H, W] float32 ground-truth penalty R (<= 0)
  kAgentMaps,       // [E, N, H, W] float32 agent maps M_i
  kMapId,           // [E] int32 pool index of each env's current map
  kEpisode,         // [E] int32 episode counter of each env (random stream address)
  kRunningStats,    // [E, 6] float64 statistics of the running episode
  kCount
};

const char* buffer_name(Buffer b);

class VecEnv {
 public:
  // num_threads: CPU worker threads (0: all cores); ignored on CUDA.
  // env_offset: global index of env 0 when the batch is one shard of a larger one (the
  // random streams are addressed by global index, so shards reproduce the whole).
  // stream_envs > 0: env e draws the random stream of env e % stream_envs, so that copies of
  // stream_envs envs laid out one block after another (vecenv/planner.h) step exactly as their
  // originals; 0: every env its own.
  VecEnv(const EnvConfig& config, int num_envs, uint64_t seed, torch::Device device = torch::kCPU, int num_threads = 0,
         int env_offset = 0, int stream_envs = 0);
  ~VecEnv();

  // Resets every environment to a new episode (episode counters advance after the first).
  void reset();
  // Resets the environments where mask (bool or uint8 [E] on the env's device) is set: each
  // starts its next episode (its counter advances by one), exactly as the same env of a
  // full reset would; the others are untouched and go on with their episodes. Episodes then
  // end at different steps (each env keeps its own t). Reads the mask on the device: no
  // host copy, no synchronisation.
  void reset(const torch::Tensor& mask);
  // Restarts every environment at the start of its current episode counter (Buffer::kEpisode)
  // without advancing it: resuming from a checkpoint taken at an episode boundary.
  void restart_episodes();
  // Steps with actions (int32 [E, N] on the env's device), read in place: no copy.
  void step(const torch::Tensor& actions);
  // Steps with the env's own action buffer (Buffer::kActions).
  void step();
  // Writes the baseline's actions into `out` (int32 [E, N] on the device; default: the
  // env's action buffer).
  void baseline_actions(Baseline kind, torch::Tensor out = {});
  // Gumbel noise [E, N, 5] for sampling a learned policy at the current state, from each
  // env's random stream (argmax(logits + noise) samples softmax(logits)). Written in place
  // into a buffer the env owns.
  const torch::Tensor& policy_noise();
  // CUDA: raises (and clears) an invalid-action error recorded on the device since the last
  // check. Synchronizes. CPU: nothing to check (errors are raised by step itself).
  void check_errors();

  const torch::Tensor& buffer(Buffer b) const { return buffers_[static_cast<int>(b)]; }
  const torch::Tensor& obs() const { return buffer(Buffer::kObs); }
  const torch::Tensor& state() const { return buffer(Buffer::kState); }
  const torch::Tensor& adjacency() const { return buffer(Buffer::kAdjacency); }
  const torch::Tensor& reward() const { return buffer(Buffer::kReward); }
  const torch::Tensor& done() const { return buffer(Buffer::kDone); }
  const torch::Tensor& actions() const { return buffer(Buffer::kActions); }

  const EnvConfig& config() const { return config_; }
  const EnvDims& dims() const { return dims_; }
  const MapPool& pool() const { return pool_; }
  torch::Device device() const { return device_; }
  int num_envs() const { return dims_.num_envs; }
  int num_agents() const { return dims_.num_agents; }
  int num_threads() const { return backend_->num_threads(); }
  // Device bytes held by the env's buffers and pool.
  int64_t memory_bytes() const;

 private:
  EnvPtrs pointers(const int32_t* actions) const;
  void check_actions(const torch::Tensor& actions) const;
  void* stream() const;

  EnvConfig config_;
  EnvDims dims_;
  MapPool pool_;
  torch::Device device_;
  std::array<torch::Tensor, static_cast<int>(Buffer::kCount)> buffers_;
  // Pool and tap tables on the device.
  torch::Tensor pool_obstacles_, pool_decay_, pool_free_cells_, pool_free_count_, pool_fov_, taps_r_, taps_c_;
  torch::Tensor error_word_;  // CUDA: [4] int32 flag, env, agent, value
  torch::Tensor noise_;       // [E, N, 5] float32 policy noise
  std::unique_ptr<Backend> backend_;
  bool started_ = false;
};

}  // namespace galopp
