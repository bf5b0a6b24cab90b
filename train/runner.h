// The run loop around Trainer::update() (train/mappo.h): the env-step budget, the progress
// line, logs (progress.csv, metrics.jsonl), checkpoints at episode boundaries, evaluations at
// marks and keep_best, a time limit, the exported policy. The learner knows none of these.
#pragma once

#include <cstdint>

#include "train/mappo.h"

namespace galopp {

struct RunOptions {
  bool resume = false;            // continue from run_dir/checkpoint.pt when there is one
  bool progress = true;           // the progress line on stderr
  int64_t stop_at_env_steps = 0;  // > 0: end early at the first update that reaches it, as an
                                  // interruption would (the schedule unchanged)
  double time_limit_s = 0;        // > 0: end at the first episode boundary after that many seconds,
                                  // with a checkpoint and the exported policy (the learning-rate
                                  // schedule is not shortened)
};

// Trains to cfg.total_env_steps with progress, logs in run_dir and checkpoints. Returns true
// when the run ended on the time limit.
bool run_training(Trainer& trainer, const RunOptions& options = {});

}  // namespace galopp
