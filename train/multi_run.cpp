#include "train/multi_run.h"

#include <ATen/record_function.h>
#include <c10/core/DeviceGuard.h>
#include <fmt/format.h>

#include <chrono>

#include "common/errors.h"
#include "train/device.h"

namespace galopp {

std::string stack_mismatch(const EnvConfig& env0, const TrainConfig& a, const EnvConfig& env, const TrainConfig& b) {
  std::string out;
  const auto differ = [&](const char* key, const auto& x, const auto& y) { note_difference(out, key, x, y); };
  differ("device", a.device, b.device);
  differ("num_envs", a.num_envs, b.num_envs);
  differ("rollout_steps", a.rollout_steps, b.rollout_steps);
  differ("epochs", a.epochs, b.epochs);
  differ("minibatches", a.minibatches, b.minibatches);
  differ("total_env_steps", a.total_env_steps, b.total_env_steps);
  differ("precision", a.precision, b.precision);
  differ("cudnn_benchmark", a.cudnn_benchmark, b.cudnn_benchmark);
  differ("cuda_graph", a.cuda_graph, b.cuda_graph);
  differ("adam", a.adam, b.adam);
  differ("episode_length", env0.episode_length, env.episode_length);
  return out;
}

MultiTrainer::MultiTrainer(std::vector<std::unique_ptr<Trainer>> runs) : runs_(std::move(runs)) {
  if (runs_.empty()) throw ValueError("train: no runs");
  const Trainer& first = *runs_.front();
  for (size_t r = 0; r < runs_.size(); ++r) {
    const Trainer& t = *runs_[r];
    if (t.collective()) throw ValueError("train: runs stacked in one process cannot also be data-parallel ranks");
    std::string diff = stack_mismatch(first.env_config(), first.config(), t.env_config(), t.config());
    const std::string net = first.net()->stack_mismatch(*t.net());
    if (!net.empty()) diff += (diff.empty() ? "" : "; ") + net;
    if (t.device() != first.device()) diff += (diff.empty() ? "" : "; ") + std::string("the device");
    if (!diff.empty()) {
      throw ValueError(fmt::format("train: run {} ({}) cannot be stacked with run 0 ({}): {}", r, t.config().run_dir,
                                   first.config().run_dir, diff));
    }
  }
}

std::vector<UpdateLog> MultiTrainer::update() {
  Trainer& first = *runs_.front();
  const c10::DeviceGuard guard(first.device());
  const auto start = std::chrono::steady_clock::now();
  const size_t R = runs_.size();
  std::vector<UpdateLog> logs(R);
  for (size_t r = 0; r < R; ++r) runs_[r]->collect(logs[r]);
  const auto learn_start = std::chrono::steady_clock::now();
  {
    RECORD_FUNCTION("galopp::learn", std::vector<c10::IValue>());
    for (size_t r = 0; r < R; ++r) runs_[r]->begin_learning(logs[r]);
    const TrainConfig& cfg = first.config();
    const bool graphed = first.learns_graphed();  // the same for every run (one cadence, one process)
    for (int epoch = 0; epoch < cfg.epochs; ++epoch) {
      std::vector<Minibatches> mbs;
      for (auto& t : runs_) mbs.push_back(t->next_epoch());  // each run's own permutation
      for (int m = 0; m < cfg.minibatches; ++m) {
        std::vector<torch::Tensor> idx(R);
        for (size_t r = 0; r < R; ++r) {
          if (graphed) runs_[r]->graph_indices().copy_(mbs[r].indices[m]);  // the graph's input
          idx[r] = graphed ? runs_[r]->graph_indices() : mbs[r].indices[m];
        }
        learn_graph_.start_round();
        learn_graph_.run(graphed, [&] { learn_minibatch(idx); });
        for (auto& t : runs_) t->after_minibatch();
      }
    }
    for (size_t r = 0; r < R; ++r) runs_[r]->end_learning(logs[r], cfg.epochs * cfg.minibatches);
  }
  for (size_t r = 0; r < R; ++r) runs_[r]->end_update(logs[r], start, learn_start);
  return logs;
}

void MultiTrainer::learn_minibatch(const std::vector<torch::Tensor>& idx) {
  const size_t R = runs_.size();
  Trainer& first = *runs_.front();
  const bool last = first.config().actor_last_action;
  std::vector<GaloppNetImpl*> nets;
  std::vector<torch::Tensor> adv(R), obs(R), state(R), adj(R), last_action(R);
  for (size_t r = 0; r < R; ++r) {
    nets.push_back(runs_[r]->net().get());
    adv[r] = runs_[r]->minibatch_advantages(idx[r]);
    runs_[r]->optimizer().zero_grad();
    const Trainer::MinibatchInputs in = runs_[r]->minibatch_inputs(idx[r]);
    obs[r] = in.obs;
    state[r] = in.state;
    adj[r] = in.adj;
    if (last) last_action[r] = in.last;
  }
  PolicyOutput out;
  {
    AutocastScope autocast(first.bf16());
    const auto o = GaloppNetImpl::forward_stacked(nets, torch::stack(obs), torch::stack(state), torch::stack(adj),
                                                  last ? torch::stack(last_action) : torch::Tensor());
    out = {o.logits.to(torch::kFloat32), o.value.to(torch::kFloat32)};
  }
  // The sum of the runs' losses: each run's parameters get its own loss's gradient.
  std::vector<PpoLoss> losses(R);
  torch::Tensor total;
  for (size_t r = 0; r < R; ++r) {
    losses[r] = runs_[r]->minibatch_loss(idx[r], adv[r], {out.logits[r], out.value[r]});
    total = r == 0 ? losses[r].total : total + losses[r].total;
  }
  total.backward();
  for (size_t r = 0; r < R; ++r) runs_[r]->minibatch_step(losses[r], true, 1.0);
}

bool run_trainings(MultiTrainer& runs, const RunOptions& options) {
  const c10::DeviceGuard guard(runs.run(0).device());
  std::vector<std::unique_ptr<RunLoop>> loops;
  for (size_t r = 0; r < runs.size(); ++r) {
    RunOptions opt = options;
    opt.progress = options.progress && r == 0;  // one progress line: the first run's
    loops.push_back(std::make_unique<RunLoop>(runs.run(r), opt));
  }
  for (size_t r = 1; r < runs.size(); ++r) {
    if (runs.run(r).env_steps() != runs.run(0).env_steps()) {
      throw ValueError(fmt::format("train: run {} ({}) is at {} env-steps and run 0 ({}) at {}: stacked runs resume "
                                   "together from checkpoints of the same update",
                                   r, runs.run(r).config().run_dir, runs.run(r).env_steps(),
                                   runs.run(0).config().run_dir, runs.run(0).env_steps()));
    }
  }
  while (loops.front()->wants_update()) {
    const std::vector<UpdateLog> logs = runs.update();
    bool timed_out = false;
    for (size_t r = 0; r < loops.size(); ++r) {
      loops[r]->after_update(logs[r]);
      timed_out = timed_out || loops[r]->timed_out();
    }
    if (timed_out) {
      for (auto& loop : loops) loop->stop_on_time_limit();
    }
  }
  bool timed_out = false;
  for (auto& loop : loops) timed_out = loop->finish() || timed_out;
  return timed_out;
}

}  // namespace galopp
