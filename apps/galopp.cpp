// galopp: one command line for evaluation, benchmarks and (with the trainer) training.
// apps/main.cpp runs it; the Python module runs it too (galopp.distributed), with a
// torch.distributed process group for data-parallel ranks.
#include <fmt/chrono.h>
#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include <unistd.h>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <iostream>

#include "apps/cli.h"
#include "train/checkpoint.h"
#include "train/learned_policy.h"
#include "train/mappo.h"
#include "train/tensorboard_follower.h"
#include "vecenv/backend.h"
#include "vecenv/errors.h"
#include "vecenv/evaluate.h"
#include "vecenv/files.h"
#include "vecenv/progress.h"

#ifdef GALOPP_WITH_CUDA
#include <cuda_runtime.h>
#endif

namespace galopp {
namespace {

std::string run_capture(const std::string& cmd) {
  std::string out;
  if (FILE* f = popen(cmd.c_str(), "r")) {
    char buf[256];
    while (fgets(buf, sizeof buf, f)) out += buf;
    pclose(f);
  }
  while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
  return out;
}

// The source commit, by the rule of scripts/source_commit.sh (the one place it lives):
// $GALOPP_COMMIT when set (copies of the tree without .git), else git's short HEAD with
// "-dirty" only for a changed file outside the jobs' outputs (docs/results/, runs/), else the
// tree's .galopp_commit; "unknown" where the sources' script is gone.
std::string git_commit() {
  if (const char* c = std::getenv("GALOPP_COMMIT")) return c;
  const std::string c =
      run_capture(std::string("bash '") + GALOPP_SOURCE_DIR + "/scripts/source_commit.sh' 2>/dev/null");
  return c.empty() ? "unknown" : c;
}

std::string today() {
  const std::time_t now = std::time(nullptr);
  return fmt::format("{:%Y-%m-%d}", *std::gmtime(&now));
}

std::string card_name(const torch::Device& device) {
#ifdef GALOPP_WITH_CUDA
  if (device.is_cuda()) {
    cudaDeviceProp prop{};
    if (cudaGetDeviceProperties(&prop, device.index() < 0 ? 0 : device.index()) == cudaSuccess) return prop.name;
  }
#endif
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  }
  return "unknown cpu";
}

torch::Device parse_device(const std::string& s) {
  try {
    return torch::Device(s);
  } catch (const std::exception&) {
    throw ValueError("--device '" + s + "': expected cpu or cuda[:index]");
  }
}

// Config from --config and --set key=value overrides, for one command (its name: eval,
// train, bench or soak).
struct ConfigArgs {
  std::string command;
  std::string path;
  std::vector<std::string> overrides;
  void add(CLI::App* app) {
    command = app->get_name();
    app->add_option("--config", path, "YAML config file (env keys at the top level or under env:)");
    app->add_option("--set", overrides,
                    command == "train" ? "Config override key=value (env or train key; repeatable)"
                                       : "Config override key=value (env key; repeatable)");
  }
  EnvConfig load() const {
    EnvConfig cfg = path.empty() ? EnvConfig{} : EnvConfig::from_yaml_file(path);
    cfg.apply_overrides(split_overrides(overrides, command).env, "--set");
    return cfg;
  }
  TrainConfig load_train() const {
    TrainConfig cfg = path.empty() ? TrainConfig{} : TrainConfig::from_yaml_file(path);
    cfg.apply_overrides(split_overrides(overrides, command).train, "--set");
    return cfg;
  }
};

// Baseline names and the learned policy: galopp (most probable action) and galopp-sampled.
PolicyFn make_policy(const std::string& name, const std::string& checkpoint, const torch::Device& device) {
  if (name == "galopp" || name == "galopp-sampled") {
    if (checkpoint.empty()) throw ValueError("policy '" + name + "' needs --checkpoint (a policy.pt or checkpoint.pt)");
    return learned_policy(load_policy(checkpoint, device), name == "galopp-sampled");
  }
  return baseline_policy(parse_baseline(name));
}

void write_json(const std::string& path, const nlohmann::json& j) {
  if (path.empty()) return;
  if (!parent_directory(path).empty()) make_directories(parent_directory(path));
  std::ofstream(path) << j.dump(2) << "\n";
  std::cerr << "wrote " << path << "\n";
}

int cmd_eval(const ConfigArgs& cfg_args, const std::vector<std::string>& policies, const EvalOptions& opt,
             const std::string& json_path, const std::string& checkpoint) {
  const EnvConfig cfg = cfg_args.load();
  std::vector<EvalMetrics> rows;
  nlohmann::json out = {{"config", cfg.to_yaml()},    {"seed", opt.seed}, {"episodes", opt.episodes},
                        {"device", opt.device.str()}, {"date", today()},  {"commit", git_commit()}};
  for (const auto& name : policies) {
    rows.push_back(evaluate(cfg, name, make_policy(name, checkpoint, opt.device), opt));
    out["results"].push_back(to_json(rows.back()));
  }
  std::cout << fmt::format("map {} | N = {}, K = {} | l = {}, rho = {} | T = {} | {} episodes, seed {}\n", cfg.map,
                           cfg.num_agents, cfg.num_anchors, cfg.sensing_range, cfg.comm_range, cfg.episode_length,
                           opt.episodes, opt.seed);
  std::cout << metrics_table(rows);
  write_json(json_path, out);
  return 0;
}

int cmd_train(const ConfigArgs& cfg_args, bool resume, bool quiet, bool eval_after, int64_t stop_after,
              double time_limit, std::shared_ptr<Collective> given) {
  const EnvConfig env_cfg = cfg_args.load();
  const TrainConfig cfg = cfg_args.load_train();
  auto dist = given ? given : collective_from_environment(cfg.device);
  Trainer trainer(env_cfg, cfg, dist);
  if (!trainer.is_main_process()) quiet = true;
  if (!quiet)
    std::cerr << fmt::format("train: {} envs x {} steps per update on {}, {} env-steps, run dir {}\n", cfg.num_envs,
                             cfg.rollout_steps, trainer.device().str(), cfg.total_env_steps, cfg.run_dir);
  // Rank 0 only: its logs are the run's. Stopped after training (a last read of the logs).
  TensorBoardFollower tensorboard(trainer.is_main_process() ? cfg.tensorboard : "off", cfg.run_dir, quiet);
  const auto start = std::chrono::steady_clock::now();
  const bool timed_out = trainer.train(resume, !quiet, stop_after, time_limit);
  tensorboard.stop();
  if (!timed_out && trainer.env_steps() < cfg.total_env_steps) return 0;  // stopped early (--stop-after)
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!trainer.is_main_process()) return 0;
  std::cerr << fmt::format("train: done in {:.1f} s; policy {}/policy.pt\n", seconds, cfg.run_dir);
  if (!eval_after || cfg.eval_episodes == 0) return 0;
  EvalOptions opt;
  opt.episodes = cfg.eval_episodes;
  opt.device = trainer.device();
  opt.num_threads = cfg.num_threads;
  opt.progress = !quiet;
  const std::string policy_path = cfg.run_dir + "/policy.pt";
  std::vector<EvalMetrics> rows;
  nlohmann::json out = {
      {"env_config", env_cfg.to_yaml()}, {"train_config", cfg.to_yaml()}, {"date", today()},
      {"commit", git_commit()},          {"train_seconds", seconds},      {"env_steps", trainer.env_steps()}};
  for (const std::string name : {"galopp", "galopp-sampled", "rs", "rsec", "gs"}) {
    rows.push_back(evaluate(env_cfg, name, make_policy(name, policy_path, opt.device), opt));
    out["results"].push_back(to_json(rows.back()));
  }
  std::cout << metrics_table(rows);
  write_json(cfg.run_dir + "/eval.json", out);
  return 0;
}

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

}  // namespace
}  // namespace galopp

namespace galopp {

int cli_main(int argc, char** argv, std::shared_ptr<Collective> group) {
  CLI::App app{"galopp: multi-agent persistent monitoring with localization constraints (GALOPP)"};
  app.require_subcommand(1);

  // eval
  auto* eval = app.add_subcommand("eval", "Evaluate policies with the paper's protocol");
  ConfigArgs eval_cfg;
  eval_cfg.add(eval);
  std::vector<std::string> policies = {"rs", "rsec", "gs"};
  EvalOptions eval_opt;
  std::string eval_device = "cpu", eval_json, eval_checkpoint;
  eval->add_option("--policy", policies, "Policies: rs, rsec, gs, galopp, galopp-sampled (repeatable)")
      ->capture_default_str();
  eval->add_option("--episodes", eval_opt.episodes, "Evaluation episodes n")->capture_default_str();
  eval->add_option("--seed", eval_opt.seed, "Env seed (same for every policy)")->capture_default_str();
  eval->add_option("--threads", eval_opt.num_threads, "CPU threads (0: all cores)")->capture_default_str();
  eval->add_option("--max-envs", eval_opt.max_envs, "Envs stepped together")->capture_default_str();
  eval->add_option("--device", eval_device, "cpu or cuda")->capture_default_str();
  eval->add_option("--json", eval_json, "Write results as JSON here");
  bool quiet = false;
  eval->add_flag("--quiet", quiet, "No progress line");

  eval->add_option("--checkpoint", eval_checkpoint,
                   "Policy for 'galopp' / 'galopp-sampled' (policy.pt or checkpoint.pt)");

  // train
  auto* train = app.add_subcommand("train", "Train GALOPP with MAPPO");
  ConfigArgs train_cfg;
  train_cfg.add(train);
  bool resume = false, train_quiet = false, no_eval = false;
  int nproc = 0;
  int64_t stop_after = 0;
  double time_limit = 0;
  train
      ->add_option("--time-limit", time_limit,
                   "Seconds of training: stop at the first episode boundary after it, export the policy and "
                   "evaluate it (the learning-rate schedule still spans total_env_steps)")
      ->check(CLI::NonNegativeNumber);
  train->add_option("--stop-after", stop_after,
                    "Stop (with a checkpoint at the next episode boundary) once this many env-steps are done; "
                    "the schedule still spans total_env_steps");
  train->add_option(
      "--nproc-per-node", nproc,
      "Start this many data-parallel ranks on this host (RANK, LOCAL_RANK, WORLD_SIZE, MASTER_ADDR/PORT): NCCL between "
      "CUDA ranks, Gloo (python3 -m galopp.distributed) between CPU ranks");
  train->add_flag("--resume", resume, "Continue from run_dir/checkpoint.pt");
  train->add_flag("--quiet", train_quiet, "No progress line");
  train->add_flag("--no-eval", no_eval, "Skip the evaluation against the baselines after training");

  // bench
  auto* bench = app.add_subcommand("bench", "Env-step throughput for a list of E and thread counts");
  ConfigArgs bench_cfg;
  bench_cfg.add(bench);
  std::vector<int> bench_envs = {1, 64, 1024}, bench_threads = {1, 2};
  std::string bench_device = "cpu", bench_out = std::string(GALOPP_SOURCE_DIR) + "/bench/results";
  double bench_seconds = 2.0;
  bench->add_option("--envs", bench_envs, "Env counts E")->delimiter(',')->capture_default_str();
  bench->add_option("--threads", bench_threads, "CPU thread counts")->delimiter(',')->capture_default_str();
  bench->add_option("--device", bench_device, "cpu or cuda")->capture_default_str();
  bench->add_option("--seconds", bench_seconds, "Timed seconds per point")->capture_default_str();
  bench->add_option("--out", bench_out, "Results directory")->capture_default_str();
  bool list_kernels = false;
  bench->add_flag("--list-step-kernels", list_kernels,
                  "Print the CUDA step kernels that GALOPP_CUDA_STEP can name (the first is the default) and exit");

  // soak
  auto* soak = app.add_subcommand("soak", "Long run checking the invariant R == max M_i and flat device memory");
  ConfigArgs soak_cfg;
  soak_cfg.add(soak);
  std::string soak_device = "cpu", soak_json;
  int soak_envs = 1024, soak_check = 500;
  int64_t soak_steps = 10000000;
  soak->add_option("--device", soak_device, "cpu or cuda")->capture_default_str();
  soak->add_option("--envs", soak_envs, "Env count E")->capture_default_str();
  soak->add_option("--env-steps", soak_steps, "Total env-steps")->capture_default_str();
  soak->add_option("--check-every", soak_check, "Steps between checks")->capture_default_str();
  soak->add_option("--json", soak_json, "Write the result here");

  // fly: the Crazyflie executor, a separate program (galopp-fly, docs/HARDWARE.md) so that the
  // hardware side links no more than it needs; `galopp fly ARGS` runs it with ARGS.
  auto* fly = app.add_subcommand("fly", "Fly a policy on Crazyflies (runs galopp-fly; see galopp-fly --help)");
  fly->allow_extras();
  fly->prefix_command();

  CLI11_PARSE(app, argc, argv);
  if (*fly) {
    char self[4096];
    const ssize_t n = readlink("/proc/self/exe", self, sizeof self - 1);
    std::string dir = n > 0 ? std::string(self, static_cast<size_t>(n)) : std::string();
    dir = dir.substr(0, dir.find_last_of('/') + 1);
    std::string exe = dir + "galopp-fly";
    std::vector<std::string> args = {exe};
    for (const auto& a : fly->remaining()) args.push_back(a);
    std::vector<char*> cargs;
    for (auto& a : args) cargs.push_back(a.data());
    cargs.push_back(nullptr);
    execv(exe.c_str(), cargs.data());
    std::cerr << fmt::format(
        "galopp fly: cannot run {} (galopp-fly is built beside galopp when the hw "
        "targets are on)\n",
        exe);
    return 2;
  }
  try {
    if (*eval) {
      eval_opt.device = parse_device(eval_device);
      eval_opt.progress = !quiet;
      return cmd_eval(eval_cfg, policies, eval_opt, eval_json, eval_checkpoint);
    }
    if (*train && nproc > 0) {
      if (group) throw ValueError("--nproc-per-node: this process is already a rank of a process group");
      const std::string device = train_cfg.load_train().device;
      const bool cpu_ranks = device == "cpu" || (device == "auto" && !torch::cuda::is_available());
      return launch_local(nproc, cpu_ranks, argc, argv);
    }
    if (*train) return cmd_train(train_cfg, resume, train_quiet, !no_eval, stop_after, time_limit, group);
    if (*soak) return cmd_soak(soak_cfg, parse_device(soak_device), soak_envs, soak_steps, soak_check, soak_json);
    if (*bench && list_kernels) {
      for (const auto& name : cuda_step_variants()) std::cout << name << "\n";
      return 0;
    }
    if (*bench)
      return cmd_bench(bench_cfg, bench_envs, bench_threads, parse_device(bench_device), bench_seconds, bench_out);
  } catch (const std::exception& ex) {
    std::cerr << "galopp: error: " << ex.what() << "\n";
    return 2;
  }
  return 0;
}

}  // namespace galopp
