// Trainer tests, part network: The GALOPP network: graph normalization, shapes for every window and team, dense
// convolutions and the broadcast graph mix against torch's, gradients, actor inputs, the
// blocked-move mask and the last-action input.
#include "tests/train_helpers.h"

namespace galopp {
namespace {

using namespace train_test;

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

// gemm_padding: the zero-padded GEMMs compute the same logits, values and gradients (l = 5
// and 7: actor inputs 81 and 61 wide with concat and the last action, 2 g^2 = 242 and 450).
TEST(Network, PaddedGemmsComputeTheSameFunction) {
  for (int l : {5, 7}) {
    NetShape s{3, 2 * l + 1, 30, 30, 1000, false};
    s.dense_conv = s.actor_concat = s.last_action = s.mask_blocked = true;
    s.hidden1 = 24;
    s.hidden2 = 18;
    NetShape padded = s;
    padded.pad_gemms = true;
    auto [plain, pad] = twin_nets(s, padded);
    torch::manual_seed(l);
    const int g = 2 * l + 1;
    const auto obs = torch::rand({6, 3, 2, g, g}) * 2 - 1, state = torch::rand({6, 3, 6}) * 5;
    const auto adj = (torch::rand({6, 3, 3}) < 0.5).to(torch::kUInt8);
    const auto last = torch::randint(0, 5, {6, 3}, torch::kInt64);
    const auto a = plain->forward(obs, state, adj, last), b = pad->forward(obs, state, adj, last);
    ASSERT_EQ(a.logits.sizes(), b.logits.sizes());
    const auto pack = [](const PolicyOutput& o) { return torch::cat({o.logits.clamp(-1e3, 1e3).flatten(), o.value}); };
    expect_same_function(plain, pack(a), pad, pack(b), "", "l=" + std::to_string(l));
  }
}

// split_k_grads: the actors' weight gradients over slices of the batch, summed, are the same
// gradients (the net's logits, values and every parameter's gradient), padded or not; the
// slices are as documented, and the split backward is the one that runs.
TEST(Network, SplitKWeightGradientsComputeTheSameFunction) {
  EXPECT_EQ(split_k_slices(4, 25600, 81, 500), 16);  // 16 tiles of 128 x 128: 256 / 16
  EXPECT_EQ(split_k_slices(4, 25600, 256, 5), 32);   // at most B / 256 = 100, 256 / 8 = 32
  EXPECT_EQ(split_k_slices(4, 25600, 500, 256), 8);
  EXPECT_EQ(split_k_slices(1, 1000, 100, 100), 2);   // at most 3 slices of 256; 3 does not divide 1000
  EXPECT_EQ(split_k_slices(64, 25600, 500, 256), 1);
  EXPECT_EQ(split_k_slices(4, 300, 81, 500), 1);

  const auto x = torch::randn({3, 1024, 61}, torch::requires_grad()), w = torch::randn({3, 61, 7}, torch::requires_grad()),
             b = torch::randn({3, 7}, torch::requires_grad());
  const auto y = agent_gemm(x, w, b, true);
  ASSERT_NE(y.grad_fn(), nullptr);
  EXPECT_NE(y.grad_fn()->name().find("SplitKGemm"), std::string::npos) << y.grad_fn()->name();
  EXPECT_EQ(agent_gemm(x, w, b, false).grad_fn()->name().find("SplitKGemm"), std::string::npos);

  for (bool pad : {false, true}) {
    NetShape s{3, 11, 30, 30, 1000, false};
    s.dense_conv = s.actor_concat = s.last_action = true;
    s.hidden1 = 24;
    s.hidden2 = 18;
    s.pad_gemms = pad;
    NetShape split = s;
    split.split_k = true;
    auto [plain, sk] = twin_nets(s, split);
    torch::manual_seed(5);
    const auto obs = torch::rand({1024, 3, 2, 11, 11}) * 2 - 1, state = torch::rand({1024, 3, 6}) * 5;
    const auto adj = (torch::rand({1024, 3, 3}) < 0.5).to(torch::kUInt8);
    const auto last = torch::randint(0, 5, {1024, 3}, torch::kInt64);
    const auto a = plain->forward(obs, state, adj, last), c = sk->forward(obs, state, adj, last);
    const auto pack = [](const PolicyOutput& o) { return torch::cat({o.logits.flatten(), o.value}); };
    expect_same_function(plain, pack(a), sk, pack(c), "", pad ? "padded" : "plain");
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

}  // namespace
}  // namespace galopp
