#include "train/cuda_graphs.h"

#include <stdexcept>
#include <vector>

#ifdef GALOPP_WITH_CUDA
#include <ATen/cuda/CUDAGraph.h>
#include <c10/cuda/CUDAGuard.h>
#endif

namespace galopp {

#ifdef GALOPP_WITH_CUDA

struct CudaGraphs::Graphs {
  at::cuda::MempoolId_t pool{0, 0};
  std::vector<std::unique_ptr<at::cuda::CUDAGraph>> list;
};

bool CudaGraphs::available() { return true; }

void CudaGraphs::capture(const std::function<void()>& fn) {
  if (graphs_->list.empty()) graphs_->pool = at::cuda::graph_pool_handle();
  auto graph = std::make_unique<at::cuda::CUDAGraph>();
  c10::cuda::CUDAStreamGuard guard(c10::cuda::getStreamFromPool());
  graph->capture_begin(graphs_->pool);
  try {
    fn();
  } catch (...) {
    graph->capture_end();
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

CudaGraphs::CudaGraphs() : graphs_(std::make_unique<Graphs>()) {}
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

}  // namespace galopp
