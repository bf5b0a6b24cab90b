#include "train/distributed.h"

#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <torch/csrc/distributed/c10d/TCPStore.hpp>

#include <cstdlib>
#include <cstring>

#include "vecenv/errors.h"

extern char** environ;

namespace galopp {

Collective::Collective(int rank, int world_size, const std::string& master_addr, int master_port)
    : rank_(rank), world_(world_size) {
  if (world_size < 1 || rank < 0 || rank >= world_size) {
    throw ValueError("distributed: RANK = " + std::to_string(rank) + ", WORLD_SIZE = " + std::to_string(world_size) +
                     ": expected 0 <= RANK < WORLD_SIZE");
  }
  c10d::TCPStoreOptions opts;
  opts.port = static_cast<uint16_t>(master_port);
  // Under `--nproc-per-node` the launcher hosts the store (GALOPP_LAUNCHER_STORE=1) on a port
  // the kernel picked, so no rank can race another program for a guessed port.
  const char* hosted = std::getenv("GALOPP_LAUNCHER_STORE");
  opts.isServer = rank == 0 && !(hosted && std::string(hosted) == "1");
  opts.numWorkers = world_size;
  opts.waitWorkers = true;
  opts.timeout = std::chrono::minutes(10);
  store_ = c10::make_intrusive<c10d::TCPStore>(master_addr, opts);
}

Collective::~Collective() = default;

std::string Collective::key(const std::string& op, int rank, int64_t round) const {
  return op + "/" + std::to_string(round) + "/" + std::to_string(rank);
}

void Collective::all_reduce_sum(std::vector<torch::Tensor>& tensors) {
  if (world_ == 1) return;
  std::vector<torch::Tensor> flat;
  for (auto& t : tensors) flat.push_back(t.detach().reshape({-1}).to(torch::kCPU, torch::kFloat64));
  const auto mine = torch::cat(flat).contiguous();
  const auto* bytes = reinterpret_cast<const uint8_t*>(mine.data_ptr());
  store_->set(key("ar", rank_, round_), std::vector<uint8_t>(bytes, bytes + mine.numel() * 8));
  auto total = torch::zeros_like(mine);
  for (int r = 0; r < world_; ++r) {  // rank order: the same sum on every rank
    const auto data = store_->get(key("ar", r, round_));
    if (data.size() != static_cast<size_t>(mine.numel() * 8)) {
      throw std::runtime_error("distributed: rank " + std::to_string(r) + " sent " + std::to_string(data.size()) +
                               " bytes to all_reduce, expected " + std::to_string(mine.numel() * 8));
    }
    auto other = torch::empty_like(mine);
    std::memcpy(other.data_ptr(), data.data(), data.size());
    total += other;
  }
  // Everyone has read round - 1 before anyone finishes this round: drop our key of round - 2.
  if (round_ >= 2) store_->deleteKey(key("ar", rank_, round_ - 2));
  ++round_;
  int64_t offset = 0;
  for (auto& t : tensors) {
    const int64_t n = t.numel();
    t.copy_(total.narrow(0, offset, n).view(t.sizes()).to(t.device(), t.scalar_type()));
    offset += n;
  }
}

void Collective::broadcast(std::vector<torch::Tensor>& tensors, int root) {
  if (world_ == 1) return;
  // A sum where only the root contributes is a broadcast.
  std::vector<torch::Tensor> contrib;
  for (auto& t : tensors) contrib.push_back(rank_ == root ? t.detach().clone() : torch::zeros_like(t));
  all_reduce_sum(contrib);
  for (size_t k = 0; k < tensors.size(); ++k) {
    torch::NoGradGuard no_grad;
    tensors[k].copy_(contrib[k]);
  }
}

void Collective::barrier() {
  std::vector<torch::Tensor> one = {torch::ones({1})};
  all_reduce_sum(one);
}

std::shared_ptr<Collective> collective_from_environment() {
  auto get = [](const char* name, const char* fallback) {
    const char* v = std::getenv(name);
    return std::string(v ? v : fallback);
  };
  const int world = std::atoi(get("WORLD_SIZE", "1").c_str());
  if (world <= 1) return nullptr;
  const int rank = std::atoi(get("RANK", "0").c_str());
  return std::make_shared<Collective>(rank, world, get("MASTER_ADDR", "127.0.0.1"),
                                      std::atoi(get("MASTER_PORT", "29500").c_str()));
}

int launch_local(int nproc, int argc, char** argv) {
  if (nproc < 1 || nproc > 64) throw ValueError("--nproc-per-node " + std::to_string(nproc) + ": expected 1..64");
  std::vector<std::string> args;
  for (int i = 0; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--nproc-per-node") {
      ++i;  // skip its value
      continue;
    }
    if (a.rfind("--nproc-per-node=", 0) == 0) continue;
    args.push_back(a);
  }
  // The store lives here, in the launcher, for as long as the ranks run: MASTER_PORT when
  // set, else a free port the kernel assigns (port 0).
  const char* port_env = std::getenv("MASTER_PORT");
  c10d::TCPStoreOptions opts;
  opts.port = static_cast<uint16_t>(port_env ? std::atoi(port_env) : 0);
  opts.isServer = true;
  opts.waitWorkers = false;
  opts.timeout = std::chrono::minutes(10);
  const auto store = c10::make_intrusive<c10d::TCPStore>("127.0.0.1", opts);
  const std::string port = std::to_string(store->getPort());
  std::vector<pid_t> children;
  for (int r = 0; r < nproc; ++r) {
    std::vector<std::string> env_strings = {"RANK=" + std::to_string(r),
                                            "LOCAL_RANK=" + std::to_string(r),
                                            "WORLD_SIZE=" + std::to_string(nproc),
                                            "MASTER_ADDR=127.0.0.1",
                                            "MASTER_PORT=" + port,
                                            "GALOPP_LAUNCHER_STORE=1"};
    for (char** e = environ; *e; ++e) {
      const std::string kv = *e;
      const std::string name = kv.substr(0, kv.find('='));
      if (name != "RANK" && name != "LOCAL_RANK" && name != "WORLD_SIZE" && name != "MASTER_ADDR" &&
          name != "MASTER_PORT" && name != "GALOPP_LAUNCHER_STORE") {
        env_strings.push_back(kv);
      }
    }
    std::vector<char*> cargv, cenv;
    for (auto& a : args) cargv.push_back(a.data());
    cargv.push_back(nullptr);
    for (auto& e : env_strings) cenv.push_back(e.data());
    cenv.push_back(nullptr);
    pid_t pid;
    if (posix_spawn(&pid, "/proc/self/exe", nullptr, nullptr, cargv.data(), cenv.data()) != 0) {
      throw std::runtime_error("--nproc-per-node: cannot start rank " + std::to_string(r));
    }
    children.push_back(pid);
  }
  int failures = 0;
  for (pid_t pid : children) {
    int status = 0;
    waitpid(pid, &status, 0);
    failures += !(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  }
  return failures == 0 ? 0 : 1;
}

}  // namespace galopp
