// Trainer: GAE, the PPO loss, graph normalization, network shapes and gradients,
// checkpoints, determinism and exact resume, and a short run that must beat RS.
#include <gtest/gtest.h>
#include <cmath>
#include <fstream>
#include <iterator>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#ifdef GALOPP_WITH_CUDA
#include <c10/cuda/CUDACachingAllocator.h>
#endif

#include "tests/test_errors.h"
#include "tests/test_util.h"
#include "train/checkpoint.h"
#include "train/device.h"
#include "train/distributed.h"
#include "train/eval_marks.h"
#include "train/learned_policy.h"
#include "train/mappo.h"
#include "vecenv/errors.h"
#include "vecenv/files.h"

namespace galopp {
namespace {

using testing::error_of;
using testing::temp_dir;

TEST(GAE, MatchesANaiveLoopIncludingTruncation) {
  torch::manual_seed(0);
  const int K = 23, E = 5;
  auto r = torch::randn({K, E}, torch::kFloat64), v = torch::randn({K, E}, torch::kFloat64);
  auto done = (torch::rand({K, E}) < 0.15).to(torch::kFloat64);
  auto fin = torch::randn({K, E}, torch::kFloat64), last = torch::randn({E}, torch::kFloat64);
  done[K - 1][0] = 1.0;  // truncated on the very last step
  for (double lambda : {0.95, 1.0}) {
    const double gamma = 0.97;
    auto adv = compute_gae(r, v, done, fin, last, gamma, lambda);
    for (int e = 0; e < E; ++e) {
      // Naive: for each k, sum the discounted TD errors until the episode ends.
      for (int k = 0; k < K; ++k) {
        double a = 0, w = 1;
        for (int j = k; j < K; ++j) {
          const bool d = done[j][e].item<double>() > 0.5;
          const double next =
              d ? fin[j][e].item<double>() : (j == K - 1 ? last[e].item<double>() : v[j + 1][e].item<double>());
          a += w * (r[j][e].item<double>() + gamma * next - v[j][e].item<double>());
          if (d) break;
          w *= gamma * lambda;
        }
        ASSERT_NEAR(adv[k][e].item<double>(), a, 1e-9) << "k=" << k << " e=" << e << " lambda=" << lambda;
      }
    }
  }
  // lambda = 1 without truncation gives the Monte-Carlo return minus V (the paper's G - V).
  auto no_done = torch::zeros({K, E}, torch::kFloat64);
  auto adv = compute_gae(r, v, no_done, fin, last, 0.9, 1.0);
  double g = last[2].item<double>();
  for (int k = K - 1; k >= 0; --k) {
    g = r[k][2].item<double>() + 0.9 * g;
    ASSERT_NEAR(adv[k][2].item<double>(), g - v[k][2].item<double>(), 1e-9);
  }
}

TEST(PPO, LossMatchesAHandComputation) {
  TrainConfig cfg;
  cfg.clip = 0.2;
  cfg.value_clip = 0.5;
  cfg.value_coef = 0.5;
  cfg.entropy_coef = 0.01;
  // Two samples, two agents. ratios: [[1.5, 0.5], [1.1, 0.9]]; advantages [2, -1].
  auto old_logp = torch::zeros({2, 2}, torch::kFloat64);
  auto logp = torch::log(torch::tensor({{1.5, 0.5}, {1.1, 0.9}}, torch::kFloat64));
  auto adv = torch::tensor({2.0, -1.0}, torch::kFloat64);
  auto values = torch::tensor({1.0, 0.0}, torch::kFloat64);
  auto old_values = torch::tensor({0.0, 0.2}, torch::kFloat64);
  auto targets = torch::tensor({2.0, 0.5}, torch::kFloat64);
  auto entropy = torch::tensor({{1.0, 2.0}, {3.0, 4.0}}, torch::kFloat64);
  const auto l = ppo_loss(logp, old_logp, adv, values, old_values, targets, entropy, cfg);
  // min(r A, clip(r) A): (1.5*2 vs 1.2*2) -> 2.4; (0.5*2 vs 0.8*2) -> 1.0;
  // (1.1*-1 vs 1.1*-1) -> -1.1; (0.9*-1 vs 0.9*-1) -> -0.9. Policy loss = -mean = -0.35.
  EXPECT_NEAR(l.policy.item<double>(), -(2.4 + 1.0 - 1.1 - 0.9) / 4, 1e-12);
  // Value: sample 0 unclipped (1-2)^2 = 1, clipped 0+0.5 -> (0.5-2)^2 = 2.25 -> 2.25;
  // sample 1: (0-0.5)^2 = 0.25, clipped 0.2-0.2=0 -> 0.25. 0.5 * mean = 0.625.
  EXPECT_NEAR(l.value.item<double>(), 0.625, 1e-12);
  EXPECT_NEAR(l.entropy.item<double>(), 2.5, 1e-12);
  EXPECT_NEAR(l.total.item<double>(), -0.35 + 0.5 * 0.625 - 0.01 * 2.5, 1e-12);
  EXPECT_NEAR(l.clipfrac.item<double>(), 0.5, 1e-7);  // 1.5 and 0.5 are outside [0.8, 1.2]
}

TEST(Graph, NormalizedAdjacencyOnSmallGraphs) {
  // Isolated agents: A_hat = I.
  auto iso = torch::zeros({1, 3, 3}, torch::kUInt8);
  EXPECT_TRUE(torch::allclose(GaloppNetImpl::normalized_adjacency(iso)[0], torch::eye(3)));
  // Chain 0-1-2: degrees with self loops 2, 3, 2.
  auto chain = torch::tensor({0, 1, 0, 1, 0, 1, 0, 1, 0}, torch::kUInt8).view({1, 3, 3});
  auto c = GaloppNetImpl::normalized_adjacency(chain)[0];
  EXPECT_NEAR(c[0][0].item<float>(), 0.5, 1e-6);
  EXPECT_NEAR(c[1][1].item<float>(), 1.0 / 3, 1e-6);
  EXPECT_NEAR(c[0][1].item<float>(), 1.0 / std::sqrt(6.0), 1e-6);
  EXPECT_NEAR(c[0][2].item<float>(), 0.0, 1e-7);
  // Full graph of 4: every entry 1/4.
  auto full = (torch::ones({1, 4, 4}) - torch::eye(4)).to(torch::kUInt8);
  EXPECT_TRUE(torch::allclose(GaloppNetImpl::normalized_adjacency(full)[0], torch::full({4, 4}, 0.25)));
}

TEST(Network, ShapesForEveryWindowAndTeamSize) {
  for (int l : {5, 6, 7}) {
    for (int n = 2; n <= 5; ++n) {
      for (bool shared : {false, true}) {
        NetShape s{n, 2 * l + 1, 30, 30, 1000, shared};
        GaloppNet net(s);
        EXPECT_EQ(net->embedding_size(), 38) << "l=" << l;
        auto obs = torch::rand({3, n, 2, 2 * l + 1, 2 * l + 1});
        auto out = net->forward(obs, torch::rand({3, n, 6}) * 10, torch::zeros({3, n, n}, torch::kUInt8));
        EXPECT_EQ(out.logits.sizes(), (std::vector<int64_t>{3, n, 5}));
        EXPECT_EQ(out.value.sizes(), (std::vector<int64_t>{3}));
      }
    }
  }
  EXPECT_THROW(GaloppNet(NetShape{2, 7, 30, 30, 1000, false}), ValueError);
}

// Two networks that differ only in how they compute (shape b), with a's parameters copied
// into b.
std::pair<GaloppNet, GaloppNet> twin_nets(const NetShape& a, const NetShape& b) {
  GaloppNet first(a), second(b);
  torch::NoGradGuard no_grad;
  const auto from = first->parameters(), to = second->parameters();
  for (size_t i = 0; i < from.size(); ++i) to[i].copy_(from[i]);
  return {first, second};
}

// outputs a of net x and b of net y agree within 1e-5, and so do the gradients of a
// weighted sum of them in every parameter of x that has one (its name starting with
// prefix).
void expect_same_function(const GaloppNet& x, const torch::Tensor& a, const GaloppNet& y, const torch::Tensor& b,
                          const std::string& prefix, const std::string& label) {
  ASSERT_EQ(a.sizes(), b.sizes()) << label;
  EXPECT_LT((a - b).abs().max().item<double>(), 1e-5) << label;
  (a * torch::arange(a.numel()).view(a.sizes()).sin()).sum().backward();
  (b * torch::arange(b.numel()).view(b.sizes()).sin()).sum().backward();
  const auto want = x->named_parameters(), got = y->named_parameters();
  int compared = 0;
  for (const auto& p : want) {
    const auto& gw = p.value().grad();
    if (p.key().rfind(prefix, 0) != 0 || !gw.defined()) continue;
    const auto& gy = got[p.key()].grad();
    ASSERT_TRUE(gy.defined()) << label << " " << p.key();
    EXPECT_LT((gw - gy).abs().max().item<double>(), 1e-5 * (1.0 + gw.abs().max().item<double>()))
        << label << " " << p.key();
    ++compared;
  }
  EXPECT_GT(compared, 0) << label << ": no gradient compared";
}

// conv: dense runs the ConvNet as GEMMs with matrices built from the kernels: the same
// embeddings and the same kernel gradients as torch's convolutions, for every window.
TEST(Network, DenseConvolutionsEqualTorchConvolutions) {
  for (int l : {5, 6, 7}) {
    const int g = 2 * l + 1;
    NetShape s{3, g, 30, 30, 1000, false};
    NetShape dense_shape = s;
    dense_shape.dense_conv = true;
    auto [direct, dense] = twin_nets(s, dense_shape);
    torch::manual_seed(l);
    const auto obs = torch::rand({5, 3, 2, g, g}), state = torch::rand({5, 3, 6}) * 10;
    const auto a = direct->embed(obs, state), b = dense->embed(obs, state);
    EXPECT_GT(a.narrow(-1, 0, 32).abs().sum().item<double>(), 1.0) << "l=" << l << ": the features are all zero";
    expect_same_function(direct, a, dense, b, "conv", "l=" + std::to_string(l));
  }
}

// gcn_mix: broadcast computes A_hat x H without bmm: the same logits and gradients.
TEST(Network, BroadcastGraphMixEqualsBmm) {
  for (int n : {2, 3, 5}) {
    NetShape s{n, 11, 30, 30, 1000, false};
    NetShape broadcast_shape = s;
    broadcast_shape.broadcast_mix = true;
    auto [with_bmm, broadcast] = twin_nets(s, broadcast_shape);
    torch::manual_seed(n);
    // A directed (non-symmetric) adjacency, so a transposed mix cannot pass.
    const auto adj = (torch::rand({6, n, n}) < 0.5).to(torch::kUInt8);
    const auto emb = torch::randn({6, n, 38});
    const auto a = with_bmm->actor_logits(emb, adj), b = broadcast->actor_logits(emb, adj);
    expect_same_function(with_bmm, a, broadcast, b, "", "N=" + std::to_string(n));
  }
}

TEST(Network, EveryParameterReceivesGradientAndActorsAreIndividual) {
  for (bool shared : {false, true}) {
    GaloppNet net(NetShape{3, 15, 30, 30, 1000, shared});
    auto adj = torch::tensor({0, 1, 0, 1, 0, 0, 0, 0, 0}, torch::kUInt8).view({1, 3, 3}).repeat({4, 1, 1});
    auto out = net->forward(torch::rand({4, 3, 2, 15, 15}), torch::rand({4, 3, 6}), adj);
    (out.logits.pow(2).sum() + out.value.pow(2).sum()).backward();
    for (const auto& p : net->named_parameters()) {
      ASSERT_TRUE(p.value().grad().defined()) << p.key();
      EXPECT_GT(p.value().grad().abs().sum().item<double>(), 0.0) << p.key();
    }
  }
  // Per-agent actors: the same input row gives different logits for different agents.
  GaloppNet net(NetShape{2, 15, 30, 30, 1000, false});
  auto obs = torch::rand({1, 1, 2, 15, 15}).repeat({1, 2, 1, 1, 1});
  auto st = torch::rand({1, 1, 6}).repeat({1, 2, 1});
  auto out = net->forward(obs, st, torch::zeros({1, 2, 2}, torch::kUInt8));
  EXPECT_FALSE(torch::allclose(out.logits[0][0], out.logits[0][1]));
}

EnvConfig tiny_env() {
  EnvConfig e;
  e.map = "small_room";
  e.num_agents = 2;
  e.num_anchors = 1;
  e.sensing_range = 5;
  e.comm_range = 8;
  e.episode_length = 20;
  return e;
}

TrainConfig tiny_train(const std::string& dir) {
  TrainConfig t;
  t.num_envs = 4;
  t.rollout_steps = 10;
  t.epochs = 2;
  t.minibatches = 2;
  t.total_env_steps = 4 * 10 * 8;
  t.device = "cpu";
  t.num_threads = 1;
  t.run_dir = dir;
  t.checkpoint_every_episodes = 1;
  return t;
}

std::vector<torch::Tensor> parameters_of(Trainer& t) {
  std::vector<torch::Tensor> out;
  for (const auto& p : t.net()->parameters()) out.push_back(p.detach().clone());
  return out;
}

// The largest absolute difference between two parameter lists of the same network.
double max_difference(const std::vector<torch::Tensor>& a, const std::vector<torch::Tensor>& b) {
  EXPECT_EQ(a.size(), b.size());
  double worst = 0;
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i) {
    worst = std::max(worst, (a[i] - b[i]).abs().max().item<double>());
  }
  return worst;
}

TEST(Trainer, SameSeedSameLossesOtherSeedOther) {
  torch::set_num_threads(1);
  auto run = [](uint64_t seed) {
    TrainConfig cfg = tiny_train(temp_dir("det" + std::to_string(seed)));
    cfg.seed = seed;
    Trainer t(tiny_env(), cfg);
    std::vector<double> losses;
    for (int k = 0; k < 3; ++k) {
      const auto l = t.update();
      losses.push_back(l.policy_loss);
      losses.push_back(l.value_loss);
    }
    return losses;
  };
  EXPECT_EQ(run(5), run(5));
  EXPECT_NE(run(5), run(6));
}

TEST(Trainer, CheckpointRoundTripAndExactResume) {
  torch::set_num_threads(1);
  const std::string dir_a = temp_dir("resume_a"), dir_b = temp_dir("resume_b");
  // Uninterrupted: 8 updates (4 episodes of 20 steps with rollouts of 10).
  Trainer full(tiny_env(), tiny_train(dir_a));
  full.train(false, false);
  // Interrupted: 4 updates, checkpoint, a fresh trainer resumes and finishes.
  {
    Trainer first(tiny_env(), tiny_train(dir_b));
    first.train(false, false, /*stop_at_env_steps=*/4 * 10 * 4);
    EXPECT_FALSE(file_exists(dir_b + "/policy.pt"));  // not finished
  }
  Trainer resumed(tiny_env(), tiny_train(dir_b));
  resumed.train(true, false);
  EXPECT_EQ(resumed.env_steps(), full.env_steps());
  const auto a = parameters_of(full), b = parameters_of(resumed);
  ASSERT_EQ(a.size(), b.size());
  for (size_t k = 0; k < a.size(); ++k) EXPECT_TRUE(torch::equal(a[k], b[k])) << "parameter " << k;
  // Round trip: a loaded checkpoint holds the same weights and counters.
  Trainer loaded(tiny_env(), tiny_train(temp_dir("resume_c")));
  loaded.load_checkpoint(dir_a + "/checkpoint.pt");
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
  t.train(/*resume=*/true, false);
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
  t.save_checkpoint(dir + "/checkpoint.pt");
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
  good.load_checkpoint(dir + "/checkpoint.pt");
  const auto loaded = parameters_of(good);
  for (size_t k = 0; k < loaded.size(); ++k) {
    EXPECT_TRUE(torch::isfinite(loaded[k]).all().item<bool>());
    EXPECT_TRUE(torch::equal(loaded[k], before[k])) << "parameter " << k;
  }
}

// Parameters and Adam state (moments and step counts) of a trainer, copied.
struct TrainState {
  std::vector<torch::Tensor> params, avgs, sqs;
  std::vector<int64_t> steps;
};

TrainState train_state_of(Trainer& t) {
  torch::NoGradGuard no_grad;
  TrainState s;
  for (const auto& p : t.net()->parameters()) {
    const auto& st = adam_state(t.optimizer(), p);
    s.params.push_back(p.detach().clone());
    s.avgs.push_back(st.exp_avg().clone());
    s.sqs.push_back(st.exp_avg_sq().clone());
    s.steps.push_back(st.step());
  }
  return s;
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

TEST(Optimizer, ForeachAdamEqualsTorchAdam) {
  torch::manual_seed(3);
  NetShape shape{4, 15, 30, 30, 1000, false};
  GaloppNet a(shape), b(shape);
  {
    torch::NoGradGuard no_grad;
    auto pa = a->parameters(), pb = b->parameters();
    for (size_t k = 0; k < pa.size(); ++k) pb[k].copy_(pa[k]);
  }
  torch::optim::Adam oa(a->parameters(), torch::optim::AdamOptions(3e-4).eps(1e-5));
  torch::optim::Adam ob(b->parameters(), torch::optim::AdamOptions(3e-4).eps(1e-5));
  for (int step = 0; step < 6; ++step) {
    auto pa = a->parameters(), pb = b->parameters();
    for (size_t k = 0; k < pa.size(); ++k) {
      const auto g = torch::randn_like(pa[k]) * (1.0 + step);
      pa[k].mutable_grad() = g.clone();
      pb[k].mutable_grad() = g.clone();
    }
    if (step == 3) {  // a learning-rate change between steps, as the schedule does
      for (auto* o : {&oa, &ob}) static_cast<torch::optim::AdamOptions&>(o->param_groups()[0].options()).lr(1e-4);
    }
    oa.step();
    if (step % 2 == 0) {
      foreach_adam_step(ob);
    } else {  // a skip of 0 is Adam's step to the bit
      foreach_adam_step(ob, torch::zeros({}));
    }
  }
  auto pa = a->parameters(), pb = b->parameters();
  for (size_t k = 0; k < pa.size(); ++k) EXPECT_TRUE(torch::equal(pa[k], pb[k])) << "parameter " << k;
  // The state is the optimizer's own: the same step count and moments.
  for (size_t k = 0; k < pa.size(); ++k) {
    const auto& sa = static_cast<torch::optim::AdamParamState&>(*oa.state().at(pa[k].unsafeGetTensorImpl()));
    const auto& sb = static_cast<torch::optim::AdamParamState&>(*ob.state().at(pb[k].unsafeGetTensorImpl()));
    EXPECT_EQ(sa.step(), sb.step());
    EXPECT_TRUE(torch::equal(sa.exp_avg(), sb.exp_avg()) && torch::equal(sa.exp_avg_sq(), sb.exp_avg_sq())) << k;
  }
  // A skip of 1 with NaN gradients changes no weight or moment.
  for (auto& p : pb) p.mutable_grad() = torch::full_like(p, std::nanf(""));
  foreach_adam_step(ob, torch::ones({}));
  for (size_t k = 0; k < pa.size(); ++k) {
    const auto& sa = static_cast<torch::optim::AdamParamState&>(*oa.state().at(pa[k].unsafeGetTensorImpl()));
    const auto& sb = static_cast<torch::optim::AdamParamState&>(*ob.state().at(pb[k].unsafeGetTensorImpl()));
    EXPECT_TRUE(torch::equal(pa[k], pb[k])) << "skipped step, parameter " << k;
    EXPECT_TRUE(torch::equal(sa.exp_avg(), sb.exp_avg()) && torch::equal(sa.exp_avg_sq(), sb.exp_avg_sq())) << k;
  }
}

TEST(Trainer, TraceUpdateWritesATraceAndATimeTable) {
  const std::string dir = temp_dir("trace");
  TrainConfig cfg = tiny_train(dir);
  cfg.trace_update = 2;
  Trainer t(tiny_env(), cfg);
  t.train(false, false);
  EXPECT_FALSE(file_exists(dir + "/trace_update_1.json"));
  ASSERT_TRUE(file_exists(dir + "/trace_update_2.json"));
  std::ifstream in(dir + "/kernels_update_2.txt");
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("update 2 traced"), std::string::npos) << text;
  EXPECT_NE(text.find("aten::"), std::string::npos) << text;  // the CPU ops of the update
}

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
  full.train(false, false);
  {
    Trainer first(tiny_env(), config(dir_b));
    first.train(false, false, /*stop_at_env_steps=*/64 * 10 * 4);
  }
  Trainer resumed(tiny_env(), config(dir_b));
  resumed.train(true, false);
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

// The tiny run on the GPU for the graphed evaluations' tests: 64 envs, fp32.
TrainConfig tiny_cuda_train(const std::string& name) {
  TrainConfig cfg = tiny_train(temp_dir(name));
  cfg.device = "cuda";
  cfg.num_envs = 64;
  cfg.precision = "fp32";
  return cfg;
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

// adam: fused is Adam too: the same run as adam: foreach within float rounding, and the
// graph-only combination without it is refused.
TEST(Trainer, FusedAdamTracksForeachAdam) {
  torch::set_num_threads(1);
  auto run = [](const std::string& adam) {
    TrainConfig cfg = tiny_train(temp_dir("adam_" + adam));
    cfg.adam = adam;
    Trainer t(tiny_env(), cfg);
    for (int k = 0; k < 3; ++k) t.update();
    return parameters_of(t);
  };
  EXPECT_LT(max_difference(run("foreach"), run("fused")), 1e-4) << "after 3 updates x 4 minibatches";
  TrainConfig bad;
  bad.cuda_graph = "all";
  EXPECT_THROW(bad.validate("test"), ValueError);
  bad.adam = "fused";
  EXPECT_NO_THROW(bad.validate("test"));
}

// Four tiny CPU updates with one setting changed: the first episodes' returns and the final
// parameters.
std::pair<std::vector<double>, std::vector<torch::Tensor>> four_updates(const std::string& name, const std::string& key,
                                                                        const std::string& value) {
  TrainConfig cfg = tiny_train(temp_dir(name + "_" + value));
  cfg.set(key, value, "test");
  Trainer t(tiny_env(), cfg);
  std::vector<double> returns;
  for (int k = 0; k < 4; ++k) returns.push_back(t.update().episode_return);
  return {returns, parameters_of(t)};
}

// conv: dense trains like torch's convolutions within float rounding.
TEST(Trainer, DenseConvolutionsTrackDirect) {
  torch::set_num_threads(1);
  const auto a = four_updates("conv", "conv", "direct"), b = four_updates("conv", "conv", "dense");
  EXPECT_EQ(a.first, b.first);
  EXPECT_LT(max_difference(a.second, b.second), 1e-4) << "after 4 updates";
}

TEST(Trainer, RolloutMustAlignWithEpisodes) {
  TrainConfig cfg = tiny_train(temp_dir("align"));
  cfg.rollout_steps = 7;
  EXPECT_THROW(Trainer(tiny_env(), cfg), ValueError);
}

// actor_input: concat feeds [embedding, GCN output] to the actors: twice the first layer's
// inputs, and the logits then depend on an agent's own embedding beyond what the mix gives.
TEST(Network, ConcatActorInputReadsEmbeddingAndGraphVector) {
  NetShape plain{3, 15, 30, 30, 1000, false};
  NetShape concat = plain;
  concat.actor_concat = true;
  GaloppNet a(plain), b(concat);
  const auto params_of = [](GaloppNet& n) {
    std::map<std::string, std::vector<int64_t>> m;
    for (const auto& p : n->named_parameters()) m[p.key()] = p.value().sizes().vec();
    return m;
  };
  const int d = a->embedding_size();
  EXPECT_EQ(params_of(a)["agent1.weight"], (std::vector<int64_t>{3, d, 500}));
  EXPECT_EQ(params_of(b)["agent1.weight"], (std::vector<int64_t>{3, 2 * d, 500}));
  auto obs = torch::rand({2, 3, 2, 15, 15}), st = torch::rand({2, 3, 6});
  auto adj = torch::ones({2, 3, 3}, torch::kUInt8) - torch::eye(3, torch::kUInt8);
  const auto emb = b->embed(obs, st);
  const auto logits = b->actor_logits(emb, adj);
  EXPECT_EQ(logits.sizes().vec(), (std::vector<int64_t>{2, 3, 5}));
  // By hand: [emb, gcn(A_hat emb)] through agent 0's layers.
  const auto h = torch::cat({emb, b->named_modules()["gcn"]->as<torch::nn::Linear>()->forward(
                                      torch::bmm(GaloppNetImpl::normalized_adjacency(adj), emb))},
                            -1);
  auto w = b->named_parameters();
  auto x = torch::relu(torch::matmul(h.select(1, 0), w["agent1.weight"][0]) + w["agent1.bias"][0]);
  x = torch::relu(torch::matmul(x, w["agent2.weight"][0]) + w["agent2.bias"][0]);
  x = torch::matmul(x, w["agent3.weight"][0]) + w["agent3.bias"][0];
  EXPECT_TRUE(torch::allclose(x, logits.select(1, 0), 1e-4, 1e-5));
}

// A tiny trainer with set applied to its config, after two updates (each with a finite
// entropy), and its policy exported to and loaded back from the run dir.
struct ExportedRun {
  std::unique_ptr<Trainer> trainer;
  GaloppNet loaded{nullptr};
};
template <class Set>
ExportedRun train_and_export(const std::string& name, Set set) {
  const std::string dir = temp_dir(name);
  TrainConfig cfg = tiny_train(dir);
  set(cfg);
  ExportedRun run;
  run.trainer = std::make_unique<Trainer>(tiny_env(), cfg);
  for (int k = 0; k < 2; ++k) EXPECT_TRUE(std::isfinite(run.trainer->update().entropy));
  run.trainer->export_policy(dir + "/policy.pt");
  run.loaded = load_policy(dir + "/policy.pt", torch::kCPU);
  return run;
}

// blocked_moves reads the four cells beside the centre of each agent's local map: -1
// (an obstacle or off the grid) blocks that move; stay is never blocked.
TEST(Network, BlockedMovesComeFromTheLocalMap) {
  auto obs = torch::rand({1, 2, 2, 11, 11});  // free cells read [0, 1]; the centre is (5, 5)
  obs[0][0][0][4][5] = -1.0f;                 // agent 0: the cell above is blocked
  obs[0][0][0][5][6] = -1.0f;                 // and the one to the right
  obs[0][0][1].fill_(-1.0f);                  // the mini-map plays no part
  obs[0][1][0][6][5] = -1.0f;                 // agent 1: the cell below
  obs[0][1][0][3][5] = -1.0f;                 // two rows up: not a neighbour
  obs[0][1][0][4][4] = -1.0f;                 // diagonal: not a neighbour
  const auto blocked = GaloppNetImpl::blocked_moves(obs);
  EXPECT_TRUE(torch::equal(blocked, torch::tensor({0, 1, 0, 0, 1, 0, 0, 1, 0, 0}, torch::kBool).view({1, 2, 5})));
  NetShape shape{2, 11, 15, 15, 100, false};
  shape.mask_blocked = true;
  GaloppNet net(shape);
  torch::NoGradGuard no_grad;
  const auto st = torch::rand({1, 2, 6});
  const auto adj = torch::zeros({1, 2, 2}, torch::kUInt8);
  const auto logits = net->policy_logits(obs, st, adj);
  const auto p = torch::softmax(logits, -1);
  EXPECT_EQ(p.masked_select(blocked).abs().max().item<float>(), 0.0f);
  EXPECT_NEAR(p.sum(-1).min().item<float>(), 1.0f, 1e-6);
  // p log p is 0, not NaN, for a blocked move: the entropy stays finite.
  EXPECT_TRUE(torch::isfinite(-(p * torch::log_softmax(logits, -1)).sum(-1)).all().item<bool>());
  // Unblocked moves keep the network's own logits.
  const auto raw = net->actor_logits(net->embed(obs, st), adj);
  EXPECT_TRUE(torch::equal(logits.masked_select(~blocked), raw.masked_select(~blocked)));
  EXPECT_TRUE(torch::equal(net->forward(obs, st, adj).logits, logits));
}

// action_mask: blocked: neither the trained nor the exported policy (argmax or sampled) ever
// sends a move into an obstacle or off the grid, checked against the map itself; without the
// mask the same setting does send such moves.
TEST(Trainer, ActionMaskNeverSendsABlockedMove) {
  torch::set_num_threads(1);
  auto blocked_sent = [](const std::string& mask) {
    GaloppNet loaded = train_and_export("mask_" + mask, [&](TrainConfig& c) { c.action_mask = mask; }).loaded;
    EXPECT_EQ(loaded->shape().mask_blocked, mask == "blocked");
    int64_t blocked = 0;
    for (bool sampled : {false, true}) {
      VecEnv env(tiny_env(), 16, 3);
      PolicyFn policy = learned_policy(loaded, sampled);
      const MapPool& pool = env.pool();
      for (int step = 0; step < 60; ++step) {
        policy(env);
        auto pos = env.buffer(Buffer::kPosition).accessor<int32_t, 3>();
        auto act = env.actions().accessor<int32_t, 2>();
        auto map_id = env.buffer(Buffer::kMapId).accessor<int32_t, 1>();
        for (int e = 0; e < 16; ++e) {
          for (int i = 0; i < 2; ++i) {
            static const int dr[] = {0, -1, 1, 0, 0}, dc[] = {0, 0, 0, -1, 1};
            const int r = pos[e][i][0] + dr[act[e][i]], c = pos[e][i][1] + dc[act[e][i]];
            const bool off = r < 0 || c < 0 || r >= pool.height || c >= pool.width;
            blocked += act[e][i] != 0 &&
                       (off || pool.obstacles[(static_cast<size_t>(map_id[e]) * pool.height + r) * pool.width + c]);
          }
        }
        env.step();
      }
    }
    return blocked;
  };
  EXPECT_EQ(blocked_sent("blocked"), 0);
  EXPECT_GT(blocked_sent("none"), 0);  // the check can see a blocked move
}

// last_actions: the env's action buffer (the actions of the last step), stay where an
// episode has just started: after the reset, and at the auto-reset of the T-th step.
TEST(Network, LastActionsAreTheLastStepsWithStayAtAnEpisodeStart) {
  VecEnv env(tiny_env(), 3, 2);
  env.actions().fill_(3);  // written, not stepped: the episode has not started moving
  EXPECT_EQ(last_actions(env).abs().max().item<int>(), 0);
  for (int t = 1; t <= tiny_env().episode_length; ++t) {
    env.actions().copy_(torch::randint(0, 5, {3, 2}, torch::kInt32));
    const auto sent = env.actions().clone();
    env.step();
    if (t < tiny_env().episode_length) {
      EXPECT_TRUE(torch::equal(last_actions(env), sent)) << t;
    } else {  // the auto-reset's first observation: a new episode
      EXPECT_EQ(last_actions(env).abs().max().item<int>(), 0);
    }
  }
}

// actor_last_action: 5 more actor inputs, the one-hot last action; the logits depend on it,
// a network that reads it refuses to run without it, and an exported policy keeps it.
TEST(Trainer, LastActionInputChangesTheLogitsAndExports) {
  torch::set_num_threads(1);
  NetShape shape{2, 11, 15, 15, 20, false};
  shape.last_action = true;
  GaloppNet net(shape);
  const int d = net->embedding_size();
  EXPECT_EQ(net->named_parameters()["agent1.weight"].sizes().vec(), (std::vector<int64_t>{2, d + 5, 500}));
  auto obs = torch::rand({4, 2, 2, 11, 11}), st = torch::rand({4, 2, 6});
  auto adj = torch::ones({4, 2, 2}, torch::kUInt8) - torch::eye(2, torch::kUInt8);
  {
    torch::NoGradGuard no_grad;
    const auto stay = net->policy_logits(obs, st, adj, torch::zeros({4, 2}, torch::kInt32));
    const auto left = net->policy_logits(obs, st, adj, torch::full({4, 2}, 3, torch::kInt32));
    EXPECT_FALSE(torch::allclose(stay, left));
    EXPECT_THROW(net->policy_logits(obs, st, adj), std::invalid_argument);
  }

  const ExportedRun run = train_and_export("last_action", [](TrainConfig& c) { c.actor_last_action = true; });
  Trainer& t = *run.trainer;
  GaloppNet loaded = run.loaded;
  EXPECT_TRUE(loaded->shape().last_action);
  torch::NoGradGuard no_grad;
  const auto last = torch::randint(0, 5, {4, 2}, torch::kInt32);
  EXPECT_TRUE(torch::allclose(t.net()->forward(obs, st, adj, last).logits, loaded->forward(obs, st, adj, last).logits,
                              1e-4, 1e-5));
  VecEnv env(tiny_env(), 4, 1);
  PolicyFn policy = learned_policy(loaded, false);
  for (int k = 0; k < 25; ++k) {  // across an episode's end
    policy(env);
    env.step();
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
  t.export_policy(dir + "/policy.pt");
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

// entropy_schedule: linear moves the coefficient from entropy_coef to entropy_coef_final:
// with a large start and 0 at the end, the first update's loss differs from a constant
// schedule's at 0 only through the entropy term, and the last update's weight is ~0.
TEST(ValueNorm, WindowZeroIsTheMomentsOfEveryReturnAndAWindowFollowsTheLastBatches) {
  const auto a = torch::tensor({1.0, 2.0, 4.0, 9.0}, torch::kFloat64), b = torch::tensor({20.0, 22.0, 27.0});
  ValueNorm all, ema;
  all.init(torch::kCPU);
  ema.init(torch::kCPU);
  all.update(a);
  all.update(b);
  const auto ab = torch::cat({a, b.to(torch::kFloat64)});
  EXPECT_NEAR(all.mean.item<double>(), ab.mean().item<double>(), 1e-3);  // the 1e-4 initial count
  EXPECT_NEAR(all.var.item<double>(), ab.var(/*unbiased=*/false).item<double>(), 1e-2);
  // A window: the first batch sets the moments, each later one weighs 1/W.
  const int W = 4;
  ema.update(a, nullptr, W);
  EXPECT_NEAR(ema.mean.item<double>(), 4.0, 1e-12);
  EXPECT_NEAR(ema.var.item<double>(), a.var(false).item<double>(), 1e-12);
  ema.update(b, nullptr, W);
  const double w = 1.0 / W, bm = b.mean().item<double>(), bv = b.to(torch::kFloat64).var(false).item<double>();
  const double av = a.var(false).item<double>();
  EXPECT_NEAR(ema.mean.item<double>(), (1 - w) * 4.0 + w * bm, 1e-12);
  // The variance of the mixture of the two distributions, weights 1 - w and w.
  const double m = (1 - w) * 4.0 + w * bm;
  EXPECT_NEAR(ema.var.item<double>(), (1 - w) * (av + 16.0) + w * (bv + bm * bm) - m * m, 1e-9);
  // After many batches of b the moments are b's, where the run's moments still hold a.
  for (int k = 0; k < 200; ++k) ema.update(b, nullptr, W);
  EXPECT_NEAR(ema.mean.item<double>(), bm, 1e-9);
  EXPECT_NEAR(ema.var.item<double>(), bv, 1e-9);
}

TEST(Network, RescaledCriticOutputIsScaleTimesOutputPlusShift) {
  torch::manual_seed(3);
  NetShape shape;
  shape.num_agents = 3;
  shape.window = 11;
  GaloppNet net(shape);
  const auto emb = torch::randn({5, 3, net->embedding_size()});
  const auto before = net->critic_value(emb).detach();
  net->rescale_critic_output(torch::tensor(0.25, torch::kFloat64), torch::tensor(-3.0, torch::kFloat64));
  EXPECT_TRUE(torch::allclose(net->critic_value(emb).detach(), 0.25 * before - 3.0, 1e-5, 1e-5));
}

// With lr 0 nothing but the value normalizer and PopArt's rescale changes the critic: with
// popart its denormalized predictions stay those of before the update, without they jump
// with the normalizer's moments (the first update moves them from mean 0, variance 1).
TEST(Trainer, PopArtKeepsTheDenormalizedPredictions) {
  torch::set_num_threads(1);
  for (const bool popart : {true, false}) {
    TrainConfig cfg = tiny_train(temp_dir(std::string("popart_") + (popart ? "on" : "off")));
    cfg.lr = 0.0;
    cfg.lr_schedule = "constant";
    cfg.value_norm_window = 2;
    cfg.popart = popart;
    Trainer t(tiny_env(), cfg);
    const auto obs = t.env().obs().clone(), state = t.env().state().clone();
    auto value = [&] {
      torch::NoGradGuard no_grad;
      return t.value_norm().denormalize(t.net()->critic_value(t.net()->embed(obs, state)));
    };
    for (int u = 0; u < 3; ++u) {
      const auto before = value();
      const double mean_before = t.value_norm().mean.item<double>();
      t.update();
      EXPECT_NE(t.value_norm().mean.item<double>(), mean_before) << "update " << u;
      const double diff = (value() - before).abs().max().item<double>(), scale = before.abs().max().item<double>();
      if (popart) {
        EXPECT_LT(diff, 1e-4 * std::max(1.0, scale)) << "update " << u;
      } else if (u == 0) {
        EXPECT_GT(diff, 1e-2 * std::max(1.0, scale)) << "update " << u;
      }
    }
  }
}

TEST(Config, PopArtNeedsTheValueNormalizer) {
  TrainConfig t;
  t.value_norm = false;
  t.popart = true;
  EXPECT_NE(error_of([&] { t.validate("test"); }).find("popart"), std::string::npos);
  t.popart = false;
  t.value_norm_window = -1;
  EXPECT_NE(error_of([&] { t.validate("test"); }).find("value_norm_window"), std::string::npos);
}

// stagger_episodes: env e starts at time e T / E, so its first episode is shorter and the
// envs finish at their own steps; the log's return is the mean of the finished ones'.
TEST(Trainer, StaggeredEpisodesFinishAtTheirOwnSteps) {
  torch::set_num_threads(1);
  TrainConfig cfg = tiny_train(temp_dir("stagger"));
  cfg.stagger_episodes = true;  // T = 20, E = 4, K = 10: starts at 0, 5, 10, 15
  Trainer t(tiny_env(), cfg);
  EXPECT_TRUE(torch::equal(t.env().buffer(Buffer::kT).to(torch::kInt64), torch::tensor({0, 5, 10, 15}, torch::kInt64)));
  const UpdateLog first = t.update();  // 10 steps: the envs started at 10 and 15 finish
  EXPECT_TRUE(torch::equal(t.env().buffer(Buffer::kEpisodesDone).to(torch::kInt64),
                           torch::tensor({0, 0, 1, 1}, torch::kInt64)));
  const auto stats = t.env().buffer(Buffer::kEpisodeStats);
  // The env counts time, not steps since the start: a shortened episode ends at t = T too
  // (its per-step statistics are divided by T; its return is the sum of its own steps).
  EXPECT_EQ(stats[2][kStatLength].item<double>(), 20);
  EXPECT_EQ(stats[3][kStatLength].item<double>(), 20);
  EXPECT_EQ(first.episodes, 1);
  EXPECT_NEAR(first.episode_return, 0.5 * (stats[2][kStatReturn].item<double>() + stats[3][kStatReturn].item<double>()),
              1e-6 * std::abs(first.episode_return));
  const UpdateLog second = t.update();  // steps 11-20: the envs started at 0 and 5 finish
  EXPECT_TRUE(torch::equal(t.env().buffer(Buffer::kEpisodesDone).to(torch::kInt64),
                           torch::tensor({1, 1, 1, 1}, torch::kInt64)));
  EXPECT_EQ(second.episodes, 1);
  // Without it every env finishes at step 20, in the second update.
  TrainConfig lock = tiny_train(temp_dir("lockstep"));
  Trainer l(tiny_env(), lock);
  EXPECT_EQ(l.update().episodes, 0);
  EXPECT_EQ(l.env().buffer(Buffer::kEpisodesDone).sum().item<int64_t>(), 0);
  EXPECT_EQ(l.update().episodes, 1);
}

TEST(Trainer, LinearEntropyScheduleChangesTheObjective) {
  torch::set_num_threads(1);
  auto first_entropy_loss = [](const std::string& schedule, double coef) {
    TrainConfig cfg = tiny_train(temp_dir("ent_" + schedule + std::to_string(coef)));
    cfg.entropy_schedule = schedule;
    cfg.entropy_coef = coef;
    cfg.entropy_coef_final = 0.0;
    Trainer t(tiny_env(), cfg);
    std::vector<double> pl;
    for (int k = 0; k < 8; ++k) pl.push_back(t.update().policy_loss);
    return pl;
  };
  const auto constant0 = first_entropy_loss("constant", 0.0);
  const auto linear = first_entropy_loss("linear", 5.0);
  const auto constant5 = first_entropy_loss("constant", 5.0);
  // Update 1 uses coef 5 in both linear and constant-5 runs: the same first update.
  EXPECT_EQ(linear[0], constant5[0]);
  EXPECT_NE(linear[0], constant0[0]);
  // Later updates diverge from the constant-5 run as the coefficient decays.
  EXPECT_NE(linear.back(), constant5.back());
}

// keep_best: policy.pt is the policy of the mark with the best argmax R_avg on the validation
// episodes (env seed validation_seed): best.json names a mark, the exported policy scores
// exactly its validation R_avg, which is at least the final state's (a run without keep_best
// trains the same trajectory, since the validation draws on no training randomness).
// The two patterns seen on the GPU: a later mark within the noise of the best replaces it
// (open_room seed 2, docs/results/learning_h200_session9); one beyond it does not (two_room
// seed 2's last mark, docs/results/learning_h100_session8).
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
    t.train(false, false);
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

// The rows of a run's validation.csv (keep_best's), its header checked.
struct ValidationRow {
  int64_t steps;
  std::string policy;
  int episodes;
  double r, worst_return, worst_staleness;
  bool passed;
};
std::vector<ValidationRow> validation_rows(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::vector<ValidationRow> rows;
  std::getline(in, line);
  EXPECT_EQ(line, "env_steps,policy,episodes,r_avg,r_se,worst_return,worst_staleness_max,passed");
  while (std::getline(in, line)) {
    std::istringstream f(line);
    std::vector<std::string> v;
    for (std::string x; std::getline(f, x, ',');) v.push_back(x);
    EXPECT_EQ(v.size(), 8u) << line;
    if (v.size() != 8u) continue;
    rows.push_back(
        {std::stoll(v[0]), v[1], std::stoi(v[2]), std::stod(v[3]), std::stod(v[5]), std::stod(v[6]), v[7] == "1"});
  }
  return rows;
}

// A tiny run with keep_best on: marks every 80 env-steps of 2 episodes, 6 validation episodes
// (env seed 5), and the guard's two tests as asked.
TrainConfig guarded_train(const std::string& dir, int64_t total, bool guard, bool staleness) {
  TrainConfig cfg = tiny_train(dir);
  cfg.total_env_steps = total;
  cfg.eval_every = 80;
  cfg.eval_mark_episodes = 2;
  cfg.keep_best = true;
  cfg.keep_best_guard = guard;
  cfg.keep_best_guard_staleness = staleness;
  cfg.validation_seed = 5;
  cfg.validation_episodes = 6;
  return cfg;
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
    t.train(false, false);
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
    t.train(false, false, 4 * 10 * 6);
  }
  {
    Trainer t(tiny_env(), config(split));
    t.train(true, false);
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
    t.train(false, false);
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
      t.train(false, false, 4 * 10 * 6);
    }
    Trainer t(tiny_env(), guarded_train(d, total, false, true));
    t.train(split, false);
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
    t.train(false, false);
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

// A short CPU run of the quick preset's setting must clearly beat RS.
TEST(Trainer, ShortRunBeatsRandomSearch) {
  EnvConfig env = tiny_env();
  env.episode_length = 100;
  TrainConfig cfg = tiny_train(temp_dir("beat_rs"));
  cfg.num_envs = 32;
  cfg.rollout_steps = 50;
  cfg.epochs = 4;
  cfg.minibatches = 4;
  cfg.lr = 5e-4;
  cfg.gamma = 0.95;
  cfg.total_env_steps = 120000;
  cfg.num_threads = 0;
  cfg.checkpoint_every_episodes = 0;
  torch::set_num_threads(2);
  Trainer t(env, cfg);
  t.train(false, false);
  EvalOptions opt;
  opt.episodes = 50;
  opt.progress = false;
  const auto learned = evaluate(env, "galopp-sampled", learned_policy(t.net(), true), opt);
  const auto rs = evaluate(env, "rs", baseline_policy(kBaselineRS), opt);
  RecordProperty("galopp_return", std::to_string(learned.episode_return.mean));
  RecordProperty("rs_return", std::to_string(rs.episode_return.mean));
  // Returns are negative: beating RS by a margin means at most 70% of RS's penalty.
  EXPECT_GT(learned.episode_return.mean, 0.7 * rs.episode_return.mean)
      << "galopp " << learned.episode_return.mean << " vs rs " << rs.episode_return.mean;
}

void expect_all_in(const std::string& msg, const std::vector<std::string>& parts) {
  EXPECT_FALSE(msg.empty()) << "no ValueError";
  for (const auto& p : parts) EXPECT_NE(msg.find(p), std::string::npos) << "'" << p << "' not in: " << msg;
}

TEST(Config, SetOverridesAreCheckedForTheirCommand) {
  const auto t = split_overrides({"num_agents=3", "lr=0.1"}, "train");
  EXPECT_EQ(t.env, std::vector<std::string>{"num_agents=3"});
  EXPECT_EQ(t.train, std::vector<std::string>{"lr=0.1"});
  const auto e = split_overrides({"map=two_room"}, "eval");
  EXPECT_EQ(e.env, std::vector<std::string>{"map=two_room"});
  EXPECT_TRUE(e.train.empty());
  for (const std::string cmd : {"eval", "bench", "soak", "train"}) {
    expect_all_in(error_of([&] { split_overrides({"num_agentz=3"}, cmd); }), {"'num_agentz'", "galopp " + cmd});
  }
  for (const std::string cmd : {"eval", "bench", "soak"}) {
    expect_all_in(error_of([&] { split_overrides({"lr=0.1"}, cmd); }), {"'lr'", "galopp " + cmd, "train key"});
  }
  expect_all_in(error_of([] { split_overrides({"lr"}, "train"); }), {"'lr'", "key=value"});
}

TEST(Config, MisspelledSectionsAndStrayKeysAreErrorsNamingTheFile) {
  const std::string trian = "env:\n  map: two_room\ntrian:\n  lr: 0.1\n";
  expect_all_in(error_of([&] { EnvConfig::from_yaml_string(trian, "a.yaml"); }), {"'trian'", "a.yaml"});
  expect_all_in(error_of([&] { TrainConfig::from_yaml_string(trian, "a.yaml"); }), {"'trian'", "a.yaml"});
  // A flat file with a misspelled section.
  const std::string flat_trian = "map: two_room\ntrian:\n  lr: 0.1\n";
  expect_all_in(error_of([&] { EnvConfig::from_yaml_string(flat_trian, "b.yaml"); }), {"'trian'", "b.yaml"});
  expect_all_in(error_of([&] { TrainConfig::from_yaml_string(flat_trian, "b.yaml"); }), {"'trian'", "b.yaml"});
  // Env keys at the top level beside a train: section are env keys.
  const std::string beside = "map: two_room\nnum_agents: 3\ntrain:\n  lr: 0.1\n";
  const EnvConfig env = EnvConfig::from_yaml_string(beside, "c.yaml");
  EXPECT_EQ(env.map, "two_room");
  EXPECT_EQ(env.num_agents, 3);
  EXPECT_DOUBLE_EQ(TrainConfig::from_yaml_string(beside, "c.yaml").lr, 0.1);
  // Env keys both at the top level and under env: is ambiguous.
  const std::string both = "map: two_room\nenv:\n  num_agents: 3\n";
  expect_all_in(error_of([&] { EnvConfig::from_yaml_string(both, "d.yaml"); }), {"'map'", "d.yaml"});
  // A train key where env keys go, read by either loader.
  expect_all_in(error_of([] { TrainConfig::from_yaml_string("lr: 0.1\n", "e.yaml"); }), {"'lr'", "e.yaml"});
  expect_all_in(error_of([] { EnvConfig::from_yaml_string("lr: 0.1\n", "e.yaml"); }), {"'lr'", "e.yaml"});
  expect_all_in(error_of([] { TrainConfig::from_yaml_string("env:\n  lr: 0.1\n", "f.yaml"); }), {"'lr'", "f.yaml"});
  // An env key under train: and an unknown key under train:.
  expect_all_in(error_of([] { TrainConfig::from_yaml_string("train:\n  map: x\n", "g.yaml"); }), {"'map'", "g.yaml"});
  expect_all_in(error_of([] { TrainConfig::from_yaml_string("train:\n  lrr: 1\n", "h.yaml"); }), {"'lrr'", "h.yaml"});
}

TEST(Config, ShippedConfigsLoad) {
  for (const char* name : {"four_room", "open_room", "open_room_long", "quick", "two_room"}) {
    const std::string path = std::string(GALOPP_SOURCE_DIR) + "/configs/" + name + ".yaml";
    EXPECT_EQ(error_of([&] { EnvConfig::from_yaml_file(path); }), "") << path;
    EXPECT_EQ(error_of([&] { TrainConfig::from_yaml_file(path); }), "") << path;
  }
  EXPECT_EQ(EnvConfig::from_yaml_file(std::string(GALOPP_SOURCE_DIR) + "/configs/quick.yaml").map, "small_room");
}

TEST(Config, GradientClipAndMinibatchesAreChecked) {
  TrainConfig c;
  c.max_grad_norm = 0;
  expect_all_in(error_of([&] { c.validate("t.yaml"); }), {"max_grad_norm", "t.yaml"});
  TrainConfig d;
  d.num_envs = 4;
  d.rollout_steps = 10;
  d.minibatches = 3;
  expect_all_in(error_of([&] { d.validate("u.yaml"); }), {"minibatches = 3", "40", "u.yaml"});
  d.minibatches = 4;
  EXPECT_EQ(error_of([&] { d.validate("u.yaml"); }), "");
}

// reward_scale: 0 (1 / free cells) is one number for every env: a random pool's maps have
// other free-cell counts, so it is refused there; an explicit scale is accepted.
TEST(Trainer, RewardScaleZeroNeedsMapsOfOneFreeCellCount) {
  EnvConfig env = tiny_env();
  env.map = "random";
  env.random_height = 12;
  env.random_width = 12;
  env.pool_size = 16;
  TrainConfig cfg = tiny_train(temp_dir("reward_scale"));
  expect_all_in(error_of([&] { Trainer t(env, cfg); }), {"reward_scale", "random"});
  cfg.reward_scale = 0.01;
  EXPECT_EQ(error_of([&] { Trainer t(env, cfg); }), "");
}

// reward_tail_coef: the learner's reward gains c x (free cells) x the stalest cell's R, which at
// step k of a fresh episode is an integer in [-(k + 1), 0] (Delta = 1); the env's reward, the
// logged return and the trajectory (same seed) are unchanged.
TEST(Trainer, RewardTailCoefAddsTheStalestCell) {
  torch::set_num_threads(1);
  TrainConfig cfg = tiny_train(temp_dir("tail0"));
  Trainer plain(tiny_env(), cfg);
  cfg.run_dir = temp_dir("tail1");
  cfg.reward_tail_coef = 0.5;
  Trainer tail(tiny_env(), cfg);
  const auto log0 = plain.update();
  const auto log1 = tail.update();
  EXPECT_DOUBLE_EQ(log0.episode_return, log1.episode_return);
  EXPECT_TRUE(torch::equal(plain.env().buffer(Buffer::kPenalty), tail.env().buffer(Buffer::kPenalty)));
  // reward_scale 0 is 1 / free cells, so the term is c x the stalest cell's R.
  const auto worst = (tail.rollout_rewards() - plain.rollout_rewards()) / 0.5;  // [K, E]
  const int64_t K = cfg.rollout_steps;
  const auto k1 = torch::arange(1, K + 1, torch::kFloat32).unsqueeze(1);
  EXPECT_TRUE((worst <= 1e-4).all().item<bool>());
  EXPECT_TRUE((worst >= -k1 - 1e-4).all().item<bool>());
  EXPECT_LT((worst - worst.round()).abs().max().item<float>(), 1e-3);
  EXPECT_LT(worst.min().item<float>(), -0.5);  // some cell is stale: the term is there
  EXPECT_FALSE(error_of([&] {
                 TrainConfig bad;
                 bad.reward_tail_coef = -1;
                 bad.validate("t.yaml");
               }).empty());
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
    t.save_checkpoint(ckpt);
  }
  auto load_with = [&](const EnvConfig& env, const TrainConfig& cfg) {
    return error_of([&] {
      Trainer other(env, cfg);
      other.load_checkpoint(ckpt);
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
                  r.train(/*resume=*/true, false);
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
    t.save_checkpoint(dir + "/checkpoint.pt");
  }
  expect_all_in(error_of([&] {
                  Trainer wide(tiny_env(), tiny_train(temp_dir("hidden_resume_wide")));
                  wide.load_checkpoint(dir + "/checkpoint.pt");
                }),
                {"hidden1", "24", "500"});
  EXPECT_EQ(error_of([&] {
              Trainer same(tiny_env(), narrow);
              same.load_checkpoint(dir + "/checkpoint.pt");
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
  t.export_policy(dir + "/policy.pt");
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

// The binary cannot make a Gloo group (no gloo headers in the wheel): CPU ranks started
// without a launcher are refused, naming both launchers; bad rank variables name the values.
TEST(Distributed, TheBinaryRefusesCpuRanksAndBadRankVariables) {
  setenv("WORLD_SIZE", "2", 1);
  setenv("RANK", "0", 1);
  const std::string cpu = testing::error_of([] { collective_from_environment("cpu"); });
  EXPECT_NE(cpu.find("--nproc-per-node"), std::string::npos) << cpu;
  EXPECT_NE(cpu.find("-m galopp.distributed"), std::string::npos) << cpu;
  setenv("RANK", "2", 1);
  const std::string rank = testing::error_of([] { rank_environment(); });
  EXPECT_NE(rank.find("RANK = 2, WORLD_SIZE = 2"), std::string::npos) << rank;
  setenv("RANK", "x", 1);
  EXPECT_NE(testing::error_of([] { rank_environment(); }).find("RANK=x: expected an integer"), std::string::npos);
  unsetenv("WORLD_SIZE");
  unsetenv("RANK");
  EXPECT_EQ(collective_from_environment("cpu"), nullptr);  // one process: no group
  if (!torch::cuda::is_available()) {
    EXPECT_NE(testing::error_of([] { resolve_device("cuda", 0); }).find("no CUDA device"), std::string::npos);
  } else {
    const int count = static_cast<int>(torch::cuda::device_count());
    const std::string past = testing::error_of([count] { resolve_device("cuda", count); });
    EXPECT_NE(past.find("cuda:" + std::to_string(count) + " (LOCAL_RANK)"), std::string::npos) << past;
  }
}

}  // namespace
}  // namespace galopp
