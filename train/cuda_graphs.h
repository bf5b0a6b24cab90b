// CUDA graphs of the trainer's phases: a phase's kernels are captured once and replayed in
// every later update, without their launch overhead. Plain C++ here: the graphs and their
// memory pool live in train/cuda_graphs.cpp, so no CUDA header reaches the trainer's users.
#pragma once

#include <cstddef>
#include <functional>
#include <memory>
#include <string>

namespace galopp {

// Graphs captured one after another into one memory pool, so they must be replayed in
// capture order (a graph may reuse memory that an earlier one freed).
class CudaGraphs {
 public:
  // high_priority: capture on the pool's high-priority streams, apart from graphs captured on
  // the ordinary ones (destroying a graph clears the cuBLAS workspaces of its capture stream,
  // which a longer-lived graph captured on the same stream may hold).
  explicit CudaGraphs(bool high_priority = false);
  ~CudaGraphs();
  CudaGraphs(const CudaGraphs&) = delete;
  CudaGraphs& operator=(const CudaGraphs&) = delete;

  // Whether this build has CUDA graphs (the CUDA backend); without, capture() throws.
  static bool available();
  // Whether a run graphs its phases: available, on CUDA, train key cuda_graph not off, and not
  // under bf16 autocast (its weight-cast cache does not belong in a graph). The trainer's
  // rollout and the evaluations at its marks (train/eval_marks.h) ask the same question.
  static bool wanted(const std::string& cuda_graph, const std::string& precision, bool on_cuda) {
    return available() && on_cuda && cuda_graph != "off" && precision != "bf16";
  }
  // Appends fn's kernels as a graph, captured on a side stream (replayed on the current
  // one); the first capture after construction or clear() opens a new pool. Nothing is
  // left capturing when fn throws (fn's exception comes out, and the allocator is told the
  // capture ended).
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
  bool high_priority_ = false;
};

// The trainer's phases in a fixed order, the same every round (a rollout's K steps of
// inference and env step; the learning phase's one minibatch step, a round of one): with
// `graphed` false a phase runs eagerly; with it true, phase i of the round is captured as a
// graph the first time it comes and replayed then and in every later round. Graphed rounds
// must come after an eager one (cuDNN's algorithm search and first allocations cannot happen
// inside a capture); the phases must keep the addresses of what they read and write.
class GraphedPhases {
 public:
  void start_round() { next_ = 0; }
  void run(bool graphed, const std::function<void()>& phase);
  // Drops every graph (they were captured against tensors that have changed).
  void clear() {
    graphs_.clear();
    next_ = 0;
  }

 private:
  CudaGraphs graphs_;  // one pool: replayed in capture order
  size_t next_ = 0;
};

// One repeated step as a graph (the evaluations' steps, vecenv/evaluate.h's StepRunner): the
// first call runs the step eagerly (cuDNN's algorithm search and first allocations cannot
// happen inside a capture), the second captures it and replays it, later calls replay it. The
// step must keep the addresses of what it reads and writes from call to call and do no host
// work that a replay would skip. When the capture fails (a build without CUDA, an operation
// that cannot be captured) the step runs eagerly from then on and reason() says why.
class GraphedSteps {
 public:
  void operator()(const std::function<void()>& step);
  bool replaying() const { return !graphs_.empty(); }
  const std::string& reason() const { return reason_; }  // empty unless a capture failed

 private:
  CudaGraphs graphs_{/*high_priority=*/true};  // apart from the trainer's rollout graphs
  int calls_ = 0;
  std::string reason_;
};

}  // namespace galopp
