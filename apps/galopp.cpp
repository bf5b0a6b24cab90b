// galopp: one command line for evaluation, training, benchmarks, the Crazyflie executor and
// the experiments (sweep, studies, report, render, figures: the Python package's modules).
// apps/main.cpp runs it; the Python module runs it too (galopp.distributed), with a
// torch.distributed process group for data-parallel ranks.
#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <sstream>

#include "apps/cli.h"
#include "apps/commands.h"
#include "common/errors.h"
#include "common/files.h"
#include "train/checkpoint.h"
#include "train/learned_policy.h"
#include "train/mappo.h"
#include "train/multi_run.h"
#include "train/runner.h"
#include "train/tensorboard_follower.h"
#include "vecenv/backend.h"
#include "vecenv/evaluate.h"
#include "vecenv/planner.h"

namespace galopp {
namespace {

using cli::cmd_bench;
using cli::cmd_soak;
using cli::ConfigArgs;
using cli::git_commit;
using cli::parse_device;
using cli::today;
using cli::write_json;

// This binary's folder (with a trailing /): galopp-fly and the Python package are beside it.
std::string self_dir() {
  char self[4096];
  const ssize_t n = readlink("/proc/self/exe", self, sizeof self - 1);
  const std::string path = n > 0 ? std::string(self, static_cast<size_t>(n)) : std::string();
  return path.substr(0, path.find_last_of('/') + 1);
}

// Replaces this process by argv[0] with argv; returns only when that fails.
void exec(std::vector<std::string> args) {
  std::vector<char*> cargs;
  for (auto& a : args) cargs.push_back(a.data());
  cargs.push_back(nullptr);
  execvp(cargs[0], cargs.data());
}

// `galopp VERB ARGS` for the experiment verbs: python3 -m galopp.VERB ARGS, with the package
// of this build first on PYTHONPATH (build/python holds the modules and the extension; the
// sources' python/ when the extension is not built) and GALOPP_BIN naming this binary.
int run_python_module(const std::string& verb, const std::vector<std::string>& rest) {
  const std::string dir = self_dir();
  std::string path =
      file_exists(dir + "python/galopp/__init__.py") ? dir + "python" : std::string(GALOPP_SOURCE_DIR) + "/python";
  if (const char* old = std::getenv("PYTHONPATH"); old && *old) path += std::string(":") + old;
  setenv("PYTHONPATH", path.c_str(), 1);
  setenv("GALOPP_BIN", (dir + "galopp").c_str(), 0);
  std::vector<std::string> args = {"python3", "-m", "galopp." + verb};
  args.insert(args.end(), rest.begin(), rest.end());
  exec(args);
  std::cerr << fmt::format("galopp {}: cannot run python3 -m galopp.{} ({})\n", verb, verb, std::strerror(errno));
  return 2;
}

// Every policy `galopp eval --policy` takes: the baselines, the reference planner
// (vecenv/planner.h) and the learned policy, galopp (most probable action) and galopp-sampled.
const std::vector<std::string> kPolicies = {"rs", "rsec", "gs", "plan", "galopp", "galopp-sampled"};

std::string policy_list() {
  std::string list;
  for (const auto& p : kPolicies) list += (list.empty() ? "" : ", ") + p;
  return list;
}

// learned: the policy already loaded from checkpoint (else it is loaded here).
PolicyFn make_policy(const std::string& name, const std::string& checkpoint, const torch::Device& device,
                     const PlannerOptions& plan = {}, const GaloppNet* learned = nullptr) {
  if (std::find(kPolicies.begin(), kPolicies.end(), name) == kPolicies.end()) {
    throw ValueError("policy '" + name + "': expected one of " + policy_list());
  }
  if (name == "plan") return planner_policy(plan, "--plan-candidates, --plan-depth");
  if (name == "galopp" || name == "galopp-sampled") {
    if (checkpoint.empty()) throw ValueError("policy '" + name + "' needs --checkpoint (a policy.pt or checkpoint.pt)");
    return learned_policy(learned ? *learned : load_policy(checkpoint, device), name == "galopp-sampled");
  }
  return baseline_policy(parse_baseline(name));
}

int cmd_eval(const ConfigArgs& cfg_args, const std::vector<std::string>& policies, const EvalOptions& opt,
             const PlannerOptions& plan, const std::string& json_path, const std::string& checkpoint,
             bool allow_config_mismatch) {
  const EnvConfig cfg = cfg_args.load();
  const bool learned = std::any_of(policies.begin(), policies.end(),
                                   [](const std::string& p) { return p == "galopp" || p == "galopp-sampled"; });
  if (learned && !checkpoint.empty() && !allow_config_mismatch) {
    check_policy_env_config("policy " + checkpoint, recorded_env_config(checkpoint), cfg, "--allow-config-mismatch");
  }
  // The policy file read once for galopp and galopp-sampled.
  GaloppNet net{nullptr};
  if (learned && !checkpoint.empty()) net = load_policy(checkpoint, opt.device);
  std::vector<EvalMetrics> rows;
  nlohmann::json out = {{"config", cfg.to_yaml()},    {"seed", opt.seed}, {"episodes", opt.episodes},
                        {"device", opt.device.str()}, {"date", today()},  {"commit", git_commit()}};
  for (const auto& name : policies) {
    rows.push_back(evaluate(cfg, name, make_policy(name, checkpoint, opt.device, plan, net ? &net : nullptr), opt));
    out["results"].push_back(to_json(rows.back()));
    if (name == "plan") {  // its budget, and what an env-step costs under it
      const PlannerSearch search = planner_search(plan, cfg.num_agents, "--plan-candidates, --plan-depth");
      out["results"].back()["plan"] = to_json(search);
      std::cerr << fmt::format("plan: {}; {:.3f} ms per env-step on {}\n", search.describe(),
                               1e3 / rows.back().env_steps_per_s, opt.device.str());
    }
  }
  std::cout << fmt::format("map {} | N = {}, K = {} | l = {}, rho = {} | T = {} | {} episodes, seed {}\n", cfg.map,
                           cfg.num_agents, cfg.num_anchors, cfg.sensing_range, cfg.comm_range, cfg.episode_length,
                           opt.episodes, opt.seed);
  std::cout << metrics_table(rows);
  write_json(json_path, out);
  return 0;
}

// After a training: the policy against the baselines on eval_episodes episodes, eval.json.
void evaluate_trained(const EnvConfig& env_cfg, const TrainConfig& cfg, const torch::Device& device, double seconds,
                      int64_t env_steps, bool quiet) {
  EvalOptions opt;
  opt.episodes = cfg.eval_episodes;
  opt.device = device;
  opt.num_threads = cfg.num_threads;
  opt.progress = !quiet;
  const std::string policy_path = cfg.run_dir + "/policy.pt";
  const GaloppNet net = load_policy(policy_path, opt.device);  // read once for galopp and galopp-sampled
  std::vector<EvalMetrics> rows;
  nlohmann::json out = {
      {"env_config", env_cfg.to_yaml()}, {"train_config", cfg.to_yaml()}, {"date", today()},
      {"commit", git_commit()},          {"train_seconds", seconds},      {"env_steps", env_steps}};
  for (const std::string name : {"galopp", "galopp-sampled", "rs", "rsec", "gs"}) {
    rows.push_back(evaluate(env_cfg, name, make_policy(name, policy_path, opt.device, {}, &net), opt));
    out["results"].push_back(to_json(rows.back()));
  }
  std::cout << metrics_table(rows);
  write_json(cfg.run_dir + "/eval.json", out);
}

int cmd_train(const ConfigArgs& cfg_args, RunOptions run, bool quiet, bool eval_after,
              std::shared_ptr<Collective> given) {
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
  run.progress = !quiet;
  const bool timed_out = run_training(trainer, run);
  tensorboard.stop();
  if (!timed_out && trainer.env_steps() < cfg.total_env_steps) return 0;  // stopped early (--stop-after)
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!trainer.is_main_process()) return 0;
  std::cerr << fmt::format("train: done in {:.1f} s; policy {}/policy.pt\n", seconds, cfg.run_dir);
  if (!eval_after || cfg.eval_episodes == 0) return 0;
  evaluate_trained(env_cfg, cfg, trainer.device(), seconds, trainer.env_steps(), quiet);
  return 0;
}

// The runs of `galopp train --run ... --seeds ...`: each --run's overrides (after --set; a word
// config=PATH: that run's config file instead of --config's), each repeated for every seed of
// --seeds (seed=S and run_dir=<its run_dir>/seedS added).
std::vector<ConfigArgs> stacked_runs(const ConfigArgs& base, const std::vector<std::string>& runs,
                                     const std::vector<uint64_t>& seeds) {
  std::vector<ConfigArgs> out;
  const std::vector<std::string> given = runs.empty() ? std::vector<std::string>{""} : runs;
  for (const std::string& r : given) {
    ConfigArgs a = base;
    std::istringstream words(r);
    for (std::string kv; words >> kv;) {
      if (kv.rfind("config=", 0) == 0) {
        a.path = kv.substr(7);
        if (!file_exists(a.path)) throw ValueError("train --run: config " + a.path + " is not a readable file");
      } else {
        a.overrides.push_back(kv);
      }
    }
    if (seeds.empty()) {
      out.push_back(a);
      continue;
    }
    const std::string dir = a.load_train().run_dir;
    for (const uint64_t seed : seeds) {
      ConfigArgs b = a;
      b.overrides.push_back("seed=" + std::to_string(seed));
      b.overrides.push_back("run_dir=" + dir + "/seed" + std::to_string(seed));
      out.push_back(b);
    }
  }
  return out;
}

// R runs in one process (train/multi_run.h), each then evaluated as a single run is.
int cmd_train_stacked(const std::vector<ConfigArgs>& runs, RunOptions run, bool quiet, bool eval_after) {
  std::vector<EnvConfig> envs;
  std::vector<TrainConfig> cfgs;
  for (size_t r = 0; r < runs.size(); ++r) {
    envs.push_back(runs[r].load());
    cfgs.push_back(runs[r].load_train());
    for (size_t q = 0; q < r; ++q) {
      if (cfgs[q].run_dir == cfgs[r].run_dir) {
        throw ValueError(fmt::format("train: runs {} and {} share run_dir {} (give each --run its own run_dir=, or "
                                     "use --seeds)",
                                     q, r, cfgs[r].run_dir));
      }
    }
  }
  std::vector<std::unique_ptr<Trainer>> trainers;
  for (size_t r = 0; r < runs.size(); ++r) trainers.push_back(std::make_unique<Trainer>(envs[r], cfgs[r]));
  MultiTrainer multi(std::move(trainers));
  if (!quiet) {
    std::cerr << fmt::format("train: {} runs stacked, each {} envs x {} steps per update on {}, {} env-steps:\n",
                             runs.size(), cfgs[0].num_envs, cfgs[0].rollout_steps, multi.run(0).device().str(),
                             cfgs[0].total_env_steps);
    for (size_t r = 0; r < runs.size(); ++r) {
      std::cerr << fmt::format("  run {}: {} (map {}, seed {})\n", r, cfgs[r].run_dir, envs[r].map, cfgs[r].seed);
    }
  }
  std::vector<std::unique_ptr<TensorBoardFollower>> tensorboards;
  for (const TrainConfig& c : cfgs) tensorboards.push_back(std::make_unique<TensorBoardFollower>(c.tensorboard, c.run_dir, true));
  const auto start = std::chrono::steady_clock::now();
  run.progress = !quiet;
  const bool timed_out = run_trainings(multi, run);
  for (auto& tb : tensorboards) tb->stop();
  if (!timed_out && multi.run(0).env_steps() < cfgs[0].total_env_steps) return 0;  // --stop-after
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::cerr << fmt::format("train: {} runs done in {:.1f} s\n", runs.size(), seconds);
  for (size_t r = 0; r < runs.size(); ++r) {
    if (!eval_after || cfgs[r].eval_episodes == 0) continue;
    std::cout << fmt::format("run {}: {}\n", r, cfgs[r].run_dir);
    evaluate_trained(envs[r], cfgs[r], multi.run(r).device(), seconds, multi.run(r).env_steps(), quiet);
  }
  return 0;
}

}  // namespace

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
  eval->add_option("--policy", policies, "Policies: " + policy_list() + " (repeatable)")->capture_default_str();
  PlannerOptions plan_opt;
  eval->add_option("--plan-candidates", plan_opt.candidates,
                   "plan: candidates simulated per env and step, C (docs/PLANNER.md)")
      ->check(CLI::Range(1, 1 << 20))
      ->capture_default_str();
  eval->add_option("--plan-depth", plan_opt.depth, "plan: steps each candidate is simulated, d")
      ->check(CLI::Range(1, 1 << 20))
      ->capture_default_str();
  eval->add_option("--episodes", eval_opt.episodes, "Evaluation episodes n")
      ->check(CLI::Range(1, 1 << 20))
      ->capture_default_str();
  eval->add_option("--seed", eval_opt.seed, "Env seed (same for every policy)")
      ->check(CLI::Validator(
          [](std::string& v) { return v.find('-') == std::string::npos ? std::string() : "expected an integer >= 0"; },
          "SEED >= 0"))
      ->capture_default_str();
  eval->add_option("--threads", eval_opt.num_threads, "CPU threads (0: all cores)")
      ->check(CLI::Range(0, 1024))
      ->capture_default_str();
  eval->add_option("--max-envs", eval_opt.max_envs, "Envs stepped together")
      ->check(CLI::Range(1, 1 << 24))
      ->capture_default_str();
  eval->add_option("--device", eval_device, "cpu or cuda")->capture_default_str();
  eval->add_option("--json", eval_json, "Write results as JSON here");
  bool quiet = false;
  eval->add_flag("--quiet", quiet, "No progress line");

  eval->add_option("--checkpoint", eval_checkpoint,
                   "Policy for 'galopp' / 'galopp-sampled' (policy.pt or checkpoint.pt)");
  bool allow_config_mismatch = false;
  eval->add_flag("--allow-config-mismatch", allow_config_mismatch,
                 "Evaluate the policy on an env config other than the one it was trained for (map, team, window, ...)");

  // train
  auto* train = app.add_subcommand("train", "Train GALOPP with MAPPO");
  ConfigArgs train_cfg;
  train_cfg.add(train);
  bool train_quiet = false, no_eval = false;
  int nproc = 0;
  RunOptions run;
  train
      ->add_option("--time-limit", run.time_limit_s,
                   "Seconds of training: stop at the first episode boundary after it, export the policy and "
                   "evaluate it (the learning-rate schedule still spans total_env_steps)")
      ->check(CLI::NonNegativeNumber);
  train
      ->add_option("--stop-after", run.stop_at_env_steps,
                   "Stop (with a checkpoint at the next episode boundary) once this many env-steps are done; "
                   "the schedule still spans total_env_steps")
      ->check(CLI::PositiveNumber);
  train
      ->add_option("--nproc-per-node", nproc,
                   "Start this many data-parallel ranks on this host (RANK, LOCAL_RANK, WORLD_SIZE, MASTER_ADDR/PORT): "
                   "NCCL between "
                   "CUDA ranks, Gloo (python3 -m galopp.distributed) between CPU ranks")
      ->check(CLI::Range(1, 1024));
  auto* resume_flag = train->add_flag("--resume", run.resume, "Continue from run_dir/checkpoint.pt (an error when there is none)");
  bool resume_or_start = false;
  auto* resume_or_start_flag = train->add_flag(
      "--resume-or-start", resume_or_start,
      "Continue from run_dir/checkpoint.pt when there is one, else start a fresh run there (restart loops)");
  train
      ->add_flag("--overwrite", run.overwrite,
                 "Replace the run in run_dir (its checkpoint, policies and logs are deleted first); without it, "
                 "and without --resume, a run_dir that holds a run is refused")
      ->excludes(resume_flag)
      ->excludes(resume_or_start_flag);
  std::vector<std::string> train_runs;
  std::vector<uint64_t> train_seeds;
  train->add_option("--run", train_runs,
                    "Train several runs in one process, their learning batched (docs/TRAINING.md): one run per "
                    "--run, its overrides as 'key=value key=value' after --set, config=PATH its own config file (each "
                    "its own run_dir; seeds, rho, Delta, map, ...: keys that keep the network's shape and the cadence)");
  train->add_option("--seeds", train_seeds,
                    "Train one run per seed in one process (with --run: every run per seed), run_dir <run_dir>/seed<S>")
      ->delimiter(',');
  train->add_flag("--quiet", train_quiet, "No progress line");
  train->add_flag("--no-eval", no_eval, "Skip the evaluation against the baselines after training");

  // bench
  auto* bench = app.add_subcommand("bench", "Env-step throughput for a list of E and thread counts");
  ConfigArgs bench_cfg;
  bench_cfg.add(bench);
  std::vector<int> bench_envs = {1, 64, 1024}, bench_threads = {1, 2};
  std::string bench_device = "cpu", bench_out = std::string(GALOPP_SOURCE_DIR) + "/bench/results";
  double bench_seconds = 2.0;
  bench->add_option("--envs", bench_envs, "Env counts E")
      ->delimiter(',')
      ->check(CLI::Range(1, 1 << 24))
      ->capture_default_str();
  bench->add_option("--threads", bench_threads, "CPU thread counts")
      ->delimiter(',')
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  bench->add_option("--device", bench_device, "cpu or cuda")->capture_default_str();
  bench->add_option("--seconds", bench_seconds, "Timed seconds per point")
      ->check(CLI::Range(1e-3, 3600.0))
      ->capture_default_str();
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
  soak->add_option("--envs", soak_envs, "Env count E")->check(CLI::Range(1, 1 << 24))->capture_default_str();
  soak->add_option("--env-steps", soak_steps, "Total env-steps")
      ->check(CLI::Range(int64_t{1}, int64_t{1} << 50))
      ->capture_default_str();
  soak->add_option("--check-every", soak_check, "Steps between checks")
      ->check(CLI::Range(1, 1 << 30))
      ->capture_default_str();
  soak->add_option("--json", soak_json, "Write the result here");

  // fly: the Crazyflie executor, a separate program (galopp-fly, docs/HARDWARE.md) so that the
  // hardware side links no more than it needs; `galopp fly ARGS` runs it with ARGS.
  auto* fly = app.add_subcommand("fly", "Fly a policy on Crazyflies (runs galopp-fly; see galopp-fly --help)");
  fly->allow_extras();
  fly->prefix_command();

  // The experiments, modules of the Python package (python/galopp/): `galopp VERB ARGS` runs
  // `python3 -m galopp.VERB ARGS`; `galopp VERB --help` is the module's help.
  std::vector<CLI::App*> experiments;
  for (const auto& [verb, what] : std::vector<std::pair<std::string, std::string>>{
           {"sweep", "A grid of train-config variants x seeds, trained and evaluated (python -m galopp.sweep)"},
           {"studies", "The paper's studies: train, evaluate, tables (python -m galopp.studies)"},
           {"report", "The studies' report with figures (python -m galopp.report)"},
           {"render", "An episode of a policy as GIF, frames and trajectories (python -m galopp.render)"},
           {"generalist", "A policy trained on floor plans, evaluated zero-shot (python -m galopp.generalist)"},
           {"figures", "Figures of studies, learning curves and guards (python -m galopp.figures)"}}) {
    auto* sub = app.add_subcommand(verb, what);
    sub->allow_extras();
    sub->prefix_command();
    sub->set_help_flag();
    experiments.push_back(sub);
  }

  // A first word that is no option and no command: name the commands (CLI11 would say only that
  // one is required).
  if (argc > 1 && argv[1][0] != '-') {
    std::string names;
    bool known = false;
    for (const auto* sub : app.get_subcommands([](const CLI::App*) { return true; })) {
      names += (names.empty() ? "" : ", ") + sub->get_name();
      known = known || sub->get_name() == argv[1];
    }
    if (!known) {
      std::cerr << "galopp: unknown command '" << argv[1] << "': expected one of " << names << "\n";
      return 2;
    }
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // CLI11's message (an option out of its range names the option and the range); exit 2 as
    // every refused input does, 0 for --help.
    return app.exit(e) == 0 ? 0 : 2;
  }
  if (*fly) {
    std::vector<std::string> args = {self_dir() + "galopp-fly"};
    for (const auto& a : fly->remaining()) args.push_back(a);
    exec(args);
    std::cerr << fmt::format(
        "galopp fly: cannot run {} (galopp-fly is built beside galopp when the hw targets are on)\n", args[0]);
    return 2;
  }
  for (auto* verb : experiments) {
    if (*verb) return run_python_module(verb->get_name(), verb->remaining());
  }
  try {
    if (*eval) {
      eval_opt.device = parse_device(eval_device);
      eval_opt.progress = !quiet;
      return cmd_eval(eval_cfg, policies, eval_opt, plan_opt, eval_json, eval_checkpoint, allow_config_mismatch);
    }
    if (*train && nproc > 0) {
      if (group) throw ValueError("--nproc-per-node: this process is already a rank of a process group");
      const std::string device = train_cfg.load_train().device;
      const bool cpu_ranks = device == "cpu" || (device == "auto" && !torch::cuda::is_available());
      return launch_local(nproc, cpu_ranks, argc, argv);
    }
    if (*train) {
      run.resume = run.resume || resume_or_start;
      run.resume_or_start = resume_or_start;
      if (!train_runs.empty() || !train_seeds.empty()) {
        if (nproc > 0) throw ValueError("train: --run / --seeds and --nproc-per-node exclude each other");
        return cmd_train_stacked(stacked_runs(train_cfg, train_runs, train_seeds), run, train_quiet, !no_eval);
      }
      return cmd_train(train_cfg, run, train_quiet, !no_eval, group);
    }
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
