// MAPPO for GALOPP (train/mappo.cpp reads top to bottom): rollout from VecEnv's tensors
// (same device, no host round trip per step), GAE with truncation bootstrapping from final_*
// observations, clipped surrogate averaged over agents and minibatches, value clipping and
// normalization, entropy bonus, gradient clipping, Adam with a learning-rate schedule.
// The pieces around it, each in its own file:
//   train/runner.h       the run loop: budget, logs, checkpoints, marks, keep_best, time limit;
//   train/checkpoint.h   checkpoint.pt and policy.pt, as functions over a Trainer;
//   train/value_norm.h   the critic's value normalizer;
//   train/cuda_graphs.h  the rollout's and the minibatch's CUDA graphs;
//   train/distributed.h  the data-parallel process group;
//   train/optimizers.h   Adam's fused and foreach steps;
//   train/run_log.h      the per-update diagnostics (UpdateLog) and their files.
#pragma once

#include <torch/torch.h>

#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "train/cuda_graphs.h"
#include "train/distributed.h"
#include "train/networks.h"
#include "train/optimizers.h"
#include "train/rollout_buffers.h"
#include "train/run_log.h"
#include "train/train_config.h"
#include "train/value_norm.h"
#include "vecenv/vec_env.h"

namespace galopp {

// GAE(gamma, lambda) over a rollout. rewards, values, dones, final_values: [K, E];
// last_value: [E] value of the observation after the last step. Where dones[k] = 1 the
// episode was truncated by the time limit: the step bootstraps from final_values[k] (the
// value of the finished episode's last observation) and the trace stops there.
torch::Tensor compute_gae(const torch::Tensor& rewards, const torch::Tensor& values, const torch::Tensor& dones,
                          const torch::Tensor& final_values, const torch::Tensor& last_value, double gamma,
                          double lambda);

struct PpoLoss {
  torch::Tensor total, policy, value, entropy;  // scalars
  torch::Tensor approx_kl, clipfrac;            // diagnostics (no grad)
};

// The PPO objective of one minibatch. logp, old_logp: [B, N] (log-prob of the taken action
// per agent); advantages: [B] team advantages broadcast over agents; values, old_values,
// targets: [B] in the critic's (normalized) units; entropy: [B, N]. entropy_coef: a scalar
// tensor (the scheduled coefficient, read on the device); undefined: cfg.entropy_coef.
PpoLoss ppo_loss(const torch::Tensor& logp, const torch::Tensor& old_logp, const torch::Tensor& advantages,
                 const torch::Tensor& values, const torch::Tensor& old_values, const torch::Tensor& targets,
                 const torch::Tensor& entropy, const TrainConfig& cfg, const torch::Tensor& entropy_coef = {});

class Trainer {
 public:
  // dist: the data-parallel collective (nullptr: one process). cfg.num_envs is the total
  // over ranks; each rank steps its shard with its own slice of the env streams.
  Trainer(const EnvConfig& env_cfg, const TrainConfig& cfg, std::shared_ptr<Collective> dist = nullptr);

  // One rollout and one learning phase.
  UpdateLog update();

  // The state a checkpoint holds (train/checkpoint.h).
  GaloppNet& net() { return net_; }
  const GaloppNet& net() const { return net_; }
  ValueNorm& value_norm() { return value_norm_; }
  const ValueNorm& value_norm() const { return value_norm_; }
  torch::optim::Adam& optimizer() { return *optimizer_; }
  at::Generator& generator() { return gen_; }
  VecEnv& env() { return *env_; }
  int64_t env_steps() const { return env_steps_; }
  int64_t updates() const { return updates_; }
  // Steps into the current episode of the run's clock (0: at an episode boundary, where
  // checkpoints are taken).
  int64_t episode_step() const { return episode_step_; }
  // After a checkpoint's state has been loaded into the network, optimizer, value normalizer,
  // generator and the envs' episode counters: the counters it saved, the envs restarted at
  // an episode boundary and every captured graph dropped.
  void resume_at(int64_t env_steps, int64_t updates);

  // The pieces of update() that train/multi_run.h interleaves across runs (update() is
  // begin_update, collect, begin_learning, per epoch next_epoch, per minibatch
  // minibatch_inputs / minibatch_loss / backward / minibatch_step, end_learning, end_update).
  struct MinibatchInputs {
    torch::Tensor obs, state, adj, last;  // [mb, N, 2, g, g], [mb, N, 6], [mb, N, N], [mb, N] (or none)
  };
  void collect(UpdateLog& log);
  void begin_learning(UpdateLog& log);
  Minibatches next_epoch();
  MinibatchInputs minibatch_inputs(const torch::Tensor& idx);
  // The minibatch's normalized advantages (with ranks, the moments of the global minibatch).
  torch::Tensor minibatch_advantages(const torch::Tensor& idx);
  // The PPO objective of minibatch idx from the network's outputs on minibatch_inputs(idx).
  PpoLoss minibatch_loss(const torch::Tensor& idx, const torch::Tensor& advantages, const PolicyOutput& out);
  // After the backward: the gradients (reduced over ranks), clipped, Adam's step, the logged sums.
  void minibatch_step(const PpoLoss& loss, bool any, double weight);
  // On the host after each minibatch step (replayed or not).
  void after_minibatch() { adam_->after_step(); }
  void end_learning(UpdateLog& log, int minibatch_steps);
  // The update's counters and speed, started at `start`, learning from `learn_start`.
  void end_update(UpdateLog& log, std::chrono::steady_clock::time_point start,
                  std::chrono::steady_clock::time_point learn_start);
  // The network under the precision setting (bf16 autocast on CUDA), outputs in float32.
  PolicyOutput policy_forward(const torch::Tensor& obs, const torch::Tensor& state, const torch::Tensor& adj,
                              const torch::Tensor& last_action = {});
  bool bf16() const { return bf16_; }
  // Whether this update's learning phase replays a graph (cuda_graph: all, one process, after
  // this process's first update), and the minibatch indices such a graph reads.
  bool learns_graphed() const;
  torch::Tensor& graph_indices() { return mb_idx_; }

  // The last rollout's learner rewards [K, E]: the env's, times reward_scale, plus the tail term.
  const torch::Tensor& rollout_rewards() const { return ro_.rewards; }
  const EnvConfig& env_config() const { return env_cfg_; }
  const TrainConfig& config() const { return cfg_; }
  torch::Device device() const { return device_; }
  bool is_main_process() const { return !dist_ || dist_->rank() == 0; }
  Collective* collective() const { return dist_.get(); }

 private:
  void collect_rollout(UpdateLog& log);
  void learn(UpdateLog& log);
  // stagger_episodes: after a reset of every env (the start, a resume), env e (global index g
  // of E in all) starts at time g T / E, so that its first episode has T - g T / E steps.
  void stagger_episode_starts();
  // The end of a rollout's step k: dones, final values and the finished episodes' statistics
  // when every env finishes at once (lock step).
  void finish_lock_step(int k, bool boundary, double& returns, double& disconnection, UpdateLog& log);
  // stagger_episodes: the end of a rollout whose envs finish at different steps: final values
  // from each env's last finished episode (at most one per rollout, since K <= T) and the
  // finished episodes' statistics.
  void finish_staggered_rollout(UpdateLog& log);
  torch::Tensor sample_actions(const torch::Tensor& logits);
  // The critic's prediction in return units (denormalized when value_norm).
  torch::Tensor value(const torch::Tensor& obs, const torch::Tensor& state);
  double current_lr() const;
  double current_entropy_coef() const;
  // The rollout's step k: inference (observations into the buffers, the policy, the
  // sampled actions into the env) and the env step (with its reward). With cuda_graph each
  // phase is captured once as a CUDA graph and replayed.
  void rollout_inference(int k);
  void rollout_env_step(int k);
  bool use_graphs() const;
  // One minibatch of the learning phase (graph-capturable; cuda_graph: all captures it).
  // weight: this rank's share of the global minibatch (its samples / the minibatch's), 1
  // in one process; a rank may hold none of a minibatch's samples (weight 0).
  void learn_minibatch(const torch::Tensor& idx, double weight = 1.0);

  EnvConfig env_cfg_;
  TrainConfig cfg_;
  std::shared_ptr<Collective> dist_;
  int local_envs_ = 0;
  torch::Device device_;
  std::unique_ptr<VecEnv> env_;
  GaloppNet net_{nullptr};
  std::unique_ptr<torch::optim::Adam> optimizer_;
  std::unique_ptr<GuardedAdam> adam_;  // the learning phase's steps on optimizer_
  at::Generator gen_;
  ValueNorm value_norm_;
  double reward_scale_ = 1.0;
  double tail_scale_ = 0.0;  // reward_tail_coef x mean free cells x reward_scale
  bool bf16_ = false;        // autocast the network to bf16 (precision: bf16 on CUDA)
  int64_t env_steps_ = 0, updates_ = 0, total_updates_ = 0;
  int64_t process_updates_ = 0;  // updates run by this process (the graphs' warm-up count)
  int64_t episode_step_ = 0;     // steps into the current (lock-step) episode of every env
  RolloutBuffers ro_;
  // Learning-phase inputs at fixed addresses (a graph reads them): minibatch indices, the
  // scheduled entropy coefficient.
  torch::Tensor mb_idx_, entropy_coef_t_;
  GraphedPhases rollout_graphs_;  // 2 K phases: step k's inference, then its env step
  GraphedPhases learn_graph_;     // cuda_graph: all: the minibatch step
};

}  // namespace galopp
