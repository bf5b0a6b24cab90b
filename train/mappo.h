// MAPPO for GALOPP (train/mappo.cpp reads top to bottom): rollout from VecEnv's tensors
// (same device, no host round trip per step), GAE with truncation bootstrapping from final_*
// observations, clipped surrogate averaged over agents and minibatches, value clipping and
// normalization, entropy bonus, gradient clipping, Adam with a learning-rate schedule.
// The machinery beside it: train/cuda_graphs.h, train/optimizers.h, train/profiling.h,
// train/checkpoint.h (checkpoint I/O), train/run_log.h (progress.csv, metrics.jsonl),
// train/learned_policy.h (a trained network as an evaluation policy).
#pragma once

#include <torch/torch.h>

#include <memory>
#include <string>
#include <vector>

#include "train/cuda_graphs.h"
#include "train/distributed.h"
#include "train/networks.h"
#include "train/optimizers.h"
#include "train/run_log.h"
#include "train/train_config.h"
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

// Running mean and variance of returns; the critic learns normalized returns and the
// trainer denormalizes its predictions for GAE. window 0: the moments of every return so far
// (parallel Welford); window W > 0: an exponential moving average that gives each new batch
// weight 1/W (the first batch sets the moments), so that the moments follow the returns of the
// last ~W updates: in lock-step episodes a batch holds one phase of the episode, and against
// the moments of the whole run its returns differ by ~1e-3 normalized units.
struct ValueNorm {
  torch::Tensor mean, var, count;  // float64 scalars on the device
  void init(const torch::Device& device);
  // With a collective, the batch moments are those of all ranks' x together.
  void update(const torch::Tensor& x, Collective* dist = nullptr, int window = 0);
  torch::Tensor normalize(const torch::Tensor& x) const;
  torch::Tensor denormalize(const torch::Tensor& x) const;
};

class Trainer {
 public:
  // dist: the data-parallel collective (nullptr: one process). cfg.num_envs is the total
  // over ranks; each rank steps its shard with its own slice of the env streams.
  Trainer(const EnvConfig& env_cfg, const TrainConfig& cfg, std::shared_ptr<Collective> dist = nullptr);

  // Trains to cfg.total_env_steps with progress, logs in run_dir, checkpoints; resumes
  // from run_dir/checkpoint.pt when `resume`. stop_at_env_steps > 0 ends the run early (at
  // the first update that reaches it) as an interruption would, the schedule unchanged.
  // time_limit_s > 0 ends it at the first episode boundary after that many seconds, with a
  // checkpoint and the exported policy (the learning-rate schedule is not shortened).
  // Returns true when the run ended on the time limit.
  bool train(bool resume, bool progress = true, int64_t stop_at_env_steps = 0, double time_limit_s = 0);
  // One rollout and one learning phase.
  UpdateLog update();
  // update() under the torch profiler (train: trace_update), writing its trace and tables.
  UpdateLog traced_update();

  // Checkpoint I/O (train/checkpoint.cpp).
  void save_checkpoint(const std::string& path);
  void load_checkpoint(const std::string& path);
  // The policy alone (network shape and weights), for evaluation, the executor and Python.
  void export_policy(const std::string& path);
  // The parameters of other (a network of the same shape, e.g. a loaded policy) into the
  // trainer's network.
  void load_parameters(GaloppNet other);

  GaloppNet& net() { return net_; }
  const ValueNorm& value_norm() const { return value_norm_; }
  torch::optim::Adam& optimizer() { return *optimizer_; }
  VecEnv& env() { return *env_; }
  int64_t env_steps() const { return env_steps_; }
  // The last rollout's learner rewards [K, E]: the env's, times reward_scale, plus the tail term.
  const torch::Tensor& rollout_rewards() const { return rewards_; }
  int64_t updates() const { return updates_; }
  const TrainConfig& config() const { return cfg_; }
  torch::Device device() const { return device_; }
  bool is_main_process() const { return !dist_ || dist_->rank() == 0; }

 private:
  void collect_rollout(UpdateLog& log);
  void learn(UpdateLog& log);
  // Adds this rollout's returns to the value normalizer; with a window or popart, also
  // re-expresses the rollout's predictions in the new units (and with popart rescales the
  // critic's output layer so that its denormalized predictions are unchanged).
  void update_value_norm();
  // stagger_episodes: after a reset of every env (the start, a resume), env e (global index g
  // of E in all) starts at time g T / E, so that its first episode has T - g T / E steps.
  void stagger_episode_starts();
  // stagger_episodes: the end of a rollout whose envs finish at different steps: final values
  // from each env's last finished episode (at most one per rollout, since K <= T) and the
  // finished episodes' statistics.
  void finish_staggered_rollout(UpdateLog& log);
  torch::Tensor sample_actions(const torch::Tensor& logits);
  // The network under the precision setting (bf16 autocast on CUDA), outputs in float32.
  PolicyOutput policy_forward(const torch::Tensor& obs, const torch::Tensor& state, const torch::Tensor& adj,
                              const torch::Tensor& last_action = {});
  torch::Tensor critic_forward(const torch::Tensor& obs, const torch::Tensor& state);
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
  // The minibatches of one epoch with ranks: one permutation of all ranks' samples, drawn
  // as one process draws it; this rank's indices of each, in order, and its share of each.
  std::vector<torch::Tensor> rank_minibatches(std::vector<double>& shares);
  bool use_learn_graph() const;

  EnvConfig env_cfg_;
  TrainConfig cfg_;
  std::shared_ptr<Collective> dist_;
  int local_envs_ = 0;
  torch::Device device_;
  std::unique_ptr<VecEnv> env_;
  GaloppNet net_{nullptr};
  std::unique_ptr<torch::optim::Adam> optimizer_;
  FusedAdam fused_adam_;  // adam: fused
  at::Generator gen_;
  ValueNorm value_norm_;
  double reward_scale_ = 1.0;
  double tail_scale_ = 0.0;  // reward_tail_coef x mean free cells x reward_scale
  bool bf16_ = false;  // autocast the network to bf16 (precision: bf16 on CUDA)
  int64_t env_steps_ = 0, updates_ = 0, total_updates_ = 0;
  int64_t process_updates_ = 0;  // updates run by this process (the graphs' warm-up count)
  int64_t episode_step_ = 0;     // steps into the current (lock-step) episode of every env
  // Rollout storage [K, E, ...] on the device.
  torch::Tensor obs_, state_, adj_, actions_, logp_, values_, raw_values_, rewards_, dones_, final_values_;
  torch::Tensor last_;  // [K, E, N] int32 the last actions the actors read (actor_last_action)
  torch::Tensor advantages_, returns_, targets_;
  // Learning-phase state at fixed addresses: minibatch indices, learning rate, loss sums,
  // first non-finite minibatch, minibatch counter.
  torch::Tensor mb_idx_, lr_t_, entropy_coef_t_, stats_, first_bad_, slot_;
  CudaGraphs learn_graph_;     // cuda_graph: all: [1] the minibatch
  CudaGraphs rollout_graphs_;  // [2 K]: step k's inference, then its env step
};

}  // namespace galopp
