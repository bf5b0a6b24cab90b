#include "train/tensorboard_follower.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fmt/format.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <thread>
#include <vector>

#include "common/errors.h"
#include "common/files.h"

extern char** environ;

namespace galopp {
namespace {

constexpr double kReadyTimeoutS = 120;  // "on": torch's import on a busy 2-core machine
constexpr double kStopTimeoutS = 30;    // the follower's last read and flush
constexpr int kNoTensorBoard = 3;       // its exit status without torch.utils.tensorboard

// The galopp package beside the binary (build/python/galopp next to build/galopp), so that
// a build tree works without PYTHONPATH; an installed package is found by python3 itself.
std::string package_dir_beside_binary() {
  char buf[4096];
  const ssize_t n = readlink("/proc/self/exe", buf, sizeof buf - 1);
  if (n <= 0) return "";
  buf[n] = '\0';
  const std::string dir = parent_directory(buf) + "/python";
  return file_exists(dir + "/galopp/tensorboard.py") ? dir : "";
}

std::vector<std::string> child_environment() {
  std::vector<std::string> env;
  std::string pythonpath;
  for (char** e = environ; *e; ++e) {
    if (std::strncmp(*e, "PYTHONPATH=", 11) == 0) {
      pythonpath = *e + 11;
    } else {
      env.emplace_back(*e);
    }
  }
  const std::string here = package_dir_beside_binary();
  if (!here.empty()) pythonpath = pythonpath.empty() ? here : here + ":" + pythonpath;
  if (!pythonpath.empty()) env.push_back("PYTHONPATH=" + pythonpath);
  return env;
}

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

std::string exit_text(int status) {
  if (WIFEXITED(status)) return "exit status " + std::to_string(WEXITSTATUS(status));
  if (WIFSIGNALED(status)) return "signal " + std::to_string(WTERMSIG(status));
  return "status " + std::to_string(status);
}

}  // namespace

TensorBoardFollower::TensorBoardFollower(const std::string& mode, const std::string& run_dir, bool quiet)
    : mode_(mode), run_dir_(run_dir), quiet_(quiet) {
  if (mode_ == "off") return;
  make_directories(run_dir_);
  const std::string log = run_dir_ + "/tensorboard.log";
  const bool wait_ready = mode_ == "on";
  // The follower's stdin is a pipe we hold open: closing it (stop(), or our death, SIGKILL
  // included) tells it to finish. "on": its stdout is a second pipe that says "ready".
  // O_CLOEXEC: only the dup2'ed ends reach the follower, and no other child inherits ours.
  int stdin_pipe[2] = {-1, -1}, ready_pipe[2] = {-1, -1};
  if (pipe2(stdin_pipe, O_CLOEXEC) != 0 || (wait_ready && pipe2(ready_pipe, O_CLOEXEC) != 0)) {
    throw ValueError("tensorboard: cannot create a pipe for the follower: " + std::string(std::strerror(errno)));
  }
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, stdin_pipe[0], 0);
  posix_spawn_file_actions_addopen(&actions, 2, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  if (wait_ready) {
    posix_spawn_file_actions_adddup2(&actions, ready_pipe[1], 1);
  } else {
    posix_spawn_file_actions_adddup2(&actions, 2, 1);
  }
  std::vector<std::string> args = {"python3", "-m", "galopp.tensorboard", run_dir_, "--until-stdin-closes"};
  std::vector<char*> argv, envp;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  auto env = child_environment();
  for (auto& e : env) envp.push_back(e.data());
  envp.push_back(nullptr);
  const int rc = posix_spawnp(&pid_, "python3", &actions, nullptr, argv.data(), envp.data());
  posix_spawn_file_actions_destroy(&actions);
  close(stdin_pipe[0]);
  stdin_fd_ = stdin_pipe[1];
  if (wait_ready) close(ready_pipe[1]);
  if (rc != 0) {
    pid_ = -1;
    close(stdin_fd_);
    stdin_fd_ = -1;
    if (wait_ready) close(ready_pipe[0]);
    const std::string why = std::string("cannot start python3: ") + std::strerror(rc);
    if (wait_ready) throw ValueError("tensorboard: on: " + why);
    if (!quiet_) fmt::print(stderr, "tensorboard: off ({})\n", why);
    return;
  }
  const std::string logdir = parent_directory(run_dir_).empty() ? "." : parent_directory(run_dir_);
  if (!wait_ready) {
    if (!quiet_) fmt::print(stderr, "tensorboard: following {} (tensorboard --logdir {})\n", run_dir_, logdir);
    return;
  }
  // "on": wait for the follower's "ready" line (its imports worked) or its exit.
  const auto t0 = std::chrono::steady_clock::now();
  std::string got;
  while (got.find('\n') == std::string::npos && seconds_since(t0) < kReadyTimeoutS) {
    pollfd p{ready_pipe[0], POLLIN, 0};
    if (::poll(&p, 1, 200) <= 0) continue;
    char buf[64];
    const ssize_t n = read(ready_pipe[0], buf, sizeof buf);
    if (n <= 0) break;  // the follower exited
    got.append(buf, static_cast<size_t>(n));
  }
  close(ready_pipe[0]);
  if (got.rfind("ready", 0) != 0) {
    const bool was_quiet = quiet_;
    quiet_ = true;
    stop();
    quiet_ = was_quiet;
    throw ValueError("tensorboard: on, but `python3 -m galopp.tensorboard " + run_dir_ + "` did not start (see " + log +
                     "; it needs torch and the tensorboard package: scripts/install_deps.sh)");
  }
  if (!quiet_) fmt::print(stderr, "tensorboard: writing {} (tensorboard --logdir {})\n", run_dir_, logdir);
}

TensorBoardFollower::~TensorBoardFollower() { stop(); }

void TensorBoardFollower::stop() {
  if (stdin_fd_ >= 0) close(stdin_fd_);  // the follower's cue: a last read, flush, exit
  stdin_fd_ = -1;
  if (pid_ <= 0) return;
  const pid_t pid = pid_;
  pid_ = -1;
  int status = 0;
  const auto t0 = std::chrono::steady_clock::now();
  while (waitpid(pid, &status, WNOHANG) == 0) {
    if (seconds_since(t0) > kStopTimeoutS) {
      kill(pid, SIGKILL);
      waitpid(pid, &status, 0);
      if (!quiet_) fmt::print(stderr, "tensorboard: the follower did not finish in {:.0f} s; killed\n", kStopTimeoutS);
      return;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  if (quiet_ || (WIFEXITED(status) && WEXITSTATUS(status) == 0)) return;
  if (WIFEXITED(status) && WEXITSTATUS(status) == kNoTensorBoard) {
    fmt::print(stderr, "tensorboard: off (python3 has no tensorboard package; scripts/install_deps.sh installs it)\n");
  } else {  // "auto": e.g. no galopp package for python3 (a build without the Python module)
    fmt::print(stderr, "tensorboard: {} (python3 -m galopp.tensorboard: {}; see {}/tensorboard.log)\n",
               mode_ == "auto" ? "off" : "the follower failed", exit_text(status), run_dir_);
  }
}

}  // namespace galopp
