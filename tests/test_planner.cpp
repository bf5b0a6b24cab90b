// The reference planner (vecenv/planner.h): its copies step bit for bit as their envs, with
// every sequence enumerated and full depth it reaches the brute-force optimum, at full depth it
// never loses an episode to GS, with a modest budget it beats GS, and its budget is checked.
#include <cstring>

#include "tests/test_util.h"
#include "vecenv/evaluate.h"
#include "vecenv/planner.h"

namespace galopp {
namespace {

using namespace galopp::testing;

// "" when rows [c * E, (c + 1) * E) of every buffer of the planning env hold the bytes of the
// env's buffer for every c; else the first (buffer, copy) that differs.
std::string first_copy_difference(VecEnv& plan, const VecEnv& env) {
  const int64_t copies = plan.num_envs() / env.num_envs();
  for (int b = 0; b < static_cast<int>(Buffer::kCount); ++b) {
    const torch::Tensor mine = plan.buffer(static_cast<Buffer>(b)).cpu();
    const torch::Tensor theirs = env.buffer(static_cast<Buffer>(b)).cpu();
    const size_t bytes = theirs.numel() * theirs.element_size();
    for (int64_t c = 0; c < copies; ++c) {
      if (std::memcmp(static_cast<const char*>(mine.data_ptr()) + c * bytes, theirs.data_ptr(), bytes) != 0) {
        return std::string(buffer_name(static_cast<Buffer>(b))) + " of copy " + std::to_string(c);
      }
    }
  }
  return "";
}

std::vector<torch::Device> devices() {
  if (have_cuda()) return {torch::kCPU, torch::kCUDA};
  return {torch::kCPU};
}

// Every env's return of its finished episode ([E] float64, on the CPU).
torch::Tensor episode_returns(const VecEnv& env) {
  return env.buffer(Buffer::kEpisodeStats).select(1, kStatReturn).cpu().clone();
}

// Runs one episode of T steps from a fresh env (seed) under policy; returns each env's return.
// small_room with 3 agents, one of them an anchor, the default sensing range.
EnvConfig three_on_small_room(double comm_range, int episode_length) {
  EnvConfig c;
  c.map = "small_room";
  c.num_agents = 3;
  c.num_anchors = 1;
  c.comm_range = comm_range;
  c.episode_length = episode_length;
  return c;
}

torch::Tensor run_episode(const EnvConfig& cfg, int envs, uint64_t seed, const PolicyFn& policy,
                          torch::Device device = torch::kCPU) {
  VecEnv env(cfg, envs, seed, device, 1);
  for (int t = 0; t < cfg.episode_length; ++t) {
    policy(env);
    env.step();
  }
  return episode_returns(env);
}

TEST(Planner, CopiesStepBitForBitAsTheirEnvs) {
  // Auxiliaries that lose and regain the anchors (rho = 5 on small_room) make the belief
  // noisy; 2 T steps cross an episode end, so the copies' auto-reset spawns are checked too.
  const EnvConfig c = three_on_small_room(5.0, 20);
  for (const torch::Device device : devices()) {
    VecEnv env(c, 3, 11, device, 1);
    for (int t = 0; t < 7; ++t) {
      env.baseline_actions(kBaselineRS);
      env.step();
    }
    Planner planner({4, 1});
    planner.copy_from(env);
    VecEnv& plan = planner.planning_env();
    ASSERT_EQ(plan.num_envs(), 4 * 3);
    ASSERT_EQ(first_copy_difference(plan, env), "") << device;
    for (int t = 0; t < 2 * c.episode_length; ++t) {
      env.baseline_actions(kBaselineRS);
      plan.actions().view({4, 3, 3}).copy_(env.actions().unsqueeze(0));
      plan.step();
      env.step();
      ASSERT_EQ(first_copy_difference(plan, env), "") << device << " step " << t;
    }
  }
}

TEST(Planner, EveryJointActionSequenceAtFullDepthReachesTheBruteForceOptimum) {
  // 4 x 4, one obstacle, 2 agents (1 anchor) that see one cell around them and talk within
  // rho = 1.5: 25^3 joint action sequences per episode of T = 3.
  EnvConfig c = small_config(write_map("plan4", {"....", ".#..", "....", "...."}), 2, 1, 1, 1.5);
  c.episode_length = 3;
  constexpr int kSequences = 25 * 25 * 25, kEnvs = 2;
  // The brute force: every sequence from the env's start, each in its own copy of the env.
  std::vector<torch::Tensor> sequence_actions;  // per step [kSequences, 2] int32
  for (int s = 0; s < 3; ++s) {
    auto a = torch::empty({kSequences, 2}, torch::kInt32);
    for (int q = 0; q < kSequences; ++q) {
      const int joint = q / (s == 0 ? 625 : s == 1 ? 25 : 1) % 25;
      a[q][0] = joint / 5;
      a[q][1] = joint % 5;
    }
    sequence_actions.push_back(a);
  }
  int gs_below_optimum = 0;
  for (uint64_t seed : {1, 2, 3, 4}) {
    const torch::Tensor planned = run_episode(c, kEnvs, seed, planner_policy({kSequences, 3}));
    const torch::Tensor gs = run_episode(c, kEnvs, seed, baseline_policy(kBaselineGS));
    VecEnv start(c, kEnvs, seed, torch::kCPU, 1);
    for (int e = 0; e < kEnvs; ++e) {
      VecEnv every(c, kSequences, 0, torch::kCPU, 1);
      for (int b = 0; b < static_cast<int>(Buffer::kCount); ++b) {
        every.buffer(static_cast<Buffer>(b)).copy_(start.buffer(static_cast<Buffer>(b)).narrow(0, e, 1));
      }
      auto sum = torch::zeros({kSequences}, torch::kFloat64);
      for (int s = 0; s < 3; ++s) {
        every.step(sequence_actions[s]);
        sum += every.reward().to(torch::kFloat64);
      }
      const double best = sum.max().item<double>(), worst = sum.min().item<double>();
      ASSERT_LT(worst, best) << "seed " << seed << " env " << e << ": every sequence scores the same";
      EXPECT_EQ(planned[e].item<double>(), best) << "seed " << seed << " env " << e;
      gs_below_optimum += gs[e].item<double>() < best;
    }
  }
  EXPECT_GT(gs_below_optimum, 0);  // the optimum is not simply GS's
  Planner planner({kSequences, 3});
  planner.copy_from(VecEnv(c, 1, 0, torch::kCPU, 1));
  EXPECT_TRUE(planner.search().exhaustive);
  EXPECT_EQ(planner.search().prefix_steps, 3);
}

TEST(Planner, FullDepthNeverLosesAnEpisodeToGS) {
  // With depth >= T the trajectory GS would take is among the candidates and is simulated
  // exactly (the same random streams), so the planner's return is at least GS's in every
  // episode; with one candidate (GS's action) it is GS.
  const EnvConfig c = three_on_small_room(6.0, 16);
  constexpr int kEnvs = 6;
  const torch::Tensor gs = run_episode(c, kEnvs, 5, baseline_policy(kBaselineGS));
  EXPECT_TRUE(torch::equal(run_episode(c, kEnvs, 5, planner_policy({1, 16})), gs));
  int better = 0;
  for (int candidates : {8, 20}) {  // deviations only; deviations and random joint actions
    const torch::Tensor planned = run_episode(c, kEnvs, 5, planner_policy({candidates, 16}));
    for (int e = 0; e < kEnvs; ++e) {
      EXPECT_GE(planned[e].item<double>(), gs[e].item<double>()) << candidates << " candidates, env " << e;
      better += planned[e].item<double>() > gs[e].item<double>();
    }
  }
  EXPECT_GT(better, 0);
}

TEST(Planner, CudaPlansExactlyAsTheCpu) {
  if (!have_cuda()) GTEST_SKIP() << "no CUDA device: differential tests run on the GPU machine";
  // Without random candidates the plan is a function of the env alone, which both backends
  // step bit for bit (SPEC 11).
  const EnvConfig c = three_on_small_room(6.0, 30);
  for (int candidates : {8, 125}) {  // GS and deviations; every joint action
    const PolicyFn cpu = planner_policy({candidates, 5}), cuda = planner_policy({candidates, 5});
    EXPECT_TRUE(torch::equal(run_episode(c, 4, 2, cpu), run_episode(c, 4, 2, cuda, torch::kCUDA))) << candidates;
  }
}

TEST(Planner, AModestBudgetBeatsGS) {
  EnvConfig c;
  c.map = "small_room";
  c.episode_length = 100;
  EvalOptions opt;
  opt.episodes = 4;
  opt.seed = 3;
  opt.num_threads = 1;
  opt.progress = false;
  const EvalMetrics gs = evaluate(c, "gs", baseline_policy(kBaselineGS), opt);
  const EvalMetrics plan = evaluate(c, "plan", planner_policy({16, 6}), opt);
  EXPECT_GT(plan.episode_return.mean, gs.episode_return.mean);
}

TEST(Planner, TheSearchFollowsTheBudget) {
  const PlannerSearch pairs = planner_search({32, 8}, 2, "test");  // 25 <= 32 < 625
  EXPECT_TRUE(pairs.exhaustive);
  EXPECT_EQ(pairs.candidates, 25);
  EXPECT_EQ(pairs.prefix_steps, 1);
  const PlannerSearch two_steps = planner_search({625, 8}, 2, "test");
  EXPECT_EQ(two_steps.candidates, 625);
  EXPECT_EQ(two_steps.prefix_steps, 2);
  EXPECT_EQ(planner_search({15625, 2}, 2, "test").prefix_steps, 2);   // never beyond the depth
  const PlannerSearch sampled = planner_search({100, 4}, 3, "test");  // 125 > 100
  EXPECT_FALSE(sampled.exhaustive);
  EXPECT_EQ(sampled.candidates, 100);
  EXPECT_EQ(sampled.deviations, 12);
  EXPECT_EQ(sampled.random, 87);
  EXPECT_NE(sampled.describe().find("= 400 env-steps per env-step"), std::string::npos) << sampled.describe();
  EXPECT_EQ(planner_search({8, 4}, 4, "test").deviations, 7);
}

TEST(Planner, ABudgetOutOfRangeIsAnErrorNamingTheKey) {
  EXPECT_NE(error_of([] { Planner({0, 4}); }).find("plan_candidates = 0"), std::string::npos);
  EXPECT_NE(error_of([] { Planner({4, 0}); }).find("plan_depth = 0"), std::string::npos);
  EXPECT_NE(error_of([] { Planner({(1 << 20) + 1, 4}); }).find("expected 1..1048576"), std::string::npos);
  EnvConfig c;
  c.map = "small_room";
  c.num_agents = 9;  // 5^9 joint actions: 2^20 sampled candidates
  VecEnv env(c, 32, 0, torch::kCPU, 1);
  Planner planner({1 << 20, 1});
  EXPECT_NE(error_of([&] { planner.act(env); }).find("1048576 candidates x 32 envs"), std::string::npos);
}

}  // namespace
}  // namespace galopp
