// Data-parallel collectives for MAPPO over several processes, one per GPU (or CPU shard).
//
// Rendezvous from the usual variables (RANK, WORLD_SIZE, LOCAL_RANK, MASTER_ADDR,
// MASTER_PORT), so torchrun-style launchers and schedulers start it; `galopp train
// --nproc-per-node N` is a convenience launcher. The collectives run over c10d's TCPStore
// (LibTorch's own rendezvous store): the PyPI LibTorch ships no gloo headers, so
// ProcessGroupGloo cannot be built against it (docs/DISTRIBUTED.md). Sums are taken in rank
// order, so every rank gets bit-identical results.
#pragma once

#include <torch/torch.h>

#include <memory>
#include <string>
#include <vector>

namespace c10d {
class Store;
}

namespace galopp {

class Collective {
 public:
  Collective(int rank, int world_size, const std::string& master_addr, int master_port);
  ~Collective();

  int rank() const { return rank_; }
  int world_size() const { return world_; }
  // In place: every tensor becomes the sum over ranks (taken in rank order).
  void all_reduce_sum(std::vector<torch::Tensor>& tensors);
  // In place: every rank gets root's values.
  void broadcast(std::vector<torch::Tensor>& tensors, int root = 0);
  void barrier();

 private:
  std::string key(const std::string& op, int rank, int64_t round) const;
  int rank_, world_;
  int64_t round_ = 0;
  c10::intrusive_ptr<c10d::Store> store_;
};

// nullptr when WORLD_SIZE is unset or 1; else the collective of this process.
std::shared_ptr<Collective> collective_from_environment();

// Starts `nproc` copies of this program (argv without --nproc-per-node) with RANK,
// LOCAL_RANK, WORLD_SIZE, MASTER_ADDR=127.0.0.1 and MASTER_PORT set; returns 0 when all
// succeed. The launcher itself hosts the TCPStore (on MASTER_PORT when set, else on a port
// the kernel assigns) and tells the ranks with GALOPP_LAUNCHER_STORE=1.
int launch_local(int nproc, int argc, char** argv);

}  // namespace galopp
