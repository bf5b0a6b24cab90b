#include "train/runner.h"

#include <c10/core/DeviceGuard.h>
#include <dirent.h>

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>
#include <vector>

#include "common/errors.h"
#include "common/files.h"
#include "common/lock.h"
#include "common/progress.h"
#include "train/checkpoint.h"
#include "train/eval_marks.h"
#include "train/profiling.h"
#include "train/run_log.h"

namespace galopp {
namespace {

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

// keep_best: offers the mark to the rule, exports the policy when it becomes the kept one,
// and rewrites best.json.
void keep_best_mark(Trainer& t, EvalMarks& marks, KeepBest& keep, const std::string& best_policy,
                    const std::string& best_json) {
  const auto v = marks.validate(t.net(), t.env_steps());
  if (keep.offer({t.env_steps(), v.r, v.se, v.passed})) export_policy(t, best_policy);
  keep.save(best_json, t.config());
}

// At the end of a run with keep_best: the kept mark's policy into the trainer (the final
// checkpoint keeps the last state for a resume), said on stderr.
void hand_over_kept_mark(Trainer& t, const KeepBest& keep, const std::string& best_policy) {
  const TrainConfig& cfg = t.config();
  GaloppNet kept = load_policy(best_policy, t.device());
  load_parameters(t.net(), kept);
  fmt::print(stderr,
             "keep_best: the policy of the mark at {} env-steps (validation argmax R_avg {:.6g} +- {:.3g}, "
             "seed {}; the best mark: {} env-steps, {:.6g} +- {:.3g}){}\n",
             keep.kept().env_steps, keep.kept().r, keep.kept().se, cfg.validation_seed, keep.best().env_steps,
             keep.best().r, keep.best().se,
             !(cfg.keep_best_guard || cfg.keep_best_guard_staleness) ? ""
             : keep.any_passed()                                     ? "; it passed the guard"
                                 : "; no mark passed the guard (validation.csv), so it was chosen among all marks");
}

// What run_dir holds of a finished or interrupted run, for the refusal's message ("" when
// nothing): the first of these that exists.
std::string run_evidence(const std::string& dir) {
  for (const char* name : {"checkpoint.pt", "policy.pt", "progress.csv", "metrics.jsonl"}) {
    if (file_exists(dir + "/" + name)) return name;
  }
  return "";
}

// Decides how the run starts in cfg.run_dir (with its lock held) and says so: refuses what the
// options do not allow, deletes the old run's files on overwrite. True: load the checkpoint.
bool prepare_run_dir(const std::string& dir, const RunOptions& opt) {
  const std::string ckpt = dir + "/checkpoint.pt";
  if (opt.resume && opt.overwrite) throw ValueError("train: --resume and --overwrite exclude each other");
  if (opt.resume) {
    if (file_exists(ckpt)) return true;
    if (!opt.resume_or_start) {
      throw ValueError("train --resume: run_dir " + dir +
                       " has no checkpoint.pt to continue from (without --resume a fresh run starts; "
                       "--resume-or-start does either)");
    }
    fmt::print(stderr, "train: no checkpoint in {}: starting a fresh run\n", dir);
    return false;
  }
  const std::string evidence = run_evidence(dir);
  if (evidence.empty()) return false;
  if (!opt.overwrite) {
    throw ValueError("train: run_dir " + dir + " holds a run (" + evidence +
                     "); pass --resume to continue it or --overwrite to replace it, or choose another run_dir");
  }
  if (DIR* d = opendir(dir.c_str())) {
    std::vector<std::string> names;
    while (const dirent* e = readdir(d)) names.emplace_back(e->d_name);
    closedir(d);
    for (const std::string& name : names) {
      if (is_run_file(name)) remove_tree(dir + "/" + name);
    }
  }
  fmt::print(stderr, "train: --overwrite: removed the run in {}\n", dir);
  return false;
}

}  // namespace

bool is_run_file(const std::string& name) {
  static const char* const exact[] = {"checkpoint.pt", "policy.pt",     "policy_best.pt", "best.json",
                                      "config.yaml",   "progress.csv",  "metrics.jsonl",  "evals.csv",
                                      "validation.csv", "eval.json"};
  for (const char* e : exact) {
    if (name == e) return true;
  }
  const auto starts = [&](const char* p) { return name.rfind(p, 0) == 0; };
  return starts("trace_update_") || starts("kernels_update_") || starts("events.out.tfevents.");
}

bool run_training(Trainer& t, const RunOptions& opt) {
  const c10::DeviceGuard guard(t.device());  // a rank on cuda:LOCAL_RANK, a run on cuda:1
  const auto started = std::chrono::steady_clock::now();
  const TrainConfig& cfg = t.config();
  make_directories(cfg.run_dir);
  const bool main = t.is_main_process();  // rank 0 writes logs, checkpoints and the policy
  // Rank 0 owns the run directory while it trains (the other ranks write nothing there).
  std::optional<DirectoryLock> lock;
  if (main) lock.emplace(cfg.run_dir);
  const std::string ckpt = cfg.run_dir + "/checkpoint.pt";
  const bool resumed = main ? prepare_run_dir(cfg.run_dir, opt) : opt.resume && file_exists(ckpt);
  if (resumed) {
    load_checkpoint(t, ckpt);
    fmt::print(stderr, "resumed from {} at {} env-steps (update {})\n", ckpt, t.env_steps(), t.updates());
  }
  RunLog run_log(t.env_config(), cfg, main, resumed, t.updates());
  Progress bar("train", cfg.total_env_steps, "env-steps", opt.progress && main);
  const int64_t steps_per_episode = static_cast<int64_t>(cfg.num_envs) * t.env_config().episode_length;
  double last_return = std::nan("");
  const int64_t stop =
      opt.stop_at_env_steps > 0 ? std::min(opt.stop_at_env_steps, cfg.total_env_steps) : cfg.total_env_steps;
  bool timed_out = false;
  // Evaluations at marks (eval_every): GS once, then the policy; their time is not training time.
  std::optional<EvalMarks> marks;
  if (main && cfg.eval_every > 0) marks.emplace(t.env_config(), cfg, t.device(), resumed ? t.env_steps() : -1);
  double marks_s = 0;
  // keep_best: the best validated mark so far (kept across a resume in best.json).
  const std::string best_policy = cfg.run_dir + "/policy_best.pt", best_json = cfg.run_dir + "/best.json";
  KeepBest keep;
  if (main && cfg.keep_best && resumed && file_exists(best_json) && file_exists(best_policy)) {
    keep = KeepBest::load(best_json);
  }
  const auto train_started = std::chrono::steady_clock::now();
  while (t.env_steps() < stop) {
    const UpdateLog l = cfg.trace_update == t.updates() + 1
                            ? traced_update([&] { return t.update(); }, cfg.run_dir, t.device().is_cuda(), main)
                            : t.update();
    if (l.episodes > 0) last_return = l.episode_return;
    run_log.append(l);
    bar.update(t.env_steps(), fmt::format("| upd {} | sps {:.0f} | return {:.4g} | ent {:.3f} | kl {:.4f}", l.update,
                                          l.sps, last_return, l.entropy, l.approx_kl));
    const bool boundary = t.episode_step() == 0;
    const int64_t episodes = t.env_steps() / steps_per_episode;
    if (main && boundary && cfg.checkpoint_every_episodes > 0 && episodes % cfg.checkpoint_every_episodes == 0) {
      save_checkpoint(t, ckpt);
    }
    if (marks && marks->due(t.env_steps())) {
      const auto t0 = std::chrono::steady_clock::now();
      marks->evaluate(t.net(), t.env_steps(), marks->resumed_train_seconds() + seconds_since(train_started) - marks_s);
      if (cfg.keep_best) keep_best_mark(t, *marks, keep, best_policy, best_json);
      marks_s += seconds_since(t0);
    }
    if (boundary && opt.time_limit_s > 0 && seconds_since(started) >= opt.time_limit_s) {
      timed_out = true;
      break;
    }
  }
  bar.finish();
  if (timed_out && main) {
    fmt::print(stderr, "train: time limit of {:.0f} s reached at {} of {} env-steps\n", opt.time_limit_s, t.env_steps(),
               cfg.total_env_steps);
  }
  if (main && t.episode_step() == 0) save_checkpoint(t, ckpt);
  if (main && (timed_out || t.env_steps() >= cfg.total_env_steps)) {
    if (cfg.keep_best && keep.kept().env_steps >= 0) hand_over_kept_mark(t, keep, best_policy);
    export_policy(t, cfg.run_dir + "/policy.pt");
  }
  return timed_out;
}

}  // namespace galopp
