// The rollout's storage on the device, written in place by every update (the rollout's CUDA
// graphs read and write these addresses): K steps of E envs of N agents, window g.
#pragma once

#include <torch/torch.h>

#include "kernels/env_core.h"

namespace galopp {

struct RolloutBuffers {
  torch::Tensor obs;                           // [K, E, N, 2, g, g] float32: what the policy saw
  torch::Tensor state;                         // [K, E, N, kStateDim] float32
  torch::Tensor adj;                           // [K, E, N, N] uint8: the communication graph
  torch::Tensor actions;                       // [K, E, N] int64: the sampled actions
  torch::Tensor last;                          // [K, E, N] int32: the last actions the actors read (actor_last_action)
  torch::Tensor logp;                          // [K, E, N] float32: the sampled actions' log-probabilities
  torch::Tensor values;                        // [K, E] float32: the critic's predictions in return units
  torch::Tensor raw_values;                    // [K, E] float32: the same in the critic's (normalized) units
  torch::Tensor rewards, dones, final_values;  // [K, E] float32
  torch::Tensor advantages, returns, targets;  // [K, E] float32 (targets: returns in the critic's units)

  void allocate(int64_t K, int64_t E, int64_t N, int64_t g, bool last_action, const torch::Device& device) {
    const auto f32 = torch::dtype(torch::kFloat32).device(device);
    obs = torch::zeros({K, E, N, 2, g, g}, f32);
    state = torch::zeros({K, E, N, kStateDim}, f32);
    adj = torch::zeros({K, E, N, N}, torch::dtype(torch::kUInt8).device(device));
    actions = torch::zeros({K, E, N}, torch::dtype(torch::kInt64).device(device));
    if (last_action) last = torch::zeros({K, E, N}, torch::dtype(torch::kInt32).device(device));
    logp = torch::zeros({K, E, N}, f32);
    for (auto* t : {&values, &raw_values, &rewards, &dones, &final_values, &advantages, &returns, &targets}) {
      *t = torch::zeros({K, E}, f32);
    }
  }
};

}  // namespace galopp
