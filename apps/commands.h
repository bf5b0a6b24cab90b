// What the galopp command's verbs share (apps/galopp.cpp parses, apps/bench.cpp and
// apps/soak.cpp are verbs of their own): the config of one command from --config and --set,
// the device, the results' provenance (card, date, commit) and the JSON writer.
#pragma once

#include <torch/torch.h>
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

#include "common/config_keys.h"
#include "train/train_config.h"
#include "vecenv/config.h"

namespace galopp::cli {

// Config from --config and --set key=value overrides, for one command (its name: eval,
// train, bench or soak).
struct ConfigArgs {
  std::string command;
  std::string path;
  std::vector<std::string> overrides;
  void add(CLI::App* app);
  EnvConfig load() const;
  TrainConfig load_train() const;
};

torch::Device parse_device(const std::string& s);
// The source commit, by the rule of scripts/source_commit.sh (the one place it lives):
// $GALOPP_COMMIT when set (copies of the tree without .git), else git's short HEAD with
// "-dirty" only for a changed file outside the jobs' outputs (docs/results/, runs/), else the
// tree's .galopp_commit; "unknown" where the sources' script is gone.
std::string git_commit();
std::string today();  // UTC, YYYY-MM-DD
// The GPU's name on cuda, the CPU's model name otherwise.
std::string card_name(const torch::Device& device);
// Writes j to path (nothing when path is empty) and says so on stderr.
void write_json(const std::string& path, const nlohmann::json& j);

// galopp bench: env-step throughput for a list of E and thread counts (apps/bench.cpp).
int cmd_bench(const ConfigArgs& cfg_args, const std::vector<int>& env_counts, const std::vector<int>& thread_counts,
              const torch::Device& device, double seconds, const std::string& out_dir);
// galopp soak: a long run checking R == max_i M_i and flat device memory (apps/soak.cpp).
int cmd_soak(const ConfigArgs& cfg_args, const torch::Device& device, int E, int64_t total_env_steps, int check_every,
             const std::string& json_path);

}  // namespace galopp::cli
