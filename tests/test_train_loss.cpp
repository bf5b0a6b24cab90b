// Trainer tests, part loss: GAE, the PPO loss, the value normalizer and the optimizers (foreach and fused Adam against
// torch's).
#include "tests/train_helpers.h"

namespace galopp {
namespace {

using namespace train_test;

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

}  // namespace
}  // namespace galopp
