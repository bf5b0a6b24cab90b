#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <iostream>

#include "apps/commands.h"
#include "common/progress.h"
#include "vecenv/vec_env.h"

#ifdef GALOPP_WITH_CUDA
#include <cuda_runtime.h>
#endif

namespace galopp::cli {

// Long run checking the SPEC invariant (R == max_i M_i) on sampled envs and that device
// memory stays flat after the first check (which allocates the check's own buffers).
// Testing: GALOPP_SOAK_CORRUPT_CHECK=k corrupts the k-th check's copy of R (a violation).
int cmd_soak(const ConfigArgs& cfg_args, const torch::Device& device, int E, int64_t total_env_steps, int check_every,
             const std::string& json_path) {
  const EnvConfig cfg = cfg_args.load();
  VecEnv env(cfg, E, /*seed=*/7, device, 0);
  auto free_bytes = [&]() -> int64_t {
#ifdef GALOPP_WITH_CUDA
    if (device.is_cuda()) {
      size_t f = 0, t = 0;
      cudaMemGetInfo(&f, &t);
      return static_cast<int64_t>(f);
    }
#endif
    return 0;
  };
  const int64_t steps = (total_env_steps + E - 1) / E;
  const auto opts = torch::dtype(torch::kInt32).device(device);
  std::vector<torch::Tensor> action_sets;
  for (int k = 0; k < 8; ++k) action_sets.push_back(torch::randint(0, kNumActions, {E, cfg.num_agents}, opts));
  const int sample = std::min(E, 256);
  const auto sample_idx = torch::randperm(E, torch::dtype(torch::kInt64).device(device)).narrow(0, 0, sample);
  const char* corrupt_env = std::getenv("GALOPP_SOAK_CORRUPT_CHECK");
  const int64_t corrupt_check = corrupt_env ? std::atoll(corrupt_env) : 0;
  Progress bar("soak", steps * E, "env-steps");
  int64_t checks = 0, violations = 0, free_after_first = 0, min_free = 0, max_free = 0;
  const auto start = std::chrono::steady_clock::now();
  for (int64_t t = 1; t <= steps; ++t) {
    if (t % 50 == 0) {
      env.baseline_actions(t % 100 == 0 ? kBaselineGS : kBaselineRSEC);
      env.step();
    } else {
      env.step(action_sets[t % action_sets.size()]);
    }
    if (t % check_every == 0 || t == steps) {
      env.check_errors();
      const auto maps = env.buffer(Buffer::kAgentMaps).index_select(0, sample_idx);
      auto R = env.buffer(Buffer::kPenalty).index_select(0, sample_idx);
      ++checks;
      if (checks == corrupt_check) R.add_(1.0f);
      if (!torch::equal(std::get<0>(maps.max(1)), R)) ++violations;
      const int64_t f = free_bytes();
      if (checks == 1) free_after_first = min_free = max_free = f;
      min_free = std::min(min_free, f);
      max_free = std::max(max_free, f);
      bar.update(t * E, fmt::format("| checks {} | violations {}", checks, violations));
    }
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  bar.finish();
  nlohmann::json out = {{"card", card_name(device)},
                        {"date", today()},
                        {"commit", git_commit()},
                        {"num_envs", E},
                        {"env_steps", steps * E},
                        {"seconds", seconds},
                        {"env_steps_per_s", steps * E / seconds},
                        {"invariant_checks", checks},
                        {"sampled_envs_per_check", sample},
                        {"invariant_violations", violations},
                        {"device_free_bytes_after_first_check", free_after_first},
                        {"device_free_bytes_min", min_free},
                        {"device_free_bytes_max", max_free}};
  std::cout << out.dump(2) << "\n";
  write_json(json_path, out);
  return violations == 0 && min_free == max_free ? 0 : 1;
}

}  // namespace galopp::cli
