// Trainer tests, part files: every checkpoint, policy and log is written through the checked
// path (a failed write names the path and the reason, keeps the last good file and leaves no
// temporary) and every archive is verified when read (a corrupted, truncated or foreign file
// is refused naming its path and what is wrong). docs/RELIABILITY.md lists these rows.
#include <unistd.h>

#include <algorithm>
#include <cstdlib>

#include "common/lock.h"
#include "tests/train_helpers.h"
#include "train/archive_io.h"

namespace galopp {
namespace {

using namespace train_test;

void write_bytes(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
}

// Sets GALOPP_FAIL_WRITES for the scope (common/files.h's test hook).
struct FailWrites {
  explicit FailWrites(const char* text) { setenv("GALOPP_FAIL_WRITES", text, 1); }
  ~FailWrites() { unsetenv("GALOPP_FAIL_WRITES"); }
};

TEST(Files, ACorruptedPolicyIsRefusedNamingThePathAndTheMember) {
  torch::set_num_threads(1);
  const std::string dir = temp_dir("files_corrupt");
  Trainer t(tiny_env(), tiny_train(dir));
  const std::string path = dir + "/policy.pt";
  export_policy(t, path);
  ASSERT_EQ(archive_problem(read_file(path)), "");
  load_policy(path, torch::kCPU);  // the intact file loads
  std::string bytes = read_file(path);
  for (size_t i = bytes.size() / 3; i < bytes.size() / 3 + 400; ++i) bytes[i] = static_cast<char>(~bytes[i]);
  write_bytes(path, bytes);
  const std::string err = error_of([&] { load_policy(path, torch::kCPU); });
  expect_all_in(err, {path, "CRC-32"});
  EXPECT_EQ(err.find('\n'), std::string::npos) << err;  // no C++ frames
}

TEST(Files, TruncatedRandomAndForeignFilesAreRefused) {
  torch::set_num_threads(1);
  const std::string dir = temp_dir("files_truncated");
  Trainer t(tiny_env(), tiny_train(dir));
  export_policy(t, dir + "/policy.pt");
  const std::string good = read_file(dir + "/policy.pt");
  write_bytes(dir + "/half.pt", good.substr(0, good.size() / 2));
  expect_all_in(error_of([&] { load_policy(dir + "/half.pt", torch::kCPU); }), {dir + "/half.pt", "truncated"});
  write_bytes(dir + "/random.pt", std::string(5000, '\x5a'));
  expect_all_in(error_of([&] { load_policy(dir + "/random.pt", torch::kCPU); }), {dir + "/random.pt", "refused"});
  // A sound torch archive that is not a policy: its path, no C++ frames.
  torch::serialize::OutputArchive other;
  other.write("something", torch::ones({3}));
  save_archive(other, dir + "/other.pt");
  const std::string err = error_of([&] { load_policy(dir + "/other.pt", torch::kCPU); });
  expect_all_in(err, {dir + "/other.pt", "not a galopp policy"});
  EXPECT_EQ(err.find('\n'), std::string::npos) << err;
}

TEST(Files, ACorruptedCheckpointIsRefusedOnResume) {
  torch::set_num_threads(1);
  const std::string dir = temp_dir("files_ckpt");
  Trainer t(tiny_env(), tiny_train(dir));
  t.update();
  t.update();  // 2 x 10 steps: an episode boundary
  save_checkpoint(t, dir + "/checkpoint.pt");
  std::string bytes = read_file(dir + "/checkpoint.pt");
  bytes[bytes.size() / 2] = static_cast<char>(bytes[bytes.size() / 2] ^ 0x40);
  write_bytes(dir + "/checkpoint.pt", bytes);
  Trainer resumed(tiny_env(), tiny_train(dir));
  expect_all_in(error_of([&] { load_checkpoint(resumed, dir + "/checkpoint.pt"); }),
                {dir + "/checkpoint.pt", "refused"});
}

TEST(Files, AFailedWriteKeepsTheLastGoodFileAndLeavesNoTemporary) {
  torch::set_num_threads(1);
  const std::string dir = temp_dir("files_fail");
  Trainer t(tiny_env(), tiny_train(dir));
  const std::string path = dir + "/policy.pt";
  export_policy(t, path);
  const std::string before = read_file(path);
  t.update();  // other weights
  {
    FailWrites fail("policy.pt");
    try {
      export_policy(t, path);
      ADD_FAILURE() << "the write did not fail";
    } catch (const std::runtime_error& e) {
      expect_all_in(e.what(), {path, "No space left on device"});
    }
  }
  EXPECT_EQ(read_file(path), before);
  EXPECT_FALSE(file_exists(path + ".tmp"));
}

TEST(Files, ATrainingThatCannotWriteItsLogStopsWithTheErrorAndResumes) {
  torch::set_num_threads(1);
  const std::string dir = temp_dir("files_train");
  TrainConfig cfg = tiny_train(dir);
  {
    Trainer t(tiny_env(), cfg);
    run_training(t, {false, false, /*stop_at_env_steps=*/4 * 10 * 4});  // 2 episodes, checkpointed
  }
  {
    FailWrites fail("metrics.jsonl");
    Trainer t(tiny_env(), cfg);
    try {
      run_training(t, {true, false});
      ADD_FAILURE() << "the training went on without its log";
    } catch (const std::runtime_error& e) {
      expect_all_in(e.what(), {dir + "/metrics.jsonl", "No space left on device"});
    }
  }
  Trainer t(tiny_env(), cfg);
  run_training(t, {true, false});  // from the last good checkpoint
  EXPECT_EQ(t.env_steps(), cfg.total_env_steps);
  EXPECT_TRUE(file_exists(dir + "/policy.pt"));
}

TEST(Files, ARunDirectoryHasOneHolderAtATime) {
  const std::string dir = temp_dir("files_lock");
  {
    DirectoryLock first(dir);
    expect_all_in(error_of([&] { DirectoryLock second(dir); }),
                  {"run_dir " + dir, "in use by another training", "pid " + std::to_string(::getpid())});
  }
  DirectoryLock again(dir);  // free once the holder is gone
}

TEST(Files, AppendsToAFullDiskNameThePathAndTheReason) {
  // /dev/full: every write fails with ENOSPC, as on a full file system.
  try {
    append_text("/dev/full", "update,env_steps\n");
    ADD_FAILURE() << "a write to /dev/full succeeded";
  } catch (const std::runtime_error& e) {
    expect_all_in(e.what(), {"/dev/full", "No space left on device"});
  }
}

// A run_dir is owned by its run: training into one that holds a run is refused unless resume
// or overwrite (it used to replace the checkpoint and logs without a word); overwrite deletes
// the old run's files and nothing else.
TEST(Files, ATrainingIntoARunDirThatHoldsARunIsRefusedUnlessResumeOrOverwrite) {
  torch::set_num_threads(1);
  const std::string dir = temp_dir("files_owned");
  const TrainConfig cfg = tiny_train(dir);
  {
    Trainer t(tiny_env(), cfg);
    run_training(t, {false, false});
  }
  const std::string policy = read_file(dir + "/policy.pt"), progress = read_file(dir + "/progress.csv");
  atomic_write_text(dir + "/notes.txt", "the user's own file\n");
  {
    Trainer t(tiny_env(), cfg);
    expect_all_in(error_of([&] { run_training(t, {false, false}); }),
                  {"run_dir " + dir, "holds a run", "--resume", "--overwrite"});
  }
  EXPECT_EQ(read_file(dir + "/policy.pt"), policy);  // untouched
  EXPECT_EQ(read_file(dir + "/progress.csv"), progress);
  RunOptions overwrite;
  overwrite.progress = false;
  overwrite.overwrite = true;
  TrainConfig shorter = cfg;
  shorter.total_env_steps = 4 * 10 * 2;  // 2 updates: a different run
  {
    Trainer t(tiny_env(), shorter);
    run_training(t, overwrite);
    EXPECT_EQ(t.env_steps(), shorter.total_env_steps);
  }
  EXPECT_EQ(read_file(dir + "/notes.txt"), "the user's own file\n");  // not a run file
  const std::string rows = read_file(dir + "/progress.csv");
  EXPECT_EQ(std::count(rows.begin(), rows.end(), '\n'), 1 + 2) << rows;  // header + the new run's 2 updates
  EXPECT_TRUE(is_run_file("checkpoint.pt") && is_run_file("events.out.tfevents.1.galopp") &&
              is_run_file("trace_update_3.json") && !is_run_file("notes.txt") && !is_run_file(".lock"));
}

// --resume needs a checkpoint (it used to start fresh silently); resume_or_start (the CLI's
// --resume-or-start) starts fresh when there is none.
TEST(Files, ResumeWithoutACheckpointIsAnErrorUnlessAskedToStartFresh) {
  torch::set_num_threads(1);
  const std::string dir = temp_dir("files_resume_none");
  const TrainConfig cfg = tiny_train(dir);
  {
    Trainer t(tiny_env(), cfg);
    expect_all_in(error_of([&] { run_training(t, {true, false}); }),
                  {"--resume", "run_dir " + dir, "no checkpoint.pt", "--resume-or-start"});
  }
  EXPECT_FALSE(file_exists(dir + "/progress.csv"));
  RunOptions or_start;
  or_start.resume = or_start.resume_or_start = true;
  or_start.progress = false;
  Trainer t(tiny_env(), cfg);
  run_training(t, or_start);
  EXPECT_EQ(t.env_steps(), cfg.total_env_steps);
  RunOptions both = or_start;
  both.overwrite = true;
  Trainer u(tiny_env(), cfg);
  expect_all_in(error_of([&] { run_training(u, both); }), {"--resume and --overwrite"});
}

// A policy records the env config it was trained for; another map, team or window is refused
// naming every key that differs (it used to evaluate, or fail inside torch on another team).
TEST(Files, APolicyIsRefusedOnAnotherEnvConfigNamingEveryKeyThatDiffers) {
  torch::set_num_threads(1);
  const std::string dir = temp_dir("files_policy_config");
  Trainer t(tiny_env(), tiny_train(dir));
  export_policy(t, dir + "/policy.pt");
  const std::string recorded = recorded_env_config(dir + "/policy.pt");
  EXPECT_EQ(recorded, tiny_env().to_yaml());
  check_policy_env_config("policy p", recorded, tiny_env(), "--allow");  // its own config passes
  EnvConfig other = tiny_env();
  other.map = "open_room";
  other.num_agents = 3;
  other.sensing_range = 6;
  expect_all_in(error_of([&] { check_policy_env_config("policy " + dir + "/policy.pt", recorded, other, "--allow-x"); }),
                {dir + "/policy.pt", "trained for another env config", "map: small_room (trained) vs open_room (here)",
                 "num_agents: 2 (trained) vs 3 (here)", "sensing_range: 5 (trained) vs 6 (here)", "--allow-x"});
  EXPECT_EQ(env_config_differences("", other).size(), 0U);  // a file that records no config
}

}  // namespace
}  // namespace galopp
