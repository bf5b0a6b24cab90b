// The run loop around Trainer::update() (train/mappo.h): the env-step budget, the progress
// line, logs (progress.csv, metrics.jsonl), checkpoints at episode boundaries, evaluations at
// marks and keep_best, a time limit, the exported policy. The learner knows none of these.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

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
  bool overwrite = false;         // a run_dir that holds a run: delete that run's files and start
                                  // fresh (without it, and without resume, such a run_dir is refused)
  bool resume_or_start = false;   // with resume: no checkpoint starts a fresh run (said on stderr)
                                  // instead of being an error (restart loops)
};

// The files a training writes into its run_dir (checkpoints, policies, logs, marks, the
// evaluation, profiles, TensorBoard events); --overwrite deletes these and nothing else.
bool is_run_file(const std::string& name);

// Trains to cfg.total_env_steps with progress, logs in run_dir and checkpoints. Returns true
// when the run ended on the time limit. The run_dir is locked while it trains (a second
// training is refused naming the holder); one that holds a run (checkpoint.pt, policy.pt or a
// log) is refused unless options.resume or options.overwrite; resume needs a checkpoint unless
// options.resume_or_start. Refusals are ValueErrors naming the run_dir and what to pass.
bool run_training(Trainer& trainer, const RunOptions& options = {});

// run_training's loop in parts, for trainers stepped together (train/multi_run.h): the
// constructor starts the run (lock, run_dir check, resume, logs, marks), after_update() does
// what follows one update (logs, progress, checkpoint, marks, keep_best, the time limit) and
// finish() ends it (checkpoint, kept mark, policy.pt); it returns true on the time limit.
class RunLoop {
 public:
  RunLoop(Trainer& trainer, const RunOptions& options);
  ~RunLoop();
  bool wants_update() const;
  void after_update(const UpdateLog& log);
  // Ends the run at this update as the time limit does (a run stepped with others that reached it).
  void stop_on_time_limit();
  bool timed_out() const;
  bool finish();

 private:
  struct State;
  std::unique_ptr<State> s_;
};

}  // namespace galopp
