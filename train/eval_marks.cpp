#include "train/eval_marks.h"

#include <fmt/format.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include "train/learned_policy.h"
#include "vecenv/files.h"

namespace galopp {

namespace {
const char* kHeader =
    "env_steps,train_seconds,policy,episodes,r_avg,r_std,worst_staleness_max,disconnection_pct,eval_seconds\n";
}  // namespace

EvalMarks::EvalMarks(const EnvConfig& env_cfg, const TrainConfig& cfg, const torch::Device& device,
                     int64_t resume_env_steps)
    : env_cfg_(env_cfg),
      validation_seed_(static_cast<uint64_t>(cfg.validation_seed)),
      path_(cfg.run_dir + "/evals.csv"),
      every_(cfg.eval_every),
      total_(cfg.total_env_steps) {
  if (every_ <= 0) return;
  opt_.episodes = cfg.eval_mark_episodes > 0 ? cfg.eval_mark_episodes : std::max(1, cfg.eval_episodes);
  opt_.device = device;
  opt_.num_threads = cfg.num_threads;
  opt_.progress = false;
  // Keep the rows up to the resumed mark (written before an interruption: later ones go).
  std::string kept = kHeader;
  bool have_reference = false;
  if (resume_env_steps >= 0 && file_exists(path_)) {
    std::ifstream in(path_);
    std::string line;
    while (std::getline(in, line)) {
      if (line.rfind("env_steps,", 0) == 0 || line.empty()) continue;
      std::istringstream fields(line);
      std::string steps, seconds, policy;
      if (!std::getline(fields, steps, ',') || !std::getline(fields, seconds, ',') ||
          !std::getline(fields, policy, ','))
        continue;
      int64_t s = 0;
      try {
        s = std::stoll(steps);
      } catch (const std::exception&) {
        continue;  // a torn line
      }
      if (s > resume_env_steps) continue;
      kept += line + "\n";
      if (policy == "gs") have_reference = true;
      if (s > 0) {
        last_mark_ = std::max(last_mark_, s);
        resumed_seconds_ = std::max(resumed_seconds_, std::stod(seconds));
      }
    }
  }
  atomic_write_text(path_, kept);
  if (!have_reference) append(galopp::evaluate(env_cfg_, "gs", baseline_policy(kBaselineGS), opt_), 0, 0.0);
}

bool EvalMarks::due(int64_t env_steps) const {
  if (every_ <= 0 || env_steps <= last_mark_) return false;
  return env_steps / every_ > last_mark_ / every_ || env_steps >= total_;
}

void EvalMarks::evaluate(GaloppNet net, int64_t env_steps, double train_seconds) {
  append(galopp::evaluate(env_cfg_, "galopp", learned_policy(net, false), opt_), env_steps, train_seconds);
  append(galopp::evaluate(env_cfg_, "galopp-sampled", learned_policy(net, true), opt_), env_steps, train_seconds);
  last_mark_ = env_steps;
}

EvalMarks::Validation EvalMarks::validate(GaloppNet net) const {
  EvalOptions opt = opt_;
  opt.seed = validation_seed_;
  const auto m = galopp::evaluate(env_cfg_, "galopp", learned_policy(net, false), opt);
  return {m.episode_return.mean, m.episode_return.std / std::sqrt(std::max(1, m.episodes))};
}

bool KeepBest::offer(const Mark& m) {
  if (best.env_steps < 0 || m.r > best.r) best = m;
  const bool keep = best.r - m.r <= kKeepBestTolerance * std::sqrt(best.se * best.se + m.se * m.se);
  if (keep) kept = m;
  return keep;
}

void EvalMarks::append(const EvalMetrics& m, int64_t env_steps, double train_seconds) {
  std::ofstream(path_, std::ios::app) << fmt::format(
      "{},{:.3f},{},{},{:.6g},{:.6g},{:.6g},{:.6g},{:.3f}\n", env_steps, train_seconds, m.policy, m.episodes,
      m.episode_return.mean, m.episode_return.std, m.worst_staleness_max, m.disconnection_pct.mean, m.seconds);
}

}  // namespace galopp
