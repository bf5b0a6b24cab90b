// Evaluations at fixed marks during training (train key eval_every): the current policy,
// argmax (the paper's) and sampled, on the same seeded episodes as GS, the reference
// evaluated once per run. One CSV row per policy and mark, run_dir/evals.csv:
//   env_steps, train_seconds, policy, episodes, r_avg, r_std, worst_staleness_max,
//   disconnection_pct, eval_seconds
// train_seconds counts training only (not these evaluations). The GS row has env_steps 0.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "train/networks.h"
#include "train/train_config.h"
#include "vecenv/evaluate.h"

namespace galopp {

class EvalMarks {
 public:
  // resume_env_steps >= 0: keep the rows of marks up to it (a resumed run), else start anew.
  EvalMarks(const EnvConfig& env_cfg, const TrainConfig& cfg, const torch::Device& device, int64_t resume_env_steps);
  bool enabled() const { return every_ > 0; }
  // Whether a mark is due after env_steps (every eval_every env-steps, and at the end).
  bool due(int64_t env_steps) const;
  // Evaluates net (argmax and sampled) at env_steps and appends their rows.
  void evaluate(GaloppNet net, int64_t env_steps, double train_seconds);
  // keep_best: argmax R_avg of net on the validation episodes (env seed validation_seed,
  // validation_episodes of them, else as many as a mark) with its standard error, the worst
  // episode and the worst staleness; passed: the guard's tests against GS on the same episodes
  // (keep_best_guard's, keep_best_guard_staleness's: those switched on; true with neither). One
  // row per call in run_dir/validation.csv.
  struct Validation {
    double r = 0, se = 0, worst_return = 0, worst_staleness = 0;
    bool passed = true;
  };
  Validation validate(GaloppNet net, int64_t env_steps);
  // The training seconds of the last kept mark (a resumed run continues the count).
  double resumed_train_seconds() const { return resumed_seconds_; }
  // The evaluations whose steps replayed a CUDA graph (CUDA, cuda_graph not off,
  // eval_cuda_graph, not bf16),
  // and why a capture failed (empty: none did; after one failure every evaluation is eager).
  int graphed_evaluations() const { return graph_state_->evaluations; }
  const std::string& graph_failure() const { return graph_state_->failed; }

 private:
  void append(const EvalMetrics& m, int64_t env_steps, double train_seconds);
  void append_validation(const Validation& v, int64_t env_steps, const char* policy) const;
  EnvConfig env_cfg_;
  EvalOptions opt_, validation_opt_;
  bool guard_ = false, guard_staleness_ = false;
  Validation gs_validation_;  // GS on the validation episodes (the guard's reference, both tests)
  std::string path_, validation_path_;
  int64_t every_ = 0, total_ = 0, last_mark_ = 0;
  double resumed_seconds_ = 0;
  struct GraphState {
    int evaluations = 0;
    std::string failed;
  };
  std::shared_ptr<GraphState> graph_state_ = std::make_shared<GraphState>();  // shared with the runners
};

// keep_best's rule: the run keeps the latest mark whose validation R_avg is within
// kKeepBestTolerance standard errors of the difference from the best mark's. Picking the
// maximum alone picks on noise: on an H200 (docs/results/learning/popart_keep_best) open_room
// seed 2 kept its 15M mark over its 30M one by 0.3 standard errors of 50 validation episodes,
// and the 15M policy had a looping episode (-160M) in the evaluation that the 30M one has not.
// A later mark is trained longer with a smaller learning rate and entropy; it gives way only
// to a mark that is better beyond the noise.
constexpr double kKeepBestTolerance = 2.0;
// keep_best_guard's test: no validation episode worse than kGuardLoopFactor x GS's mean R_avg on
// the same episodes. A loop shows as such an episode (the quick preset's looping marks: -110k to
// -470k against GS's -46k). On the CPU preset a policy that loops in 1 of 100 episodes passed the
// plain rule (its looping marks are within the noise of the best: the loops widen their own
// standard error). The first form of the test, target 2 literally (1.5 x GS, and a worst
// staleness at most GS's), rejected clean last marks for a one-step or a few-percent excess on
// the validation episodes (seeds 18 and 22, docs/results/quick_cpu, "The loop guard").
constexpr double kGuardLoopFactor = 2.0;
bool passes_guard(double worst_return, double gs_mean_return);
// keep_best_guard_staleness's further test: the worst staleness of the validation episodes (max
// over them) at most GS's on the same episodes, target 2's second half. It is for open_room,
// whose argmax policy can leave a corner cell unseen for a whole episode without any episode
// near 2 x GS: an H100 run of seed 1 without it (docs/results/learning/staleness_guard) left
// cells (25, 6) and (26, 4) unseen from the start in 2 of 100 episodes (worst staleness 400,
// GS's 323) while its worst episode was 0.94 x GS's mean; its marks at 17.5M and 20M had 84 and 119.
bool passes_staleness_guard(double worst_staleness, double gs_worst_staleness);
class KeepBest {
 public:
  struct Mark {
    int64_t env_steps = -1;
    double r = 0, se = 0;
    bool passed = true;  // the guard's tests (true without keep_best_guard and keep_best_guard_staleness)
  };
  // The rule among a set of marks (best: the highest validation R_avg; kept: the mark kept).
  struct Track {
    Mark best, kept;
    bool offer(const Mark& m);  // true when m becomes the kept one
  };
  // guarded: the marks that passed; all: every mark. The rule in force is guarded's once a mark
  // has passed, all's before.
  Track guarded, all;
  bool any_passed() const { return guarded.kept.env_steps >= 0; }
  const Track& in_force() const { return any_passed() ? guarded : all; }
  const Mark& kept() const { return in_force().kept; }
  const Mark& best() const { return in_force().best; }
  // Takes a new mark; true when it becomes the kept one (its policy is to be exported). The kept
  // mark changes only to the mark offered, so one exported policy always holds it.
  bool offer(const Mark& m);

  // run_dir/best.json: the kept mark and the best one of the rule in force, with the rule's
  // settings, and both tracks for a resume. Written atomically.
  void save(const std::string& path, const TrainConfig& cfg) const;
  // The tracks of a best.json (the ones it has: a file without the guard's tracks records one
  // rule, under which every mark passes, so the tracks are equal).
  static KeepBest load(const std::string& path);
};

}  // namespace galopp
