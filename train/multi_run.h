// Many runs in one process: R trainers (each with its own env, network, Adam, value
// normalizer, generator, run_dir, logs, marks, checkpoints and policy.pt, all in a single
// run's formats) whose learning phases share one batched forward and backward per minibatch
// (GaloppNetImpl::forward_stacked: the runs' weights stacked, the GEMMs batched over runs).
// Each run learns what it would learn alone, up to float rounding (tests/test_train_multi_run.cpp).
// The runs differ in seed and in any key that keeps the network's shape and the learning
// phase's cadence: rho, Delta, the map, the reward, the learning rate (docs/TRAINING.md).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "train/mappo.h"
#include "train/runner.h"

namespace galopp {

class MultiTrainer {
 public:
  // The runs must agree on what the shared learning phase needs: the device, one process,
  // num_envs, rollout_steps, epochs, minibatches, total_env_steps, the episode length,
  // precision, cuda_graph, adam and the network's shape; otherwise a ValueError names the run and the key.
  explicit MultiTrainer(std::vector<std::unique_ptr<Trainer>> runs);

  // One update of every run: each run's rollout, then the learning phases together. The logs'
  // sps is each run's env-steps over the update's wall time (R runs step R times that).
  std::vector<UpdateLog> update();

  size_t size() const { return runs_.size(); }
  Trainer& run(size_t r) { return *runs_.at(r); }

 private:
  // One minibatch of every run (idx: each run's indices): the stacked forward, the sum of the
  // runs' losses, one backward, each run's clipping and Adam step. Graph-capturable as a
  // single run's minibatch is (cuda_graph: all: captured once, replayed after).
  void learn_minibatch(const std::vector<torch::Tensor>& idx);

  std::vector<std::unique_ptr<Trainer>> runs_;
  GraphedPhases learn_graph_;
};

// What a run's configs must share to be stacked with the first's ("" when they can).
std::string stack_mismatch(const EnvConfig& env0, const TrainConfig& cfg0, const EnvConfig& env,
                           const TrainConfig& cfg);

// run_training for R runs stepped together: each run's RunLoop, the progress line of the
// first; a time limit reached by one run ends them all at that update. Returns true on the
// time limit.
bool run_trainings(MultiTrainer& runs, const RunOptions& options = {});

}  // namespace galopp
