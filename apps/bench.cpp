// galopp bench: VecEnv::step's throughput over a list of env counts (and CPU thread counts),
// with the bytes a step must move and, on CUDA, their share of the card's copy bandwidth.
// Prints a table and writes bench/results/env_step_<device>_<date>_<card>.json.
#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdlib>
#include <iostream>

#include "apps/commands.h"
#include "vecenv/backend.h"
#include "vecenv/vec_env.h"

#ifdef GALOPP_WITH_CUDA
#include <cuda_runtime.h>
#endif

namespace galopp::cli {
namespace {

// The fewest bytes one env-step must move through device memory: read and write R and
// every M_i, write the observations, state, flags and reward. Obstacles, decay and the FOV
// table of a one-map pool stay in cache and are not counted.
double step_bytes(const EnvDims& d) {
  const double C = d.cells(), N = d.num_agents;
  const double maps = 2.0 * 4.0 * C * (N + 1);
  const double obs = 4.0 * N * d.obs_size();
  const double small = 4.0 * N * kStateDim + N * N + 2.0 * N + 8.0 * N + 4.0 * N + 4 + 1 + 4 + 2.0 * 8 * kNumStats;
  return maps + obs + small;
}

// Device-to-device copy bandwidth (bytes read + bytes written per second) of a 1 GiB copy.
double copy_bandwidth(const torch::Device& device) {
  auto a = torch::rand({256 << 20}, torch::dtype(torch::kFloat32).device(device));
  auto b = torch::empty_like(a);
  double best = 0.0;
#ifdef GALOPP_WITH_CUDA
  for (int rep = 0; rep < 6; ++rep) {
    cudaDeviceSynchronize();
    const auto start = std::chrono::steady_clock::now();
    for (int k = 0; k < 5; ++k) b.copy_(a);
    cudaDeviceSynchronize();
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    best = std::max(best, 5.0 * 2.0 * a.numel() * 4.0 / s);
  }
#endif
  return best;
}

}  // namespace

// Throughput of VecEnv::step with fixed random valid actions.
int cmd_bench(const ConfigArgs& cfg_args, const std::vector<int>& env_counts, const std::vector<int>& thread_counts,
              const torch::Device& device, double seconds, const std::string& out_dir) {
  const EnvConfig cfg = cfg_args.load();
  const bool cuda = device.is_cuda();
  nlohmann::json out = {{"card", card_name(device)},
                        {"date", today()},
                        {"commit", git_commit()},
                        {"device", device.str()},
                        {"config", cfg.to_yaml()}};
  const double copy_bw = cuda ? copy_bandwidth(device) : 0.0;
  if (cuda) {
    out["copy_bandwidth_bytes_per_s"] = copy_bw;
    const char* kernel = std::getenv("GALOPP_CUDA_STEP");
    out["step_kernel"] = kernel && *kernel ? kernel : cuda_step_variants().front();
  }
  std::string table = fmt::format("| {:>7} | {:>7} | {:>14} | {:>16} | {:>10} |", "E", "threads", "env-steps/s",
                                  "agent-steps/s", "us/step");
  table += cuda ? fmt::format(" {:>8} | {:>7} | {:>9} |\n", "GB/s", "of D2D", "B/env") : "\n";
  table += "|---------|---------|----------------|------------------|------------|";
  table += cuda ? "----------|---------|-----------|\n" : "\n";
  double bytes = 0.0;
  for (int E : env_counts) {
    for (int th : cuda ? std::vector<int>{1} : thread_counts) {
      VecEnv env(cfg, E, /*seed=*/1, device, th);
      bytes = step_bytes(env.dims());
      const auto actions =
          torch::randint(0, kNumActions, {E, cfg.num_agents}, torch::dtype(torch::kInt32).device(device));
      auto sync = [&] {
#ifdef GALOPP_WITH_CUDA
        if (cuda) cudaDeviceSynchronize();
#endif
      };
      for (int i = 0; i < 5; ++i) env.step(actions);  // warm-up
      sync();
      int64_t steps = 0;
      const auto start = std::chrono::steady_clock::now();
      double elapsed = 0.0;
      for (int batch = 1; elapsed < seconds; batch = std::min(batch * 2, 1024)) {
        for (int i = 0; i < batch; ++i) env.step(actions);
        sync();
        steps += batch;
        elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      }
      env.check_errors();
      const double sps = steps * static_cast<double>(E) / elapsed;
      const double achieved = bytes * sps;
      table += fmt::format("| {:>7} | {:>7} | {:>14.0f} | {:>16.0f} | {:>10.1f} |", E, th, sps, sps * cfg.num_agents,
                           1e6 * elapsed / steps);
      table += cuda ? fmt::format(" {:>8.0f} | {:>6.1f}% | {:>9} |\n", achieved / 1e9, 100.0 * achieved / copy_bw,
                                  env.memory_bytes() / E)
                    : "\n";
      out["results"].push_back({{"num_envs", E},
                                {"threads", th},
                                {"env_steps_per_s", sps},
                                {"agent_steps_per_s", sps * cfg.num_agents},
                                {"steps", steps},
                                {"seconds", elapsed},
                                {"memory_bytes_per_env", env.memory_bytes() / E},
                                {"step_bytes_per_env", bytes},
                                {"achieved_bytes_per_s", achieved}});
    }
  }
  std::cout << "card: " << out["card"].get<std::string>() << " | commit " << out["commit"].get<std::string>() << " | "
            << out["date"].get<std::string>() << "\n";
  if (cuda) {
    std::cout << fmt::format(
        "D2D copy bandwidth {:.0f} GB/s (read + write); bytes one env-step must move: {:.0f}; "
        "step kernel {}\n",
        copy_bw / 1e9, bytes, out["step_kernel"].get<std::string>());
  }
  std::cout << table;
  std::string card = out["card"].get<std::string>();
  for (auto& ch : card) {
    if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
  }
  write_json(out_dir + "/env_step_" + (cuda ? "cuda" : "cpu") + "_" + today() + "_" + card.substr(0, 40) + ".json",
             out);
  return 0;
}

}  // namespace galopp::cli
