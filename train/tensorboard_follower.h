// TensorBoard for `galopp train`: starts the Python follower that writes the run's
// metrics.jsonl and evals.csv as TensorBoard scalars while the run goes
// (python -m galopp.tensorboard RUN_DIR, python/galopp/tensorboard.py), and stops it at the
// end. The trainer knows nothing of it: it only writes and flushes its logs.
#pragma once

#include <sys/types.h>

#include <string>

namespace galopp {

class TensorBoardFollower {
 public:
  // mode (train key `tensorboard`): "off" starts nothing; "on" starts the follower and waits
  // until it has imported torch.utils.tensorboard, a ValueError if it cannot; "auto" starts
  // it without waiting and, if it could not run (no tensorboard package), says so at stop().
  // The follower's output goes to run_dir/tensorboard.log.
  TensorBoardFollower(const std::string& mode, const std::string& run_dir, bool quiet);
  ~TensorBoardFollower();
  TensorBoardFollower(const TensorBoardFollower&) = delete;
  TensorBoardFollower& operator=(const TensorBoardFollower&) = delete;

  // Closes the follower's stdin: it reads what is left of the logs, flushes and exits
  // (SIGKILL after 30 s). Reports a follower that could not run (auto mode). Idempotent.
  void stop();
  bool started() const { return pid_ > 0; }

 private:
  pid_t pid_ = -1;
  int stdin_fd_ = -1;  // our end of the follower's stdin
  std::string mode_, run_dir_;
  bool quiet_ = false;
};

}  // namespace galopp
