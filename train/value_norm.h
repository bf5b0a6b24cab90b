// The critic's value normalizer: running moments of the returns, in float64 on the device.
#pragma once

#include <torch/torch.h>

#include <functional>

#include "train/distributed.h"

namespace galopp {

// Running mean and variance of returns; the critic learns normalized returns and the
// trainer denormalizes its predictions for GAE. window 0: the moments of every return so far
// (parallel Welford); window W > 0: an exponential moving average that gives each new batch
// weight 1/W (the first batch sets the moments), so that the moments follow the returns of the
// last ~W updates: in lock-step episodes a batch holds one phase of the episode, and against
// the moments of the whole run its returns differ by ~1e-3 normalized units.
struct ValueNorm {
  torch::Tensor mean, var, count;  // float64 scalars on the device
  void init(const torch::Device& device);
  // With a collective, the batch moments are those of all ranks' x together.
  void update(const torch::Tensor& x, Collective* dist = nullptr, int window = 0);
  // A rollout's returns into the moments. With a window or popart the moments move, so the
  // rollout's predictions `values` (return units) are re-expressed in the new units into
  // raw_values, for the value clip (which bounds the move away from the prediction the rollout
  // made, not from its number in the old units); with popart, rescale(scale, shift) is given
  // the critic output's affine map that keeps its denormalized predictions unchanged.
  void update_for_rollout(const torch::Tensor& returns, const torch::Tensor& values, torch::Tensor& raw_values,
                          Collective* dist, int window, bool popart,
                          const std::function<void(const torch::Tensor&, const torch::Tensor&)>& rescale);
  torch::Tensor normalize(const torch::Tensor& x) const;
  torch::Tensor denormalize(const torch::Tensor& x) const;
};

}  // namespace galopp
