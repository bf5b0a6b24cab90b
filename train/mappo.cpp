// MAPPO for GALOPP, top to bottom:
//   1. set-up: the env shard, the network, Adam, the rollout buffers;
//   2. the rollout: K steps of every env (policy, sampled actions, env step) into buffers;
//   3. returns and advantages: GAE with truncation bootstrapping;
//   4. the PPO objective;
//   5. the learning phase: epochs x minibatches of the clipped objective, clipping, Adam;
//   6. the update: one rollout and one learning phase.
// The run loop that calls update() is train/runner.cpp; the machinery is named in mappo.h.
#include "train/mappo.h"

#include <ATen/record_function.h>
#include <c10/core/DeviceGuard.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>

#include "common/errors.h"
#include "train/device.h"
#include "train/learned_policy.h"
#include "train/profiling.h"

namespace galopp {

// ---- 1. Set-up -------------------------------------------------------------------------------
Trainer::Trainer(const EnvConfig& env_cfg, const TrainConfig& cfg, std::shared_ptr<Collective> dist)
    : env_cfg_(env_cfg),
      cfg_(cfg),
      dist_(std::move(dist)),
      device_(resolve_device(cfg.device, dist_ ? dist_->local_rank() : 0)) {
  cfg_.validate("Trainer");
  const c10::DeviceGuard guard(device_);
  const int world = dist_ ? dist_->world_size() : 1, rank = dist_ ? dist_->rank() : 0;
  check_run_shape(cfg_, env_cfg_.episode_length, world);
  local_envs_ = cfg_.num_envs / world;
  torch::manual_seed(cfg_.seed);
  if (device_.is_cuda()) {  // process-wide: TF32 tensor cores for float32 matmuls unless fp32
    at::globalContext().setFloat32MatmulPrecision(cfg_.precision == "fp32" ? "highest" : "high");
    bf16_ = cfg_.precision == "bf16";
    at::globalContext().setBenchmarkCuDNN(cfg_.cudnn_benchmark);
  }
  env_ = std::make_unique<VecEnv>(env_cfg_, local_envs_, cfg_.seed, device_, cfg_.num_threads, rank * local_envs_);
  if (cfg_.stagger_episodes) stagger_episode_starts();
  const EnvDims& d = env_->dims();
  net_ = GaloppNet(net_shape(cfg_, d, device_.is_cuda()));
  net_->to(device_);
  if (dist_) {  // same seed gives the same initialization; make it certain
    auto params = net_->parameters();
    dist_->broadcast(params, 0);
  }
  optimizer_ = std::make_unique<torch::optim::Adam>(net_->parameters(), torch::optim::AdamOptions(cfg_.lr).eps(1e-5));
  adam_ = std::make_unique<GuardedAdam>(*optimizer_, cfg_.adam == "fused", cfg_.max_grad_norm, device_);
  // The run's own stream of minibatch permutations, continuing the default generator after
  // the initialization (so a run is what it was with the default one), so that runs trained
  // side by side in one process (train/multi_run.h) draw independently.
  gen_ = at::globalContext().defaultGenerator(device_).clone();
  value_norm_.init(device_);
  const auto& free_cells = env_->pool().free_count;
  reward_scale_ = learner_reward_scale(cfg_, free_cells, env_cfg_.map);
  const double mean_free = std::accumulate(free_cells.begin(), free_cells.end(), 0.0) / free_cells.size();
  tail_scale_ = cfg_.reward_tail_coef * mean_free * reward_scale_;
  const int64_t per_update = static_cast<int64_t>(cfg_.num_envs) * cfg_.rollout_steps;
  total_updates_ = std::max<int64_t>(1, (cfg_.total_env_steps + per_update - 1) / per_update);

  const int64_t K = cfg_.rollout_steps, E = local_envs_, N = d.num_agents, g = d.window;
  ro_.allocate(K, E, N, g, cfg_.actor_last_action, device_);
  mb_idx_ = torch::zeros({K * E / cfg_.minibatches}, torch::dtype(torch::kInt64).device(device_));
  entropy_coef_t_ = torch::full({}, cfg_.entropy_coef, torch::dtype(torch::kFloat32).device(device_));
}

double Trainer::current_lr() const {
  if (cfg_.lr_schedule == "constant") return cfg_.lr;
  return cfg_.lr * std::max(0.0, 1.0 - static_cast<double>(updates_) / total_updates_);
}

double Trainer::current_entropy_coef() const {
  if (cfg_.entropy_schedule == "constant") return cfg_.entropy_coef;
  const double f = std::min(1.0, static_cast<double>(updates_) / total_updates_);
  return cfg_.entropy_coef + f * (cfg_.entropy_coef_final - cfg_.entropy_coef);
}

torch::Tensor Trainer::sample_actions(const torch::Tensor& logits) {
  // Gumbel-max: argmax(logits + Gumbel noise) is a sample of softmax(logits). The noise
  // comes from each env's counter-based stream, so samples do not depend on how the envs
  // are split across processes.
  return (logits + env_->policy_noise()).argmax(-1);
}

PolicyOutput Trainer::policy_forward(const torch::Tensor& obs, const torch::Tensor& state, const torch::Tensor& adj,
                                     const torch::Tensor& last_action) {
  AutocastScope autocast(bf16_);
  const auto out = net_->forward(obs, state, adj, last_action);
  return {out.logits.to(torch::kFloat32), out.value.to(torch::kFloat32)};
}

torch::Tensor Trainer::value(const torch::Tensor& obs, const torch::Tensor& state) {
  torch::Tensor v;
  {
    AutocastScope autocast(bf16_);
    v = net_->critic_value(net_->embed(obs, state)).to(torch::kFloat32);
  }
  return cfg_.value_norm ? value_norm_.denormalize(v) : v;
}

void Trainer::resume_at(int64_t env_steps, int64_t updates) {
  env_steps_ = env_steps;
  updates_ = updates;
  rollout_graphs_.clear();  // captured against the state before the load
  adam_->reset();
  learn_graph_.clear();
  env_->restart_episodes();
  // Staggered starts again: a resumed run's envs restart their episodes, spread as at the start
  // (so a staggered run's resume is not bit-exact: the running episodes are not saved).
  if (cfg_.stagger_episodes) stagger_episode_starts();
  episode_step_ = 0;
}

// ---- 2. The rollout --------------------------------------------------------------------------
// One rollout step in two phases with fixed addresses (rollout buffers at k, the env's
// buffers, the network's parameters, the value normalizer), so each can be a CUDA graph.
void Trainer::rollout_inference(int k) {
  ro_.obs[k].copy_(env_->obs());
  ro_.state[k].copy_(env_->state());
  ro_.adj[k].copy_(env_->adjacency());
  if (cfg_.actor_last_action) ro_.last[k].copy_(last_actions(*env_));
  const auto out =
      policy_forward(ro_.obs[k], ro_.state[k], ro_.adj[k], cfg_.actor_last_action ? ro_.last[k] : torch::Tensor());
  const auto a = sample_actions(out.logits);
  ro_.actions[k].copy_(a);
  ro_.logp[k].copy_(torch::log_softmax(out.logits, -1).gather(-1, a.unsqueeze(-1)).squeeze(-1));
  ro_.raw_values[k].copy_(out.value);
  ro_.values[k].copy_(cfg_.value_norm ? value_norm_.denormalize(out.value) : out.value);
  env_->actions().copy_(a);
}

void Trainer::rollout_env_step(int k) {
  env_->step();
  ro_.rewards[k].copy_(env_->reward() * reward_scale_);
  if (tail_scale_ > 0) {  // reward_tail_coef: the stalest cell's R, weighted as c x (free cells) cells
    // An env that has just finished holds its next episode's fresh map here: no term at that step.
    ro_.rewards[k].add_(std::get<0>(env_->buffer(Buffer::kPenalty).flatten(1).min(1)), tail_scale_);
  }
  if (cfg_.stagger_episodes) ro_.dones[k].copy_(env_->done());  // envs finish at their own steps
}

void Trainer::stagger_episode_starts() {
  const int64_t T = env_cfg_.episode_length, E = cfg_.num_envs, first = env_->dims().env_offset;
  const auto g = torch::arange(first, first + local_envs_, torch::kInt64);  // the envs' global indices
  env_->buffer(Buffer::kT).copy_((g * T / E).to(torch::kInt32));
}

void Trainer::finish_lock_step(int k, bool boundary, double& returns, double& disconnection, UpdateLog& log) {
  if (!boundary) {
    ro_.dones[k].zero_();
    ro_.final_values[k].zero_();
    return;
  }
  ro_.dones[k].fill_(1.0f);  // every env finishes now: episodes run in lock step
  ro_.final_values[k].copy_(value(env_->buffer(Buffer::kFinalObs), env_->buffer(Buffer::kFinalState)));
  auto stats = env_->buffer(Buffer::kEpisodeStats).mean(0).cpu();
  if (dist_) stats = sum_over_ranks(dist_.get(), stats) / dist_->world_size();  // equal shards
  returns += stats[kStatReturn].item<double>();
  disconnection += stats[kStatDisconnected].item<double>();
  ++log.episodes;
}

void Trainer::finish_staggered_rollout(UpdateLog& log) {
  const auto fv = value(env_->buffer(Buffer::kFinalObs), env_->buffer(Buffer::kFinalState));
  ro_.final_values.copy_(ro_.dones * fv.unsqueeze(0));
  const auto finished = std::get<0>(ro_.dones.max(0)).to(torch::kFloat64);  // [E]: an episode ended in this rollout
  const auto stats = env_->buffer(Buffer::kEpisodeStats);                   // [E, 6]: each env's last finished one
  const auto h =
      sum_over_ranks(dist_.get(), torch::cat({(stats * finished.unsqueeze(1)).sum(0), finished.sum().unsqueeze(0)}))
          .cpu();
  const double count = h[kNumStats].item<double>();
  if (count > 0) {
    log.episodes = 1;  // the mean over the envs that finished: one row of the log
    log.episode_return = h[kStatReturn].item<double>() / count;
    log.disconnection_pct = h[kStatDisconnected].item<double>() / count;
  }
}

bool Trainer::use_graphs() const { return CudaGraphs::wanted(cfg_.cuda_graph, cfg_.precision, device_.is_cuda()); }

void Trainer::collect_rollout(UpdateLog& log) {
  torch::NoGradGuard no_grad;
  net_->eval();
  PhaseClock clock{cfg_.profile, device_.is_cuda()};
  const int T = env_cfg_.episode_length;
  double returns = 0, disconnection = 0;
  // With cuda_graph, this process's first update runs eagerly as warm-up, also after a
  // resume; the second captures each step k's two phases as graphs; later ones replay.
  const bool graphed = use_graphs() && process_updates_ > 0;
  rollout_graphs_.start_round();
  for (int k = 0; k < cfg_.rollout_steps; ++k) {
    rollout_graphs_.run(graphed, [&] { rollout_inference(k); });
    log.inference_s += clock.lap();
    rollout_graphs_.run(graphed, [&] { rollout_env_step(k); });
    log.env_s += clock.lap();
    const bool boundary = ++episode_step_ == T;  // the run's episode clock: checkpoints fall on it
    if (boundary) episode_step_ = 0;
    // Staggered: dones came from the env; final values at the rollout's end.
    if (!cfg_.stagger_episodes) finish_lock_step(k, boundary, returns, disconnection, log);
  }
  if (cfg_.stagger_episodes) finish_staggered_rollout(log);
  const auto last_value = value(env_->obs(), env_->state());
  ro_.advantages.copy_(
      compute_gae(ro_.rewards, ro_.values, ro_.dones, ro_.final_values, last_value, cfg_.gamma, cfg_.gae_lambda));
  ro_.returns.copy_(ro_.advantages + ro_.values);
  if (log.episodes > 0 && !cfg_.stagger_episodes) {
    log.episode_return = returns / log.episodes;
    log.disconnection_pct = disconnection / log.episodes;
  }
}

// ---- 3. Returns and advantages ---------------------------------------------------------------
torch::Tensor compute_gae(const torch::Tensor& rewards, const torch::Tensor& values, const torch::Tensor& dones,
                          const torch::Tensor& final_values, const torch::Tensor& last_value, double gamma,
                          double lambda) {
  const int64_t K = rewards.size(0);
  auto adv = torch::empty_like(rewards);
  auto running = torch::zeros_like(last_value);
  for (int64_t k = K - 1; k >= 0; --k) {
    const auto next_value = k == K - 1 ? last_value : values[k + 1];
    const auto alive = 1.0 - dones[k];
    // Truncation: bootstrap from the finished episode's last observation, cut the trace.
    const auto bootstrap = alive * next_value + dones[k] * final_values[k];
    const auto delta = rewards[k] + gamma * bootstrap - values[k];
    running = delta + gamma * lambda * alive * running;
    adv[k] = running;
  }
  return adv;
}

// ---- 4. The PPO objective --------------------------------------------------------------------
PpoLoss ppo_loss(const torch::Tensor& logp, const torch::Tensor& old_logp, const torch::Tensor& advantages,
                 const torch::Tensor& values, const torch::Tensor& old_values, const torch::Tensor& targets,
                 const torch::Tensor& entropy, const TrainConfig& cfg, const torch::Tensor& entropy_coef) {
  PpoLoss out;
  const auto log_ratio = logp - old_logp;
  const auto ratio = log_ratio.exp();
  const auto adv = advantages.unsqueeze(1);  // the team advantage, for every agent
  const auto surr1 = ratio * adv;
  const auto surr2 = ratio.clamp(1.0 - cfg.clip, 1.0 + cfg.clip) * adv;
  out.policy = -torch::min(surr1, surr2).mean();  // mean over agents and samples
  auto vloss = (values - targets).pow(2);
  if (cfg.value_clip > 0) {
    const auto clipped = old_values + (values - old_values).clamp(-cfg.value_clip, cfg.value_clip);
    vloss = torch::max(vloss, (clipped - targets).pow(2));
  }
  out.value = 0.5 * vloss.mean();
  out.entropy = entropy.mean();
  out.total = entropy_coef.defined() ? out.policy + cfg.value_coef * out.value - entropy_coef * out.entropy
                                     : out.policy + cfg.value_coef * out.value - cfg.entropy_coef * out.entropy;
  {
    torch::NoGradGuard no_grad;
    out.approx_kl = ((ratio - 1.0) - log_ratio).mean();
    out.clipfrac = ((ratio - 1.0).abs() > cfg.clip).to(torch::kFloat32).mean();
  }
  return out;
}

// ---- 5. The learning phase -------------------------------------------------------------------
// One minibatch of the PPO update: forward, losses, backward, clipping, Adam and the sums
// of the logged losses, all on the device (train/optimizers.h's GuardedAdam). Every tensor it
// reads has a fixed address (the rollout buffers, ro_.targets, mb_idx_ when graphed), so it can
// be captured as one graph.
void Trainer::learn_minibatch(const torch::Tensor& idx, double weight) {
  const auto adv = minibatch_advantages(idx);  // every rank: its moments are a collective
  optimizer_->zero_grad();
  // A rank with none of this minibatch's samples contributes zero gradients and losses.
  PpoLoss loss;
  const bool any = idx.numel() > 0;
  if (any) {
    const MinibatchInputs in = minibatch_inputs(idx);
    loss = minibatch_loss(idx, adv, policy_forward(in.obs, in.state, in.adj, in.last));
    // With ranks each rank's mean loss is weighted by its share, so that the sum over
    // ranks of the gradients is the gradient of the global minibatch's mean loss.
    (dist_ ? loss.total * weight : loss.total).backward();
  }
  minibatch_step(loss, any, weight);
}

Trainer::MinibatchInputs Trainer::minibatch_inputs(const torch::Tensor& idx) {
  const int64_t n = static_cast<int64_t>(cfg_.rollout_steps) * local_envs_, N = env_->dims().num_agents;
  MinibatchInputs in;
  in.obs = ro_.obs.flatten(0, 1).index_select(0, idx);  // [mb, N, 2, g, g]
  in.state = ro_.state.view({n, N, kStateDim}).index_select(0, idx);
  in.adj = ro_.adj.view({n, N, N}).index_select(0, idx);
  if (cfg_.actor_last_action) in.last = ro_.last.view({n, N}).index_select(0, idx);
  return in;
}

PpoLoss Trainer::minibatch_loss(const torch::Tensor& idx, const torch::Tensor& advantages, const PolicyOutput& out) {
  const int64_t n = static_cast<int64_t>(cfg_.rollout_steps) * local_envs_, N = env_->dims().num_agents;
  const auto act = ro_.actions.view({n, N}), old_logp = ro_.logp.view({n, N});
  const auto old_values = ro_.raw_values.view({n}), targets = ro_.targets.view({n});
  const auto logp_all = torch::log_softmax(out.logits, -1);
  const auto logp = logp_all.gather(-1, act.index_select(0, idx).unsqueeze(-1)).squeeze(-1);
  const auto entropy = -(logp_all.exp() * logp_all).sum(-1);
  return ppo_loss(logp, old_logp.index_select(0, idx), advantages, out.value, old_values.index_select(0, idx),
                  targets.index_select(0, idx), entropy, cfg_, entropy_coef_t_);
}

void Trainer::minibatch_step(const PpoLoss& loss, bool any, double weight) {
  // The gradients, in place (with ranks, every parameter has one: all ranks reduce the
  // same list), clipped, and Adam's step, with the sums of the logged losses.
  std::vector<torch::Tensor> grads;
  for (auto& p : net_->parameters()) {
    if (dist_ && !p.grad().defined()) p.mutable_grad() = torch::zeros_like(p);
    if (p.grad().defined()) grads.push_back(p.grad());
  }
  if (dist_) dist_->all_reduce_sum(grads);  // one flat bucket on the device
  adam_->step(grads, [&](const torch::Tensor& norm) {
    auto row = any ? torch::stack({loss.policy.detach(), loss.value.detach(), loss.entropy.detach(), loss.approx_kl,
                                   loss.clipfrac, norm.detach()})
                         .to(torch::kFloat64)
                   : torch::zeros({6}, torch::dtype(torch::kFloat64).device(device_));
    return dist_ ? row * weight : row;  // by this rank's share: summed over ranks, the global minibatch's
  });
}

torch::Tensor Trainer::minibatch_advantages(const torch::Tensor& idx) {
  const int64_t n = static_cast<int64_t>(cfg_.rollout_steps) * local_envs_;
  auto adv = ro_.advantages.view({n}).index_select(0, idx);
  if (!cfg_.advantage_norm) return adv;
  // Moments of the (global) minibatch from its sums, on the device; with ranks the sums are
  // every rank's. One formula with and without ranks, so that a group of one learns to the
  // bit what one process learns (a two-pass mean and std here would differ in the last bits,
  // and PPO's Adam steps amplify that to different weights within a few updates).
  const auto a = adv.to(torch::kFloat64);
  const auto m = sum_over_ranks(
      dist_.get(),
      torch::stack({a.sum(), a.pow(2).sum(), torch::full({}, static_cast<double>(a.numel()), a.options())}));
  const auto cnt = m[2], mean = m[0] / cnt;
  const auto var = (m[1] - cnt * mean * mean) / (cnt - 1).clamp_min(1.0);
  return ((a - mean) / (var.clamp_min(0.0).sqrt() + 1e-8)).to(torch::kFloat32);
}

void Trainer::begin_learning(UpdateLog& log) {
  net_->train();
  const double lr = current_lr();
  adam_->begin_phase(lr);
  log.lr = lr;
  entropy_coef_t_.fill_(current_entropy_coef());
  // Non-finite inputs stop the update before anything is changed, naming the tensor.
  check_finite(ro_.rewards, "rewards of the rollout");
  check_finite(ro_.values, "value predictions of the rollout");
  check_finite(ro_.logp, "action log-probabilities of the rollout");
  if (cfg_.value_norm) {
    value_norm_.update_for_rollout(ro_.returns, ro_.values, ro_.raw_values, dist_.get(), cfg_.value_norm_window,
                                   cfg_.popart, [&](const torch::Tensor& scale, const torch::Tensor& shift) {
                                     torch::NoGradGuard no_grad;
                                     net_->rescale_critic_output(scale, shift);
                                   });
  }
  ro_.targets.copy_(cfg_.value_norm ? value_norm_.normalize(ro_.returns) : ro_.returns);
  {
    const auto var_ret = ro_.returns.var();
    log.explained_variance =
        var_ret.item<double>() > 0 ? 1.0 - ((ro_.returns - ro_.values).var() / var_ret).item<double>() : 0.0;
  }
}

Minibatches Trainer::next_epoch() {
  return epoch_minibatches(gen_, cfg_.rollout_steps, cfg_.num_envs, cfg_.minibatches, device_, dist_.get());
}

bool Trainer::learns_graphed() const {
  // cuda_graph: all, one process: this process's first update runs eagerly (Adam's state,
  // warm-up), the first minibatch of its second is captured, every one after replays it.
  return use_graphs() && cfg_.cuda_graph == "all" && !dist_ && process_updates_ > 0;
}

void Trainer::learn(UpdateLog& log) {
  begin_learning(log);
  const bool graphed = learns_graphed();
  for (int epoch = 0; epoch < cfg_.epochs; ++epoch) {
    const Minibatches mbs = next_epoch();
    for (int m = 0; m < cfg_.minibatches; ++m) {
      // Graphed: the indices into the graph's input. Its backward allocates the gradients in
      // its own pool (zero_grad sets them to none first), and every replay overwrites them.
      if (graphed) mb_idx_.copy_(mbs.indices[m]);
      learn_graph_.start_round();
      learn_graph_.run(graphed, [&] { learn_minibatch(graphed ? mb_idx_ : mbs.indices[m], mbs.shares[m]); });
      adam_->after_step();
    }
  }
  end_learning(log, cfg_.epochs * cfg_.minibatches);
}

void Trainer::end_learning(UpdateLog& log, int count) {
  // One read-back per update: the loss sums (it throws where a minibatch was not finite).
  const auto h = adam_->end_phase(count, cfg_.minibatches);
  // Logged diagnostics: with ranks the loss sums are weighted by each rank's share, and the
  // explained variance is the mean over ranks.
  auto m = sum_over_ranks(dist_.get(),
                          torch::tensor({h[0], h[1], h[2], h[3], h[4], h[5], log.explained_variance}, torch::kFloat64));
  if (dist_) m[6].div_(dist_->world_size());
  log.policy_loss = m[0].item<double>() / count;
  log.value_loss = m[1].item<double>() / count;
  log.entropy = m[2].item<double>() / count;
  log.approx_kl = m[3].item<double>() / count;
  log.clipfrac = m[4].item<double>() / count;
  log.explained_variance = m[6].item<double>();
  log.grad_norm = m[5].item<double>() / count;
}

// ---- 6. The update ---------------------------------------------------------------------------
UpdateLog Trainer::update() {
  const c10::DeviceGuard guard(device_);  // a rank on cuda:LOCAL_RANK, a run on cuda:1
  const auto start = std::chrono::steady_clock::now();
  UpdateLog log;
  collect(log);
  const auto learn_start = std::chrono::steady_clock::now();
  {
    RECORD_FUNCTION("galopp::learn", std::vector<c10::IValue>());
    learn(log);
  }
  end_update(log, start, learn_start);
  return log;
}

void Trainer::collect(UpdateLog& log) {
  // Named scopes: a traced update (train key trace_update) shows the two phases.
  RECORD_FUNCTION("galopp::rollout", std::vector<c10::IValue>());
  collect_rollout(log);
}

void Trainer::end_update(UpdateLog& log, std::chrono::steady_clock::time_point start,
                         std::chrono::steady_clock::time_point learn_start) {
  if (device_.is_cuda()) torch::cuda::synchronize();
  log.learn_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - learn_start).count();
  env_->check_errors();
  ++updates_;
  ++process_updates_;
  env_steps_ += static_cast<int64_t>(cfg_.num_envs) * cfg_.rollout_steps;  // over all ranks
  log.update = updates_;
  log.env_steps = env_steps_;
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  log.sps = static_cast<double>(cfg_.num_envs) * cfg_.rollout_steps / s;
}

}  // namespace galopp
