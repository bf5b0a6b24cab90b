#include "train/distributed.h"

#include <fmt/format.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <torch/csrc/distributed/c10d/ProcessGroup.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

#include <chrono>
#include <cstdlib>
#include <iostream>
#include <thread>

#include "common/errors.h"

extern char** environ;

namespace galopp {

// Built in distributed_nccl.cpp when NCCL's header was found, else the stub below.
c10::intrusive_ptr<c10d::ProcessGroup> make_nccl_group(const RankEnvironment& env, int timeout_s);

namespace {

std::string env_or(const char* name, const char* fallback) {
  const char* v = std::getenv(name);
  return std::string(v && *v ? v : fallback);
}

int env_int(const char* name, int fallback) {
  const std::string v = env_or(name, "");
  if (v.empty()) return fallback;
  char* end = nullptr;
  const long x = std::strtol(v.c_str(), &end, 10);
  if (*end != '\0') throw ValueError(fmt::format("{}={}: expected an integer", name, v));
  return static_cast<int>(x);
}

}  // namespace

Collective::Collective(c10::intrusive_ptr<c10d::ProcessGroup> group, int local_rank)
    : group_(std::move(group)), local_rank_(local_rank) {
  if (!group_) throw ValueError("distributed: no process group");
  rank_ = group_->getRank();
  world_ = group_->getSize();
  for (const auto& d : group_->getDeviceTypes()) {
    has_cpu_ = has_cpu_ || d.is_cpu();
    has_cuda_ = has_cuda_ || d.is_cuda();
  }
  if (!has_cpu_ && !has_cuda_) throw ValueError("distributed: the process group has neither a CPU nor a CUDA backend");
}

torch::Tensor Collective::on_group_device(const torch::Tensor& bucket) const {
  if ((bucket.is_cpu() && has_cpu_) || (bucket.is_cuda() && has_cuda_)) return bucket;
  return has_cuda_ ? bucket.to(torch::Device(torch::kCUDA, local_rank_)) : bucket.cpu();
}

Collective::~Collective() = default;

void Collective::wait(const c10::intrusive_ptr<c10d::Work>& work, const char* op) const {
  try {
    work->wait();
  } catch (const std::exception& ex) {
    throw std::runtime_error(fmt::format(
        "distributed: rank {} of {}: {} failed: another rank exited or did not answer within the collective "
        "timeout ({} s, GALOPP_DIST_TIMEOUT): {}",
        rank_, world_, op, collective_timeout_seconds(), ex.what()));
  }
}

torch::Tensor Collective::flatten(const std::vector<torch::Tensor>& tensors) const {
  auto dtype = tensors.front().scalar_type();
  for (const auto& t : tensors) {
    if (t.scalar_type() != dtype) dtype = torch::kFloat64;
  }
  const auto device = tensors.front().device();
  std::vector<torch::Tensor> flat;
  flat.reserve(tensors.size());
  for (const auto& t : tensors) flat.push_back(t.detach().reshape({-1}).to(device, dtype));
  return torch::cat(flat);
}

void Collective::unflatten(const torch::Tensor& flat, std::vector<torch::Tensor>& tensors) {
  torch::NoGradGuard no_grad;
  int64_t offset = 0;
  for (auto& t : tensors) {
    const int64_t n = t.numel();
    t.copy_(flat.narrow(0, offset, n).view(t.sizes()));
    offset += n;
  }
}

void Collective::all_reduce_sum(std::vector<torch::Tensor>& tensors) {
  if (tensors.empty()) return;
  std::vector<torch::Tensor> bucket = {on_group_device(flatten(tensors))};
  c10d::AllreduceOptions opts;
  opts.reduceOp = c10d::ReduceOp::SUM;
  wait(group_->getBackend(bucket[0].device().type())->allreduce(bucket, opts), "all_reduce");
  unflatten(bucket[0], tensors);
}

void Collective::broadcast(std::vector<torch::Tensor>& tensors, int root) {
  if (tensors.empty()) return;
  std::vector<torch::Tensor> bucket = {on_group_device(flatten(tensors))};
  c10d::BroadcastOptions opts;
  opts.rootRank = root;
  wait(group_->getBackend(bucket[0].device().type())->broadcast(bucket, opts), "broadcast");
  unflatten(bucket[0], tensors);
}

RankEnvironment rank_environment() {
  RankEnvironment e;
  e.world_size = env_int("WORLD_SIZE", 1);
  e.rank = env_int("RANK", 0);
  e.local_rank = env_int("LOCAL_RANK", e.rank);
  e.master_addr = env_or("MASTER_ADDR", "127.0.0.1");
  e.master_port = env_int("MASTER_PORT", 29500);
  if (e.world_size < 1 || e.rank < 0 || e.rank >= e.world_size || e.local_rank < 0) {
    throw ValueError(
        fmt::format("distributed: RANK = {}, WORLD_SIZE = {}, LOCAL_RANK = {}: expected 0 <= RANK < "
                    "WORLD_SIZE and LOCAL_RANK >= 0",
                    e.rank, e.world_size, e.local_rank));
  }
  return e;
}

torch::Tensor sum_over_ranks(Collective* dist, torch::Tensor t) {
  if (!dist) return t;
  std::vector<torch::Tensor> v = {std::move(t)};
  dist->all_reduce_sum(v);
  return v[0];
}

Minibatches epoch_minibatches(at::Generator& gen, int64_t K, int64_t E, int count, const torch::Device& device,
                              const Collective* dist) {
  const int64_t n = K * E, mb = n / count;
  const auto i64 = torch::dtype(torch::kInt64).device(device);
  const auto perm = torch::randperm(n, gen, i64);
  Minibatches out;
  if (!dist) {
    for (int m = 0; m < count; ++m) out.indices.push_back(perm.narrow(0, m * mb, mb));
    out.shares.assign(count, 1.0);
    return out;
  }
  // Sample k E + e lives on rank e / E_local, at k E_local + e - rank E_local there.
  const int64_t rank = dist->rank(), E_local = E / dist->world_size();
  const auto env = perm.remainder(E), step = perm.div(E, "floor");
  const auto mine = env.div(E_local, "floor") == rank;
  const auto local = (step * E_local + env - rank * E_local).masked_select(mine);
  const auto which = torch::arange(n, i64).div(mb, "floor").masked_select(mine);
  const auto counts = torch::bincount(which, {}, count).cpu();
  int64_t offset = 0;
  for (int m = 0; m < count; ++m) {
    const int64_t c = counts.data_ptr<int64_t>()[m];
    out.indices.push_back(local.narrow(0, offset, c));
    out.shares.push_back(static_cast<double>(c) / mb);
    offset += c;
  }
  return out;
}

int collective_timeout_seconds() {
  const int s = env_int("GALOPP_DIST_TIMEOUT", 300);
  if (s < 1) throw ValueError(fmt::format("GALOPP_DIST_TIMEOUT={}: expected seconds >= 1", s));
  return s;
}

std::shared_ptr<Collective> collective_from_environment(const std::string& train_device) {
  const RankEnvironment env = rank_environment();
  if (env.world_size <= 1 && env_or("GALOPP_FORCE_PROCESS_GROUP", "") != "1") return nullptr;
  const bool cuda = train_device == "cuda" || (train_device == "auto" && torch::cuda::is_available());
  if (!cuda) {
    throw ValueError(fmt::format(
        "distributed: WORLD_SIZE = {} with device = {}: CPU ranks use torch's Gloo, which the galopp binary cannot "
        "make (the LibTorch wheel ships no gloo headers). Start CPU ranks with `galopp train --nproc-per-node K` "
        "or `torchrun --nproc-per-node K -m galopp.distributed train ...`",
        env.world_size, train_device));
  }
  return std::make_shared<Collective>(make_nccl_group(env, collective_timeout_seconds()), env.local_rank);
}

#ifndef GALOPP_WITH_NCCL
c10::intrusive_ptr<c10d::ProcessGroup> make_nccl_group(const RankEnvironment&, int) {
  throw ValueError(
      "distributed: this galopp was built without NCCL (a CUDA build finds nccl.h in the nvidia-nccl wheel); "
      "use `python3 -m galopp.distributed`, whose torch.distributed makes the group");
}
#endif

int launch_local(int nproc, bool cpu_ranks, int argc, char** argv) {
  if (nproc < 1 || nproc > 64) throw ValueError(fmt::format("--nproc-per-node {}: expected 1..64", nproc));
  std::vector<std::string> args;
  if (cpu_ranks) args = {"python3", "-m", "galopp.distributed"};
  for (int i = cpu_ranks ? 1 : 0; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--nproc-per-node") {
      ++i;  // skip its value
      continue;
    }
    if (a.rfind("--nproc-per-node=", 0) == 0) continue;
    args.push_back(a);
  }
  // The rendezvous store lives here, in the launcher, for as long as the ranks run: on
  // MASTER_PORT when set, else on a free port the kernel assigns (port 0). Ranks connect as
  // clients (GALOPP_LAUNCHER_STORE for the binary, torch's TORCHELASTIC_USE_AGENT_STORE).
  c10d::TCPStoreOptions opts;
  opts.port = static_cast<uint16_t>(env_int("MASTER_PORT", 0));
  opts.isServer = true;
  opts.waitWorkers = false;
  opts.timeout = std::chrono::seconds(collective_timeout_seconds());
  const auto store = c10::make_intrusive<c10d::TCPStore>("127.0.0.1", opts);
  const std::string port = std::to_string(store->getPort());
  const char* overridden[] = {"RANK",
                              "LOCAL_RANK",
                              "WORLD_SIZE",
                              "LOCAL_WORLD_SIZE",
                              "MASTER_ADDR",
                              "MASTER_PORT",
                              "GALOPP_LAUNCHER_STORE",
                              "TORCHELASTIC_USE_AGENT_STORE",
                              "PYTHONPATH"};
  std::vector<pid_t> children;
  for (int r = 0; r < nproc; ++r) {
    std::vector<std::string> env_strings = {"RANK=" + std::to_string(r),
                                            "LOCAL_RANK=" + std::to_string(r),
                                            "WORLD_SIZE=" + std::to_string(nproc),
                                            "LOCAL_WORLD_SIZE=" + std::to_string(nproc),
                                            "MASTER_ADDR=127.0.0.1",
                                            "MASTER_PORT=" + port,
                                            "GALOPP_LAUNCHER_STORE=1",
                                            "TORCHELASTIC_USE_AGENT_STORE=True"};
    // CPU ranks import this build's Python package first.
    std::string pythonpath = GALOPP_PYTHON_DIR;
    if (const char* p = std::getenv("PYTHONPATH")) pythonpath += std::string(":") + p;
    env_strings.push_back("PYTHONPATH=" + pythonpath);
    for (char** e = environ; *e; ++e) {
      const std::string kv = *e;
      const std::string name = kv.substr(0, kv.find('='));
      bool keep = true;
      for (const char* o : overridden) keep = keep && name != o;
      if (keep) env_strings.push_back(kv);
    }
    std::vector<char*> cargv, cenv;
    for (auto& a : args) cargv.push_back(a.data());
    cargv.push_back(nullptr);
    for (auto& e : env_strings) cenv.push_back(e.data());
    cenv.push_back(nullptr);
    pid_t pid;
    const int rc = cpu_ranks ? posix_spawnp(&pid, "python3", nullptr, nullptr, cargv.data(), cenv.data())
                             : posix_spawn(&pid, "/proc/self/exe", nullptr, nullptr, cargv.data(), cenv.data());
    if (rc != 0) {
      for (pid_t c : children) kill(c, SIGTERM);
      throw std::runtime_error(fmt::format("--nproc-per-node: cannot start rank {} ({})", r, args.front()));
    }
    children.push_back(pid);
  }
  // Wait for all; once one has failed, the others get the collective timeout (plus a
  // margin) to notice and exit before they are stopped.
  int failures = 0, running = nproc;
  auto deadline = std::chrono::steady_clock::time_point::max();
  while (running > 0) {
    int status = 0;
    const pid_t pid = waitpid(-1, &status, WNOHANG);
    if (pid > 0) {
      --running;
      if (!(WIFEXITED(status) && WEXITSTATUS(status) == 0)) {
        ++failures;
        if (failures == 1) {
          for (size_t r = 0; r < children.size(); ++r) {
            if (children[r] == pid) std::cerr << fmt::format("galopp: rank {} failed\n", r);
          }
          deadline = std::chrono::steady_clock::now() + std::chrono::seconds(collective_timeout_seconds() + 30);
        }
      }
      continue;
    }
    if (std::chrono::steady_clock::now() > deadline) {
      for (pid_t c : children) kill(c, SIGTERM);
      deadline = std::chrono::steady_clock::time_point::max();
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return failures == 0 ? 0 : 1;
}

}  // namespace galopp
