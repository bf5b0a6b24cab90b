// The CUDA backend: the Backend interface over the CUDA kernels' entry points
// (kernels/cuda/launch.h). The step kernel is named by the environment variable
// GALOPP_CUDA_STEP (default: the first of cuda_step_variants()).
#include <cstdlib>
#include <stdexcept>

#include "kernels/cuda/launch.h"
#include "vecenv/backend.h"

namespace galopp {
namespace {

class CudaBackend final : public Backend {
 public:
  explicit CudaBackend(int32_t* error_word) : error_word_(error_word) {
    const auto names = cuda_step_kernel_names();
    const char* want = std::getenv("GALOPP_CUDA_STEP");
    const std::string name = want && *want ? want : names.front();
    bool known = false;
    for (const auto& n : names) known = known || n == name;
    if (!known) {
      std::string list;
      for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
      throw std::invalid_argument("GALOPP_CUDA_STEP=" + name + ": expected one of " + list);
    }
    kernel_ = choose_cuda_step_kernel(name);
  }

  void reset(const EnvDims& d, const EnvPtrs& p, const uint8_t* mask, void* stream) override {
    launch_reset(d, p, mask, stream);
  }
  void step(const EnvDims& d, const EnvPtrs& p, void* stream) override {
    launch_step(kernel_, d, p, error_word_, stream);
  }
  void baseline(Baseline kind, const EnvDims& d, const EnvPtrs& p, int32_t* out, void* stream) override {
    launch_baseline(kind, d, p, out, stream);
  }
  void policy_noise(const EnvDims& d, const EnvPtrs& p, float* out, void* stream) override {
    launch_policy_noise(d, p, out, stream);
  }

 private:
  int32_t* error_word_;
  CudaStepKernel kernel_;
};

}  // namespace

std::vector<std::string> cuda_step_variants() { return cuda_step_kernel_names(); }

std::unique_ptr<Backend> make_cuda_backend(int32_t* error_word) { return std::make_unique<CudaBackend>(error_word); }

}  // namespace galopp
