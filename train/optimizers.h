// Adam's update in a few kernels instead of eight per parameter, on torch::optim::Adam's own
// state (so checkpoints are the optimizer's): foreach (ATen's multi-tensor kernels, the same
// arithmetic as Adam::step(), tested equal on the CPU) and fused (one kernel that reads the
// learning rate and the step counts from device tensors, so a CUDA graph replays it).
#pragma once

#include <torch/torch.h>

#include <functional>
#include <memory>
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

// The learning phase's optimizer steps on the device, with no host read-back per minibatch
// (so that a CUDA graph can replay one): the gradients clipped to max_grad_norm as
// torch::nn::utils::clip_grad_norm_ clips them, Adam's step (fused or foreach), the sums of
// the minibatches' logged values, and a guard: from the first minibatch of the phase whose
// gradient norm is not finite on, the steps change nothing on the device (weights, moments,
// device step counts), and end_phase() stops the update there, naming that minibatch.
class GuardedAdam {
 public:
  GuardedAdam(torch::optim::Adam& adam, bool fused, double max_grad_norm, const torch::Device& device);
  // A phase's start: its learning rate (on the host and in the device tensor the fused step
  // reads), the sums zeroed.
  void begin_phase(double lr);
  // One minibatch: grads clipped in place and Adam's step; row(norm), [6] float64, is added to
  // the sums where the step was taken.
  void step(std::vector<torch::Tensor>& grads, const std::function<torch::Tensor(const torch::Tensor& norm)>& row);
  // On the host after each step (replayed or not): the fused step's host step counts.
  void after_step();
  // The phase's sums (one read-back). When a minibatch was not finite: its steps and every later
  // one's are taken back from the host step counts, and a runtime_error names its epoch and
  // minibatch (of `minibatches` per epoch, `steps` in all).
  std::vector<double> end_phase(int steps, int minibatches);
  // After a load: the fused step's device step counts are read from the host counts again.
  void reset() { fused_.reset(); }

 private:
  torch::optim::Adam& adam_;
  bool fused_on_;
  double max_grad_norm_;
  FusedAdam fused_;
  // At fixed addresses (a graph reads them): learning rate, sums, first non-finite minibatch,
  // minibatch counter.
  torch::Tensor lr_, sums_, first_bad_, slot_;
};

}  // namespace galopp
