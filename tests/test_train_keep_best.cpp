// Trainer tests, part keep_best: Evaluation marks and keep_best: the rule, its guards, best.json and the exported mark.
#include "tests/train_helpers.h"

namespace galopp {
namespace {

using namespace train_test;

// keep_best: policy.pt is the policy of the mark with the best argmax R_avg on the validation
// episodes (env seed validation_seed): best.json names a mark, the exported policy scores
// exactly its validation R_avg, which is at least the final state's (a run without keep_best
// trains the same trajectory, since the validation draws on no training randomness).
// The two patterns seen on the GPU: a later mark within the noise of the best replaces it
// (open_room seed 2, docs/results/learning/popart_keep_best); one beyond it does not (two_room
// seed 2's last mark, docs/results/learning/mask_last_action).
TEST(KeepBest, KeepsTheLatestMarkWithinTheNoiseOfTheBest) {
  KeepBest k;
  EXPECT_TRUE(k.offer({5, -4.20, 0.10}));
  EXPECT_TRUE(k.offer({10, -2.45, 0.05}));  // a new best
  EXPECT_TRUE(k.offer({15, -2.24, 0.04}));  // a new best
  EXPECT_TRUE(k.offer({20, -2.30, 0.04}));  // 1.1 standard errors below the best: kept
  EXPECT_EQ(k.kept().env_steps, 20);
  EXPECT_EQ(k.best().env_steps, 15);
  EXPECT_FALSE(k.offer({25, -2.86, 0.10}));  // 5.8 standard errors below: not kept
  EXPECT_EQ(k.kept().env_steps, 20);
  EXPECT_DOUBLE_EQ(k.kept().r, -2.30);
  // With no noise the rule is the maximum: an equal later mark is kept, a worse one is not.
  KeepBest exact;
  EXPECT_TRUE(exact.offer({1, -3.0, 0.0}));
  EXPECT_TRUE(exact.offer({2, -3.0, 0.0}));
  EXPECT_FALSE(exact.offer({3, -3.1, 0.0}));
  EXPECT_EQ(exact.kept().env_steps, 2);
}

// keep_best_guard: the seed-11 pattern of the CPU preset (docs/results/quick_cpu): a clean mark,
// then later marks that loop in an episode and so have a wide standard error that puts them
// within the noise of the best. The plain rule keeps the looping last mark; the guard keeps the
// clean one, and before any mark has passed, it chooses among all of them.
TEST(KeepBest, TheGuardKeepsOnlyPassedMarksOnceOneHasPassed) {
  const std::vector<KeepBest::Mark> marks = {{64, -66.0, 0.6, false},  // before any passed: kept
                                             {128, -33.9, 0.6, false},
                                             {384, -30.8, 0.25, true},  // the first to pass: kept
                                             {448, -36.8, 3.8, false},  // looping, within the noise
                                             {512, -33.3, 0.4, true},   // passed, beyond the noise
                                             {640, -32.9, 2.8, false}};
  KeepBest plain, guard;
  std::vector<int64_t> plain_kept, guard_kept;
  for (const auto& m : marks) {
    KeepBest::Mark unguarded = m;
    unguarded.passed = true;  // without the guard every mark passes
    plain.offer(unguarded);
    const int64_t before = guard.kept().env_steps;
    const bool changed = guard.offer(m);
    EXPECT_EQ(changed, guard.kept().env_steps == m.env_steps) << m.env_steps;  // one exported policy holds it
    if (!changed) EXPECT_EQ(guard.kept().env_steps, before);
    plain_kept.push_back(plain.kept().env_steps);
    guard_kept.push_back(guard.kept().env_steps);
  }
  EXPECT_EQ(plain_kept, (std::vector<int64_t>{64, 128, 384, 448, 448, 640}));
  EXPECT_EQ(guard_kept, (std::vector<int64_t>{64, 128, 384, 384, 384, 384}));
  EXPECT_EQ(guard.all.kept.env_steps, 640);  // the plain rule's track goes on beside
  // The test itself: no validation episode beyond 2 x GS's mean R_avg.
  EXPECT_TRUE(passes_guard(-100.0, -50.0));   // at 2 x GS: passes
  EXPECT_TRUE(passes_guard(-72.4, -46.0));    // seed 22's clean last mark (1.57 x GS) passes
  EXPECT_FALSE(passes_guard(-100.1, -50.0));  // one episode beyond 2 x GS
  EXPECT_FALSE(passes_guard(-163.0, -46.0));  // seed 11's looping marks
}

TEST(Trainer, KeepBestExportsTheBestValidatedMark) {
  torch::set_num_threads(1);
  auto run = [](const std::string& name, bool keep) {
    const std::string dir = temp_dir(name);
    TrainConfig cfg = tiny_train(dir);
    cfg.total_env_steps = 4 * 10 * 16;
    cfg.eval_every = 80;
    cfg.eval_mark_episodes = 4;
    cfg.keep_best = keep;
    cfg.validation_seed = 5;
    Trainer t(tiny_env(), cfg);
    run_training(t, {false, false});
    return dir;
  };
  const std::string best = run("keep_best_on", true), last = run("keep_best_off", false);
  auto validation = [](const std::string& policy) {
    EvalOptions opt;
    opt.episodes = 4;
    opt.seed = 5;
    opt.num_threads = 1;
    opt.progress = false;
    const auto m = evaluate(tiny_env(), "galopp", learned_policy(load_policy(policy, torch::kCPU), false), opt);
    return std::make_pair(m.episode_return.mean, m.episode_return.std / 2.0);  // se over 4 episodes
  };
  std::ifstream in(best + "/best.json");
  const auto j = nlohmann::json::parse(in);
  const int64_t steps = j.at("env_steps").get<int64_t>(), final_steps = 4 * 10 * 16;
  EXPECT_EQ(steps % 80 == 0 || steps == final_steps, true) << steps;
  const auto kept = validation(best + "/policy.pt"), last_mark = validation(last + "/policy.pt");
  EXPECT_DOUBLE_EQ(kept.first, j.at("validation_r_avg").get<double>());
  EXPECT_DOUBLE_EQ(validation(best + "/policy_best.pt").first, j.at("validation_r_avg").get<double>());
  // The rule: the kept mark is within the tolerance of the best; a kept mark before the last
  // means the last fell beyond it.
  const double best_r = j.at("best_validation_r_avg").get<double>(), best_se = j.at("best_validation_se").get<double>();
  EXPECT_GE(best_r, kept.first);
  EXPECT_LE(best_r - kept.first, kKeepBestTolerance * std::hypot(best_se, kept.second) + 1e-9);
  if (steps == final_steps) {
    EXPECT_DOUBLE_EQ(kept.first, last_mark.first);
  } else {
    EXPECT_GT(best_r - last_mark.first, kKeepBestTolerance * std::hypot(best_se, last_mark.second));
  }
  EXPECT_FALSE(file_exists(last + "/best.json"));
  EXPECT_FALSE(j.at("guard").get<bool>());
  // keep_best needs marks, and validation episodes other than the evaluation's.
  TrainConfig bad = tiny_train(temp_dir("keep_best_bad"));
  bad.keep_best = true;
  EXPECT_THROW(bad.validate("test"), ValueError);
  bad.eval_every = 80;
  bad.validation_seed = 0;
  EXPECT_THROW(bad.validate("test"), ValueError);
}

// keep_best_guard in a run: validation.csv holds GS's row and one row per mark with the guard's
// verdict computed from its numbers; policy.pt is the kept mark's, which passed wherever any mark
// passed; validation_episodes sets the rows' episode count; a resume keeps the rows up to its
// checkpoint and ends with the same choice as the run without a break.
TEST(Trainer, KeepBestGuardChoosesAmongMarksWithoutALoop) {
  torch::set_num_threads(1);
  const int64_t total = 4 * 10 * 16;
  auto config = [&](const std::string& dir) { return guarded_train(dir, total, true, false); };
  const std::string dir = temp_dir("keep_best_guard");
  {
    Trainer t(tiny_env(), config(dir));
    run_training(t, {false, false});
  }
  const auto rows = validation_rows(dir + "/validation.csv");
  ASSERT_EQ(rows.size(), 1u + total / 80) << dir;
  const ValidationRow gs = rows[0];
  EXPECT_EQ(gs.policy, "gs");
  bool any_passed = false;
  for (size_t i = 1; i < rows.size(); ++i) {
    EXPECT_EQ(rows[i].policy, "galopp");
    EXPECT_EQ(rows[i].steps, static_cast<int64_t>(80 * i));
    EXPECT_EQ(rows[i].episodes, 6);
    EXPECT_EQ(rows[i].passed, passes_guard(rows[i].worst_return, gs.r)) << rows[i].steps;
    any_passed = any_passed || rows[i].passed;
  }
  std::ifstream in(dir + "/best.json");
  const auto j = nlohmann::json::parse(in);
  EXPECT_TRUE(j.at("guard").get<bool>());
  EXPECT_EQ(j.at("passed").get<bool>(), any_passed);
  const int64_t kept = j.at("env_steps").get<int64_t>();
  const auto row = std::find_if(rows.begin(), rows.end(), [&](const ValidationRow& r) { return r.steps == kept; });
  ASSERT_NE(row, rows.end()) << kept;
  EXPECT_EQ(row->passed, any_passed);
  // policy.pt is that mark's policy: it scores the row's numbers on the validation episodes.
  EvalOptions opt;
  opt.episodes = 6;
  opt.seed = 5;
  opt.num_threads = 1;
  opt.progress = false;
  const auto kept_policy = learned_policy(load_policy(dir + "/policy.pt", torch::kCPU), false);
  const auto m = evaluate(tiny_env(), "galopp", kept_policy, opt);
  EXPECT_NEAR(m.episode_return.mean, row->r, 1e-5 * std::abs(row->r));
  EXPECT_EQ(m.worst_staleness_max, row->worst_staleness);
  // Stopped at 6 of 16 updates and resumed: the same rows and the same choice.
  const std::string split = temp_dir("keep_best_guard_resume");
  {
    Trainer t(tiny_env(), config(split));
    run_training(t, {false, false, 4 * 10 * 6});
  }
  {
    Trainer t(tiny_env(), config(split));
    run_training(t, {true, false});
  }
  const auto resumed = validation_rows(split + "/validation.csv");
  ASSERT_EQ(resumed.size(), rows.size());
  for (size_t i = 0; i < rows.size(); ++i) {
    EXPECT_EQ(resumed[i].steps, rows[i].steps);
    EXPECT_EQ(resumed[i].passed, rows[i].passed) << rows[i].steps;
  }
  std::ifstream in2(split + "/best.json");
  EXPECT_EQ(nlohmann::json::parse(in2).at("env_steps").get<int64_t>(), kept);
  // Without keep_best the guard has nothing to choose (no effect, no validation.csv), so that
  // `--set keep_best=false` on the quick preset turns both off; bad counts are refused.
  TrainConfig off = config(temp_dir("keep_best_guard_off"));
  off.keep_best = false;
  EXPECT_NO_THROW(off.validate("test"));
  off.validation_episodes = -1;
  EXPECT_THROW(off.validate("test"), ValueError);
}

// keep_best_guard_staleness, here without keep_best_guard: each mark's verdict is "worst validation
// staleness at most GS's on the same episodes"; the young policy leaves cells staler than GS does on
// some marks, which fail; policy.pt is a mark that passed wherever one did.
TEST(Trainer, KeepBestGuardStalenessRejectsMarksStalerThanGS) {
  EXPECT_TRUE(passes_staleness_guard(323.0, 323.0));   // GS's own worst: passes
  EXPECT_TRUE(passes_staleness_guard(119.0, 323.0));   // the H100 run's 20M mark
  EXPECT_FALSE(passes_staleness_guard(324.0, 323.0));  // one step staler than GS
  EXPECT_FALSE(passes_staleness_guard(400.0, 323.0));  // a cell unseen all episode (rmax 400)
  torch::set_num_threads(1);
  EnvConfig env = tiny_env();
  env.episode_length = 60;  // long enough for staleness to differ from policy to policy
  const int64_t total = 4 * 10 * 16;
  const std::string dir = temp_dir("keep_best_guard_staleness");
  const TrainConfig cfg = guarded_train(dir, total, false, true);
  EXPECT_NO_THROW(cfg.validate("test"));
  {
    Trainer t(env, cfg);
    run_training(t, {false, false});
  }
  const auto rows = validation_rows(dir + "/validation.csv");
  ASSERT_EQ(rows.size(), 1u + total / 80) << dir;
  const ValidationRow gs = rows[0];
  EXPECT_EQ(gs.policy, "gs");
  int passed = 0;
  for (size_t i = 1; i < rows.size(); ++i) {
    EXPECT_EQ(rows[i].passed, passes_staleness_guard(rows[i].worst_staleness, gs.worst_staleness))
        << rows[i].steps << ": staleness " << rows[i].worst_staleness << " vs GS " << gs.worst_staleness;
    passed += rows[i].passed ? 1 : 0;
  }
  EXPECT_LT(passed, static_cast<int>(rows.size()) - 1) << "no mark was staler than GS: the test shows nothing";
  std::ifstream in(dir + "/best.json");
  const auto j = nlohmann::json::parse(in);
  EXPECT_TRUE(j.at("guard_staleness").get<bool>());
  EXPECT_FALSE(j.at("guard").get<bool>());
  EXPECT_EQ(j.at("passed").get<bool>(), passed > 0);
  const int64_t kept = j.at("env_steps").get<int64_t>();
  const auto row = std::find_if(rows.begin(), rows.end(), [&](const ValidationRow& r) { return r.steps == kept; });
  ASSERT_NE(row, rows.end()) << kept;
  EXPECT_EQ(row->passed, passed > 0);
  // A resume must score GS's reference again (this guard alone needs it). In 20-step episodes
  // every policy leaves some cell unseen all episode (worst staleness 20, GS's too), so every
  // mark passes; a resumed run whose reference were missing would fail its marks. Stopped at 6
  // of 16 updates and resumed: the rows and the choice of the run without a break.
  auto short_run = [&](const std::string& name, bool split) {
    const std::string d = temp_dir(name);
    if (split) {
      Trainer t(tiny_env(), guarded_train(d, total, false, true));
      run_training(t, {false, false, 4 * 10 * 6});
    }
    Trainer t(tiny_env(), guarded_train(d, total, false, true));
    run_training(t, {split, false});
    return d;
  };
  const std::string whole = short_run("keep_best_guard_staleness_whole", false);
  const std::string split = short_run("keep_best_guard_staleness_split", true);
  const auto whole_rows = validation_rows(whole + "/validation.csv");
  const auto resumed = validation_rows(split + "/validation.csv");
  ASSERT_EQ(resumed.size(), whole_rows.size());
  ASSERT_EQ(whole_rows.size(), 1u + total / 80);
  for (size_t i = 1; i < whole_rows.size(); ++i) {
    EXPECT_TRUE(whole_rows[i].passed) << whole_rows[i].steps << ": " << whole_rows[i].worst_staleness << " vs GS "
                                      << whole_rows[0].worst_staleness;
    EXPECT_EQ(resumed[i].steps, whole_rows[i].steps);
    EXPECT_EQ(resumed[i].passed, whole_rows[i].passed) << whole_rows[i].steps;
  }
  std::ifstream w(whole + "/best.json"), r(split + "/best.json");
  EXPECT_EQ(nlohmann::json::parse(r).at("env_steps").get<int64_t>(),
            nlohmann::json::parse(w).at("env_steps").get<int64_t>());
}

// eval_every writes evals.csv: a GS reference row, then argmax and sampled rows at each
// mark and at the end; the marks do not change training (progress.csv equal but for time).
TEST(Trainer, EvaluationMarksWriteRowsAndLeaveTrainingUnchanged) {
  torch::set_num_threads(1);
  auto run = [](const std::string& name, int64_t every) {
    const std::string dir = temp_dir(name);
    TrainConfig cfg = tiny_train(dir);
    cfg.eval_every = every;
    cfg.eval_mark_episodes = 3;
    Trainer t(tiny_env(), cfg);
    run_training(t, {false, false});
    return dir;
  };
  const std::string with = run("marks_on", 120), without = run("marks_off", 0);
  std::ifstream in(with + "/evals.csv");
  std::string line;
  std::vector<std::string> rows;
  while (std::getline(in, line)) rows.push_back(line);
  // total 320 env-steps at 40 per update: marks at 120, 240 (first update at or past each) and 320.
  ASSERT_EQ(rows.size(), 1u + 1 + 3 * 2) << with;
  EXPECT_EQ(rows[0].rfind("env_steps,train_seconds,policy", 0), 0u);
  EXPECT_EQ(rows[1].rfind("0,0.000,gs,3,", 0), 0u) << rows[1];
  EXPECT_EQ(rows[2].rfind("120,", 0), 0u) << rows[2];
  EXPECT_NE(rows[2].find(",galopp,3,"), std::string::npos) << rows[2];
  EXPECT_NE(rows[3].find(",galopp-sampled,3,"), std::string::npos) << rows[3];
  EXPECT_EQ(rows[4].rfind("240,", 0), 0u) << rows[4];
  EXPECT_EQ(rows[6].rfind("320,", 0), 0u) << rows[6];
  EXPECT_FALSE(file_exists(without + "/evals.csv"));
  // progress.csv: the loss and return columns agree (columns 0, 1 and 3..13; 2 and 14..16 are times).
  auto columns = [](const std::string& path) {
    std::ifstream f(path);
    std::string l;
    std::vector<std::string> out;
    while (std::getline(f, l)) {
      std::stringstream ss(l);
      std::string c, kept;
      for (int i = 0; std::getline(ss, c, ','); ++i) {
        if (i != 2 && i < 14) kept += c + ",";
      }
      out.push_back(kept);
    }
    return out;
  };
  EXPECT_EQ(columns(with + "/progress.csv"), columns(without + "/progress.csv"));
}

}  // namespace
}  // namespace galopp
