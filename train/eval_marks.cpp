#include "train/eval_marks.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <functional>
#include <memory>
#include <sstream>
#include <vector>

#include "common/files.h"
#include "train/cuda_graphs.h"
#include "train/learned_policy.h"

namespace galopp {

namespace {
const char* kHeader =
    "env_steps,train_seconds,policy,episodes,r_avg,r_std,worst_staleness_max,disconnection_pct,eval_seconds\n";
const char* kValidationHeader = "env_steps,policy,episodes,r_avg,r_se,worst_return,worst_staleness_max,passed\n";

// The rows of a marks file (header first, env_steps in the first column, policy in column
// policy_column) up to resume_env_steps: a resumed run drops the rows written after its
// checkpoint. Calls row(env_steps, policy, fields) for each row kept; torn lines are dropped.
std::string rows_up_to(const std::string& path, const char* header, int64_t resume_env_steps, int policy_column,
                       const std::function<void(int64_t, const std::string&, const std::vector<std::string>&)>& row) {
  std::string kept = header;
  if (resume_env_steps < 0 || !file_exists(path)) return kept;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("env_steps,", 0) == 0 || line.empty()) continue;
    std::istringstream text(line);
    std::vector<std::string> fields;
    for (std::string f; std::getline(text, f, ',');) fields.push_back(f);
    if (static_cast<int>(fields.size()) <= policy_column) continue;
    int64_t s = 0;
    try {
      s = std::stoll(fields[0]);
    } catch (const std::exception&) {
      continue;  // a torn line
    }
    if (s > resume_env_steps) continue;
    kept += line + "\n";
    row(s, fields[policy_column], fields);
  }
  return kept;
}
}  // namespace

bool passes_guard(double worst_return, double gs_mean_return) {
  return worst_return >= kGuardLoopFactor * gs_mean_return;
}

bool passes_staleness_guard(double worst_staleness, double gs_worst_staleness) {
  return worst_staleness <= gs_worst_staleness;
}

EvalMarks::EvalMarks(const EnvConfig& env_cfg, const TrainConfig& cfg, const torch::Device& device,
                     int64_t resume_env_steps)
    : env_cfg_(env_cfg),
      guard_(cfg.keep_best_guard),
      guard_staleness_(cfg.keep_best_guard_staleness),
      path_(cfg.run_dir + "/evals.csv"),
      validation_path_(cfg.run_dir + "/validation.csv"),
      every_(cfg.eval_every),
      total_(cfg.total_env_steps) {
  if (every_ <= 0) return;
  opt_.episodes = cfg.eval_mark_episodes > 0 ? cfg.eval_mark_episodes : std::max(1, cfg.eval_episodes);
  opt_.device = device;
  opt_.num_threads = cfg.num_threads;
  opt_.progress = false;
  // The learned policy's steps as one CUDA graph per evaluation, where the rollout has graphs:
  // the marks and validations are ~1,000 short steps each, bound by launch overhead. A failed
  // capture warns once and evaluates eagerly.
  if (cfg.eval_cuda_graph && CudaGraphs::wanted(cfg.cuda_graph, cfg.precision, device.is_cuda())) {
    auto graphs = graph_state_;
    opt_.step_runner = [graphs] {
      if (!graphs->failed.empty()) return StepRunner();  // one failed capture: eager from then on
      auto graphed = std::make_shared<GraphedSteps>();
      return StepRunner([graphed, graphs, counted = false](const StepFn& step) mutable {
        (*graphed)(step);
        if (graphed->replaying() && !counted) {
          counted = true;
          ++graphs->evaluations;
        }
        if (!graphed->reason().empty() && graphs->failed.empty()) {
          graphs->failed = graphed->reason();
          fmt::print(stderr, "eval marks: evaluating without CUDA graphs ({})\n", graphs->failed);
        }
      });
    };
  }
  validation_opt_ = opt_;
  validation_opt_.seed = static_cast<uint64_t>(cfg.validation_seed);
  if (cfg.validation_episodes > 0) validation_opt_.episodes = cfg.validation_episodes;
  auto eager = [](EvalOptions o) {  // GS, evaluated once per run: no graph
    o.step_runner = nullptr;
    return o;
  };
  // Keep the rows up to the resumed mark (written before an interruption: later ones go).
  bool have_reference = false;
  const std::string kept =
      rows_up_to(path_, kHeader, resume_env_steps, 2, [&](int64_t s, const std::string& policy, const auto& f) {
        if (policy == "gs") have_reference = true;
        if (s > 0) {
          last_mark_ = std::max(last_mark_, s);
          resumed_seconds_ = std::max(resumed_seconds_, std::stod(f[1]));
        }
      });
  atomic_write_text(path_, kept);
  if (!have_reference) append(galopp::evaluate(env_cfg_, "gs", baseline_policy(kBaselineGS), eager(opt_)), 0, 0.0);
  if (!cfg.keep_best) return;
  // GS on the validation episodes: the file's reference row, and the guard's reference (scored
  // again on a resume: the guard compares with the exact value, not the row's rounding).
  bool have_gs = false;
  atomic_write_text(validation_path_, rows_up_to(validation_path_, kValidationHeader, resume_env_steps, 1,
                                                 [&](int64_t, const std::string& policy, const auto&) {
                                                   have_gs = have_gs || policy == "gs";
                                                 }));
  if (have_gs && !guard_ && !guard_staleness_) return;  // the row is there and nothing else needs GS
  const auto gs = galopp::evaluate(env_cfg_, "gs", baseline_policy(kBaselineGS), eager(validation_opt_));
  gs_validation_ = {gs.episode_return.mean, gs.episode_return.std / std::sqrt(std::max(1, gs.episodes)),
                    gs.episode_return_min, gs.worst_staleness_max, true};
  if (!have_gs) append_validation(gs_validation_, 0, "gs");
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

EvalMarks::Validation EvalMarks::validate(GaloppNet net, int64_t env_steps) {
  const auto m = galopp::evaluate(env_cfg_, "galopp", learned_policy(net, false), validation_opt_);
  Validation v{m.episode_return.mean, m.episode_return.std / std::sqrt(std::max(1, m.episodes)), m.episode_return_min,
               m.worst_staleness_max, true};
  if (guard_) v.passed = passes_guard(v.worst_return, gs_validation_.r);
  if (guard_staleness_) {
    v.passed = v.passed && passes_staleness_guard(v.worst_staleness, gs_validation_.worst_staleness);
  }
  append_validation(v, env_steps, "galopp");
  return v;
}

bool KeepBest::Track::offer(const Mark& m) {
  if (best.env_steps < 0 || m.r > best.r) best = m;
  const bool keep = best.r - m.r <= kKeepBestTolerance * std::sqrt(best.se * best.se + m.se * m.se);
  if (keep) kept = m;
  return keep;
}

bool KeepBest::offer(const Mark& m) {
  const bool kept_all = all.offer(m);
  const bool kept_guarded = m.passed && guarded.offer(m);
  return guarded.kept.env_steps >= 0 ? kept_guarded : kept_all;
}

void EvalMarks::append_validation(const Validation& v, int64_t env_steps, const char* policy) const {
  append_text(validation_path_,
              fmt::format("{},{},{},{:.6g},{:.6g},{:.6g},{:.6g},{}\n", env_steps, policy, validation_opt_.episodes, v.r,
                          v.se, v.worst_return, v.worst_staleness, v.passed ? 1 : 0));
}

void EvalMarks::append(const EvalMetrics& m, int64_t env_steps, double train_seconds) {
  append_text(path_, fmt::format("{},{:.3f},{},{},{:.6g},{:.6g},{:.6g},{:.6g},{:.3f}\n", env_steps, train_seconds,
                                 m.policy, m.episodes, m.episode_return.mean, m.episode_return.std,
                                 m.worst_staleness_max, m.disconnection_pct.mean, m.seconds));
}

namespace {

nlohmann::json track_json(const KeepBest::Track& t) {
  return nlohmann::json{{"env_steps", t.kept.env_steps},     {"validation_r_avg", t.kept.r},
                        {"validation_se", t.kept.se},        {"best_env_steps", t.best.env_steps},
                        {"best_validation_r_avg", t.best.r}, {"best_validation_se", t.best.se}};
}

KeepBest::Track track_of(const nlohmann::json& j) {
  KeepBest::Track t;
  // A best.json with the kept mark alone: it is the best.
  t.kept = {j.at("env_steps").get<int64_t>(), j.at("validation_r_avg").get<double>(), j.value("validation_se", 0.0)};
  t.best = {j.value("best_env_steps", t.kept.env_steps), j.value("best_validation_r_avg", t.kept.r),
            j.value("best_validation_se", t.kept.se)};
  return t;
}

}  // namespace

void KeepBest::save(const std::string& path, const TrainConfig& cfg) const {
  auto j = track_json(in_force());
  j["tolerance_se"] = kKeepBestTolerance;
  j["validation_seed"] = cfg.validation_seed;
  j["guard"] = cfg.keep_best_guard;
  j["guard_staleness"] = cfg.keep_best_guard_staleness;
  j["passed"] = any_passed();
  j["guarded"] = track_json(guarded);  // an empty track is written with env_steps -1
  j["all"] = track_json(all);
  atomic_write_text(path, j.dump() + "\n");
}

KeepBest KeepBest::load(const std::string& path) {
  std::ifstream in(path);
  const auto j = nlohmann::json::parse(in);
  KeepBest keep;
  keep.all = track_of(j.contains("all") ? j.at("all") : j);
  keep.guarded = j.contains("guarded") ? track_of(j.at("guarded")) : keep.all;
  return keep;
}

}  // namespace galopp
