#include "train/device.h"

#include <ATen/autocast_mode.h>

#include "common/errors.h"

namespace galopp {

torch::Device resolve_device(const std::string& name, int index) {
  if (name == "cpu") return torch::kCPU;
  const bool cuda = torch::cuda::is_available();
  if (name == "cuda" && !cuda) throw ValueError("train device = cuda, but torch sees no CUDA device");
  if (!cuda) return torch::kCPU;
  const int count = static_cast<int>(torch::cuda::device_count());
  if (index < 0 || index >= count) {
    throw ValueError("train device cuda:" + std::to_string(index) + " (LOCAL_RANK), but this host has " +
                     std::to_string(count) + " CUDA device(s)");
  }
  return torch::Device(torch::kCUDA, static_cast<c10::DeviceIndex>(index));
}

AutocastScope::AutocastScope(bool enable) : on_(enable) {
  if (!on_) return;
  at::autocast::set_autocast_dtype(at::kCUDA, at::kBFloat16);
  at::autocast::set_autocast_enabled(at::kCUDA, true);
}

AutocastScope::~AutocastScope() {
  if (!on_) return;
  at::autocast::set_autocast_enabled(at::kCUDA, false);
  at::autocast::clear_cache();
}

void check_finite(const torch::Tensor& t, const std::string& what) {
  if (!torch::isfinite(t).all().item<bool>()) {
    throw std::runtime_error("non-finite " + what + ": update stopped; the last good checkpoint is kept");
  }
}

}  // namespace galopp
