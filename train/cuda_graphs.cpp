#include "train/cuda_graphs.h"

#include <functional>
#include <stdexcept>
#include <vector>

#ifdef GALOPP_WITH_CUDA
#include <ATen/core/CachingHostAllocator.h>
#include <ATen/cuda/CUDAGeneratorImpl.h>
#include <ATen/cuda/CUDAGraph.h>
#include <c10/cuda/CUDACachingAllocator.h>
#include <c10/cuda/CUDAFunctions.h>
#include <c10/cuda/CUDAGuard.h>
#endif

namespace galopp {

#ifdef GALOPP_WITH_CUDA

namespace {
// at::cuda::CUDAGraph with what a failed capture needs: whether the capture ended, and the
// generators whose capture_prologue ran in capture_begin (their capture_epilogue, which
// capture_end would have run, is not exported).
struct Graph : at::cuda::CUDAGraph {
  bool capture_ended() const { return capture_ended_; }
  // Leaves the generators' capture mode: else every later eager use of the CUDA generator
  // fails ("Offset increment outside graph capture").
  void end_generators() {
    for (auto& entry : captured_generator_states_) entry.first->capturing_ = false;
  }
};

// What capture_end and the graph's destructor would have done for a capture that never ended
// (capture_begin returned, so both allocators route to the pool and hold one use of it): the
// device and host caching allocators stop routing to the capture's pool and release that use.
// Each call quietly: capture_end may have done the first before it failed; the release is owed
// either way.
void end_capture_pools(c10::DeviceIndex device, const at::cuda::MempoolId_t& pool) {
  auto quietly = [](const std::function<void()>& f) {
    try {
      f();
    } catch (...) {
    }
  };
  quietly([&] { c10::cuda::CUDACachingAllocator::endAllocateToPool(device, pool); });
  quietly([&] { c10::cuda::CUDACachingAllocator::releasePool(device, pool); });
  quietly([&] { at::getHostAllocator(at::kCUDA)->end_allocate_to_pool(pool); });
  quietly([&] { at::getHostAllocator(at::kCUDA)->release_pool(pool); });
}
}  // namespace

struct CudaGraphs::Graphs {
  at::cuda::MempoolId_t pool{0, 0};
  std::vector<std::unique_ptr<Graph>> list;
};

bool CudaGraphs::available() { return true; }

void CudaGraphs::capture(const std::function<void()>& fn) {
  if (graphs_->list.empty()) graphs_->pool = at::cuda::graph_pool_handle();
  auto graph = std::make_unique<Graph>();
  c10::cuda::CUDAStreamGuard guard(c10::cuda::getStreamFromPool(high_priority_));
  const c10::DeviceIndex device = c10::cuda::current_device();
  graph->capture_begin(graphs_->pool);
  try {
    fn();
  } catch (...) {
    // An operation that cannot be captured (a host synchronisation, say) invalidates the
    // capture: capture_end then throws too, before it tells the caching allocators and the
    // generator that the capture is over, and the graph's destructor releases no pool. Left
    // so, the allocators would keep a capture underway for the rest of the process (no cached
    // block released again) and the CUDA generator would refuse eager use. So end them here,
    // and throw fn's exception, which names the cause. (PyTorch 2.11's CUDAGraph.)
    try {
      graph->capture_end();
    } catch (...) {
      if (!graph->capture_ended()) {
        graph->end_generators();
        end_capture_pools(device, graphs_->pool);
      }
    }
    throw;
  }
  graph->capture_end();
  graphs_->list.push_back(std::move(graph));
}

void CudaGraphs::replay(size_t i) const { graphs_->list.at(i)->replay(); }

size_t CudaGraphs::size() const { return graphs_->list.size(); }

void CudaGraphs::clear() { graphs_->list.clear(); }

#else

struct CudaGraphs::Graphs {};

bool CudaGraphs::available() { return false; }

void CudaGraphs::capture(const std::function<void()>&) {
  throw std::logic_error("CUDA graphs: this build has no CUDA backend");
}

void CudaGraphs::replay(size_t) const { throw std::logic_error("CUDA graphs: this build has no CUDA backend"); }

size_t CudaGraphs::size() const { return 0; }

void CudaGraphs::clear() {}

#endif

CudaGraphs::CudaGraphs(bool high_priority) : graphs_(std::make_unique<Graphs>()), high_priority_(high_priority) {}
CudaGraphs::~CudaGraphs() = default;

void GraphedSteps::operator()(const std::function<void()>& step) {
  if (calls_++ == 0 || !reason_.empty()) return step();  // the warm-up, or eager after a failed capture
  if (graphs_.empty()) {
    try {
      graphs_.capture(step);  // captured, not run: the replay below runs it
    } catch (const std::exception& e) {
      graphs_.clear();
      reason_ = std::string("capture failed: ") + e.what();
      return step();
    }
  }
  graphs_.replay(0);
}

void GraphedPhases::run(bool graphed, const std::function<void()>& phase) {
  if (!graphed) return phase();
  if (next_ == graphs_.size()) graphs_.capture(phase);  // captured, not run: the replay runs it
  graphs_.replay(next_++);
}

}  // namespace galopp
