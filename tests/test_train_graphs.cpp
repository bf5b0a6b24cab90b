// Trainer tests, part graphs: CUDA graphs of the rollout, the learning phase and the evaluations against eager runs
// (skipped without a GPU), and the step runner.
#include "tests/train_helpers.h"

namespace galopp {
namespace {

using namespace train_test;

// cuda_graph: update 1 runs eagerly, update 2 captures (the rollout steps; with all, also
// the learning minibatch), later updates replay. The env side must be identical (episode
// returns to the bit: the policy noise is the env's counter-based stream), the learning
// equal within float noise: CUDA's backward accumulates with atomics (gather,
// index_select), so even two eager runs differ at ~1e-8 (seen on an H200: the first,
// eager, update's policy loss already differed in the 7th digit). A graph that replayed
// stale or nothing would change the episodes. Skipped without a GPU.
TEST(TrainerCuda, GraphedRunEqualsEager) {
  if (!torch::cuda::is_available()) GTEST_SKIP() << "no CUDA device: runs on the GPU machine";
  struct Run {
    std::vector<UpdateLog> logs;
    std::vector<torch::Tensor> params;
  };
  auto run = [](const std::string& graph, const std::string& adam) {
    TrainConfig cfg = tiny_train(temp_dir("graph_" + graph + "_" + adam));
    cfg.device = "cuda";
    cfg.num_envs = 64;
    cfg.cuda_graph = graph;
    cfg.adam = adam;
    cfg.precision = "fp32";
    cfg.reward_tail_coef = 0.01;  // its reduction over the penalty map is captured with the env step
    Trainer t(tiny_env(), cfg);
    Run r;
    for (int k = 0; k < 5; ++k) r.logs.push_back(t.update());  // 5 updates x 10 steps: 2 episode ends
    r.params = parameters_of(t);
    return r;
  };
  for (const std::string adam : {"foreach", "fused"}) {
    const std::string graph = adam == "fused" ? "all" : "rollout";
    const Run eager = run("off", adam), graphed = run(graph, adam);
    for (size_t u = 0; u < eager.logs.size(); ++u) {
      const UpdateLog &a = eager.logs[u], &b = graphed.logs[u];
      const std::string where = "cuda_graph: " + graph + ", update " + std::to_string(u + 1);
      EXPECT_EQ(a.episodes, b.episodes) << where;
      EXPECT_EQ(a.episode_return, b.episode_return) << where;
      EXPECT_NEAR(a.policy_loss, b.policy_loss, 1e-6) << where;
      EXPECT_NEAR(a.value_loss, b.value_loss, 1e-5 * std::abs(a.value_loss) + 1e-7) << where;
      EXPECT_NEAR(a.entropy, b.entropy, 1e-5) << where;
      EXPECT_NEAR(a.grad_norm, b.grad_norm, 1e-4 * a.grad_norm + 1e-7) << where;
    }
    ASSERT_EQ(eager.params.size(), graphed.params.size());
    for (size_t i = 0; i < eager.params.size(); ++i) {
      const double diff = (eager.params[i] - graphed.params[i]).abs().max().item<double>();
      EXPECT_LT(diff, 1e-6) << "cuda_graph: " << graph << ", parameter " << i;
    }
  }
}

// A resumed run is a fresh process for the graphs: its first update must run eagerly
// again (cuDNN's algorithm search cannot happen inside a capture) and the captures come
// after it. Same result as the uninterrupted graphed run, within float noise.
TEST(TrainerCuda, GraphedRunResumes) {
  if (!torch::cuda::is_available()) GTEST_SKIP() << "no CUDA device: runs on the GPU machine";
  auto config = [](const std::string& dir) {
    TrainConfig cfg = tiny_train(dir);
    cfg.device = "cuda";
    cfg.num_envs = 64;
    cfg.total_env_steps = 64 * 10 * 8;
    cfg.cuda_graph = "all";
    cfg.adam = "fused";
    cfg.precision = "fp32";
    return cfg;
  };
  const std::string dir_a = temp_dir("graph_full"), dir_b = temp_dir("graph_resumed");
  Trainer full(tiny_env(), config(dir_a));
  run_training(full, {false, false});
  {
    Trainer first(tiny_env(), config(dir_b));
    run_training(first, {false, false, /*stop_at_env_steps=*/64 * 10 * 4});
  }
  Trainer resumed(tiny_env(), config(dir_b));
  run_training(resumed, {true, false});
  EXPECT_EQ(resumed.env_steps(), full.env_steps());
  EXPECT_LT(max_difference(parameters_of(full), parameters_of(resumed)), 1e-5);
}

// EvalOptions::step_runner: evaluate() makes one runner per call and hands it every step (the
// policy and the env's step), so a runner that runs them as given changes nothing, over
// several rounds (episodes > max_envs) too.
TEST(Evaluate, StepRunnerRunsEveryStepOnce) {
  torch::set_num_threads(1);
  EvalOptions opt;
  opt.episodes = 3;
  opt.max_envs = 2;  // two rounds of 2 envs
  opt.progress = false;
  opt.num_threads = 1;
  const EnvConfig env = tiny_env();
  const auto eager = evaluate(env, "gs", baseline_policy(kBaselineGS), opt);
  int made = 0, steps = 0;
  opt.step_runner = [&] {
    ++made;
    return StepRunner([&](const StepFn& step) {
      ++steps;
      step();
    });
  };
  const auto run = evaluate(env, "gs", baseline_policy(kBaselineGS), opt);
  EXPECT_EQ(made, 1);
  EXPECT_EQ(steps, 2 * env.episode_length);
  EXPECT_EQ(run.episodes, 3);
  EXPECT_EQ(run.episode_return.mean, eager.episode_return.mean);
  EXPECT_EQ(run.episode_return.std, eager.episode_return.std);
  EXPECT_EQ(run.episode_return_min, eager.episode_return_min);
  EXPECT_EQ(run.worst_staleness_max, eager.worst_staleness_max);
  // A runner that skips its steps is seen: the episodes never move.
  opt.step_runner = [] { return StepRunner([](const StepFn&) {}); };
  EXPECT_NE(evaluate(env, "gs", baseline_policy(kBaselineGS), opt).episode_return.mean, eager.episode_return.mean);
}

// GraphedSteps without a GPU: the first call is the eager warm-up, the capture then fails
// (no CUDA device, or a build without CUDA) and every step runs eagerly, with the reason kept.
TEST(GraphedSteps, WithoutAGpuEveryStepRunsEagerly) {
  if (torch::cuda::is_available()) GTEST_SKIP() << "a CUDA device is present: TrainerCuda.GraphedEvaluationEqualsEager";
  GraphedSteps graphed;
  int runs = 0;
  for (int k = 0; k < 4; ++k) graphed([&] { ++runs; });
  EXPECT_EQ(runs, 4);
  EXPECT_FALSE(graphed.replaying());
  EXPECT_NE(graphed.reason().find("capture failed"), std::string::npos) << graphed.reason();
}

// The marks' evaluations as one CUDA graph per evaluation (EvalMarks, cuda_graph != off): the
// same episodes as eager evaluation to the bit, argmax and sampled (the sampled policy's noise
// is the env's counter-based stream), with the graph replaying (a graph that replayed nothing
// or stale addresses would change them). Skipped without a GPU.
TEST(TrainerCuda, GraphedEvaluationEqualsEager) {
  if (!torch::cuda::is_available()) GTEST_SKIP() << "no CUDA device: runs on the GPU machine";
  const TrainConfig cfg = tiny_cuda_train("graph_eval");
  Trainer t(tiny_env(), cfg);
  for (int k = 0; k < 2; ++k) t.update();
  EvalOptions opt;
  opt.episodes = 12;
  opt.max_envs = 8;  // two rounds: the graph outlives the reset between them
  opt.device = torch::Device(torch::kCUDA);
  opt.progress = false;
  for (const bool sampled : {false, true}) {
    const std::string name = sampled ? "galopp-sampled" : "galopp";
    opt.step_runner = nullptr;
    const auto eager = evaluate(tiny_env(), name, learned_policy(t.net(), sampled), opt);
    std::shared_ptr<GraphedSteps> last;
    opt.step_runner = [&last] {
      last = std::make_shared<GraphedSteps>();
      auto g = last;
      return StepRunner([g](const StepFn& step) { (*g)(step); });
    };
    const auto graphed = evaluate(tiny_env(), name, learned_policy(t.net(), sampled), opt);
    ASSERT_TRUE(last);
    EXPECT_TRUE(last->replaying()) << name << ": " << last->reason();
    EXPECT_EQ(graphed.episode_return.mean, eager.episode_return.mean) << name;
    EXPECT_EQ(graphed.episode_return.std, eager.episode_return.std) << name;
    EXPECT_EQ(graphed.episode_return_min, eager.episode_return_min) << name;
    EXPECT_EQ(graphed.worst_staleness_max, eager.worst_staleness_max) << name;
    EXPECT_EQ(graphed.disconnection_pct.mean, eager.disconnection_pct.mean) << name;
  }
}

// EvalMarks wires the graphs in where the rollout has them (and eval_cuda_graph): its marks and
// validations replay a graph per evaluation and write the rows an eager EvalMarks writes (but
// for eval_seconds).
TEST(TrainerCuda, EvalMarksReplayGraphsAndWriteTheEagerRows) {
  if (!torch::cuda::is_available()) GTEST_SKIP() << "no CUDA device: runs on the GPU machine";
  TrainConfig cfg = tiny_cuda_train("graph_marks_net");
  Trainer t(tiny_env(), cfg);
  t.update();
  auto rows = [&](const std::string& graph, int expected_graphed) {
    TrainConfig c = cfg;
    c.run_dir = temp_dir("graph_marks_" + graph);
    c.cuda_graph = graph;
    c.eval_every = 1000;
    c.eval_mark_episodes = 6;
    c.keep_best = true;
    c.validation_episodes = 5;
    EvalMarks marks(tiny_env(), c, torch::Device(torch::kCUDA), -1);
    marks.evaluate(t.net(), 1000, 1.0);
    marks.validate(t.net(), 1000);
    EXPECT_EQ(marks.graphed_evaluations(), expected_graphed) << graph << ": " << marks.graph_failure();
    EXPECT_EQ(marks.graph_failure(), "") << graph;
    std::vector<std::string> out;
    for (const char* f : {"/evals.csv", "/validation.csv"}) {
      std::ifstream in(c.run_dir + f);
      for (std::string line; std::getline(in, line);) {
        if (std::string(f) == "/evals.csv") line = line.substr(0, line.rfind(','));  // eval_seconds differ
        out.push_back(line);
      }
    }
    return out;
  };
  EXPECT_EQ(rows("rollout", 3), rows("off", 0));  // argmax and sampled marks, one validation
  cfg.eval_cuda_graph = false;                    // the rollout keeps its graphs, the marks run eagerly
  EXPECT_EQ(rows("rollout", 0), rows("off", 0));
}

// A step that cannot be captured (a host synchronisation) fails the capture; the step then runs
// eagerly, once per call, and the CUDA generator and the caching allocator are left working:
// eager random numbers, a later capture succeeds and the cache can be emptied.
TEST(TrainerCuda, GraphedStepsRecoverFromAFailedCapture) {
  if (!torch::cuda::is_available()) GTEST_SKIP() << "no CUDA device: runs on the GPU machine";
  const auto cuda = torch::TensorOptions().device(torch::kCUDA);
  auto x = torch::zeros({1}, cuda);
  GraphedSteps bad;
  for (int k = 0; k < 4; ++k) bad([&] {
      x.add_(1);
      (void)x.item<float>();  // a device-to-host copy: not capturable
    });
  EXPECT_FALSE(bad.replaying());
  EXPECT_NE(bad.reason().find("capture failed"), std::string::npos) << bad.reason();
  EXPECT_EQ(x.item<float>(), 4.0f) << "each call runs the step exactly once";
  EXPECT_NO_THROW(torch::rand({1}, cuda)) << "the CUDA generator left its capture mode";
  auto y = torch::zeros({1}, cuda);
  GraphedSteps good;
  for (int k = 0; k < 4; ++k) good([&] { y.add_(1); });
  EXPECT_TRUE(good.replaying()) << good.reason();
  EXPECT_EQ(y.item<float>(), 4.0f);
#ifdef GALOPP_WITH_CUDA
  EXPECT_NO_THROW(c10::cuda::CUDACachingAllocator::emptyCache());
#endif
}

}  // namespace
}  // namespace galopp
