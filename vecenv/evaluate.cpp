#include "vecenv/evaluate.h"

#include <fmt/format.h>

#include <chrono>
#include <cmath>

#include "common/errors.h"
#include "common/progress.h"

namespace galopp {

namespace {

MeanStd mean_std(const torch::Tensor& x) {
  MeanStd m;
  m.mean = x.mean().item<double>();
  m.std = x.std(/*unbiased=*/false).item<double>();  // population (ddof 0), SPEC 13
  return m;
}

}  // namespace

EvalMetrics summarize(const std::string& name, const torch::Tensor& stats) {
  EvalMetrics m;
  m.policy = name;
  m.episodes = static_cast<int>(stats.size(0));
  m.episode_return = mean_std(stats.select(1, kStatReturn));
  m.episode_return_min = stats.select(1, kStatReturn).min().item<double>();
  m.disconnection_pct = mean_std(stats.select(1, kStatDisconnected));
  m.mean_staleness = mean_std(stats.select(1, kStatMeanStaleness));
  m.fresh_fraction = mean_std(stats.select(1, kStatFreshFraction));
  m.worst_staleness = mean_std(stats.select(1, kStatWorstStaleness));
  m.worst_staleness_max = stats.select(1, kStatWorstStaleness).max().item<double>();
  return m;
}

EvalMetrics evaluate(const EnvConfig& config, const std::string& name, const PolicyFn& policy, const EvalOptions& opt) {
  if (opt.episodes < 1) throw ValueError("evaluate: episodes = " + std::to_string(opt.episodes) + ", expected >= 1");
  const int envs = std::min(opt.episodes, std::max(1, opt.max_envs));
  const int rounds = (opt.episodes + envs - 1) / envs;
  const int T = config.episode_length;
  VecEnv env(config, envs, opt.seed, opt.device, opt.num_threads);
  Progress progress("eval " + name, static_cast<int64_t>(rounds) * T * envs, "env-steps", opt.progress);
  std::vector<torch::Tensor> finished;
  const auto start = std::chrono::steady_clock::now();
  const StepFn one_step = [&] {
    policy(env);
    env.step();
  };
  const StepRunner run = opt.step_runner ? opt.step_runner() : StepRunner();
  for (int round = 0; round < rounds; ++round) {
    if (round > 0) env.reset();  // in place: the buffers keep their addresses
    for (int t = 0; t < T; ++t) {
      if (run) {
        run(one_step);
      } else {
        one_step();
      }
      progress.update((static_cast<int64_t>(round) * T + t + 1) * envs);
    }
    env.check_errors();
    const int take = std::min(envs, opt.episodes - round * envs);
    finished.push_back(env.buffer(Buffer::kEpisodeStats).narrow(0, 0, take).cpu().clone());
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  progress.finish();
  EvalMetrics m = summarize(name, torch::cat(finished));
  m.seconds = seconds;
  m.env_steps_per_s = static_cast<double>(rounds) * T * envs / seconds;
  return m;
}

PolicyFn baseline_policy(Baseline kind) {
  return [kind](VecEnv& env) { env.baseline_actions(kind); };
}

Baseline parse_baseline(const std::string& name) {
  if (name == "rs") return kBaselineRS;
  if (name == "rsec") return kBaselineRSEC;
  if (name == "gs") return kBaselineGS;
  throw ValueError("policy '" + name + "': expected rs, rsec or gs");
}

nlohmann::json to_json(const EvalMetrics& m) {
  auto ms = [](const MeanStd& x) { return nlohmann::json{{"mean", x.mean}, {"std", x.std}}; };
  return {{"policy", m.policy},
          {"episodes", m.episodes},
          {"episode_return", ms(m.episode_return)},
          {"episode_return_min", m.episode_return_min},
          {"disconnection_pct", ms(m.disconnection_pct)},
          {"mean_staleness", ms(m.mean_staleness)},
          {"fresh_fraction", ms(m.fresh_fraction)},
          {"worst_staleness", ms(m.worst_staleness)},
          {"worst_staleness_max", m.worst_staleness_max},
          {"seconds", m.seconds},
          {"env_steps_per_s", m.env_steps_per_s}};
}

std::string metrics_table(const std::vector<EvalMetrics>& rows) {
  std::string out = fmt::format("| {:<14} | {:>5} | {:>22} | {:>15} | {:>15} | {:>13} | {:>13} |\n", "policy", "n",
                                "R_avg +- std", "disconn. %", "mean stale.", "fresh frac.", "worst stale.");
  out += "|" + std::string(16, '-') + "|" + std::string(7, '-') + "|" + std::string(24, '-') + "|" +
         std::string(17, '-') + "|" + std::string(17, '-') + "|" + std::string(15, '-') + "|" + std::string(15, '-') +
         "|\n";
  for (const auto& m : rows) {
    out += fmt::format(
        "| {:<14} | {:>5} | {:>12.0f} +- {:>6.0f} | {:>6.2f} +- {:>5.2f} | {:>6.2f} +- {:>5.2f} | {:>5.3f} +- {:.3f} | "
        "{:>13.1f} |\n",
        m.policy, m.episodes, m.episode_return.mean, m.episode_return.std, m.disconnection_pct.mean,
        m.disconnection_pct.std, m.mean_staleness.mean, m.mean_staleness.std, m.fresh_fraction.mean,
        m.fresh_fraction.std, m.worst_staleness_max);
  }
  return out;
}

}  // namespace galopp
