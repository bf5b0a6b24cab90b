// Checkpoints and exported policies (torch archives).
//   checkpoint.pt: model, optimizer, value normalizer, RNG state, counters, the envs'
//     episode counters, the env and train configs and the network shape. Taken at episode
//     boundaries, where an env's state is a function of (seed, env, episode) alone, so a
//     resumed run continues as the uninterrupted one would (Trainer::save_checkpoint).
//   policy.pt: the network's shape and weights and the env config (Trainer::export_policy),
//     for evaluation, the executor and Python.
// Both are written whole or not at all (atomic_write, vecenv/files.h).
#pragma once

#include <torch/torch.h>

#include <string>

#include "train/networks.h"

namespace galopp {

// Loads an exported policy (or a checkpoint) and returns it with its shape, in eval mode.
GaloppNet load_policy(const std::string& path, const torch::Device& device);

}  // namespace galopp
