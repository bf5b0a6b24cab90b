// Data-parallel training: 2 processes (launched by `galopp train --nproc-per-node 2`, the
// collectives over c10d's TCPStore) must end with the parameters of a single process over
// the same total batch, and a resume may use another number of ranks.
#include <gtest/gtest.h>

#include <cstdlib>
#include <string>

#include "tests/test_util.h"
#include "train/checkpoint.h"
#include "train/mappo.h"
#include "vecenv/files.h"

namespace galopp {
namespace {

const std::string kArgs =
    " --set map=small_room --set num_agents=2 --set num_anchors=1 --set sensing_range=5 --set episode_length=20"
    " --set num_envs=8 --set rollout_steps=10 --set epochs=2 --set minibatches=1 --set device=cpu"
    " --set num_threads=1 --no-eval --quiet";

int train(const std::string& run_dir, const std::string& extra) {
  const std::string cmd = std::string(GALOPP_CLI_PATH) + " train" + kArgs + " --set run_dir=" + run_dir + " " + extra;
  return std::system(cmd.c_str());
}

double max_difference(const std::string& a_path, const std::string& b_path, double* scale) {
  GaloppNet a = load_policy(a_path, torch::kCPU), b = load_policy(b_path, torch::kCPU);
  const auto pa = a->named_parameters(), pb = b->named_parameters();
  double diff = 0;
  *scale = 0;
  for (const auto& kv : pa) {
    diff = std::max(diff, (kv.value() - pb[kv.key()]).abs().max().item<double>());
    *scale = std::max(*scale, kv.value().abs().max().item<double>());
  }
  return diff;
}

TEST(Distributed, TwoRanksEqualOneProcessOverTheSameBatch) {
  const std::string dir = testing::temp_dir("dist");
  ASSERT_EQ(train(dir + "/single", "--set total_env_steps=240"), 0);
  ASSERT_EQ(train(dir + "/ranks", "--set total_env_steps=240 --nproc-per-node 2"), 0);
  double scale = 0;
  const double diff = max_difference(dir + "/single/policy.pt", dir + "/ranks/policy.pt", &scale);
  RecordProperty("max_abs_difference", std::to_string(diff));
  EXPECT_GT(scale, 0.01);
  EXPECT_LT(diff, 1e-5 * std::max(1.0, scale)) << "after 3 updates";
  // A different seed does move the parameters: the comparison can fail.
  ASSERT_EQ(train(dir + "/other", "--set total_env_steps=240 --set seed=9"), 0);
  EXPECT_GT(max_difference(dir + "/single/policy.pt", dir + "/other/policy.pt", &scale), 1e-3);
}

TEST(Distributed, ResumeWithAnotherNumberOfRanks) {
  const std::string dir = testing::temp_dir("dist_resume");
  ASSERT_EQ(train(dir + "/single", "--set total_env_steps=480"), 0);
  // Two ranks stop after the first episode boundary (160 steps), one process finishes.
  ASSERT_EQ(train(dir + "/mixed", "--set total_env_steps=480 --stop-after 160 --nproc-per-node 2"), 0);
  ASSERT_EQ(train(dir + "/mixed", "--set total_env_steps=480 --resume"), 0);
  double scale = 0;
  EXPECT_LT(max_difference(dir + "/single/policy.pt", dir + "/mixed/policy.pt", &scale), 1e-5 * std::max(1.0, scale));
}

}  // namespace
}  // namespace galopp
