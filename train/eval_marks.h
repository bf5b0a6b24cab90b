// Evaluations at fixed marks during training (train key eval_every): the current policy,
// argmax (the paper's) and sampled, on the same seeded episodes as GS, the reference
// evaluated once per run. One CSV row per policy and mark, run_dir/evals.csv:
//   env_steps, train_seconds, policy, episodes, r_avg, r_std, worst_staleness_max,
//   disconnection_pct, eval_seconds
// train_seconds counts training only (not these evaluations). The GS row has env_steps 0.
#pragma once

#include <cstdint>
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
  // keep_best: argmax R_avg of net on the validation episodes (env seed validation_seed, as
  // many episodes as a mark) and its standard error, written to no file.
  struct Validation {
    double r = 0, se = 0;
  };
  Validation validate(GaloppNet net) const;
  // The training seconds of the last kept mark (a resumed run continues the count).
  double resumed_train_seconds() const { return resumed_seconds_; }

 private:
  void append(const EvalMetrics& m, int64_t env_steps, double train_seconds);
  EnvConfig env_cfg_;
  EvalOptions opt_;
  uint64_t validation_seed_ = 1;
  std::string path_;
  int64_t every_ = 0, total_ = 0, last_mark_ = 0;
  double resumed_seconds_ = 0;
};

// keep_best's rule: the run keeps the latest mark whose validation R_avg is within
// kKeepBestTolerance standard errors of the difference from the best mark's. Picking the
// maximum alone picks on noise: on an H200 (docs/results/learning_h200_session9) open_room
// seed 2 kept its 15M mark over its 30M one by 0.3 standard errors of 50 validation episodes,
// and the 15M policy had a looping episode (-160M) in the evaluation that the 30M one has not.
// A later mark is trained longer with a smaller learning rate and entropy; it gives way only
// to a mark that is better beyond the noise.
constexpr double kKeepBestTolerance = 2.0;
class KeepBest {
 public:
  // The state of a run so far (best: the highest validation R_avg; kept: the mark kept).
  struct Mark {
    int64_t env_steps = -1;
    double r = 0, se = 0;
  };
  Mark best, kept;
  // Takes a new mark; true when it becomes the kept one (its policy is to be exported).
  bool offer(const Mark& m);
};

}  // namespace galopp
