// VecEnv on the CPU backend: golden scenarios for each step rule, the invariant over long
// random runs, determinism, auto-reset, and every bad input of SPEC 11.
#include <cmath>
#include <set>

#include "tests/test_util.h"
#include "vecenv/evaluate.h"

namespace galopp {
namespace {

using namespace galopp::testing;

// 12 x 12 open map, l = 2 (5 x 5 window), rho = 3.
class Scenario : public ::testing::Test {
 protected:
  EnvConfig cfg(int n, int k) { return small_config(write_map("open12", open_rows(12, 12)), n, k, 2, 3.0); }
};

TEST_F(Scenario, DecayFovResetAndUnlocalizedAuxiliaryChangesNothing) {
  VecEnv env(cfg(2, 1), 1, 0);
  place(env, 0, {{2, 2}, {9, 9}});  // far apart: the auxiliary is unlocalized
  env.step(actions_of(env, {0, 0}));
  auto R = env.buffer(Buffer::kPenalty)[0];
  auto M = env.buffer(Buffer::kAgentMaps)[0];
  EXPECT_EQ(env.buffer(Buffer::kLocalized)[0][0].item<int>(), 1);
  EXPECT_EQ(env.buffer(Buffer::kLocalized)[0][1].item<int>(), 0);
  EXPECT_EQ(env.buffer(Buffer::kAdjacency).sum().item<int>(), 0);
  for (int r = 0; r < 12; ++r) {
    for (int c = 0; c < 12; ++c) {
      const bool seen = std::abs(r - 2) <= 2 && std::abs(c - 2) <= 2;
      ASSERT_EQ(R[r][c].item<float>(), seen ? 0.0f : -1.0f) << r << "," << c;
      ASSERT_EQ(M[0][r][c].item<float>(), seen ? 0.0f : -1.0f) << r << "," << c;
      ASSERT_EQ(M[1][r][c].item<float>(), -1.0f) << r << "," << c;  // its own FOV not cleared
    }
  }
  EXPECT_EQ(env.reward()[0].item<float>(), -(144.0f - 25.0f));
  // Anchor moves right: column 0 of the old window decays once, the rest twice.
  env.step(actions_of(env, {4, 0}));
  EXPECT_EQ(env.reward()[0].item<float>(), -(5.0f * 1 + (144 - 25 - 5) * 2.0f));
  EXPECT_EQ(R[0][0].item<float>(), -1.0f);
  EXPECT_EQ(R[0][5].item<float>(), 0.0f);
  EXPECT_EQ(R[11][11].item<float>(), -2.0f);
  EXPECT_TRUE(invariant_holds(env));
}

TEST_F(Scenario, CapAtRmax) {
  EnvConfig c = cfg(2, 2);
  c.rmax = 3;
  VecEnv env(c, 1, 0);
  place(env, 0, {{0, 0}, {0, 0}});
  for (int k = 0; k < 5; ++k) env.step(actions_of(env, {0, 0}));
  EXPECT_EQ(env.buffer(Buffer::kPenalty)[0][11][11].item<float>(), -3.0f);
  EXPECT_EQ(env.buffer(Buffer::kPenalty).min().item<float>(), -3.0f);
  EXPECT_EQ(env.buffer(Buffer::kPenalty)[0][1][1].item<float>(), 0.0f);
  // A mini-map pixel over capped cells only reads 1 (staleness of -Rmax).
  EXPECT_NEAR(env.obs()[0][0][1][4][4].item<float>(), 1.0f, 1e-6);
}

TEST_F(Scenario, MergeIsTheMaxOverAComponentAndNotBeyond) {
  VecEnv env(cfg(3, 1), 1, 0);
  place(env, 0, {{2, 2}, {2, 4}, {2, 8}});  // 0-1 adjacent (d^2 = 4), 2 is 16 away from 1
  env.step(actions_of(env, {0, 0, 0}));
  auto M = env.buffer(Buffer::kAgentMaps)[0];
  auto R = env.buffer(Buffer::kPenalty)[0];
  EXPECT_TRUE(torch::equal(M[0], M[1]));
  EXPECT_TRUE(torch::equal(M[0], R));
  EXPECT_EQ(M[0][2][6].item<float>(), 0.0f);   // seen by agent 1 only, shared with agent 0
  EXPECT_EQ(M[0][2][0].item<float>(), 0.0f);   // seen by agent 0 only, shared with agent 1
  EXPECT_EQ(M[2][2][6].item<float>(), -1.0f);  // not shared beyond the component
  EXPECT_EQ(M[2].max().item<float>(), -1.0f);
  // Agent 2 joins: localized, and its map becomes the component's max (= R here).
  env.step(actions_of(env, {0, 0, 3}));
  EXPECT_EQ(env.buffer(Buffer::kLocalized)[0][2].item<int>(), 1);
  EXPECT_TRUE(torch::equal(M[2], R));
  EXPECT_TRUE(torch::equal(M[0], R));
}

TEST_F(Scenario, UnlocalizedComponentsMergeAmongThemselves) {
  VecEnv env(cfg(4, 1), 1, 0);
  place(env, 0, {{0, 0}, {0, 2}, {10, 10}, {10, 11}});  // {0,1} localized, {2,3} not
  env.step(actions_of(env, {0, 0, 0, 0}));
  auto M = env.buffer(Buffer::kAgentMaps)[0];
  EXPECT_TRUE(torch::equal(M[2], M[3]));
  EXPECT_EQ(M[2].max().item<float>(), -1.0f);
  EXPECT_EQ(env.buffer(Buffer::kAdjacency)[0][2][3].item<int>(), 1);
  EXPECT_EQ(env.buffer(Buffer::kAdjacency)[0][3][2].item<int>(), 1);
  EXPECT_EQ(env.buffer(Buffer::kAdjacency)[0][2][2].item<int>(), 0);  // no self loops
}

TEST_F(Scenario, MultiHopLocalizationThroughTheGraph) {
  VecEnv env(cfg(4, 1), 1, 0);
  place(env, 0, {{5, 0}, {5, 3}, {5, 6}, {5, 9}});  // chain of hops of 3 = rho
  env.step(actions_of(env, {0, 0, 0, 0}));
  EXPECT_EQ(env.buffer(Buffer::kLocalized)[0].sum().item<int>(), 4);
  env.step(actions_of(env, {0, 0, 4, 0}));  // agent 2 steps right: 1-2 at distance 4
  auto loc = env.buffer(Buffer::kLocalized)[0];
  EXPECT_EQ(loc[1].item<int>(), 1);
  EXPECT_EQ(loc[2].item<int>(), 0);
  EXPECT_EQ(loc[3].item<int>(), 0);  // still adjacent to 2, but the chain to the anchor broke
  EXPECT_EQ(env.buffer(Buffer::kAdjacency)[0][2][3].item<int>(), 1);
}

TEST_F(Scenario, KalmanCovarianceThroughTheEnv) {
  VecEnv env(cfg(2, 1), 1, 0);
  place(env, 0, {{0, 0}, {11, 11}});
  auto st = env.state()[0];
  for (int k = 1; k <= 3; ++k) {
    env.step(actions_of(env, {0, 0}));
    EXPECT_FLOAT_EQ(st[1][2].item<float>(), 0.5f * k);
    EXPECT_FLOAT_EQ(st[1][5].item<float>(), 0.5f * k);
    EXPECT_EQ(st[1][3].item<float>(), 0.0f);
    EXPECT_EQ(st[0][2].item<float>(), 0.0f);  // anchors: exact
    EXPECT_EQ(st[0][0].item<float>(), 0.0f);
  }
  // Dead reckoning drifts by N(0, 0.5) per step: after 3 steps within ~6 sigma.
  EXPECT_LT(std::abs(st[1][0].item<float>() - 11.0f), 6 * std::sqrt(1.5f));
  // Move the anchor next to the auxiliary: the update collapses the covariance.
  place(env, 0, {{11, 9}, {11, 11}});
  st[1][2] = 1.5f;
  st[1][5] = 1.5f;
  env.step(actions_of(env, {0, 0}));
  EXPECT_NEAR(st[1][2].item<float>(), 1e-4 * 2.0 / 2.0001, 1e-9);
  EXPECT_NEAR(st[1][0].item<float>(), 11.0f, 0.05f);
  EXPECT_NEAR(st[1][1].item<float>(), 11.0f, 0.05f);
}

// SPEC 13 metrics on two hand-computed episodes (3 x 7 open map, l = 1, rho = 1, T = 3,
// anchor at (1, 0)). Env 0: the auxiliary at (1, 6) is never localized; the anchor's 6 FOV
// cells stay fresh, the other 15 decay: returns -15, -30, -45. Env 1: the auxiliary at (1, 1)
// stays (localized, FOV columns 0..2 with the anchor's), moves right (distance 2: unlocalized,
// only columns 0..1 reset), moves back: -12, -27, -36.
TEST(Metrics, HandComputedEpisodes) {
  EnvConfig c = small_config(write_map("metrics37", open_rows(3, 7)), 2, 1, 1, 1.0);
  c.episode_length = 3;
  VecEnv env(c, 2, 0);
  place(env, 0, {{1, 0}, {1, 6}});
  place(env, 1, {{1, 0}, {1, 1}});
  const std::vector<std::vector<int32_t>> aux_moves = {{0, 0}, {0, 4}, {0, 3}};  // env 1's per step
  const std::vector<std::vector<float>> rewards = {{-15, -12}, {-30, -27}, {-45, -36}};
  for (int t = 0; t < 3; ++t) {
    auto a = torch::zeros({2, 2}, torch::kInt32);
    a[1][1] = aux_moves[t][1];
    env.step(a);
    EXPECT_EQ(env.reward()[0].item<float>(), rewards[t][0]) << "t " << t + 1;
    EXPECT_EQ(env.reward()[1].item<float>(), rewards[t][1]) << "t " << t + 1;
  }
  const auto stats = env.buffer(Buffer::kEpisodeStats).to(torch::kFloat64);
  const double free_cells = 21, T = 3;
  // Env 0.
  EXPECT_DOUBLE_EQ(stats[0][kStatReturn].item<double>(), -90);
  EXPECT_DOUBLE_EQ(stats[0][kStatDisconnected].item<double>(), 100);
  EXPECT_NEAR(stats[0][kStatMeanStaleness].item<double>(), 90 / free_cells / T, 1e-6);
  EXPECT_NEAR(stats[0][kStatFreshFraction].item<double>(), 6 / free_cells, 1e-6);
  EXPECT_DOUBLE_EQ(stats[0][kStatWorstStaleness].item<double>(), 3);
  // Env 1: unlocalized on 1 of 3 auxiliary-steps.
  EXPECT_DOUBLE_EQ(stats[1][kStatReturn].item<double>(), -75);
  EXPECT_NEAR(stats[1][kStatDisconnected].item<double>(), 100.0 / 3, 1e-4);
  EXPECT_NEAR(stats[1][kStatMeanStaleness].item<double>(), 75 / free_cells / T, 1e-6);
  EXPECT_NEAR(stats[1][kStatFreshFraction].item<double>(), (9 + 6 + 9) / free_cells / T, 1e-6);
  EXPECT_DOUBLE_EQ(stats[1][kStatWorstStaleness].item<double>(), 3);
  // The summary over the two episodes: means and population standard deviations (ddof 0).
  const EvalMetrics m = summarize("scripted", stats.cpu());
  EXPECT_DOUBLE_EQ(m.episode_return.mean, -82.5);
  EXPECT_DOUBLE_EQ(m.episode_return.std, 7.5);  // the sample std would be 10.6
  EXPECT_DOUBLE_EQ(m.episode_return_min, -90);
  EXPECT_NEAR(m.disconnection_pct.mean, (100 + 100.0 / 3) / 2, 1e-4);
  EXPECT_NEAR(m.disconnection_pct.std, (100 - 100.0 / 3) / 2, 1e-4);
  EXPECT_NEAR(m.fresh_fraction.mean, (6.0 / 21 + 24.0 / 63) / 2, 1e-6);
  EXPECT_DOUBLE_EQ(m.worst_staleness_max, 3);
}

TEST(Observations, LocalMapValuesAtTheEdgeAndBehindObstacles) {
  // Anchor at (0,0) with l = 2: window rows/cols -2..2. Obstacle at (0,1) hides (0,2).
  auto rows = open_rows(8, 8);
  rows[0][1] = '#';
  VecEnv env(small_config(write_map("edge", rows), 2, 2, 2, 20.0), 1, 0);
  place(env, 0, {{0, 0}, {7, 7}});
  env.step(actions_of(env, {0, 0}));
  auto local = env.obs()[0][0][0];  // [g, g], centre (2, 2) = agent cell
  for (int y = 0; y < 2; ++y) {
    for (int x = 0; x < 5; ++x) EXPECT_EQ(local[y][x].item<float>(), -1.0f) << "outside row " << y;
  }
  for (int y = 0; y < 5; ++y) EXPECT_EQ(local[y][0].item<float>(), -1.0f) << "outside col";
  EXPECT_EQ(local[2][3].item<float>(), -1.0f);  // obstacle (0,1)
  const float seen = local[2][2].item<float>();
  EXPECT_EQ(seen, 0.0f);
  EXPECT_FALSE(std::signbit(seen));                        // a fresh cell is +0.0
  EXPECT_EQ(local[3][2].item<float>(), 0.0f);              // (1,0) visible
  EXPECT_FLOAT_EQ(local[2][4].item<float>(), 1.0f / 400);  // (0,2) hidden behind (0,1): decayed once
  // Mini-map: whole 8x8 map into 5x5, obstacles -1: values in [-1, 1].
  auto mini = env.obs()[0][0][1];
  EXPECT_GE(mini.min().item<float>(), -1.0f);
  EXPECT_LE(mini.max().item<float>(), 1.0f);
}

TEST(Centralized, EveryAgentMapIsTheGroundTruth) {
  EnvConfig c;
  c.map = "four_room";
  c.map_sharing = "centralized";
  c.comm_range = 5;
  VecEnv env(c, 4, 3);
  for (int k = 0; k < 200; ++k) {
    env.baseline_actions(kBaselineRS);
    env.step();
    auto R = env.buffer(Buffer::kPenalty).unsqueeze(1).expand_as(env.buffer(Buffer::kAgentMaps));
    ASSERT_TRUE(torch::equal(env.buffer(Buffer::kAgentMaps), R)) << "step " << k;
  }
}

TEST(Reward, IsTheSumOfGroundTruthOverFreeCells) {
  VecEnv env(EnvConfig{}, 8, 11);
  for (int k = 0; k < 300; ++k) {
    env.baseline_actions(kBaselineRS);
    env.step();
    const auto sums = env.buffer(Buffer::kPenalty).to(torch::kFloat64).sum({1, 2}).to(torch::kFloat32);
    ASSERT_TRUE(torch::equal(sums, env.reward())) << "step " << k;
  }
  EXPECT_LT(env.reward().max().item<float>(), 0.0f);
}

// SPEC 7: R == max_i M_i, from reset on, on every reference map with 2..5 agents.
TEST(Invariant, GroundTruthIsTheMaxOfAgentMapsOverLongRuns) {
  for (const char* map : {"open_room", "two_room", "four_room"}) {
    for (int n = 2; n <= 5; ++n) {
      EnvConfig c;
      c.map = map;
      c.num_agents = n;
      c.num_anchors = std::max(1, n / 2);
      c.comm_range = 8;  // small enough to split the team often
      c.episode_length = 700;
      VecEnv env(c, 4, 100 + n);
      int64_t env_steps = 0, unlocalized = 0;
      while (env_steps < 10000) {
        env.baseline_actions(kBaselineRS);
        env.step();
        env_steps += env.num_envs();
        unlocalized += (env.buffer(Buffer::kLocalized) == 0).sum().item<int64_t>();
        ASSERT_TRUE(invariant_holds(env)) << map << " N=" << n << " after " << env_steps << " env-steps";
      }
      EXPECT_GT(unlocalized, 0) << map << " N=" << n << ": the run should visit disconnected states";
    }
  }
}

TEST(Determinism, SameSeedSameTrajectoryOtherSeedOther) {
  EnvConfig c;
  c.map = "random";
  c.pool_size = 8;
  c.episode_length = 50;
  c.comm_range = 6;
  VecEnv a(c, 6, 9), b(c, 6, 9), other(c, 6, 10);
  for (int k = 0; k < 120; ++k) {
    for (VecEnv* e : {&a, &b, &other}) {
      e->baseline_actions(kBaselineRS);
      e->step();
    }
    ASSERT_EQ(first_difference(snapshot(a), snapshot(b)), "") << "step " << k;
  }
  EXPECT_FALSE(torch::equal(a.buffer(Buffer::kPosition), other.buffer(Buffer::kPosition)));
  EXPECT_FALSE(torch::equal(a.buffer(Buffer::kState), other.buffer(Buffer::kState)));
}

TEST(AutoReset, FinalBuffersHoldTheLastObservationRegularOnesTheNewEpisode) {
  EnvConfig c;
  c.episode_length = 5;
  EnvConfig longer = c;
  longer.episode_length = 6;
  VecEnv env(c, 3, 21), ref(longer, 3, 21), fresh(c, 3, 21);
  fresh.reset();  // episode 1 from the start
  for (int k = 1; k <= 5; ++k) {
    env.baseline_actions(kBaselineRS, env.actions());
    ref.step(env.actions());
    env.step();
  }
  EXPECT_EQ(env.done().sum().item<int>(), 3);
  EXPECT_EQ(env.buffer(Buffer::kT).min().item<int>(), 5);
  EXPECT_EQ(ref.done().sum().item<int>(), 0);
  EXPECT_TRUE(torch::equal(env.buffer(Buffer::kFinalObs), ref.obs()));
  EXPECT_TRUE(torch::equal(env.buffer(Buffer::kFinalState), ref.state()));
  EXPECT_TRUE(torch::equal(env.buffer(Buffer::kFinalAdjacency), ref.adjacency()));
  EXPECT_TRUE(torch::equal(env.buffer(Buffer::kFinalLocalized), ref.buffer(Buffer::kLocalized)));
  EXPECT_TRUE(torch::equal(env.reward(), ref.reward()));
  EXPECT_TRUE(torch::equal(env.obs(), fresh.obs()));
  EXPECT_TRUE(torch::equal(env.buffer(Buffer::kPosition), fresh.buffer(Buffer::kPosition)));
  EXPECT_EQ(env.buffer(Buffer::kPenalty).abs().max().item<float>(), 0.0f);
  EXPECT_EQ(env.buffer(Buffer::kEpisodesDone).sum().item<int>(), 3);
  auto stats = env.buffer(Buffer::kEpisodeStats);
  EXPECT_EQ(stats[0][kStatLength].item<double>(), 5.0);
  // Episode return is the sum of the 5 rewards (ref keeps the running sum).
  EXPECT_DOUBLE_EQ(stats[1][kStatReturn].item<double>(),
                   ref.buffer(Buffer::kRunningStats)[1][kStatReturn].item<double>());
  // The next step is step 1 of the new episode.
  env.baseline_actions(kBaselineRS, env.actions());
  fresh.step(env.actions());
  env.step();
  EXPECT_EQ(env.buffer(Buffer::kT).max().item<int>(), 1);
  EXPECT_EQ(env.done().sum().item<int>(), 0);
  EXPECT_EQ(
      first_difference({env.obs(), env.state(), env.buffer(Buffer::kPenalty), env.buffer(Buffer::kAgentMaps)},
                       {fresh.obs(), fresh.state(), fresh.buffer(Buffer::kPenalty), fresh.buffer(Buffer::kAgentMaps)}),
      "");
}

TEST(Spawn, DistinctCellsConnectedByDefaultUniformOnRequest) {
  EnvConfig c = small_config(write_map("open16", open_rows(16, 16)), 5, 1, 2, 3.0);
  VecEnv conn(c, 64, 1);
  EXPECT_EQ(conn.buffer(Buffer::kLocalized).min().item<int>(), 1);
  c.spawn = "uniform";
  VecEnv uni(c, 64, 1);
  EXPECT_EQ(uni.buffer(Buffer::kLocalized).min().item<int>(), 0);
  for (VecEnv* env : {&conn, &uni}) {
    auto pos = env->buffer(Buffer::kPosition);
    for (int e = 0; e < 64; ++e) {
      for (int i = 0; i < 5; ++i) {
        for (int j = 0; j < i; ++j) {
          ASSERT_FALSE(torch::equal(pos[e][i], pos[e][j])) << "env " << e << " agents " << i << ", " << j;
        }
      }
    }
  }
}

TEST(Spawn, FallsBackToTheFirstAnchorsCell) {
  // rho = 0: no draw lands within rho of a placed agent, so the auxiliary joins anchor 0.
  EnvConfig c = small_config(write_map("open9", open_rows(9, 9)), 3, 1, 2, 0.0);
  VecEnv env(c, 8, 2);
  auto pos = env.buffer(Buffer::kPosition);
  for (int e = 0; e < 8; ++e) {
    EXPECT_TRUE(torch::equal(pos[e][1], pos[e][0]));
    EXPECT_TRUE(torch::equal(pos[e][2], pos[e][0]));
  }
  EXPECT_EQ(env.buffer(Buffer::kLocalized).min().item<int>(), 1);  // distance 0 <= rho
}

TEST(MapPool, EpisodesDrawMapsFromThePool) {
  EnvConfig c;
  c.map = "random";
  c.pool_size = 4;
  c.episode_length = 3;
  VecEnv env(c, 64, 5);
  std::set<int> seen;
  for (int k = 0; k < 12; ++k) {
    env.baseline_actions(kBaselineRS);
    env.step();
    auto ids = env.buffer(Buffer::kMapId);
    for (int e = 0; e < 64; ++e) seen.insert(ids[e].item<int>());
    // Agents stand on free cells of their env's current map.
    auto pos = env.buffer(Buffer::kPosition);
    for (int e = 0; e < 64; ++e) {
      for (int i = 0; i < 4; ++i) {
        const int cell = pos[e][i][0].item<int>() * 30 + pos[e][i][1].item<int>();
        ASSERT_EQ(env.pool().obstacles[ids[e].item<int>() * 900 + cell], 0);
      }
    }
  }
  EXPECT_EQ(seen.size(), 4u);
}

// SPEC 11: each bad input is a clear error and leaves every buffer as it was.
TEST(BadInput, ActionsAreCheckedAndAFailedStepChangesNothing) {
  VecEnv env(EnvConfig{}, 3, 1);
  for (int k = 0; k < 3; ++k) {
    env.baseline_actions(kBaselineRS);
    env.step();
  }
  const auto before = snapshot(env);
  auto expect_error = [&](const torch::Tensor& a, const std::string& needle, bool type_error) {
    try {
      env.step(a);
      ADD_FAILURE() << "no error for " << needle;
    } catch (const TypeError& e) {
      EXPECT_TRUE(type_error) << e.what();
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    } catch (const ValueError& e) {
      EXPECT_FALSE(type_error) << e.what();
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
    EXPECT_EQ(first_difference(before, snapshot(env)), "") << needle;
  };
  auto good = torch::zeros({3, 4}, torch::kInt32);
  auto bad = good.clone();
  bad[2][3] = 5;
  expect_error(bad, "action 5 of env 2, agent 3", false);
  bad[2][3] = -1;
  expect_error(bad, "action -1", false);
  expect_error(good.to(torch::kInt64), "int32", true);
  expect_error(good.to(torch::kFloat32), "int32", true);
  expect_error(torch::zeros({3, 5}, torch::kInt32), "[3, 5]", false);
  expect_error(torch::zeros({12}, torch::kInt32), "[12]", false);
  expect_error(torch::zeros({4, 3}, torch::kInt32).t(), "contiguous", false);
  expect_error(torch::Tensor(), "undefined", true);
  EXPECT_NO_THROW(env.step(good));
}

TEST(BadInput, ConstructionErrorsNameTheValue) {
  auto message = [](auto&& make) -> std::string {
    try {
      make();
    } catch (const ValueError& e) {
      return e.what();
    }
    return "";
  };
  EnvConfig c;
  c.sensing_range = 15;
  EXPECT_NE(message([&] { VecEnv(c, 1, 0); }).find("g = 31"), std::string::npos);
  c = EnvConfig{};
  c.comm_range = -2;
  EXPECT_NE(message([&] { VecEnv(c, 1, 0); }).find("comm_range"), std::string::npos);
  c = EnvConfig{};
  c.num_anchors = 5;
  EXPECT_NE(message([&] { VecEnv(c, 1, 0); }).find("num_anchors"), std::string::npos);
  c = small_config(write_map("crowded", {"..#", "###", "###"}), 3, 1, 1, 2.0);
  c.sensing_range = 1;
  EXPECT_NE(message([&] { VecEnv(c, 1, 0); }).find("free cells"), std::string::npos);
  c = EnvConfig{};
  c.map = "/nonexistent/map.txt";
  EXPECT_NE(message([&] { VecEnv(c, 1, 0); }).find("/nonexistent/map.txt"), std::string::npos);
  c.map = write_map("malformed", {"...", ".x."});
  EXPECT_NE(message([&] { VecEnv(c, 1, 0); }).find("'x'"), std::string::npos);
  EXPECT_NE(message([&] { VecEnv(EnvConfig{}, 0, 0); }).find("num_envs"), std::string::npos);
  if (!torch::cuda::is_available()) {  // without a usable GPU: a ValueError, not a torch error
    EXPECT_NE(message([&] { VecEnv(EnvConfig{}, 1, 0, torch::kCUDA); }).find("device = cuda"), std::string::npos);
  }
}

}  // namespace
}  // namespace galopp
