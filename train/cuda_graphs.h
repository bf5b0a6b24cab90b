// CUDA graphs of the trainer's phases: a phase's kernels are captured once and replayed in
// every later update, without their launch overhead. Plain C++ here: the graphs and their
// memory pool live in train/cuda_graphs.cpp, so no CUDA header reaches the trainer's users.
#pragma once

#include <cstddef>
#include <functional>
#include <memory>

namespace galopp {

// Graphs captured one after another into one memory pool, so they must be replayed in
// capture order (a graph may reuse memory that an earlier one freed).
class CudaGraphs {
 public:
  CudaGraphs();
  ~CudaGraphs();
  CudaGraphs(const CudaGraphs&) = delete;
  CudaGraphs& operator=(const CudaGraphs&) = delete;

  // Whether this build has CUDA graphs (the CUDA backend); without, capture() throws.
  static bool available();
  // Appends fn's kernels as a graph, captured on a side stream (replayed on the current
  // one); the first capture after construction or clear() opens a new pool. Nothing is
  // left capturing when fn throws.
  void capture(const std::function<void()>& fn);
  // Launches graph i (in capture order).
  void replay(size_t i) const;
  size_t size() const;
  bool empty() const { return size() == 0; }
  // Drops every graph (they were captured against tensors that have changed).
  void clear();

 private:
  struct Graphs;  // the at::cuda::CUDAGraph list and its pool
  std::unique_ptr<Graphs> graphs_;
};

}  // namespace galopp
