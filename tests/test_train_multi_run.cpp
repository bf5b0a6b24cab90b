// Trainer tests, part multi-run: runs stacked in one process (train/multi_run.h) compute and
// learn what each run computes and learns alone, and each writes a single run's files.
#include "tests/train_helpers.h"
#include "train/multi_run.h"

namespace galopp {
namespace {

using namespace train_test;

// Networks of one shape with their own initializations.
std::vector<GaloppNet> nets_of(const NetShape& shape, int count) {
  std::vector<GaloppNet> out;
  for (int r = 0; r < count; ++r) {
    torch::manual_seed(100 + r);
    out.emplace_back(shape);
  }
  return out;
}

void expect_stacked_forward_matches(const NetShape& shape, const std::string& label, int B = 5) {
  torch::manual_seed(7);
  const int R = 3, N = shape.num_agents, g = shape.window;
  auto nets = nets_of(shape, R);
  auto obs = torch::rand({R, B, N, 2, g, g}) * 2 - 1;
  obs.select(3, 0).narrow(-1, g / 2 + 1, 1).fill_(-1.0);  // a wall beside some agents: masked moves
  const auto state = torch::rand({R, B, N, 6}) * 10;
  const auto adj = (torch::rand({R, B, N, N}) > 0.5).to(torch::kUInt8);
  const auto last = torch::randint(0, 5, {R, B, N}, torch::kInt64);
  std::vector<GaloppNetImpl*> ptrs;
  for (auto& n : nets) ptrs.push_back(n.get());
  const auto stacked = GaloppNetImpl::forward_stacked(ptrs, obs, state, adj, last);
  ASSERT_EQ(stacked.logits.sizes(), (std::vector<int64_t>{R, B, N, 5})) << label;
  ASSERT_EQ(stacked.value.sizes(), (std::vector<int64_t>{R, B})) << label;
  // The gradient of one weighted sum of every output reaches each run's own parameters.
  const auto weights = [](const torch::Tensor& t) { return torch::arange(t.numel()).view(t.sizes()).sin(); };
  const auto finite = [](const torch::Tensor& t) { return t.clamp(-1e3, 1e3); };  // masked logits are -1e9
  (finite(stacked.logits) * weights(stacked.logits)).sum().add((stacked.value * weights(stacked.value)).sum()).backward();
  std::vector<std::vector<torch::Tensor>> grads(R);
  for (int r = 0; r < R; ++r) {
    for (auto& p : nets[r]->parameters()) {
      ASSERT_TRUE(p.grad().defined()) << label;
      grads[r].push_back(p.grad().clone());
      p.mutable_grad() = torch::Tensor();
    }
  }
  for (int r = 0; r < R; ++r) {
    const auto alone = nets[r]->forward(obs[r], state[r], adj[r], last[r]);
    EXPECT_LT((alone.logits - stacked.logits[r]).abs().max().item<double>(), 1e-4) << label << " run " << r;
    EXPECT_LT((alone.value - stacked.value[r]).abs().max().item<double>(), 1e-4) << label << " run " << r;
    (finite(alone.logits) * weights(stacked.logits)[r]).sum().add((alone.value * weights(stacked.value)[r]).sum()).backward();
    const auto params = nets[r]->parameters();
    for (size_t i = 0; i < params.size(); ++i) {
      const auto& want = params[i].grad();
      EXPECT_LT((want - grads[r][i]).abs().max().item<double>(), 1e-4 * (1.0 + want.abs().max().item<double>()))
          << label << " run " << r << " parameter " << i;
    }
  }
}

TEST(MultiRun, StackedForwardIsEachRunsForward) {
  torch::set_num_threads(1);
  NetShape s;
  s.num_agents = 3;
  s.window = 11;
  s.hidden1 = 24;
  s.hidden2 = 16;
  s.mask_blocked = true;
  s.last_action = true;
  s.actor_concat = true;
  s.dense_conv = true;
  expect_stacked_forward_matches(s, "dense conv, per-agent actors");
  s.dense_conv = false;
  expect_stacked_forward_matches(s, "direct conv (grouped)");
  s.dense_conv = true;
  s.pad_gemms = true;
  expect_stacked_forward_matches(s, "padded GEMMs");
  s.pad_gemms = false;
  s.split_k = true;  // a batch of 512: the R N = 9 actors' weight gradients in 2 slices
  ASSERT_EQ(split_k_slices(9, 512, 2 * 38 + 5, 24), 2);
  expect_stacked_forward_matches(s, "split-K weight gradients", 512);
  s.split_k = false;
  s.dense_conv = false;
  s.shared_actor = true;
  s.broadcast_mix = true;
  s.last_action = false;
  s.actor_concat = false;
  expect_stacked_forward_matches(s, "shared actor, broadcast mix");
}

TEST(MultiRun, StackedForwardRefusesNetworksOfOtherShapes) {
  NetShape a, b;
  a.window = b.window = 11;
  a.hidden1 = b.hidden1 = 8;
  a.hidden2 = 8;
  b.hidden2 = 6;
  GaloppNet x(a), y(b);
  const auto obs = torch::zeros({2, 1, a.num_agents, 2, 11, 11});
  EXPECT_NE(error_of([&] {
              GaloppNetImpl::forward_stacked({x.get(), y.get()}, obs, torch::zeros({2, 1, a.num_agents, 6}),
                                             torch::zeros({2, 1, a.num_agents, a.num_agents}, torch::kUInt8));
            }).find("hidden2: 8 vs 6"),
            std::string::npos);
}

// Three runs that differ in seed, rho and learning rate.
std::vector<std::pair<EnvConfig, TrainConfig>> three_runs(const std::string& name) {
  std::vector<std::pair<EnvConfig, TrainConfig>> out;
  for (int r = 0; r < 3; ++r) {
    EnvConfig e = tiny_env();
    TrainConfig t = tiny_train(temp_dir(name + std::to_string(r)));
    t.seed = 11 + r;
    t.total_env_steps = 4 * 10 * 4;
    if (r == 1) e.comm_range = 5;
    if (r == 2) t.lr = 1e-3;
    out.emplace_back(e, t);
  }
  return out;
}

TEST(MultiRun, ThreeStackedRunsLearnWhatEachLearnsAlone) {
  torch::set_num_threads(1);
  const int updates = 4;
  std::vector<std::vector<torch::Tensor>> alone;
  std::vector<std::vector<double>> alone_losses;
  for (const auto& [e, t] : three_runs("alone")) {
    Trainer trainer(e, t);
    std::vector<double> losses;
    for (int k = 0; k < updates; ++k) losses.push_back(trainer.update().value_loss);
    alone.push_back(parameters_of(trainer));
    alone_losses.push_back(losses);
  }
  std::vector<std::unique_ptr<Trainer>> trainers;
  for (const auto& [e, t] : three_runs("stacked")) trainers.push_back(std::make_unique<Trainer>(e, t));
  MultiTrainer multi(std::move(trainers));
  std::vector<std::vector<double>> losses(3);
  for (int k = 0; k < updates; ++k) {
    const auto logs = multi.update();
    ASSERT_EQ(logs.size(), 3u);
    for (int r = 0; r < 3; ++r) {
      losses[r].push_back(logs[r].value_loss);
      EXPECT_EQ(logs[r].update, k + 1);
    }
  }
  for (int r = 0; r < 3; ++r) {
    EXPECT_LT(max_difference(alone[r], parameters_of(multi.run(r))), 1e-4) << "run " << r << " after " << updates;
    for (int k = 0; k < updates; ++k) {
      EXPECT_NEAR(losses[r][k], alone_losses[r][k], 1e-4 * (1.0 + std::abs(alone_losses[r][k]))) << r << " " << k;
    }
  }
  // The runs are not one another: the comparison can tell runs apart.
  EXPECT_GT(max_difference(alone[0], parameters_of(multi.run(1))), 1e-2);
}

TEST(MultiRun, EachRunWritesASingleRunsFiles) {
  torch::set_num_threads(1);
  std::vector<std::unique_ptr<Trainer>> trainers;
  const auto runs = three_runs("files");
  for (const auto& [e, t] : runs) trainers.push_back(std::make_unique<Trainer>(e, t));
  MultiTrainer multi(std::move(trainers));
  EXPECT_FALSE(run_trainings(multi, {false, false}));
  for (int r = 0; r < 3; ++r) {
    const std::string dir = runs[r].second.run_dir;
    for (const char* f : {"/policy.pt", "/checkpoint.pt", "/progress.csv", "/metrics.jsonl", "/config.yaml"}) {
      EXPECT_TRUE(file_exists(dir + f)) << dir << f;
    }
    std::ifstream in(dir + "/progress.csv");
    int lines = 0;
    for (std::string line; std::getline(in, line);) ++lines;
    EXPECT_EQ(lines, 1 + 4) << dir;  // header and one row per update
    GaloppNet policy = load_policy(dir + "/policy.pt", torch::kCPU);
    EXPECT_EQ(max_difference(parameters_of(multi.run(r)), [&] {
                std::vector<torch::Tensor> v;
                for (const auto& p : policy->parameters()) v.push_back(p.detach());
                return v;
              }()),
              0.0)
        << dir;
  }
  // A second stacked training into the same run_dirs is refused as a single one is.
  std::vector<std::unique_ptr<Trainer>> again;
  for (const auto& [e, t] : runs) again.push_back(std::make_unique<Trainer>(e, t));
  MultiTrainer second(std::move(again));
  EXPECT_NE(error_of([&] { run_trainings(second, {false, false}); }).find("holds a run"), std::string::npos);
}

TEST(MultiRun, RefusesRunsThatCannotShareALearningPhase) {
  const EnvConfig e = tiny_env();
  auto refusal = [&](const std::function<void(TrainConfig&)>& change) {
    std::vector<std::unique_ptr<Trainer>> trainers;
    TrainConfig a = tiny_train(temp_dir("refuse_a")), b = tiny_train(temp_dir("refuse_b"));
    change(b);
    trainers.push_back(std::make_unique<Trainer>(e, a));
    trainers.push_back(std::make_unique<Trainer>(e, b));
    return error_of([&] { MultiTrainer m(std::move(trainers)); });
  };
  EXPECT_NE(refusal([](TrainConfig& c) { c.num_envs = 8; }).find("num_envs: 4 vs 8"), std::string::npos);
  EXPECT_NE(refusal([](TrainConfig& c) { c.minibatches = 1; }).find("minibatches: 2 vs 1"), std::string::npos);
  EXPECT_NE(refusal([](TrainConfig& c) { c.hidden1 = 64; }).find("hidden1: 500 vs 64"), std::string::npos);
  EXPECT_EQ(refusal([](TrainConfig& c) { c.lr = 1e-3; }), "");  // a learning rate of its own is fine
}

}  // namespace
}  // namespace galopp
