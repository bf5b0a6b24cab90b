// Adam's update in a few kernels instead of eight per parameter, on torch::optim::Adam's own
// state (so checkpoints are the optimizer's): foreach (ATen's multi-tensor kernels, the same
// arithmetic as Adam::step(), tested equal on the CPU) and fused (one kernel that reads the
// learning rate and the step counts from device tensors, so a CUDA graph replays it).
#pragma once

#include <torch/torch.h>

#include <vector>

namespace galopp {

// A parameter's Adam state, created as torch::optim::Adam creates it when absent.
torch::optim::AdamParamState& adam_state(torch::optim::Adam& opt, const torch::Tensor& p);

// torch::optim::Adam's update (no weight decay, no amsgrad) for all its parameters at once.
// skip (optional, a 0-dim float tensor on the device): where it is 1 the step changes no
// weight or moment (the host step counts still advance: the caller takes them back), with
// no read-back.
void foreach_adam_step(torch::optim::Adam& opt, const torch::Tensor& skip = {});

// Takes n steps back from the host step count of every parameter that has Adam state.
void take_back_adam_steps(torch::optim::Adam& opt, int64_t n);

// Adam as torch::optim::Adam(fused) does it, for the optimizer's first parameter group:
// one kernel for all parameters, the step counts kept on the device (from the host counts
// at the first step, so a resumed run continues them).
class FusedAdam {
 public:
  // One step with learning rate lr (a 0-dim float tensor on the device), skipped where
  // found_inf (0-dim float) is 1: weights, moments and device step counts unchanged.
  void step(torch::optim::Adam& opt, const torch::Tensor& lr, const torch::Tensor& found_inf);
  // The host step counts, one step on (after each step(); the device counts advanced in it).
  static void advance_host_steps(torch::optim::Adam& opt);
  // Forgets the device step counts (after a load: the next step reads the host counts).
  void reset() { steps_.clear(); }

 private:
  std::vector<torch::Tensor> steps_;  // per parameter: 0-dim float32 on its device
};

}  // namespace galopp
