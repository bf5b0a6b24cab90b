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

// The run loop of one trainer, in three parts so that several trainers stepped together
// (train/multi_run.h) each keep their own: the start (the run_dir's lock and check, a resume,
// the logs, the marks), what follows each update, and the end (checkpoint, kept mark, policy).
struct RunLoop::State {
  Trainer& t;
  RunOptions opt;
  std::chrono::steady_clock::time_point started = std::chrono::steady_clock::now(), train_started;
  std::optional<DirectoryLock> lock;
  std::optional<RunLog> run_log;
  std::optional<Progress> bar;
  std::optional<EvalMarks> marks;
  KeepBest keep;
  std::string ckpt, best_policy, best_json;
  int64_t steps_per_episode = 0, stop = 0;
  double last_return = std::nan(""), marks_s = 0;
  bool main = true, timed_out = false;
  State(Trainer& trainer, const RunOptions& options) : t(trainer), opt(options) {}
};

RunLoop::RunLoop(Trainer& t, const RunOptions& opt) : s_(std::make_unique<State>(t, opt)) {
  State& s = *s_;
  const TrainConfig& cfg = t.config();
  make_directories(cfg.run_dir);
  s.main = t.is_main_process();  // rank 0 writes logs, checkpoints and the policy
  // Rank 0 owns the run directory while it trains (the other ranks write nothing there).
  if (s.main) s.lock.emplace(cfg.run_dir);
  s.ckpt = cfg.run_dir + "/checkpoint.pt";
  const bool resumed = s.main ? prepare_run_dir(cfg.run_dir, opt) : opt.resume && file_exists(s.ckpt);
  if (resumed) {
    load_checkpoint(t, s.ckpt);
    fmt::print(stderr, "resumed from {} at {} env-steps (update {})\n", s.ckpt, t.env_steps(), t.updates());
  }
  s.run_log.emplace(t.env_config(), cfg, s.main, resumed, t.updates());
  s.bar.emplace("train", cfg.total_env_steps, "env-steps", opt.progress && s.main);
  s.steps_per_episode = static_cast<int64_t>(cfg.num_envs) * t.env_config().episode_length;
  s.stop = opt.stop_at_env_steps > 0 ? std::min(opt.stop_at_env_steps, cfg.total_env_steps) : cfg.total_env_steps;
  // Evaluations at marks (eval_every): GS once, then the policy; their time is not training time.
  if (s.main && cfg.eval_every > 0) s.marks.emplace(t.env_config(), cfg, t.device(), resumed ? t.env_steps() : -1);
  // keep_best: the best validated mark so far (kept across a resume in best.json).
  s.best_policy = cfg.run_dir + "/policy_best.pt";
  s.best_json = cfg.run_dir + "/best.json";
  if (s.main && cfg.keep_best && resumed && file_exists(s.best_json) && file_exists(s.best_policy)) {
    s.keep = KeepBest::load(s.best_json);
  }
  s.train_started = std::chrono::steady_clock::now();
}

RunLoop::~RunLoop() = default;

bool RunLoop::wants_update() const { return !s_->timed_out && s_->t.env_steps() < s_->stop; }

void RunLoop::stop_on_time_limit() { s_->timed_out = true; }

bool RunLoop::timed_out() const { return s_->timed_out; }

void RunLoop::after_update(const UpdateLog& l) {
  State& s = *s_;
  Trainer& t = s.t;
  const TrainConfig& cfg = t.config();
  if (l.episodes > 0) s.last_return = l.episode_return;
  s.run_log->append(l);
  s.bar->update(t.env_steps(), fmt::format("| upd {} | sps {:.0f} | return {:.4g} | ent {:.3f} | kl {:.4f}", l.update,
                                           l.sps, s.last_return, l.entropy, l.approx_kl));
  const bool boundary = t.episode_step() == 0;
  const int64_t episodes = t.env_steps() / s.steps_per_episode;
  if (s.main && boundary && cfg.checkpoint_every_episodes > 0 && episodes % cfg.checkpoint_every_episodes == 0) {
    save_checkpoint(t, s.ckpt);
  }
  if (s.marks && s.marks->due(t.env_steps())) {
    const auto t0 = std::chrono::steady_clock::now();
    s.marks->evaluate(t.net(), t.env_steps(),
                      s.marks->resumed_train_seconds() + seconds_since(s.train_started) - s.marks_s);
    if (cfg.keep_best) keep_best_mark(t, *s.marks, s.keep, s.best_policy, s.best_json);
    s.marks_s += seconds_since(t0);
  }
  if (boundary && s.opt.time_limit_s > 0 && seconds_since(s.started) >= s.opt.time_limit_s) s.timed_out = true;
}

bool RunLoop::finish() {
  State& s = *s_;
  Trainer& t = s.t;
  const TrainConfig& cfg = t.config();
  s.bar->finish();
  if (s.timed_out && s.main) {
    fmt::print(stderr, "train: time limit of {:.0f} s reached at {} of {} env-steps ({})\n", s.opt.time_limit_s,
               t.env_steps(), cfg.total_env_steps, cfg.run_dir);
  }
  if (s.main && t.episode_step() == 0) save_checkpoint(t, s.ckpt);
  if (s.main && (s.timed_out || t.env_steps() >= cfg.total_env_steps)) {
    if (cfg.keep_best && s.keep.kept().env_steps >= 0) hand_over_kept_mark(t, s.keep, s.best_policy);
    export_policy(t, cfg.run_dir + "/policy.pt");
  }
  return s.timed_out;
}

bool run_training(Trainer& t, const RunOptions& opt) {
  const c10::DeviceGuard guard(t.device());  // a rank on cuda:LOCAL_RANK, a run on cuda:1
  RunLoop loop(t, opt);
  const TrainConfig& cfg = t.config();
  while (loop.wants_update()) {
    loop.after_update(cfg.trace_update == t.updates() + 1
                          ? traced_update([&] { return t.update(); }, cfg.run_dir, t.device().is_cuda(),
                                          t.is_main_process())
                          : t.update());
  }
  return loop.finish();
}

}  // namespace galopp
