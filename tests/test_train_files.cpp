// Trainer tests, part files: every checkpoint, policy and log is written through the checked
// path (a failed write names the path and the reason, keeps the last good file and leaves no
// temporary) and every archive is verified when read (a corrupted, truncated or foreign file
// is refused naming its path and what is wrong). docs/RELIABILITY.md lists these rows.
#include <unistd.h>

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

}  // namespace
}  // namespace galopp
