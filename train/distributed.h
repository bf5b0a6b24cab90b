// Data-parallel collectives for MAPPO over several processes, one per GPU (or CPU shard), on
// torch.distributed's process groups (c10d): NCCL between CUDA ranks, Gloo between CPU ranks.
//
// Two ways in (docs/DISTRIBUTED.md):
// - The galopp binary builds NCCL itself (TCPStore rendezvous from RANK, WORLD_SIZE,
//   MASTER_ADDR, MASTER_PORT; rank r on cuda:LOCAL_RANK), so `torchrun --no-python
//   build/galopp train ...` and `galopp train --nproc-per-node K` work on CUDA.
// - Python (`python3 -m galopp.distributed train ...`, also what `--nproc-per-node` starts for
//   CPU ranks) makes the group with torch.distributed.init_process_group and hands it to the
//   trainer: the PyPI LibTorch ships no gloo headers, so Gloo is constructed only there.
// Either way the trainer calls the group's collectives through c10d's base classes.
#pragma once

#include <torch/torch.h>

#include <memory>
#include <string>
#include <vector>

namespace c10d {
class ProcessGroup;
class Work;
}  // namespace c10d

namespace galopp {

class Collective {
 public:
  // group: a torch.distributed process group (made in Python or by nccl_from_environment).
  // local_rank: this process's index on its host (the CUDA device of a CUDA rank).
  Collective(c10::intrusive_ptr<c10d::ProcessGroup> group, int local_rank);
  ~Collective();

  int rank() const { return rank_; }
  int world_size() const { return world_; }
  int local_rank() const { return local_rank_; }
  // In place: every tensor becomes the sum over ranks. One flat bucket on the first tensor's
  // device (no host copy for CUDA tensors), in their dtype (float64 when they differ). A
  // device type the group has no backend for (host statistics on an NCCL group, which
  // reduces CUDA tensors only) goes through the one it has: cuda:local_rank, or the CPU.
  void all_reduce_sum(std::vector<torch::Tensor>& tensors);
  // In place: every rank gets root's values (one flat bucket).
  void broadcast(std::vector<torch::Tensor>& tensors, int root = 0);

 private:
  void wait(const c10::intrusive_ptr<c10d::Work>& work, const char* op) const;
  torch::Tensor flatten(const std::vector<torch::Tensor>& tensors) const;
  static void unflatten(const torch::Tensor& flat, std::vector<torch::Tensor>& tensors);
  // The bucket on a device type the group reduces.
  torch::Tensor on_group_device(const torch::Tensor& bucket) const;
  c10::intrusive_ptr<c10d::ProcessGroup> group_;
  int rank_, world_, local_rank_;
  bool has_cpu_ = false, has_cuda_ = false;  // the group's backends
};

// t summed over the ranks (in place where the collective reduces in place); t itself without one.
torch::Tensor sum_over_ranks(Collective* dist, torch::Tensor t);

// The minibatches of one epoch of the learning phase: one permutation of all K x E samples
// (sample k E + e, E the envs of every rank), drawn as one process draws it (the generator's
// state is the same on every rank), cut into `count` minibatches; this process's indices into
// its own [K, E / world] samples of each, in order, and its share of each (its samples over
// the minibatch's: 1 in one process; a rank may hold none of a minibatch).
struct Minibatches {
  std::vector<torch::Tensor> indices;
  std::vector<double> shares;
};
Minibatches epoch_minibatches(at::Generator& gen, int64_t K, int64_t E, int count, const torch::Device& device,
                              const Collective* dist);

// The rank variables torchrun sets (RANK, WORLD_SIZE, LOCAL_RANK, MASTER_ADDR, MASTER_PORT).
struct RankEnvironment {
  int rank = 0, world_size = 1, local_rank = 0;
  std::string master_addr = "127.0.0.1";
  int master_port = 29500;
};
RankEnvironment rank_environment();

// Seconds a collective may wait for the other ranks (GALOPP_DIST_TIMEOUT, default 300).
int collective_timeout_seconds();

// The binary's collective: nullptr when WORLD_SIZE is unset or 1 (unless
// GALOPP_FORCE_PROCESS_GROUP=1: a group of one, to measure its cost); NCCL for a CUDA device;
// for a CPU device a ValueError that names the Python entry point (Gloo is made there).
std::shared_ptr<Collective> collective_from_environment(const std::string& train_device);

// Starts `nproc` ranks on this host with RANK, LOCAL_RANK, WORLD_SIZE, MASTER_ADDR=127.0.0.1
// and MASTER_PORT (a free port) set: copies of this program (argv without --nproc-per-node)
// for CUDA ranks, `python3 -m galopp.distributed <argv>` for CPU ranks. Returns 0 when all
// succeed; when one fails the others are stopped after the collective timeout at most.
int launch_local(int nproc, bool cpu_ranks, int argc, char** argv);

}  // namespace galopp
