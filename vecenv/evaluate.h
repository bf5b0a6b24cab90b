// The paper's evaluation protocol (SPEC 13): n episodes of T steps from the same seeds for
// every policy; R_avg with its (population) standard deviation and the other metrics.
#pragma once

#include <nlohmann/json.hpp>

#include <functional>
#include <string>

#include "vecenv/vec_env.h"

namespace galopp {

// One evaluation step's work (the policy, then the env's step), and what runs it: an empty
// runner runs it as is; train/cuda_graphs.h's GraphedSteps captures it once as a CUDA graph
// and replays it (the same kernels, without their launch overhead).
using StepFn = std::function<void()>;
using StepRunner = std::function<void(const StepFn&)>;

struct EvalOptions {
  int episodes = 100;   // n
  int max_envs = 1024;  // environments stepped together; more episodes run in rounds
  uint64_t seed = 0;    // env seed: episode k of every policy starts the same way
  int num_threads = 0;  // CPU threads (0: all cores)
  torch::Device device = torch::kCPU;
  bool progress = true;
  // Makes the runner of one evaluation's steps, called once per evaluate() (a graph holds the
  // addresses of that call's env); empty: every step runs eagerly.
  std::function<StepRunner()> step_runner;
};

struct MeanStd {
  double mean = 0, std = 0;
};

struct EvalMetrics {
  std::string policy;
  int episodes = 0;
  MeanStd episode_return;         // R_ep (negative; closer to 0 is better)
  double episode_return_min = 0;  // the worst episode's R_ep
  MeanStd disconnection_pct;      // % of auxiliary-steps unlocalized
  MeanStd mean_staleness;         // -R over free cells, averaged over the T steps
  MeanStd fresh_fraction;         // fraction of free cells with R == 0, averaged over steps
  MeanStd worst_staleness;        // per-episode max of -R
  double worst_staleness_max = 0;
  double seconds = 0;
  double env_steps_per_s = 0;
};

// Fills env.actions() for the env's current state.
using PolicyFn = std::function<void(VecEnv&)>;

EvalMetrics evaluate(const EnvConfig& config, const std::string& name, const PolicyFn& policy,
                     const EvalOptions& options);
// Metrics from finished episodes' statistics, a float64 [n, kNumStats] CPU tensor.
EvalMetrics summarize(const std::string& name, const torch::Tensor& episode_stats);
PolicyFn baseline_policy(Baseline kind);
Baseline parse_baseline(const std::string& name);  // rs, rsec, gs
nlohmann::json to_json(const EvalMetrics& m);
std::string metrics_table(const std::vector<EvalMetrics>& rows);

}  // namespace galopp
