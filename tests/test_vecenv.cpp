// VecEnv on the CPU backend: golden scenarios for each step rule, the invariant over long
// random runs, determinism, auto-reset, and every bad input of SPEC 11.
#include <algorithm>
#include <cmath>
#include <set>

#include "tests/test_util.h"
#include "vecenv/env_memory.h"
#include "vecenv/evaluate.h"

namespace galopp {
namespace {

using namespace galopp::testing;

// 12 x 12 open map, l = 2 (5 x 5 window), rho = 3.
class Scenario : public ::testing::Test {
 protected:
  EnvConfig cfg(int n, int k) { return small_config(write_map("open12", open_rows(12, 12)), n, k, 2, 3.0); }
};

// call() must throw TypeError (type_error) or ValueError with needle in its message and
// leave every buffer of env as it was (SPEC 11).
template <class Call>
void expect_error_changes_nothing(const VecEnv& env, Call call, const std::string& needle, bool type_error) {
  const auto before = snapshot(env);
  try {
    call();
    ADD_FAILURE() << "no error for " << needle;
  } catch (const TypeError& e) {
    EXPECT_TRUE(type_error) << e.what();
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  } catch (const ValueError& e) {
    EXPECT_FALSE(type_error) << e.what();
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
  EXPECT_EQ(first_difference(before, snapshot(env)), "") << needle;
}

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
  place(env, 0, {{3, 7}, {11, 11}});
  auto st = env.state()[0];
  for (int k = 1; k <= 3; ++k) {
    env.step(actions_of(env, {4, 0}));  // the anchor walks right, out of the auxiliary's range
    EXPECT_FLOAT_EQ(st[1][2].item<float>(), 0.5f * k);
    EXPECT_FLOAT_EQ(st[1][5].item<float>(), 0.5f * k);
    EXPECT_EQ(st[1][3].item<float>(), 0.0f);
    // Anchors (SPEC 4): mu is the true cell (3, 7 + k), Sigma = 0, exactly.
    EXPECT_EQ(st[0][0].item<float>(), 3.0f);
    EXPECT_EQ(st[0][1].item<float>(), 7.0f + k);
    for (int j = 2; j < 6; ++j) EXPECT_EQ(st[0][j].item<float>(), 0.0f);
  }
  EXPECT_EQ(env.buffer(Buffer::kLocalized)[0][1].item<int>(), 0);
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

// SPEC 2: moves are simultaneous and agents may share a cell: two agents stepping into the
// same cell both arrive there.
TEST_F(Scenario, TwoAgentsEnteringOneCellBothArrive) {
  VecEnv env(cfg(2, 1), 1, 0);
  place(env, 0, {{5, 4}, {5, 6}});
  env.step(actions_of(env, {4, 3}));  // right, left: both into (5, 5)
  auto pos = env.buffer(Buffer::kPosition)[0];
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(pos[i][0].item<int>(), 5) << "agent " << i;
    EXPECT_EQ(pos[i][1].item<int>(), 5) << "agent " << i;
  }
  EXPECT_EQ(env.buffer(Buffer::kAdjacency)[0][0][1].item<int>(), 1);  // distance 0 <= rho
  EXPECT_EQ(env.buffer(Buffer::kLocalized)[0][1].item<int>(), 1);
  EXPECT_EQ(env.reward()[0].item<float>(), -(144.0f - 25.0f));  // one 5 x 5 window seen
  // Both leave the shared cell the next step, in opposite directions.
  env.step(actions_of(env, {1, 2}));
  EXPECT_EQ(pos[0][0].item<int>(), 4);
  EXPECT_EQ(pos[1][0].item<int>(), 6);
}

// SPEC 2: two agents swapping cells pass through each other (no collisions): each ends on
// the other's cell. A simulator that blocked the swap would leave both where they were.
TEST_F(Scenario, TwoAgentsSwapCells) {
  VecEnv env(cfg(2, 1), 1, 0);
  place(env, 0, {{5, 4}, {5, 5}});
  env.step(actions_of(env, {4, 3}));
  auto pos = env.buffer(Buffer::kPosition)[0];
  EXPECT_EQ(pos[0][1].item<int>(), 5);
  EXPECT_EQ(pos[1][1].item<int>(), 4);
  EXPECT_EQ(pos[0][0].item<int>(), 5);
  EXPECT_EQ(pos[1][0].item<int>(), 5);
  // The auxiliary's filter saw the displacement (0, -1): localized, mu near (5, 4).
  EXPECT_NEAR(env.state()[0][1][1].item<float>(), 4.0f, 0.05f);
  EXPECT_EQ(env.reward()[0].item<float>(), -(144.0f - 30.0f));  // rows 3..7, columns 2..7 seen
}

// SPEC 4: the filter's u is the actual displacement. Two envs of one seed draw the same
// noise (same env, episode, step, agent): an auxiliary that moves and one that stays differ
// in mu by exactly the displacement; a move into an obstacle or off the grid adds nothing,
// where the action's direction would add one cell.
TEST(Kalman, DisplacementIsTheActualMoveAndABlockedMoveAddsNothing) {
  auto rows = open_rows(12, 12);
  rows[5][8] = '#';
  const EnvConfig c = small_config(write_map("kalman_wall", rows), 2, 1, 2, 3.0);
  VecEnv moving(c, 1, 5), staying(c, 1, 5);
  for (VecEnv* e : {&moving, &staying}) place(*e, 0, {{0, 0}, {5, 6}});  // unlocalized auxiliary
  // right to (5, 7); right into the obstacle (5, 8): stays; down to (6, 7).
  const int acts[3] = {4, 4, 2};
  const float want_dr[3] = {0, 0, 1}, want_dc[3] = {1, 1, 1};
  const int want_r[3] = {5, 5, 6}, want_c[3] = {7, 7, 7};
  for (int k = 0; k < 3; ++k) {
    moving.step(actions_of(moving, {0, acts[k]}));
    staying.step(actions_of(staying, {0, 0}));
    ASSERT_EQ(moving.buffer(Buffer::kLocalized)[0][1].item<int>(), 0);
    EXPECT_EQ(moving.buffer(Buffer::kPosition)[0][1][0].item<int>(), want_r[k]) << "step " << k;
    EXPECT_EQ(moving.buffer(Buffer::kPosition)[0][1][1].item<int>(), want_c[k]) << "step " << k;
    auto a = moving.state()[0][1], b = staying.state()[0][1];
    EXPECT_NEAR(a[0].item<float>() - b[0].item<float>(), want_dr[k], 1e-5) << "step " << k;
    EXPECT_NEAR(a[1].item<float>() - b[1].item<float>(), want_dc[k], 1e-5) << "step " << k;
    EXPECT_TRUE(torch::equal(a.slice(0, 2), b.slice(0, 2))) << "Sigma does not depend on u";
  }
  // Off the grid: down from row 11 stays; the state equals the staying twin's bit for bit.
  for (VecEnv* e : {&moving, &staying}) place(*e, 0, {{0, 0}, {11, 3}});
  moving.step(actions_of(moving, {0, 2}));
  staying.step(actions_of(staying, {0, 0}));
  EXPECT_TRUE(torch::equal(moving.state(), staying.state()));
  // Localized, from Sigma = 0: mu = (1 - K) mu_bar + K z and both mu_bar and z shift by u,
  // so mu shifts by u exactly; ignoring u would shift it by K u = u - 2.0e-4 u.
  for (VecEnv* e : {&moving, &staying}) place(*e, 0, {{6, 5}, {6, 6}});
  moving.step(actions_of(moving, {0, 2}));  // to (7, 6): distance^2 2 <= 9
  staying.step(actions_of(staying, {0, 0}));
  ASSERT_EQ(moving.buffer(Buffer::kLocalized)[0][1].item<int>(), 1);
  EXPECT_NEAR(moving.state()[0][1][0].item<float>() - staying.state()[0][1][0].item<float>(), 1.0f, 2e-5);
  EXPECT_NEAR(moving.state()[0][1][1].item<float>() - staying.state()[0][1][1].item<float>(), 0.0f, 2e-5);
}

// SPEC 4 noise scales: process noise O_t = 0.5 I, measurement noise Q_t = 1e-4 I. One step
// from mu = true cell, Sigma = 0, in 4096 envs (8192 errors, rows and columns):
// unlocalized, mu - p = eps ~ N(0, 0.5); localized, mu - p = (1 - K) eps + K delta with
// K = 0.5 / 0.5001, variance (1 - K)^2 0.5 + K^2 1e-4 = 0.99980e-4. sum(err^2) / variance is
// chi-square with 8192 degrees of freedom: inside [7777.4, 8619.7] with p = 0.999 (scipy
// chi2.ppf(0.0005 and 0.9995, 8192)). A scale of 0.25, 1, sqrt(0.5) or 1e-2 falls far outside.
TEST(Kalman, NoiseScalesAreTheSpecs) {
  VecEnv env(small_config(write_map("kalman_noise12", open_rows(12, 12)), 2, 1, 2, 3.0), 4096, 31);
  auto chi = [&](double variance) {
    auto err = env.state().select(1, 1).slice(1, 0, 2).to(torch::kFloat64) - 11.0;
    EXPECT_NEAR(err.mean().item<double>(), 0.0, 5 * std::sqrt(variance / 8192));
    return (err * err).sum().item<double>() / variance;
  };
  place_all(env, {{0, 0}, {11, 11}});
  env.step(actions_of(env, {0, 0}));
  ASSERT_EQ(env.buffer(Buffer::kLocalized).select(1, 1).max().item<int>(), 0);
  EXPECT_EQ(env.state().select(1, 1).select(1, 2).min().item<float>(), 0.5f);
  const double process = chi(0.5);
  EXPECT_GT(process, 7777.4);
  EXPECT_LT(process, 8619.7);
  place_all(env, {{11, 9}, {11, 11}});
  env.step(actions_of(env, {0, 0}));
  ASSERT_EQ(env.buffer(Buffer::kLocalized).select(1, 1).min().item<int>(), 1);
  const double k = 0.5 / 0.5001;
  const double measured = chi((1 - k) * (1 - k) * 0.5 + k * k * 1e-4);
  EXPECT_GT(measured, 7777.4);
  EXPECT_LT(measured, 8619.7);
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
  // Mini-map (SPEC 8): the 8 x 8 image into 5 x 5, scale 1.6, INTER_AREA weight of source
  // cell x in pixel y = overlap([x, x + 1), [1.6 y, 1.6 y + 1.6)) / 1.6. Both anchors are
  // adjacent, so M_0 = R: 0 in the seen cells of (0, 0) (rows and columns 0..2, less the
  // obstacle (0, 1) and the cells (0, 2), (1, 2) behind it) and of (7, 7) (rows and columns
  // 5..7), -1 at (0, 1), 1/400 elsewhere.
  std::vector<std::vector<float>> img(8, std::vector<float>(8, 1.0f / 400));
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) img[r][c] = 0.0f;
  }
  img[0][2] = img[1][2] = 1.0f / 400;
  img[0][1] = -1.0f;
  for (int r = 5; r < 8; ++r) {
    for (int c = 5; c < 8; ++c) img[r][c] = 0.0f;
  }
  auto w = [](int y, int x) {
    return std::max(0.0, std::min(x + 1.0, 1.6 * (y + 1)) - std::max(x + 0.0, 1.6 * y)) / 1.6;
  };
  auto mini = env.obs()[0][0][1];
  for (int y = 0; y < 5; ++y) {
    for (int x = 0; x < 5; ++x) {
      double want = 0;
      for (int r = 0; r < 8; ++r) {
        for (int c = 0; c < 8; ++c) want += w(y, r) * w(x, c) * img[r][c];
      }
      EXPECT_NEAR(mini[y][x].item<float>(), want, 1e-6) << "mini-map pixel (" << y << ", " << x << ")";
    }
  }
  // Four pixels by hand: (0, 0) = 0.625 * 0.375 * -1 from the obstacle; (0, 1) takes rows
  // 0, 1 (0.625, 0.375) and columns 1, 2, 3 (0.25, 0.625, 0.125); (2, 2) is all decayed;
  // (4, 4) all seen.
  EXPECT_NEAR(mini[0][0].item<float>(), -0.234375, 1e-6);
  EXPECT_NEAR(mini[0][1].item<float>(), 0.625 * (-0.25 + 0.75 / 400) + 0.375 * 0.75 / 400, 1e-6);
  EXPECT_NEAR(mini[2][2].item<float>(), 1.0 / 400, 1e-6);
  EXPECT_EQ(mini[4][4].item<float>(), 0.0f);
  EXPECT_EQ(env.obs()[0][1][1].sub(mini).abs().max().item<float>(), 0.0f);  // M_1 = M_0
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

// Env e's slice of every buffer but the action buffer (which each env here fills its own way).
std::vector<torch::Tensor> env_slice(const VecEnv& env, int e) {
  std::vector<torch::Tensor> out = snapshot(env);
  for (int b = 0; b < static_cast<int>(Buffer::kCount); ++b) {
    out[b] = static_cast<Buffer>(b) == Buffer::kActions ? torch::zeros({0}) : out[b][e];
  }
  return out;
}

// reset(mask): the selected envs start their next episode exactly as a full reset would
// start them, the others go on as if nothing happened; from then on each env truncates at
// its own step, and both sets stay equal to their references through the auto-resets.
TEST(PartialReset, SelectedEnvsStartTheirNextEpisodeTheOthersGoOn) {
  EnvConfig c;
  c.map = "random";  // the reset also draws each selected env's next map from the pool
  c.pool_size = 8;
  c.episode_length = 8;
  c.comm_range = 6;
  VecEnv env(c, 4, 21), whole(c, 4, 21), untouched(c, 4, 21);
  auto step_all = [&] {
    env.baseline_actions(kBaselineRS, env.actions());
    whole.step(env.actions());
    untouched.step(env.actions());
    env.step();
  };
  for (int k = 0; k < 3; ++k) step_all();
  env.reset(torch::tensor({false, true, false, true}));
  whole.reset();
  const std::vector<int> reset_envs{1, 3}, kept_envs{0, 2};
  auto check = [&](const std::string& when) {
    for (int e : reset_envs) {
      EXPECT_EQ(first_difference(env_slice(env, e), env_slice(whole, e)), "") << "env " << e << " " << when;
    }
    for (int e : kept_envs) {
      EXPECT_EQ(first_difference(env_slice(env, e), env_slice(untouched, e)), "") << "env " << e << " " << when;
    }
  };
  check("right after the reset");
  EXPECT_TRUE(torch::equal(env.buffer(Buffer::kT), torch::tensor({3, 0, 3, 0}, torch::kInt32)));
  EXPECT_TRUE(torch::equal(env.buffer(Buffer::kEpisode), torch::tensor({0, 1, 0, 1}, torch::kInt32)));
  for (int k = 4; k <= 20; ++k) {  // envs 0, 2 finish at steps 8 and 16, envs 1, 3 at 11 and 19
    step_all();
    check("at step " + std::to_string(k));
    const int done_kept = k % 8 == 0, done_reset = (k - 3) % 8 == 0;
    EXPECT_TRUE(torch::equal(env.done(), torch::tensor({done_kept, done_reset, done_kept, done_reset}, torch::kUInt8)))
        << "step " << k;
  }
  EXPECT_TRUE(torch::equal(env.buffer(Buffer::kEpisodesDone), torch::tensor({2, 2, 2, 2}, torch::kInt32)));
  // An all-False mask changes nothing; a uint8 mask selects by nonzero entries.
  const auto before = snapshot(env);
  env.reset(torch::zeros({4}, torch::kUInt8));
  EXPECT_EQ(first_difference(before, snapshot(env)), "");
  env.reset(torch::tensor({0, 0, 7, 0}, torch::kUInt8));
  EXPECT_EQ(env.buffer(Buffer::kT)[2].item<int>(), 0);
  EXPECT_EQ(env.buffer(Buffer::kEpisode)[2].item<int>(), before[static_cast<int>(Buffer::kEpisode)][2].item<int>() + 1);
  EXPECT_EQ(env.buffer(Buffer::kT)[0].item<int>(), before[static_cast<int>(Buffer::kT)][0].item<int>());
}

TEST(PartialReset, ABadMaskIsAnErrorAndChangesNothing) {
  VecEnv env(EnvConfig{}, 3, 1);
  env.baseline_actions(kBaselineRS);
  env.step();
  auto expect_error = [&](const torch::Tensor& mask, const std::string& needle, bool type_error) {
    expect_error_changes_nothing(
        env, [&] { env.reset(mask); }, needle, type_error);
  };
  expect_error(torch::ones({3}, torch::kFloat32), "dtype is Float", true);
  expect_error(torch::ones({4}, torch::kBool), "shape [4], expected [3]", false);
  expect_error(torch::ones({3, 1}, torch::kBool), "shape [3, 1]", false);
  expect_error(torch::Tensor(), "undefined", true);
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

// SPEC 10: agents 0..K-1 are the anchors and are drawn first, each uniform over the free
// cells not yet taken and unconstrained; each auxiliary is drawn (uniform over the untaken
// cells) until it lands within rho of a placed agent. 5 x 5 open map, N = 3, K = 2, rho = 1,
// 4096 envs x 16 episodes = 65536 spawns. Tests at p = 0.001 (fixed seed: deterministic).
TEST(Spawn, AnchorsFirstAndEachDrawUniformOverUntakenCells) {
  VecEnv env(small_config(write_map("open5", open_rows(5, 5)), 3, 2, 1, 1.0), 4096, 13);
  const int episodes = 16;
  std::vector<double> pairs(25 * 25, 0.0);
  // Per ordered anchor pair (a0, a1): the auxiliary's candidates (untaken cells within rho of
  // either anchor, row-major) and how often it took each.
  std::vector<std::vector<int>> cand(25 * 25);
  std::vector<std::vector<double>> took(25 * 25);
  for (int a0 = 0; a0 < 25; ++a0) {
    for (int a1 = 0; a1 < 25; ++a1) {
      auto near = [](int q, int a) { return std::abs(q / 5 - a / 5) + std::abs(q % 5 - a % 5) <= 1; };
      for (int q = 0; q < 25; ++q) {
        if (q != a0 && q != a1 && (near(q, a0) || near(q, a1))) cand[a0 * 25 + a1].push_back(q);
      }
      took[a0 * 25 + a1].assign(cand[a0 * 25 + a1].size(), 0.0);
    }
  }
  int64_t n = 0, fallbacks = 0;
  for (int episode = 0; episode < episodes; ++episode) {
    if (episode > 0) env.reset();
    const auto anchor = env.buffer(Buffer::kIsAnchor);
    ASSERT_TRUE(torch::equal(anchor.select(1, 0), torch::ones({4096}, torch::kUInt8)));
    ASSERT_TRUE(torch::equal(anchor.select(1, 1), torch::ones({4096}, torch::kUInt8)));
    ASSERT_TRUE(torch::equal(anchor.select(1, 2), torch::zeros({4096}, torch::kUInt8)));
    auto pos = env.buffer(Buffer::kPosition).accessor<int32_t, 3>();
    for (int e = 0; e < 4096; ++e, ++n) {
      const int a0 = pos[e][0][0] * 5 + pos[e][0][1], a1 = pos[e][1][0] * 5 + pos[e][1][1];
      const int x = pos[e][2][0] * 5 + pos[e][2][1];
      ASSERT_NE(a0, a1);
      pairs[a0 * 25 + a1] += 1;
      if (x == a0) {  // 64 draws all missed: starts on the first anchor's cell
        ++fallbacks;
        continue;
      }
      const auto& c = cand[a0 * 25 + a1];
      const auto it = std::find(c.begin(), c.end(), x);
      ASSERT_NE(it, c.end()) << "env " << e << ": auxiliary not within rho of an anchor";
      took[a0 * 25 + a1][it - c.begin()] += 1;
    }
  }
  // Anchors: the 600 ordered pairs of distinct cells are equally likely (were anchor 1
  // constrained like an auxiliary, it would sit next to anchor 0 nearly always).
  std::vector<double> observed;
  for (int a = 0; a < 25; ++a) {
    for (int b = 0; b < 25; ++b) {
      if (a != b) observed.push_back(pairs[a * 25 + b]);
    }
  }
  EXPECT_LT(pearson(observed, std::vector<double>(600, n / 600.0)), chi2_critical_p001(599));
  // Auxiliary, given the anchors: uniform over its m candidates (3..8): one chi-square with
  // m - 1 degrees of freedom per anchor pair, summed (about 110 spawns a pair; a draw near
  // anchor 0 only, say, would leave anchor 1's neighbours empty).
  double chi = 0;
  int df = 0;
  for (int k = 0; k < 25 * 25; ++k) {
    const int m = static_cast<int>(took[k].size());
    double total = 0;
    for (double t : took[k]) total += t;
    if (m == 0 || total / m < 5) continue;
    chi += pearson(took[k], std::vector<double>(m, total / m));
    df += m - 1;
  }
  EXPECT_GE(df, 2500);
  EXPECT_LT(chi, chi2_critical_p001(df));
  EXPECT_LE(fallbacks, 10) << "with >= 3 candidates of 23 cells, 64 draws all miss with p < 2e-4";
}

// SPEC 10, spawn mode "uniform": agents on distinct cells, each uniform over the untaken
// ones: on a 3 x 3 map the 9 * 8 * 7 = 504 ordered triples are equally likely (16384 spawns).
TEST(Spawn, UniformModeDrawsEveryOrderedTripleOfDistinctCellsAlike) {
  EnvConfig c = small_config(write_map("open3", open_rows(3, 3)), 3, 1, 1, 1.0);
  c.spawn = "uniform";
  VecEnv env(c, 4096, 14);
  std::vector<double> triples(9 * 9 * 9, 0.0);
  for (int episode = 0; episode < 4; ++episode) {
    if (episode > 0) env.reset();
    auto pos = env.buffer(Buffer::kPosition).accessor<int32_t, 3>();
    for (int e = 0; e < 4096; ++e) {
      int cell[3];
      for (int i = 0; i < 3; ++i) cell[i] = pos[e][i][0] * 3 + pos[e][i][1];
      ASSERT_TRUE(cell[0] != cell[1] && cell[0] != cell[2] && cell[1] != cell[2]) << "env " << e;
      triples[(cell[0] * 9 + cell[1]) * 9 + cell[2]] += 1;
    }
  }
  std::vector<double> observed;
  for (int a = 0; a < 9; ++a) {
    for (int b = 0; b < 9; ++b) {
      for (int x = 0; x < 9; ++x) {
        if (a != b && a != x && b != x) observed.push_back(triples[(a * 9 + b) * 9 + x]);
      }
    }
  }
  ASSERT_EQ(observed.size(), 504u);
  EXPECT_LT(pearson(observed, std::vector<double>(504, 4 * 4096 / 504.0)), chi2_critical_p001(503));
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
  auto expect_error = [&](const torch::Tensor& a, const std::string& needle, bool type_error) {
    expect_error_changes_nothing(
        env, [&] { env.step(a); }, needle, type_error);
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

// SPEC 11: g > W is an error even where g <= H (and g > H where g <= W): a 12 x 8 map with
// l = 4 (g = 9). At g = W the map is accepted and the mini-map's columns are the map's own
// (see WindowAsWideAsTheMap below).
TEST(BadInput, WindowWiderOrTallerThanTheMapIsAnError) {
  for (auto [h, w] : std::vector<std::pair<int, int>>{{12, 8}, {8, 12}}) {
    const EnvConfig c = small_config(write_map("narrow", open_rows(h, w)), 2, 1, 4, 3.0);
    std::string msg;
    try {
      VecEnv env(c, 1, 0);
    } catch (const ValueError& e) {
      msg = e.what();
    }
    EXPECT_NE(msg.find("g = 9"), std::string::npos) << h << " x " << w << ": '" << msg << "'";
    EXPECT_NE(msg.find(std::to_string(h) + " x " + std::to_string(w)), std::string::npos) << msg;
  }
}

// SPEC 8 and 11 at the edge g = W < H: 12 x 9 map, l = 4. Both anchors on (11, 4) see rows
// 7..11 whole. Mini-map columns take one source column each; rows shrink 12 -> 9 (scale 4/3):
// rows 0..4 cover decayed cells only (1/400), row 5 covers [6.67, 8): 1/4 of row 6
// (decayed) and 3/4 of row 7 (seen), rows 6..8 seen cells only.
TEST(Observations, WindowAsWideAsTheMap) {
  VecEnv env(small_config(write_map("open12x9", open_rows(12, 9)), 2, 2, 4, 3.0), 1, 0);
  place(env, 0, {{11, 4}, {11, 4}});
  env.step(actions_of(env, {0, 0}));
  auto local = env.obs()[0][0][0], mini = env.obs()[0][0][1];
  const float want[9] = {0.0025f, 0.0025f, 0.0025f, 0.0025f, 0.0025f, 0.000625f, 0, 0, 0};
  for (int y = 0; y < 9; ++y) {
    for (int x = 0; x < 9; ++x) {
      EXPECT_NEAR(mini[y][x].item<float>(), want[y], 1e-6) << "mini-map (" << y << ", " << x << ")";
      // Local window rows 7..15: 7..11 seen, 12..15 outside the grid.
      EXPECT_EQ(local[y][x].item<float>(), y < 5 ? 0.0f : -1.0f) << "local (" << y << ", " << x << ")";
    }
  }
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
  } else {  // an index past the machine's devices, before anything is allocated
    const int count = static_cast<int>(torch::cuda::device_count());
    const std::string past = message([&] { VecEnv(EnvConfig{}, 1, 0, torch::Device(torch::kCUDA, count)); });
    EXPECT_NE(past.find("device = cuda:" + std::to_string(count) + ": this machine has " + std::to_string(count) +
                        " CUDA device(s)"),
              std::string::npos)
        << past;
  }
}

}  // namespace
// What an env allocates is known before it allocates: the estimate matches the env's own
// count of its buffers and pool (the small tap tables and the policy noise aside).
TEST(VecEnvMemory, TheEstimateMatchesWhatAnEnvAllocates) {
  for (const auto& [map, envs] : {std::pair<std::string, int>{"open_room", 16}, {"random", 3}}) {
    SCOPED_TRACE(map);
    EnvConfig cfg;
    cfg.map = map;
    if (map == "random") cfg.pool_size = 5;
    VecEnv env(cfg, envs, 1);
    const GridMap m = map == "random" ? random_map(cfg.random_height, cfg.random_width, cfg.obstacle_density, 1, 0)
                                      : resolve_map(map);
    const EnvMemory e = estimate_env_memory(cfg, envs, m.height, m.width);
    EXPECT_GT(e.pool, 0);
    EXPECT_NEAR(static_cast<double>(e.total()), static_cast<double>(env.memory_bytes()), 0.02 * env.memory_bytes());
  }
}

// A map too large for memory is refused before anything is allocated, with the estimate (it
// used to fail inside an allocation, or be killed by the kernel).
TEST(VecEnvMemory, AnEnvTooLargeForMemoryIsRefusedWithTheEstimate) {
  EnvConfig cfg;
  cfg.map = "random";
  cfg.random_height = cfg.random_width = 1024;
  cfg.pool_size = 1;
  const int envs = 1 << 20;  // 1M envs of 1024 x 1024 penalty maps: terabytes
  const EnvMemory e = estimate_env_memory(cfg, envs, 1024, 1024);
  ASSERT_GT(e.total(), int64_t{1} << 42);
  const int64_t free = free_memory_bytes(false, 0);
  ASSERT_GT(free, 0) << "no MemAvailable in /proc/meminfo";
  const std::string msg = testing::error_of([&] { VecEnv env(cfg, envs, 1); });
  for (const char* part : {"VecEnv", "1024 x 1024 map", "1048576 envs", "needs about", "GB", "the host has", "num_envs"}) {
    EXPECT_NE(msg.find(part), std::string::npos) << part << " not in: " << msg;
  }
}

}  // namespace galopp
