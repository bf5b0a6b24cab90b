// MAPPO for GALOPP, top to bottom:
//   1. set-up: the env shard, the network, Adam, the rollout buffers;
//   2. the rollout: K steps of every env (policy, sampled actions, env step) into buffers;
//   3. returns and advantages: GAE with truncation bootstrapping;
//   4. the PPO objective, and the value normalizer;
//   5. the learning phase: epochs x minibatches of the clipped objective, clipping, Adam;
//   6. the update and the run loop: logs, checkpoints, evaluations at marks.
// The machinery it calls lives beside it (train/mappo.h names the files).
#include "train/mappo.h"

#include <c10/core/DeviceGuard.h>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <limits>
#include <numeric>
#include <optional>

#include "train/checkpoint.h"
#include "train/device.h"
#include "train/eval_marks.h"
#include "train/learned_policy.h"
#include "train/profiling.h"
#include "vecenv/errors.h"
#include "vecenv/files.h"
#include "vecenv/progress.h"

namespace galopp {

// ---------------------------------------------------------------------------------------
// 1. Set-up
// ---------------------------------------------------------------------------------------
namespace {

void check_finite(const torch::Tensor& t, const std::string& what) {
  if (!torch::isfinite(t).all().item<bool>()) {
    throw std::runtime_error("non-finite " + what + ": update stopped; the last good checkpoint is kept");
  }
}

}  // namespace

Trainer::Trainer(const EnvConfig& env_cfg, const TrainConfig& cfg, std::shared_ptr<Collective> dist)
    : env_cfg_(env_cfg),
      cfg_(cfg),
      dist_(std::move(dist)),
      device_(resolve_device(cfg.device, dist_ ? dist_->local_rank() : 0)) {
  cfg_.validate("Trainer");
  const c10::DeviceGuard guard(device_);
  const int world = dist_ ? dist_->world_size() : 1, rank = dist_ ? dist_->rank() : 0;
  if (cfg_.num_envs % world != 0) {
    throw ValueError("num_envs = " + std::to_string(cfg_.num_envs) +
                     " must be a multiple of WORLD_SIZE = " + std::to_string(world));
  }
  local_envs_ = cfg_.num_envs / world;
  if ((static_cast<int64_t>(cfg_.rollout_steps) * cfg_.num_envs) % cfg_.minibatches != 0) {
    throw ValueError("minibatches = " + std::to_string(cfg_.minibatches) + " must divide rollout_steps x num_envs = " +
                     std::to_string(cfg_.rollout_steps) + " x " + std::to_string(cfg_.num_envs));
  }
  if (env_cfg_.episode_length % cfg_.rollout_steps != 0) {
    throw ValueError("rollout_steps = " + std::to_string(cfg_.rollout_steps) + " must divide episode_length = " +
                     std::to_string(env_cfg_.episode_length) + " (updates align with episode boundaries)");
  }
  torch::manual_seed(cfg_.seed);
  if (device_.is_cuda()) {  // process-wide: TF32 tensor cores for float32 matmuls unless fp32
    at::globalContext().setFloat32MatmulPrecision(cfg_.precision == "fp32" ? "highest" : "high");
    bf16_ = cfg_.precision == "bf16";
    at::globalContext().setBenchmarkCuDNN(cfg_.cudnn_benchmark);
  }
  env_ = std::make_unique<VecEnv>(env_cfg_, local_envs_, cfg_.seed, device_, cfg_.num_threads, rank * local_envs_);
  if (cfg_.stagger_episodes) stagger_episode_starts();
  const EnvDims& d = env_->dims();
  NetShape shape{d.num_agents,
                 d.window,
                 d.height,
                 d.width,
                 d.episode_length,
                 cfg_.shared_actor,
                 cfg_.conv != "direct",  // auto: dense, measured faster on both backends
                 cfg_.gcn_mix == "broadcast" || (cfg_.gcn_mix == "auto" && !device_.is_cuda()),
                 cfg_.actor_input == "concat",
                 cfg_.action_mask == "blocked",
                 cfg_.actor_last_action,
                 cfg_.hidden1,
                 cfg_.hidden2};
  net_ = GaloppNet(shape);
  net_->to(device_);
  if (dist_) {  // same seed gives the same initialization; make it certain
    auto params = net_->parameters();
    dist_->broadcast(params, 0);
  }
  optimizer_ = std::make_unique<torch::optim::Adam>(net_->parameters(), torch::optim::AdamOptions(cfg_.lr).eps(1e-5));
  gen_ = at::globalContext().defaultGenerator(device_);
  value_norm_.init(device_);
  // reward_scale: 0 is 1 / free cells, one number for every env: refused for a pool whose
  // maps differ in free cells (a random pool), where it would be map 0's for all.
  const auto& free_cells = env_->pool().free_count;
  const auto [fewest, most] = std::minmax_element(free_cells.begin(), free_cells.end());
  if (cfg_.reward_scale == 0 && *fewest != *most) {
    throw ValueError("reward_scale = 0 (1 / free cells) needs maps of one free-cell count; map = " + env_cfg_.map +
                     " gives a pool of " + std::to_string(free_cells.size()) + " maps with " + std::to_string(*fewest) +
                     " to " + std::to_string(*most) +
                     " free cells: set reward_scale (e.g. 1 / the mean free-cell count)");
  }
  reward_scale_ = cfg_.reward_scale > 0 ? cfg_.reward_scale : 1.0 / free_cells.front();
  const double mean_free = std::accumulate(free_cells.begin(), free_cells.end(), 0.0) / free_cells.size();
  tail_scale_ = cfg_.reward_tail_coef * mean_free * reward_scale_;
  const int64_t per_update = static_cast<int64_t>(cfg_.num_envs) * cfg_.rollout_steps;
  total_updates_ = std::max<int64_t>(1, (cfg_.total_env_steps + per_update - 1) / per_update);

  const int64_t K = cfg_.rollout_steps, E = local_envs_, N = d.num_agents, g = d.window;
  auto f32 = torch::dtype(torch::kFloat32).device(device_);
  obs_ = torch::zeros({K, E, N, 2, g, g}, f32);
  state_ = torch::zeros({K, E, N, kStateDim}, f32);
  adj_ = torch::zeros({K, E, N, N}, torch::dtype(torch::kUInt8).device(device_));
  actions_ = torch::zeros({K, E, N}, torch::dtype(torch::kInt64).device(device_));
  if (cfg_.actor_last_action) last_ = torch::zeros({K, E, N}, torch::dtype(torch::kInt32).device(device_));
  logp_ = torch::zeros({K, E, N}, f32);
  values_ = torch::zeros({K, E}, f32);
  raw_values_ = torch::zeros({K, E}, f32);
  rewards_ = torch::zeros({K, E}, f32);
  dones_ = torch::zeros({K, E}, f32);
  final_values_ = torch::zeros({K, E}, f32);
  advantages_ = torch::zeros({K, E}, f32);
  returns_ = torch::zeros({K, E}, f32);
  targets_ = torch::zeros({K, E}, f32);
  mb_idx_ = torch::zeros({K * E / cfg_.minibatches}, torch::dtype(torch::kInt64).device(device_));
  lr_t_ = torch::full({}, cfg_.lr, f32);
  entropy_coef_t_ = torch::full({}, cfg_.entropy_coef, f32);
  stats_ = torch::zeros({6}, torch::dtype(torch::kFloat64).device(device_));
  first_bad_ = torch::full({}, -1.0, stats_.options());
  slot_ = torch::zeros({}, stats_.options());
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

torch::Tensor Trainer::critic_forward(const torch::Tensor& obs, const torch::Tensor& state) {
  AutocastScope autocast(bf16_);
  return net_->critic_value(net_->embed(obs, state)).to(torch::kFloat32);
}

torch::Tensor Trainer::value(const torch::Tensor& obs, const torch::Tensor& state) {
  const auto v = critic_forward(obs, state);
  return cfg_.value_norm ? value_norm_.denormalize(v) : v;
}

// ---------------------------------------------------------------------------------------
// 2. The rollout
// ---------------------------------------------------------------------------------------
// One rollout step in two phases with fixed addresses (rollout buffers at k, the env's
// buffers, the network's parameters, the value normalizer), so each can be a CUDA graph.
void Trainer::rollout_inference(int k) {
  obs_[k].copy_(env_->obs());
  state_[k].copy_(env_->state());
  adj_[k].copy_(env_->adjacency());
  if (cfg_.actor_last_action) last_[k].copy_(last_actions(*env_));
  const auto out = policy_forward(obs_[k], state_[k], adj_[k], cfg_.actor_last_action ? last_[k] : torch::Tensor());
  const auto a = sample_actions(out.logits);
  actions_[k].copy_(a);
  logp_[k].copy_(torch::log_softmax(out.logits, -1).gather(-1, a.unsqueeze(-1)).squeeze(-1));
  raw_values_[k].copy_(out.value);
  values_[k].copy_(cfg_.value_norm ? value_norm_.denormalize(out.value) : out.value);
  env_->actions().copy_(a);
}

void Trainer::rollout_env_step(int k) {
  env_->step();
  rewards_[k].copy_(env_->reward() * reward_scale_);
  if (tail_scale_ > 0) {  // reward_tail_coef: the stalest cell's R, weighted as c x (free cells) cells
    // An env that has just finished holds its next episode's fresh map here: no term at that step.
    rewards_[k].add_(std::get<0>(env_->buffer(Buffer::kPenalty).flatten(1).min(1)), tail_scale_);
  }
  if (cfg_.stagger_episodes) dones_[k].copy_(env_->done());  // envs finish at their own steps
}

void Trainer::stagger_episode_starts() {
  const int64_t T = env_cfg_.episode_length, E = cfg_.num_envs, first = env_->dims().env_offset;
  const auto g = torch::arange(first, first + local_envs_, torch::kInt64);  // the envs' global indices
  env_->buffer(Buffer::kT).copy_((g * T / E).to(torch::kInt32));
}

void Trainer::finish_staggered_rollout(UpdateLog& log) {
  const auto fv = value(env_->buffer(Buffer::kFinalObs), env_->buffer(Buffer::kFinalState));
  final_values_.copy_(dones_ * fv.unsqueeze(0));
  const auto finished = std::get<0>(dones_.max(0)).to(torch::kFloat64);  // [E]: an episode ended in this rollout
  const auto stats = env_->buffer(Buffer::kEpisodeStats);                // [E, 6]: each env's last finished one
  auto sums = torch::cat({(stats * finished.unsqueeze(1)).sum(0), finished.sum().unsqueeze(0)});
  if (dist_) {
    std::vector<torch::Tensor> s = {sums};
    dist_->all_reduce_sum(s);
    sums = s[0];
  }
  const auto h = sums.cpu();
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
  // resume (cuDNN's algorithm search and first allocations must not happen inside a
  // capture); the second captures each step k's two phases as graphs; later ones replay.
  const bool graphs = use_graphs();
  const bool warm = process_updates_ > 0;
  const bool capture = graphs && warm && rollout_graphs_.empty();
  for (int k = 0; k < cfg_.rollout_steps; ++k) {
    if (!graphs || !warm) {
      rollout_inference(k);
      log.inference_s += clock.lap();
      rollout_env_step(k);
      log.env_s += clock.lap();
    } else {
      if (capture) {  // replayed in capture order every update, so they share one pool
        rollout_graphs_.capture([&] { rollout_inference(k); });
        rollout_graphs_.capture([&] { rollout_env_step(k); });
      }
      rollout_graphs_.replay(2 * k);
      log.inference_s += clock.lap();
      rollout_graphs_.replay(2 * k + 1);
      log.env_s += clock.lap();
    }
    const bool boundary = ++episode_step_ == T;  // the run's episode clock: checkpoints fall on it
    if (boundary) episode_step_ = 0;
    if (cfg_.stagger_episodes) continue;  // dones came from the env; final values at the rollout's end
    if (boundary) {                       // every env finishes now: episodes run in lock step
      dones_[k].fill_(1.0f);
      final_values_[k].copy_(value(env_->buffer(Buffer::kFinalObs), env_->buffer(Buffer::kFinalState)));
      auto stats = env_->buffer(Buffer::kEpisodeStats).mean(0).cpu();
      if (dist_) {  // mean over every rank's envs (equal shards)
        std::vector<torch::Tensor> s = {stats};
        dist_->all_reduce_sum(s);
        stats = s[0] / dist_->world_size();
      }
      returns += stats[kStatReturn].item<double>();
      disconnection += stats[kStatDisconnected].item<double>();
      ++log.episodes;
    } else {
      dones_[k].zero_();
      final_values_[k].zero_();
    }
  }
  if (cfg_.stagger_episodes) finish_staggered_rollout(log);
  const auto last_value = value(env_->obs(), env_->state());
  advantages_.copy_(compute_gae(rewards_, values_, dones_, final_values_, last_value, cfg_.gamma, cfg_.gae_lambda));
  returns_.copy_(advantages_ + values_);
  if (log.episodes > 0 && !cfg_.stagger_episodes) {
    log.episode_return = returns / log.episodes;
    log.disconnection_pct = disconnection / log.episodes;
  }
}

// ---------------------------------------------------------------------------------------
// 3. Returns and advantages
// ---------------------------------------------------------------------------------------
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

// ---------------------------------------------------------------------------------------
// 4. The PPO objective and the value normalizer
// ---------------------------------------------------------------------------------------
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

void ValueNorm::init(const torch::Device& device) {
  const auto opt = torch::dtype(torch::kFloat64).device(device);
  mean = torch::zeros({}, opt);
  var = torch::ones({}, opt);
  count = torch::full({}, 1e-4, opt);
}

void ValueNorm::update(const torch::Tensor& x, Collective* dist, int window) {
  // The batch's moments from its sums, with ranks summed over every rank: one formula with
  // and without ranks, so that a group of one learns to the bit what one process learns.
  const auto xd = x.to(torch::kFloat64);
  double n = static_cast<double>(xd.numel());
  std::vector<torch::Tensor> m = {xd.sum(), xd.pow(2).sum()};
  if (dist) {
    m.push_back(torch::tensor(n, xd.options()));
    dist->all_reduce_sum(m);
    n = m[2].item<double>();
  }
  const auto batch_mean = m[0] / n;
  const auto batch_var = (m[1] / n - batch_mean.pow(2)).clamp_min(0.0);
  const auto total = count + n;
  const auto delta = batch_mean - mean;
  // The weight of the new batch: its share of every sample so far, or 1/window (1 for the
  // first batch, whose moments replace the initial ones).
  const auto w = window > 0 ? torch::where(count < 1.0, torch::ones_like(count), torch::full_like(count, 1.0 / window))
                            : n / total;
  // In place: the rollout's CUDA graphs read these tensors at fixed addresses. The mixture's
  // variance: (1 - w) var + w batch_var + w (1 - w) delta^2.
  const auto new_mean = mean + delta * w;
  const auto new_var = (1.0 - w) * var + w * batch_var + w * (1.0 - w) * delta.pow(2);
  mean.copy_(new_mean);
  var.copy_(new_var);
  count.copy_(total);
}

torch::Tensor ValueNorm::normalize(const torch::Tensor& x) const {
  return ((x.to(torch::kFloat64) - mean) / (var + 1e-8).sqrt()).to(x.scalar_type());
}

torch::Tensor ValueNorm::denormalize(const torch::Tensor& x) const {
  return (x.to(torch::kFloat64) * (var + 1e-8).sqrt() + mean).to(x.scalar_type());
}

// ---------------------------------------------------------------------------------------
// 5. The learning phase
// ---------------------------------------------------------------------------------------
// One minibatch of the PPO update: forward, losses, backward, clipping, Adam, and the
// sums of the logged losses (stats_) and the first minibatch with a non-finite gradient
// norm (first_bad_), all on the device. Every tensor it reads has a fixed address (the
// rollout buffers, targets_, mb_idx_ when graphed), so it can be captured as one graph.
void Trainer::learn_minibatch(const torch::Tensor& idx, double weight) {
  const EnvDims& d = env_->dims();
  const int64_t n = static_cast<int64_t>(cfg_.rollout_steps) * local_envs_, N = d.num_agents;
  auto adv = advantages_.view({n}).index_select(0, idx);
  if (cfg_.advantage_norm) {
    // Moments of the (global) minibatch from its sums, on the device; with ranks the sums are
    // every rank's. One formula with and without ranks, so that a group of one learns to the
    // bit what one process learns (a two-pass mean and std here would differ in the last bits,
    // and PPO's Adam steps amplify that to different weights within a few updates).
    const auto a = adv.to(torch::kFloat64);
    std::vector<torch::Tensor> m = {
        torch::stack({a.sum(), a.pow(2).sum(), torch::full({}, static_cast<double>(a.numel()), a.options())})};
    if (dist_) dist_->all_reduce_sum(m);
    const auto cnt = m[0][2], mean = m[0][0] / cnt;
    const auto var = (m[0][1] - cnt * mean * mean) / (cnt - 1).clamp_min(1.0);
    adv = ((a - mean) / (var.clamp_min(0.0).sqrt() + 1e-8)).to(torch::kFloat32);
  }
  optimizer_->zero_grad();
  // A rank with none of this minibatch's samples contributes zero gradients and losses.
  PpoLoss loss;
  const bool any = idx.numel() > 0;
  if (any) {
    const auto obs_mb = obs_.flatten(0, 1).index_select(0, idx);  // [mb, N, 2, g, g]
    const auto state = state_.view({n, N, kStateDim}), adj = adj_.view({n, N, N});
    const auto act = actions_.view({n, N}), old_logp = logp_.view({n, N});
    const auto old_values = raw_values_.view({n}), targets = targets_.view({n});
    const auto last = cfg_.actor_last_action ? last_.view({n, N}).index_select(0, idx) : torch::Tensor();
    const auto out = policy_forward(obs_mb, state.index_select(0, idx), adj.index_select(0, idx), last);
    const auto logp_all = torch::log_softmax(out.logits, -1);
    const auto logp = logp_all.gather(-1, act.index_select(0, idx).unsqueeze(-1)).squeeze(-1);
    const auto entropy = -(logp_all.exp() * logp_all).sum(-1);
    loss = ppo_loss(logp, old_logp.index_select(0, idx), adv, out.value, old_values.index_select(0, idx),
                    targets.index_select(0, idx), entropy, cfg_, entropy_coef_t_);
    // With ranks each rank's mean loss is weighted by its share, so that the sum over
    // ranks of the gradients is the gradient of the global minibatch's mean loss.
    (dist_ ? loss.total * weight : loss.total).backward();
  }
  // The gradients, in place (with ranks, every parameter has one: all ranks reduce the
  // same list).
  std::vector<torch::Tensor> grads;
  for (auto& p : net_->parameters()) {
    if (dist_ && !p.grad().defined()) p.mutable_grad() = torch::zeros_like(p);
    if (p.grad().defined()) grads.push_back(p.grad());
  }
  if (dist_) dist_->all_reduce_sum(grads);  // one flat bucket on the device
  // Clipping as torch::nn::utils::clip_grad_norm_, but without reading the norm back:
  // from the first minibatch of this update with a non-finite norm on, Adam's step is a
  // no-op on the device (weights, moments and step counts unchanged; learn() corrects the
  // host step counts) and the update stops after it. One multi-tensor kernel for the
  // per-parameter norms, one for the scaling.
  const auto norm = torch::stack(at::_foreach_norm(grads, 2)).norm(2);
  const auto finite = torch::isfinite(norm);
  const auto ok = finite & (first_bad_ < 0);
  const auto coef = torch::where(ok, (cfg_.max_grad_norm / (norm + 1e-6)).clamp_max(1.0), torch::zeros_like(norm));
  at::_foreach_mul_(grads, coef);
  const auto skip = torch::logical_not(ok).to(torch::kFloat32);
  if (cfg_.adam == "fused") {
    fused_adam_.step(*optimizer_, lr_t_, skip);
  } else {
    foreach_adam_step(*optimizer_, skip);
  }
  auto row = any ? torch::stack({loss.policy.detach(), loss.value.detach(), loss.entropy.detach(), loss.approx_kl,
                                 loss.clipfrac, norm.detach()})
                       .to(torch::kFloat64)
                 : torch::zeros({6}, stats_.options());
  if (dist_) row = row * weight;  // by this rank's share: summed over ranks, the global minibatch's
  stats_.add_(torch::where(ok, row, torch::zeros_like(row)));
  first_bad_.copy_(torch::where(torch::logical_not(finite) & (first_bad_ < 0), slot_, first_bad_));
  slot_.add_(1.0);
}

std::vector<torch::Tensor> Trainer::rank_minibatches(std::vector<double>& shares) {
  const int64_t K = cfg_.rollout_steps, E = cfg_.num_envs, E_local = local_envs_, n = K * E;
  const int64_t rank = dist_->rank(), mb = n / cfg_.minibatches;
  const auto i64 = torch::dtype(torch::kInt64).device(device_);
  // Every rank draws the permutation of one process over all K x E samples (the same
  // generator state on every rank); sample k * E + e lives on rank e / E_local.
  const auto perm = torch::randperm(n, gen_, i64);
  const auto env = perm.remainder(E), step = perm.div(E, "floor");
  const auto mine = env.div(E_local, "floor") == rank;
  const auto local = (step * E_local + env - rank * E_local).masked_select(mine);
  const auto which = torch::arange(n, i64).div(mb, "floor").masked_select(mine);
  const auto counts = torch::bincount(which, {}, cfg_.minibatches).cpu();
  std::vector<torch::Tensor> parts;
  shares.clear();
  int64_t offset = 0;
  for (int m = 0; m < cfg_.minibatches; ++m) {
    const int64_t c = counts.data_ptr<int64_t>()[m];
    parts.push_back(local.narrow(0, offset, c));
    shares.push_back(static_cast<double>(c) / mb);
    offset += c;
  }
  return parts;
}

bool Trainer::use_learn_graph() const { return use_graphs() && cfg_.cuda_graph == "all" && !dist_; }

void Trainer::update_value_norm() {
  const bool moving = cfg_.value_norm_window > 0 || cfg_.popart;
  torch::Tensor old_mean, old_std;
  if (moving) {
    old_mean = value_norm_.mean.clone();
    old_std = (value_norm_.var + 1e-8).sqrt();
  }
  value_norm_.update(returns_, dist_.get(), cfg_.value_norm_window);
  if (!moving) return;
  const auto new_std = (value_norm_.var + 1e-8).sqrt();
  // The rollout's predictions in the new units, for the value clip: the clip bounds the move
  // away from the prediction the rollout made, not from its number in the old units.
  raw_values_.copy_(value_norm_.normalize(values_));
  if (cfg_.popart) {
    // new output = (old_std * output + old_mean - new_mean) / new_std: the same denormalized value.
    torch::NoGradGuard no_grad;
    net_->rescale_critic_output(old_std / new_std, (old_mean - value_norm_.mean) / new_std);
  }
}

void Trainer::learn(UpdateLog& log) {
  net_->train();
  const double lr = current_lr();
  for (auto& group : optimizer_->param_groups()) static_cast<torch::optim::AdamOptions&>(group.options()).lr(lr);
  lr_t_.fill_(lr);
  log.lr = lr;
  entropy_coef_t_.fill_(current_entropy_coef());
  // Non-finite inputs stop the update before anything is changed, naming the tensor.
  check_finite(rewards_, "rewards of the rollout");
  check_finite(values_, "value predictions of the rollout");
  check_finite(logp_, "action log-probabilities of the rollout");
  if (cfg_.value_norm) update_value_norm();
  targets_.copy_(cfg_.value_norm ? value_norm_.normalize(returns_) : returns_);
  {
    const auto var_ret = returns_.var();
    log.explained_variance =
        var_ret.item<double>() > 0 ? 1.0 - ((returns_ - values_).var() / var_ret).item<double>() : 0.0;
  }
  const int64_t n = static_cast<int64_t>(cfg_.rollout_steps) * local_envs_;
  const int64_t mb = n / cfg_.minibatches;
  stats_.zero_();
  first_bad_.fill_(-1.0);
  slot_.zero_();
  // Graphed (cuda_graph: all): this process's first update runs eagerly (Adam's state,
  // warm-up), the first minibatch of its second is captured, every minibatch after replays it.
  const bool graph = use_learn_graph() && process_updates_ > 0;
  const int count = cfg_.epochs * cfg_.minibatches;
  for (int epoch = 0; epoch < cfg_.epochs; ++epoch) {
    // This process's indices of each minibatch, and its share of it (1 in one process).
    std::vector<torch::Tensor> parts;
    std::vector<double> shares(cfg_.minibatches, 1.0);
    if (dist_) {
      parts = rank_minibatches(shares);
    } else {
      const auto perm = torch::randperm(n, gen_, torch::dtype(torch::kInt64).device(device_));
      for (int m = 0; m < cfg_.minibatches; ++m) parts.push_back(perm.narrow(0, m * mb, mb));
    }
    for (int m = 0; m < cfg_.minibatches; ++m) {
      if (graph) {
        mb_idx_.copy_(parts[m]);
        // The graph's backward allocates the gradients in its own pool (zero_grad sets them
        // to none first), and every replay overwrites them.
        if (learn_graph_.empty()) learn_graph_.capture([&] { learn_minibatch(mb_idx_); });
        learn_graph_.replay(0);
      } else {
        learn_minibatch(parts[m], shares[m]);
      }
      if (cfg_.adam == "fused") FusedAdam::advance_host_steps(*optimizer_);
    }
  }
  // One read-back per update: the loss sums and the first minibatch with a non-finite norm.
  const auto host = torch::cat({stats_, first_bad_.unsqueeze(0)}).cpu();
  const auto* h = host.data_ptr<double>();
  if (h[6] >= 0) {
    // Minibatch `bad` and every later one stepped nothing on the device; their host step
    // counts are taken back, so Adam's state is the one minibatch `bad` found.
    const int bad = static_cast<int>(h[6]);
    take_back_adam_steps(*optimizer_, count - bad);
    throw std::runtime_error("non-finite gradient norm at epoch " + std::to_string(bad / cfg_.minibatches) +
                             ", minibatch " + std::to_string(bad % cfg_.minibatches) +
                             ": update stopped there (that minibatch and later ones changed nothing); the last good "
                             "checkpoint is kept");
  }
  std::vector<torch::Tensor> sums = {
      torch::tensor({h[0], h[1], h[2], h[3], h[4], h[5], log.explained_variance}, torch::kFloat64)};
  if (dist_) {  // logged diagnostics: the loss sums are weighted by each rank's share
    dist_->all_reduce_sum(sums);
    sums[0][6].div_(dist_->world_size());  // explained variance: the mean over ranks
  }
  const auto m = sums[0];
  log.policy_loss = m[0].item<double>() / count;
  log.value_loss = m[1].item<double>() / count;
  log.entropy = m[2].item<double>() / count;
  log.approx_kl = m[3].item<double>() / count;
  log.clipfrac = m[4].item<double>() / count;
  log.explained_variance = m[6].item<double>();
  log.grad_norm = m[5].item<double>() / count;
}

// ---------------------------------------------------------------------------------------
// 6. The update and the run loop
// ---------------------------------------------------------------------------------------
UpdateLog Trainer::update() {
  const c10::DeviceGuard guard(device_);  // a rank on cuda:LOCAL_RANK, a run on cuda:1
  const auto start = std::chrono::steady_clock::now();
  UpdateLog log;
  collect_rollout(log);
  const auto learn_start = std::chrono::steady_clock::now();
  learn(log);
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
  return log;
}

UpdateLog Trainer::traced_update() {
  return galopp::traced_update([&] { return update(); }, cfg_.run_dir, device_.is_cuda(), is_main_process());
}

void Trainer::load_parameters(GaloppNet other) {
  torch::NoGradGuard no_grad;
  auto src = other->named_parameters();
  for (auto& p : net_->named_parameters()) p.value().copy_(src[p.key()]);
}

bool Trainer::train(bool resume, bool progress, int64_t stop_at_env_steps, double time_limit_s) {
  const c10::DeviceGuard guard(device_);  // a rank on cuda:LOCAL_RANK, a run on cuda:1
  const auto started = std::chrono::steady_clock::now();
  make_directories(cfg_.run_dir);
  const std::string ckpt = cfg_.run_dir + "/checkpoint.pt";
  if (resume && file_exists(ckpt)) {
    load_checkpoint(ckpt);
    fmt::print(stderr, "resumed from {} at {} env-steps (update {})\n", ckpt, env_steps_, updates_);
  }
  const bool main = is_main_process();  // rank 0 writes logs, checkpoints and the policy
  RunLog run_log(env_cfg_, cfg_, main, resume, updates_);
  Progress bar("train", cfg_.total_env_steps, "env-steps", progress && main);
  const int64_t steps_per_episode = static_cast<int64_t>(cfg_.num_envs) * env_cfg_.episode_length;
  double last_return = std::nan("");
  const int64_t stop = stop_at_env_steps > 0 ? std::min(stop_at_env_steps, cfg_.total_env_steps) : cfg_.total_env_steps;
  bool timed_out = false;
  // Evaluations at marks (eval_every): GS once, then the policy; their time is not training time.
  std::optional<EvalMarks> marks;
  if (main && cfg_.eval_every > 0) marks.emplace(env_cfg_, cfg_, device_, resume ? env_steps_ : -1);
  double marks_s = 0;
  // keep_best: the best validated mark so far (kept across a resume in best.json).
  const std::string best_policy = cfg_.run_dir + "/policy_best.pt", best_json = cfg_.run_dir + "/best.json";
  KeepBest keep;
  auto track_json = [](const KeepBest::Track& t) {
    return nlohmann::json{{"env_steps", t.kept.env_steps}, {"validation_r_avg", t.kept.r},
                          {"validation_se", t.kept.se},    {"best_env_steps", t.best.env_steps},
                          {"best_validation_r_avg", t.best.r}, {"best_validation_se", t.best.se}};
  };
  auto track_of = [](const nlohmann::json& j) {
    KeepBest::Track t;
    // A best.json of before the rule (eighth session) has the kept mark alone: it is the best.
    t.kept = {j.at("env_steps").get<int64_t>(), j.at("validation_r_avg").get<double>(), j.value("validation_se", 0.0)};
    t.best = {j.value("best_env_steps", t.kept.env_steps), j.value("best_validation_r_avg", t.kept.r),
              j.value("best_validation_se", t.kept.se)};
    return t;
  };
  if (main && cfg_.keep_best && resume && file_exists(best_json) && file_exists(best_policy)) {
    std::ifstream in(best_json);
    const auto j = nlohmann::json::parse(in);
    // Both tracks where the file has them (keep_best_guard, seventeenth session; an empty track
    // is written with env_steps -1), else the one rule it records: without the guard every mark
    // passes, so the tracks are equal.
    keep.all = track_of(j.contains("all") ? j.at("all") : j);
    keep.guarded = j.contains("guarded") ? track_of(j.at("guarded")) : keep.all;
  }
  auto seconds_since = [](std::chrono::steady_clock::time_point t) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
  };
  const auto train_started = std::chrono::steady_clock::now();
  while (env_steps_ < stop) {
    const UpdateLog l = cfg_.trace_update == updates_ + 1 ? traced_update() : update();
    if (l.episodes > 0) last_return = l.episode_return;
    run_log.append(l);
    bar.update(env_steps_, fmt::format("| upd {} | sps {:.0f} | return {:.4g} | ent {:.3f} | kl {:.4f}", l.update,
                                       l.sps, last_return, l.entropy, l.approx_kl));
    const bool boundary = episode_step_ == 0;
    const int64_t episodes = env_steps_ / steps_per_episode;
    if (main && boundary && cfg_.checkpoint_every_episodes > 0 && episodes % cfg_.checkpoint_every_episodes == 0) {
      save_checkpoint(ckpt);
    }
    if (marks && marks->due(env_steps_)) {
      const auto t0 = std::chrono::steady_clock::now();
      marks->evaluate(net_, env_steps_, marks->resumed_train_seconds() + seconds_since(train_started) - marks_s);
      if (cfg_.keep_best) {
        const auto v = marks->validate(net_, env_steps_);
        if (keep.offer({env_steps_, v.r, v.se, v.passed})) export_policy(best_policy);
        // best.json: the kept mark and the best one of the rule in force (eval_marks.h), and
        // both of keep_best_guard's tracks for a resume.
        auto j = track_json(keep.in_force());
        j["tolerance_se"] = kKeepBestTolerance;
        j["validation_seed"] = cfg_.validation_seed;
        j["guard"] = cfg_.keep_best_guard;
        j["guard_staleness"] = cfg_.keep_best_guard_staleness;
        j["passed"] = keep.any_passed();
        j["guarded"] = track_json(keep.guarded);
        j["all"] = track_json(keep.all);
        atomic_write_text(best_json, j.dump() + "\n");
      }
      marks_s += seconds_since(t0);
    }
    if (boundary && time_limit_s > 0 &&
        std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count() >= time_limit_s) {
      timed_out = true;
      break;
    }
  }
  bar.finish();
  if (timed_out && main) {
    fmt::print(stderr, "train: time limit of {:.0f} s reached at {} of {} env-steps\n", time_limit_s, env_steps_,
               cfg_.total_env_steps);
  }
  if (main && episode_step_ == 0) save_checkpoint(ckpt);
  if (main && (timed_out || env_steps_ >= cfg_.total_env_steps)) {
    if (cfg_.keep_best && keep.kept().env_steps >= 0) {  // the checkpoint above keeps the last state for a resume
      load_parameters(load_policy(best_policy, device_));
      fmt::print(stderr,
                 "keep_best: the policy of the mark at {} env-steps (validation argmax R_avg {:.6g} +- {:.3g}, "
                 "seed {}; the best mark: {} env-steps, {:.6g} +- {:.3g}){}\n",
                 keep.kept().env_steps, keep.kept().r, keep.kept().se, cfg_.validation_seed, keep.best().env_steps,
                 keep.best().r, keep.best().se,
                 !(cfg_.keep_best_guard || cfg_.keep_best_guard_staleness) ? ""
                 : keep.any_passed()
                     ? "; it passed the guard"
                     : "; no mark passed the guard (validation.csv), so it was chosen among all marks");
    }
    export_policy(cfg_.run_dir + "/policy.pt");
  }
  return timed_out;
}

}  // namespace galopp
