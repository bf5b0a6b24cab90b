// Baselines (SPEC 12): RS is uniform, RSEC keeps localization, GS picks the best move.
#include "tests/test_util.h"

namespace galopp {
namespace {

using namespace galopp::testing;

TEST(RS, ActionsAreUniformAndDifferPerAgentAndStep) {
  VecEnv env(EnvConfig{}, 256, 4);
  std::vector<int64_t> counts(5, 0);
  torch::Tensor prev;
  for (int k = 0; k < 40; ++k) {
    env.baseline_actions(kBaselineRS);
    for (int a = 0; a < 5; ++a) counts[a] += (env.actions() == a).sum().item<int64_t>();
    if (prev.defined()) EXPECT_FALSE(torch::equal(prev, env.actions()));
    prev = env.actions().clone();
    env.step();
  }
  for (auto c : counts) EXPECT_NEAR(c, 256 * 4 * 40 / 5, 400);
}

TEST(RSEC, NeverLosesLocalizationFromAConnectedSpawn) {
  for (const char* map : {"open_room", "two_room", "four_room"}) {
    for (int n : {3, 5}) {
      EnvConfig c;
      c.map = map;
      c.num_agents = n;
      c.num_anchors = 1;
      c.comm_range = 4;  // tight: unconstrained moves would disconnect often
      c.episode_length = 300;
      VecEnv env(c, 32, 8);
      for (int k = 0; k < 600; ++k) {  // two episodes, through an auto-reset
        ASSERT_EQ(env.buffer(Buffer::kLocalized).min().item<int>(), 1) << map << " N=" << n << " step " << k;
        env.baseline_actions(kBaselineRSEC);
        env.step();
      }
      // RS from the same start does lose it: the test can tell the two apart.
      VecEnv rs(c, 32, 8);
      int64_t lost = 0;
      for (int k = 0; k < 300; ++k) {
        rs.baseline_actions(kBaselineRS);
        rs.step();
        lost += (rs.buffer(Buffer::kLocalized) == 0).sum().item<int64_t>();
      }
      EXPECT_GT(lost, 0) << map;
    }
  }
}

// SPEC 12, RSEC's try order and the rule for agents already decided. 12 x 12 open map,
// rho = 2, 4096 envs in one state: anchor 0 on (5, 5), auxiliary 1 on (5, 7) (localized,
// distance 2), auxiliary 2 on (0, 11) (unlocalized: it constrains no one). By hand:
// - agent 0, with agent 1 where it is now: only stay (distance 2) and right (to (5, 6),
//   distance 1) keep agent 1 localized; a uniform try order keeps each with p = 1/2.
// - agent 1, with agent 0 where it decided: after stay, only stay and left (to (5, 6));
//   after right (anchor on (5, 6)) all five actions (distances 1, sqrt 2, sqrt 2, 0, 2).
// So (a0, a1) = (0, 0), (0, 3) with p = 1/4 each and (4, a) with p = 1/10 each; had agent 1
// seen agent 0 on (5, 5), (4, 1), (4, 2), (4, 4) would never occur. Agent 2: every action
// keeps the others localized: uniform over five.
TEST(RSEC, TriesActionsInAUniformOrderAndSeesDecidedAgentsWhereTheyGo) {
  VecEnv env(small_config(write_map("rsec12", open_rows(12, 12)), 3, 1, 2, 2.0), 4096, 23);
  place_all(env, {{5, 5}, {5, 7}, {0, 11}});
  env.step(actions_of(env, {0, 0, 0}));  // graph and localized flags of these positions
  ASSERT_EQ(env.buffer(Buffer::kLocalized).select(1, 1).min().item<int>(), 1);
  ASSERT_EQ(env.buffer(Buffer::kLocalized).select(1, 2).max().item<int>(), 0);
  env.baseline_actions(kBaselineRSEC);
  auto acts = env.actions().accessor<int32_t, 2>();
  std::vector<double> joint(25, 0.0), third(5, 0.0);
  for (int e = 0; e < 4096; ++e) {
    joint[acts[e][0] * 5 + acts[e][1]] += 1;
    third[acts[e][2]] += 1;
  }
  const int allowed[7] = {0 * 5 + 0, 0 * 5 + 3, 4 * 5 + 0, 4 * 5 + 1, 4 * 5 + 2, 4 * 5 + 3, 4 * 5 + 4};
  const double p[7] = {0.25, 0.25, 0.1, 0.1, 0.1, 0.1, 0.1};
  std::vector<double> observed, expected;
  double inside = 0;
  for (int k = 0; k < 7; ++k) {
    observed.push_back(joint[allowed[k]]);
    expected.push_back(4096 * p[k]);
    inside += joint[allowed[k]];
  }
  EXPECT_EQ(inside, 4096.0) << "an (a0, a1) that breaks localization was chosen";
  EXPECT_LT(pearson(observed, expected), chi2_critical_p001(6));
  EXPECT_LT(pearson(third, std::vector<double>(5, 4096 / 5.0)), chi2_critical_p001(4));
  // The choice keeps the auxiliary localized after the move.
  env.step();
  EXPECT_EQ(env.buffer(Buffer::kLocalized).select(1, 1).min().item<int>(), 1);
}

// SPEC 12: "if none qualifies, it stays". From consistent flags, staying always qualifies;
// here the agents are moved apart behind the env's back, so that the flags still say
// auxiliary 1 is localized while no action of either agent can reconnect it.
TEST(RSEC, StaysWhenNoActionKeepsALocalizedAuxiliaryLocalized) {
  VecEnv env(small_config(write_map("rsec12_stay", open_rows(12, 12)), 2, 1, 2, 2.0), 512, 24);
  place_all(env, {{5, 5}, {5, 6}});
  env.step(actions_of(env, {0, 0}));
  ASSERT_EQ(env.buffer(Buffer::kLocalized).select(1, 1).min().item<int>(), 1);
  place_all(env, {{0, 0}, {11, 11}});
  env.baseline_actions(kBaselineRSEC);
  EXPECT_EQ(env.actions().abs().max().item<int>(), 0);
}

TEST(RSEC, StillMoves) {
  VecEnv env(EnvConfig{}, 16, 2);
  int64_t moves = 0;
  for (int k = 0; k < 50; ++k) {
    env.baseline_actions(kBaselineRSEC);
    moves += (env.actions() != 0).sum().item<int64_t>();
    env.step();
  }
  EXPECT_GT(moves, 16 * 4 * 50 / 2);
}

// Independent oracle of GS's score: a direct loop over the window with in_fov.
double oracle_score(const VecEnv& env, int e, int i, int action) {
  const EnvDims& d = env.dims();
  const int map = env.buffer(Buffer::kMapId)[e].item<int>();
  const uint8_t* obst = env.pool().obstacles.data() + map * d.cells();
  auto pos = env.buffer(Buffer::kPosition)[e][i];
  int r, c;
  moved_cell(obst, d.height, d.width, action, pos[0].item<int>(), pos[1].item<int>(), &r, &c);
  auto M = env.buffer(Buffer::kAgentMaps)[e][i].contiguous();
  const float* m = M.data_ptr<float>();
  double s = 0;
  for (int qr = 0; qr < d.height; ++qr) {
    for (int qc = 0; qc < d.width; ++qc) {
      if (in_fov(obst, d.height, d.width, d.sensing_range, d.line_of_sight, r, c, qr, qc)) s -= m[qr * d.width + qc];
    }
  }
  return s;
}

TEST(GS, PicksABestScoringMoveEveryStep) {
  for (const char* map : {"open_room", "four_room"}) {
    EnvConfig c;
    c.map = map;
    VecEnv env(c, 8, 3);
    int64_t ties = 0;
    for (int k = 0; k < 60; ++k) {
      env.baseline_actions(kBaselineGS);
      auto acts = env.actions();
      for (int e = 0; e < 8; ++e) {
        for (int i = 0; i < 4; ++i) {
          double best = -1;
          std::vector<double> scores;
          for (int a = 0; a < 5; ++a)
            scores.push_back(oracle_score(env, e, i, a)), best = std::max(best, scores.back());
          const int chosen = acts[e][i].item<int>();
          ASSERT_EQ(scores[chosen], best) << map << " step " << k << " env " << e << " agent " << i;
          ties += std::count(scores.begin(), scores.end(), best) > 1;
        }
      }
      env.step();
    }
    EXPECT_GT(ties, 0);  // ties happen (e.g. at reset), so the tie-break is exercised
  }
}

TEST(GS, GoesTowardTheStaleSide) {
  VecEnv env(small_config(write_map("gs12", open_rows(12, 12)), 2, 2, 2, 20.0), 1, 0);
  place(env, 0, {{6, 6}, {6, 6}});
  auto M = env.buffer(Buffer::kAgentMaps)[0];
  M.zero_();
  M[0].select(1, 9).fill_(-50.0f);  // column 9 is stale: only "right" (to col 7) reaches it
  M[1].select(0, 3).fill_(-50.0f);  // row 3 is stale for agent 1: "up" reaches it
  env.baseline_actions(kBaselineGS);
  EXPECT_EQ(env.actions()[0][0].item<int>(), 4);
  EXPECT_EQ(env.actions()[0][1].item<int>(), 1);
}

TEST(GS, TiesAreBrokenUniformly) {
  // All-zero maps at reset: every action ties, so the choice is uniform over 0..4.
  VecEnv env(EnvConfig{}, 512, 6);
  env.baseline_actions(kBaselineGS);
  for (int a = 0; a < 5; ++a) EXPECT_NEAR((env.actions() == a).sum().item<int>(), 512 * 4 / 5, 90) << a;
}

}  // namespace
}  // namespace galopp
