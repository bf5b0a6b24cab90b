// The trainer's device, the bf16 autocast of its network (precision: bf16), and its guard
// against non-finite tensors.
#pragma once

#include <torch/torch.h>

#include <string>

namespace galopp {

// The train key device: cpu, cuda (an error without a CUDA device) or auto (cuda when
// torch sees one). A CUDA device is cuda:index (a data-parallel rank's LOCAL_RANK); an
// index past the device count is an error naming both.
torch::Device resolve_device(const std::string& name, int index = 0);

// bf16 autocast of the network's forward passes on CUDA while in scope (enable: precision
// bf16); the caller casts the outputs back to float32 before any loss or sampling.
class AutocastScope {
 public:
  explicit AutocastScope(bool enable);
  ~AutocastScope();
  AutocastScope(const AutocastScope&) = delete;
  AutocastScope& operator=(const AutocastScope&) = delete;

 private:
  bool on_;
};

// Throws (a runtime_error naming `what`: the update stops, the last good checkpoint is kept)
// when t holds a NaN or an infinity. One read-back.
void check_finite(const torch::Tensor& t, const std::string& what);

}  // namespace galopp
