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
