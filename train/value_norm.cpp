#include "train/value_norm.h"

#include <vector>

namespace galopp {

void ValueNorm::init(const torch::Device& device) {
  const auto opt = torch::dtype(torch::kFloat64).device(device);
  mean = torch::zeros({}, opt);
  var = torch::ones({}, opt);
  count = torch::full({}, 1e-4, opt);
}

void ValueNorm::update(const torch::Tensor& x, Collective* dist, int window) {
  // The batch's moments from its sums, with ranks summed over every rank: one formula with
  // and without ranks, so that a group of one learns to the bit what one process learns.
  const auto xd = x.to(torch::kFloat64);
  double n = static_cast<double>(xd.numel());
  std::vector<torch::Tensor> m = {xd.sum(), xd.pow(2).sum()};
  if (dist) {
    m.push_back(torch::tensor(n, xd.options()));
    dist->all_reduce_sum(m);
    n = m[2].item<double>();
  }
  const auto batch_mean = m[0] / n;
  const auto batch_var = (m[1] / n - batch_mean.pow(2)).clamp_min(0.0);
  const auto total = count + n;
  const auto delta = batch_mean - mean;
  // The weight of the new batch: its share of every sample so far, or 1/window (1 for the
  // first batch, whose moments replace the initial ones).
  const auto w = window > 0 ? torch::where(count < 1.0, torch::ones_like(count), torch::full_like(count, 1.0 / window))
                            : n / total;
  // In place: the rollout's CUDA graphs read these tensors at fixed addresses. The mixture's
  // variance: (1 - w) var + w batch_var + w (1 - w) delta^2.
  const auto new_mean = mean + delta * w;
  const auto new_var = (1.0 - w) * var + w * batch_var + w * (1.0 - w) * delta.pow(2);
  mean.copy_(new_mean);
  var.copy_(new_var);
  count.copy_(total);
}

void ValueNorm::update_for_rollout(const torch::Tensor& returns, const torch::Tensor& values, torch::Tensor& raw_values,
                                   Collective* dist, int window, bool popart,
                                   const std::function<void(const torch::Tensor&, const torch::Tensor&)>& rescale) {
  const bool moving = window > 0 || popart;
  torch::Tensor old_mean, old_std;
  if (moving) {
    old_mean = mean.clone();
    old_std = (var + 1e-8).sqrt();
  }
  update(returns, dist, window);
  if (!moving) return;
  const auto new_std = (var + 1e-8).sqrt();
  raw_values.copy_(normalize(values));
  // new output = (old_std * output + old_mean - new_mean) / new_std: the same denormalized value.
  if (popart) rescale(old_std / new_std, (old_mean - mean) / new_std);
}

torch::Tensor ValueNorm::normalize(const torch::Tensor& x) const {
  return ((x.to(torch::kFloat64) - mean) / (var + 1e-8).sqrt()).to(x.scalar_type());
}

torch::Tensor ValueNorm::denormalize(const torch::Tensor& x) const {
  return (x.to(torch::kFloat64) * (var + 1e-8).sqrt() + mean).to(x.scalar_type());
}

}  // namespace galopp
