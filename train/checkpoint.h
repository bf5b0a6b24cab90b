// Checkpoints and exported policies (torch archives), as functions over a Trainer's state.
//   checkpoint.pt: model, optimizer, value normalizer, RNG state, counters, the envs'
//     episode counters, the env and train configs and the network shape. Taken at episode
//     boundaries, where an env's state is a function of (seed, env, episode) alone, so a
//     resumed run continues as the uninterrupted one would.
//   policy.pt: the network's shape and weights and the env config, for evaluation, the
//     executor and Python.
// Both are written whole or not at all (atomic_write, common/files.h).
#pragma once

#include <torch/torch.h>

#include <string>
#include <vector>

#include "vecenv/config.h"

#include "train/mappo.h"
#include "train/networks.h"

namespace galopp {

// The trainer's whole state at an episode boundary (a logic_error elsewhere).
void save_checkpoint(Trainer& trainer, const std::string& path);
// A checkpoint of the same run into the trainer: refused (a ValueError naming the key) when
// the checkpoint's env config, network shape or num_envs differ from the trainer's.
void load_checkpoint(Trainer& trainer, const std::string& path);
// The policy alone (network shape and weights, env config).
void export_policy(Trainer& trainer, const std::string& path);
// Loads an exported policy (or a checkpoint) and returns it with its shape, in eval mode.
GaloppNet load_policy(const std::string& path, const torch::Device& device);

// The env config a policy or checkpoint file records (EnvConfig::to_yaml's text; "" for a file
// that records none).
std::string recorded_env_config(const std::string& path);
// The keys on which a recorded env config and cfg differ, each "key: X (trained) vs Y (here)";
// keys the record lacks are not compared.
std::vector<std::string> env_config_differences(const std::string& recorded_yaml, const EnvConfig& cfg);
// A policy is evaluated or flown only on the env config it was trained for: a ValueError
// naming `what` (its file), every key that differs and `allow` (the option that permits it).
void check_policy_env_config(const std::string& what, const std::string& recorded_yaml, const EnvConfig& cfg,
                             const std::string& allow);

}  // namespace galopp
