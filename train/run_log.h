// The run directory's text logs, written by the main process: config.yaml (the run's
// configuration), progress.csv (one row per update) and metrics.jsonl (the same as JSON
// lines, blank episode fields left out).
#pragma once

#include <cstdint>
#include <string>

#include "train/train_config.h"
#include "vecenv/config.h"

namespace galopp {

// The diagnostics of one update (a progress.csv row).
struct UpdateLog {
  int64_t update = 0, env_steps = 0;
  double sps = 0, episode_return = 0, disconnection_pct = 0;
  double policy_loss = 0, value_loss = 0, entropy = 0, approx_kl = 0, clipfrac = 0, explained_variance = 0;
  double grad_norm = 0, lr = 0;
  double env_s = 0, inference_s = 0, learn_s = 0;  // phase times (exact with profile: true)
  int episodes = 0;                                // episodes that finished during this update
};

class RunLog {
 public:
  // write: false on every rank but the main one (nothing is written). resume: continue the
  // logs in run_dir, dropping their rows of updates after `updates` (the checkpoint's: they
  // were written before an interruption), else start them anew.
  RunLog(const EnvConfig& env_cfg, const TrainConfig& cfg, bool write, bool resume, int64_t updates);
  // Appends one row to each log, flushed.
  void append(const UpdateLog& l);

 private:
  std::string csv_, jsonl_;  // the logs' paths (empty: this rank writes none)
};

}  // namespace galopp
