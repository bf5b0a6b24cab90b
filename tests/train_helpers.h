// What the trainer's tests share: tiny configs, parameter comparisons, runs that export a
// policy, the validation rows of keep_best. Included by the tests/test_train_*.cpp files.
#pragma once

#include <gtest/gtest.h>
#include <cmath>
#include <fstream>
#include <iterator>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#ifdef GALOPP_WITH_CUDA
#include <c10/cuda/CUDACachingAllocator.h>
#endif

#include "common/errors.h"
#include "common/files.h"
#include "tests/test_errors.h"
#include "tests/test_util.h"
#include "train/checkpoint.h"
#include "train/device.h"
#include "train/distributed.h"
#include "train/eval_marks.h"
#include "train/learned_policy.h"
#include "train/mappo.h"
#include "train/runner.h"

namespace galopp::train_test {

using testing::error_of;
using testing::temp_dir;

// Two networks that differ only in how they compute (shape b), with a's parameters copied
// into b.
inline std::pair<GaloppNet, GaloppNet> twin_nets(const NetShape& a, const NetShape& b) {
  GaloppNet first(a), second(b);
  torch::NoGradGuard no_grad;
  const auto from = first->parameters(), to = second->parameters();
  for (size_t i = 0; i < from.size(); ++i) to[i].copy_(from[i]);
  return {first, second};
}

// outputs a of net x and b of net y agree within 1e-5, and so do the gradients of a
// weighted sum of them in every parameter of x that has one (its name starting with
// prefix).
inline void expect_same_function(const GaloppNet& x, const torch::Tensor& a, const GaloppNet& y, const torch::Tensor& b,
                          const std::string& prefix, const std::string& label) {
  ASSERT_EQ(a.sizes(), b.sizes()) << label;
  EXPECT_LT((a - b).abs().max().item<double>(), 1e-5) << label;
  (a * torch::arange(a.numel()).view(a.sizes()).sin()).sum().backward();
  (b * torch::arange(b.numel()).view(b.sizes()).sin()).sum().backward();
  const auto want = x->named_parameters(), got = y->named_parameters();
  int compared = 0;
  for (const auto& p : want) {
    const auto& gw = p.value().grad();
    if (p.key().rfind(prefix, 0) != 0 || !gw.defined()) continue;
    const auto& gy = got[p.key()].grad();
    ASSERT_TRUE(gy.defined()) << label << " " << p.key();
    EXPECT_LT((gw - gy).abs().max().item<double>(), 1e-5 * (1.0 + gw.abs().max().item<double>()))
        << label << " " << p.key();
    ++compared;
  }
  EXPECT_GT(compared, 0) << label << ": no gradient compared";
}

inline EnvConfig tiny_env() {
  EnvConfig e;
  e.map = "small_room";
  e.num_agents = 2;
  e.num_anchors = 1;
  e.sensing_range = 5;
  e.comm_range = 8;
  e.episode_length = 20;
  return e;
}

inline TrainConfig tiny_train(const std::string& dir) {
  TrainConfig t;
  t.num_envs = 4;
  t.rollout_steps = 10;
  t.epochs = 2;
  t.minibatches = 2;
  t.total_env_steps = 4 * 10 * 8;
  t.device = "cpu";
  t.num_threads = 1;
  t.run_dir = dir;
  t.checkpoint_every_episodes = 1;
  return t;
}

inline std::vector<torch::Tensor> parameters_of(Trainer& t) {
  std::vector<torch::Tensor> out;
  for (const auto& p : t.net()->parameters()) out.push_back(p.detach().clone());
  return out;
}

// The largest absolute difference between two parameter lists of the same network.
inline double max_difference(const std::vector<torch::Tensor>& a, const std::vector<torch::Tensor>& b) {
  EXPECT_EQ(a.size(), b.size());
  double worst = 0;
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i) {
    worst = std::max(worst, (a[i] - b[i]).abs().max().item<double>());
  }
  return worst;
}

// Parameters and Adam state (moments and step counts) of a trainer, copied.
struct TrainState {
  std::vector<torch::Tensor> params, avgs, sqs;
  std::vector<int64_t> steps;
};

inline TrainState train_state_of(Trainer& t) {
  torch::NoGradGuard no_grad;
  TrainState s;
  for (const auto& p : t.net()->parameters()) {
    const auto& st = adam_state(t.optimizer(), p);
    s.params.push_back(p.detach().clone());
    s.avgs.push_back(st.exp_avg().clone());
    s.sqs.push_back(st.exp_avg_sq().clone());
    s.steps.push_back(st.step());
  }
  return s;
}

// The tiny run on the GPU for the graphed evaluations' tests: 64 envs, fp32.
inline TrainConfig tiny_cuda_train(const std::string& name) {
  TrainConfig cfg = tiny_train(temp_dir(name));
  cfg.device = "cuda";
  cfg.num_envs = 64;
  cfg.precision = "fp32";
  return cfg;
}

// Four tiny CPU updates with one setting changed: the first episodes' returns and the final
// parameters.
inline std::pair<std::vector<double>, std::vector<torch::Tensor>> four_updates(const std::string& name, const std::string& key,
                                                                        const std::string& value) {
  TrainConfig cfg = tiny_train(temp_dir(name + "_" + value));
  cfg.set(key, value, "test");
  Trainer t(tiny_env(), cfg);
  std::vector<double> returns;
  for (int k = 0; k < 4; ++k) returns.push_back(t.update().episode_return);
  return {returns, parameters_of(t)};
}

// A tiny trainer with set applied to its config, after two updates (each with a finite
// entropy), and its policy exported to and loaded back from the run dir.
struct ExportedRun {
  std::unique_ptr<Trainer> trainer;
  GaloppNet loaded{nullptr};
};
template <class Set>
ExportedRun train_and_export(const std::string& name, Set set) {
  const std::string dir = temp_dir(name);
  TrainConfig cfg = tiny_train(dir);
  set(cfg);
  ExportedRun run;
  run.trainer = std::make_unique<Trainer>(tiny_env(), cfg);
  for (int k = 0; k < 2; ++k) EXPECT_TRUE(std::isfinite(run.trainer->update().entropy));
  export_policy(*run.trainer, dir + "/policy.pt");
  run.loaded = load_policy(dir + "/policy.pt", torch::kCPU);
  return run;
}

// The rows of a run's validation.csv (keep_best's), its header checked.
struct ValidationRow {
  int64_t steps;
  std::string policy;
  int episodes;
  double r, worst_return, worst_staleness;
  bool passed;
};
inline std::vector<ValidationRow> validation_rows(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::vector<ValidationRow> rows;
  std::getline(in, line);
  EXPECT_EQ(line, "env_steps,policy,episodes,r_avg,r_se,worst_return,worst_staleness_max,passed");
  while (std::getline(in, line)) {
    std::istringstream f(line);
    std::vector<std::string> v;
    for (std::string x; std::getline(f, x, ',');) v.push_back(x);
    EXPECT_EQ(v.size(), 8u) << line;
    if (v.size() != 8u) continue;
    rows.push_back(
        {std::stoll(v[0]), v[1], std::stoi(v[2]), std::stod(v[3]), std::stod(v[5]), std::stod(v[6]), v[7] == "1"});
  }
  return rows;
}

// A tiny run with keep_best on: marks every 80 env-steps of 2 episodes, 6 validation episodes
// (env seed 5), and the guard's two tests as asked.
inline TrainConfig guarded_train(const std::string& dir, int64_t total, bool guard, bool staleness) {
  TrainConfig cfg = tiny_train(dir);
  cfg.total_env_steps = total;
  cfg.eval_every = 80;
  cfg.eval_mark_episodes = 2;
  cfg.keep_best = true;
  cfg.keep_best_guard = guard;
  cfg.keep_best_guard_staleness = staleness;
  cfg.validation_seed = 5;
  cfg.validation_episodes = 6;
  return cfg;
}

inline void expect_all_in(const std::string& msg, const std::vector<std::string>& parts) {
  EXPECT_FALSE(msg.empty()) << "no ValueError";
  for (const auto& p : parts) EXPECT_NE(msg.find(p), std::string::npos) << "'" << p << "' not in: " << msg;
}

}  // namespace galopp::train_test
