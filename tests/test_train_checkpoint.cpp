// Trainer tests, part checkpoint: Checkpoints and exported policies: the round trip and the exact resume, what a resume
// refuses, non-finite updates that keep the last good checkpoint, widths and inputs that
// travel with the policy.
#include "tests/train_helpers.h"

namespace galopp {
namespace {

using namespace train_test;

TEST(Trainer, CheckpointRoundTripAndExactResume) {
  torch::set_num_threads(1);
  const std::string dir_a = temp_dir("resume_a"), dir_b = temp_dir("resume_b");
  // Uninterrupted: 8 updates (4 episodes of 20 steps with rollouts of 10).
  Trainer full(tiny_env(), tiny_train(dir_a));
  run_training(full, {false, false});
  // Interrupted: 4 updates, checkpoint, a fresh trainer resumes and finishes.
  {
    Trainer first(tiny_env(), tiny_train(dir_b));
    run_training(first, {false, false, /*stop_at_env_steps=*/4 * 10 * 4});
    EXPECT_FALSE(file_exists(dir_b + "/policy.pt"));  // not finished
  }
  Trainer resumed(tiny_env(), tiny_train(dir_b));
  run_training(resumed, {true, false});
  EXPECT_EQ(resumed.env_steps(), full.env_steps());
  const auto a = parameters_of(full), b = parameters_of(resumed);
  ASSERT_EQ(a.size(), b.size());
  for (size_t k = 0; k < a.size(); ++k) EXPECT_TRUE(torch::equal(a[k], b[k])) << "parameter " << k;
  // Round trip: a loaded checkpoint holds the same weights and counters.
  Trainer loaded(tiny_env(), tiny_train(temp_dir("resume_c")));
  load_checkpoint(loaded, dir_a + "/checkpoint.pt");
  EXPECT_EQ(loaded.env_steps(), full.env_steps());
  EXPECT_EQ(loaded.updates(), full.updates());
  const auto c = parameters_of(loaded);
  for (size_t k = 0; k < a.size(); ++k) EXPECT_TRUE(torch::equal(a[k], c[k])) << "parameter " << k;
  // The exported policy loads with its shape.
  GaloppNet p = load_policy(dir_a + "/policy.pt", torch::kCPU);
  EXPECT_EQ(p->shape().num_agents, 2);
  EXPECT_EQ(p->shape().window, 11);
  EXPECT_FALSE(file_exists(dir_a + "/checkpoint.pt.tmp"));
}

// A run killed before its log was first flushed leaves an empty progress.csv and no
// checkpoint; the resumed run starts over and must write the header and every row once.
TEST(Trainer, ResumeAfterAnEmptyLogWritesTheHeader) {
  torch::set_num_threads(1);
  const std::string dir = temp_dir("empty_log");
  std::ofstream(dir + "/progress.csv", std::ios::trunc);
  std::ofstream(dir + "/metrics.jsonl", std::ios::trunc);
  Trainer t(tiny_env(), tiny_train(dir));
  RunOptions restart;  // a restart loop's --resume-or-start: killed before the first checkpoint
  restart.resume = restart.resume_or_start = true;
  restart.progress = false;
  run_training(t, restart);
  std::ifstream in(dir + "/progress.csv");
  std::string line;
  ASSERT_TRUE(std::getline(in, line));
  EXPECT_EQ(line.rfind("update,env_steps,", 0), 0u) << line;
  int64_t expect = 1;
  while (std::getline(in, line)) EXPECT_EQ(std::stoll(line.substr(0, line.find(','))), expect++) << line;
  EXPECT_EQ(expect - 1, t.updates());
  EXPECT_FALSE(file_exists(dir + "/progress.csv.tmp"));
}

TEST(Trainer, NonFiniteLossStopsTheUpdateAndKeepsTheLastGoodCheckpoint) {
  torch::set_num_threads(1);
  const std::string dir = temp_dir("nan");
  Trainer t(tiny_env(), tiny_train(dir));
  t.update();
  t.update();  // episode boundary (20 steps)
  save_checkpoint(t, dir + "/checkpoint.pt");
  const auto before = parameters_of(t);
  {
    torch::NoGradGuard no_grad;
    t.net()->named_parameters()["critic3.bias"].fill_(std::nanf(""));
  }
  try {
    t.update();
    FAIL() << "no error for a NaN critic";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("non-finite value predictions"), std::string::npos) << e.what();
  }
  // A NaN in an actor weight surfaces in the rollout's log-probabilities.
  {
    torch::NoGradGuard no_grad;
    t.net()->named_parameters()["critic3.bias"].zero_();
    t.net()->named_parameters()["agent3.bias"].fill_(std::nanf(""));
  }
  try {
    t.update();
    FAIL() << "no error for a NaN actor";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("non-finite action log-probabilities"), std::string::npos) << e.what();
  }
  Trainer good(tiny_env(), tiny_train(temp_dir("nan_load")));
  load_checkpoint(good, dir + "/checkpoint.pt");
  const auto loaded = parameters_of(good);
  for (size_t k = 0; k < loaded.size(); ++k) {
    EXPECT_TRUE(torch::isfinite(loaded[k]).all().item<bool>());
    EXPECT_TRUE(torch::equal(loaded[k], before[k])) << "parameter " << k;
  }
}

// A NaN gradient in the second minibatch of an update (a gradient hook, so the rollout is
// finite): that minibatch and every later one of the update leave the weights and Adam's
// moments and step counts as the first minibatch left them, and the update stops naming it.
TEST(Trainer, NonFiniteMinibatchChangesNeitherWeightsNorAdamState) {
  torch::set_num_threads(1);
  for (const std::string adam : {"foreach", "fused"}) {
    TrainConfig cfg = tiny_train(temp_dir("nan_mb_" + adam));
    cfg.adam = adam;
    Trainer t(tiny_env(), cfg);
    t.update();  // Adam's state exists
    int calls = 0;
    TrainState at_bad;
    auto p0 = t.net()->parameters().front();
    p0.register_hook([&](const torch::Tensor& g) {
      if (++calls != 2) return g;
      at_bad = train_state_of(t);  // after minibatch 0's step, before minibatch 1's
      return torch::full_like(g, std::nanf(""));
    });
    try {
      t.update();
      ADD_FAILURE() << adam << ": no error for a NaN gradient";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("non-finite gradient norm at epoch 0, minibatch 1"), std::string::npos)
          << e.what();
    }
    EXPECT_EQ(calls, cfg.epochs * cfg.minibatches) << adam;
    const TrainState after = train_state_of(t);
    ASSERT_EQ(after.params.size(), at_bad.params.size());
    for (size_t k = 0; k < after.params.size(); ++k) {
      EXPECT_TRUE(torch::equal(after.params[k], at_bad.params[k])) << adam << ": parameter " << k;
      EXPECT_TRUE(torch::equal(after.avgs[k], at_bad.avgs[k])) << adam << ": exp_avg " << k;
      EXPECT_TRUE(torch::equal(after.sqs[k], at_bad.sqs[k])) << adam << ": exp_avg_sq " << k;
      EXPECT_EQ(after.steps[k], at_bad.steps[k]) << adam << ": step " << k;
    }
  }
}

// A policy exported with actor_input: concat loads back as the same function.
TEST(Trainer, ConcatPolicyExportsAndLoads) {
  torch::set_num_threads(1);
  const std::string dir = temp_dir("concat_export");
  TrainConfig cfg = tiny_train(dir);
  cfg.actor_input = "concat";
  Trainer t(tiny_env(), cfg);
  t.update();
  export_policy(t, dir + "/policy.pt");
  GaloppNet loaded = load_policy(dir + "/policy.pt", torch::kCPU);
  EXPECT_TRUE(loaded->shape().actor_concat);
  auto obs = torch::rand({2, 2, 2, 11, 11}), st = torch::rand({2, 2, 6});
  auto adj = torch::ones({2, 2, 2}, torch::kUInt8);
  torch::NoGradGuard no_grad;
  // The trainer's net runs dense convolutions (conv: auto on the CPU), the loaded one torch's:
  // the same function up to float rounding.
  const auto last = torch::randint(0, 5, {2, 2}, torch::kInt32);  // the default actors read their last action
  EXPECT_TRUE(torch::allclose(t.net()->forward(obs, st, adj, last).logits, loaded->forward(obs, st, adj, last).logits,
                              1e-4, 1e-5));
}

// --resume: a checkpoint of another env config, team or env count is refused, naming both
// values; the same setting loads.
TEST(Trainer, ResumeRefusesAnotherEnvConfigTeamOrEnvCount) {
  torch::set_num_threads(1);
  const std::string dir = temp_dir("mismatch");
  const std::string ckpt = dir + "/checkpoint.pt";
  {
    Trainer t(tiny_env(), tiny_train(dir));
    t.update();
    t.update();
    save_checkpoint(t, ckpt);
  }
  auto load_with = [&](const EnvConfig& env, const TrainConfig& cfg) {
    return error_of([&] {
      Trainer other(env, cfg);
      load_checkpoint(other, ckpt);
    });
  };
  TrainConfig more_envs = tiny_train(temp_dir("mismatch_envs"));
  more_envs.num_envs = 8;
  expect_all_in(load_with(tiny_env(), more_envs), {"num_envs", "4", "8", ckpt});
  EnvConfig team = tiny_env();
  team.num_agents = 3;
  expect_all_in(load_with(team, tiny_train(temp_dir("mismatch_team"))), {"num_agents", "2", "3"});
  EnvConfig rho = tiny_env();
  rho.comm_range = 9;
  expect_all_in(load_with(rho, tiny_train(temp_dir("mismatch_rho"))), {"comm_range", "8", "9"});
  TrainConfig shared = tiny_train(temp_dir("mismatch_shared"));
  shared.shared_actor = true;
  expect_all_in(load_with(tiny_env(), shared), {"shared_actor"});
  EXPECT_EQ(load_with(tiny_env(), tiny_train(temp_dir("mismatch_same"))), "");
  // Through --resume (train(resume = true)) in the checkpoint's run directory.
  TrainConfig resume_cfg = tiny_train(dir);
  resume_cfg.num_envs = 8;
  expect_all_in(error_of([&] {
                  Trainer r(tiny_env(), resume_cfg);
                  run_training(r, {/*resume=*/true, false});
                }),
                {"num_envs"});
}

// hidden1 / hidden2 set the widths of the actors' and the critic's hidden layers (the paper's
// 500 and 256 by default); an exported policy keeps them, a resume with other widths is refused
// naming both, and a width of 0 is refused by the config.
TEST(Trainer, HiddenWidthsShapeTheLayersAndTravelWithThePolicy) {
  torch::set_num_threads(1);
  const auto sizes = [](GaloppNet& n) {
    std::map<std::string, std::vector<int64_t>> m;
    for (const auto& p : n->named_parameters()) m[p.key()] = p.value().sizes().vec();
    return m;
  };
  GaloppNet paper(NetShape{2, 11, 15, 15, 20, false});
  EXPECT_EQ(sizes(paper)["agent2.weight"], (std::vector<int64_t>{2, 500, 256}));
  EXPECT_EQ(sizes(paper)["critic2.weight"], (std::vector<int64_t>{256, 500}));
  const ExportedRun run = train_and_export("hidden", [](TrainConfig& c) {
    c.hidden1 = 24;
    c.hidden2 = 12;
  });
  auto trained = run.trainer->net();
  GaloppNet loaded = run.loaded;
  EXPECT_EQ(loaded->shape().hidden1, 24);
  EXPECT_EQ(loaded->shape().hidden2, 12);
  const auto m = sizes(loaded);
  EXPECT_EQ(m.at("agent1.weight")[2], 24);
  EXPECT_EQ(m.at("agent2.weight"), (std::vector<int64_t>{2, 24, 12}));
  EXPECT_EQ(m.at("agent3.weight"), (std::vector<int64_t>{2, 12, 5}));
  EXPECT_EQ(m.at("critic1.weight")[0], 24);
  EXPECT_EQ(m.at("critic3.weight"), (std::vector<int64_t>{1, 12}));
  for (const auto& p : trained->named_parameters()) {
    EXPECT_TRUE(torch::equal(p.value().cpu(), loaded->named_parameters()[p.key()])) << p.key();
  }
  // A checkpoint of the 24 / 12 run does not resume into the paper's widths.
  const std::string dir = temp_dir("hidden_resume");
  TrainConfig narrow = tiny_train(dir);
  narrow.hidden1 = 24;
  narrow.hidden2 = 12;
  {
    Trainer t(tiny_env(), narrow);
    t.update();
    t.update();  // an episode boundary
    save_checkpoint(t, dir + "/checkpoint.pt");
  }
  expect_all_in(error_of([&] {
                  Trainer wide(tiny_env(), tiny_train(temp_dir("hidden_resume_wide")));
                  load_checkpoint(wide, dir + "/checkpoint.pt");
                }),
                {"hidden1", "24", "500"});
  EXPECT_EQ(error_of([&] {
              Trainer same(tiny_env(), narrow);
              load_checkpoint(same, dir + "/checkpoint.pt");
            }),
            "");
  TrainConfig zero = tiny_train(temp_dir("hidden_zero"));
  zero.hidden2 = 0;
  expect_all_in(error_of([&] { zero.validate("t.yaml"); }), {"hidden2", "t.yaml"});
}

// A policy of another team size or window is refused when it first acts, naming both.
TEST(Trainer, PolicyOfAnotherTeamOrWindowIsRefused) {
  torch::set_num_threads(1);
  const std::string dir = temp_dir("policy_shape");
  Trainer t(tiny_env(), tiny_train(dir));
  export_policy(t, dir + "/policy.pt");
  EvalOptions opt;
  opt.episodes = 1;
  opt.progress = false;
  EnvConfig team = tiny_env();
  team.num_agents = 3;
  expect_all_in(error_of([&] {
                  evaluate(team, "galopp", learned_policy(load_policy(dir + "/policy.pt", torch::kCPU), false), opt);
                }),
                {"N = 2", "N = 3"});
  EnvConfig window = tiny_env();
  window.sensing_range = 4;
  expect_all_in(error_of([&] {
                  evaluate(window, "galopp", learned_policy(load_policy(dir + "/policy.pt", torch::kCPU), false), opt);
                }),
                {"g = 11", "g = 9"});
}

}  // namespace
}  // namespace galopp
