// Hand-computed cases for each rule of kernels/rules.h (SPEC 2-6, 8, 11).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "kernels/rules.h"

namespace galopp {
namespace {

// Obstacle grid from rows of '#'/'.'.
struct Grid {
  int H, W;
  std::vector<uint8_t> o;
  explicit Grid(const std::vector<std::string>& rows)
      : H(static_cast<int>(rows.size())), W(static_cast<int>(rows[0].size())) {
    for (const auto& r : rows) {
      for (char ch : r) o.push_back(ch == '#');
    }
  }
};

TEST(Philox, MatchesRandom123KnownAnswers) {
  // Known-answer vectors of Philox4x32-10 from the Random123 distribution (kat_vectors).
  U4 a = philox4x32_10(U4{0, 0, 0, 0}, 0, 0);
  EXPECT_EQ(a.x, 0x6627e8d5u);
  EXPECT_EQ(a.y, 0xe169c58du);
  EXPECT_EQ(a.z, 0xbc57ac4cu);
  EXPECT_EQ(a.w, 0x9b00dbd8u);
  U4 b = philox4x32_10(U4{0xffffffffu, 0xffffffffu, 0xffffffffu, 0xffffffffu}, 0xffffffffu, 0xffffffffu);
  EXPECT_EQ(b.x, 0x408f276du);
  EXPECT_EQ(b.y, 0x41c83b0eu);
  EXPECT_EQ(b.z, 0xa20bc7c6u);
  EXPECT_EQ(b.w, 0x6d5451fdu);
  U4 c = philox4x32_10(U4{0x243f6a88u, 0x85a308d3u, 0x13198a2eu, 0x03707344u}, 0xa4093822u, 0x299f31d0u);
  EXPECT_EQ(c.x, 0xd16cfe09u);
  EXPECT_EQ(c.y, 0x94fdccebu);
  EXPECT_EQ(c.z, 0x5001e420u);
  EXPECT_EQ(c.w, 0x24126ea1u);
}

TEST(Philox, StreamsAreAddressedByEveryField) {
  const U4 base = random_bits(7, 1, 2, 3, 4, kPurposeKalman);
  const U4 same = random_bits(7, 1, 2, 3, 4, kPurposeKalman);
  EXPECT_EQ(base.x, same.x);
  EXPECT_NE(base.x, random_bits(8, 1, 2, 3, 4, kPurposeKalman).x);
  EXPECT_NE(base.x, random_bits(7, 9, 2, 3, 4, kPurposeKalman).x);
  EXPECT_NE(base.x, random_bits(7, 1, 9, 3, 4, kPurposeKalman).x);
  EXPECT_NE(base.x, random_bits(7, 1, 2, 9, 4, kPurposeKalman).x);
  EXPECT_NE(base.x, random_bits(7, 1, 2, 3, 9, kPurposeKalman).x);
  EXPECT_NE(base.x, random_bits(7, 1, 2, 3, 4, kPurposeRS).x);
  EXPECT_NE(base.x, random_bits(7ull << 32, 1, 2, 3, 4, kPurposeKalman).x);  // high key word
}

TEST(Philox, UniformIndexCoversRangeEvenly) {
  std::vector<int> counts(5, 0);
  for (uint32_t k = 0; k < 50000; ++k) ++counts[uniform_index(random_bits(1, k, 0, 0, 0, kPurposeRS).x, 5)];
  for (int c : counts) EXPECT_NEAR(c, 10000, 400);
  EXPECT_EQ(uniform_index(0xFFFFFFFFu, 5), 4u);
  EXPECT_EQ(uniform_index(0u, 5), 0u);
}

TEST(Philox, BoxMullerGivesStandardNormals) {
  double sum = 0, sq = 0;
  const int n = 40000;
  for (int k = 0; k < n / 2; ++k) {
    const U4 b = random_bits(3, k, 0, 0, 0, kPurposeKalman);
    float a, c;
    box_muller(b.x, b.y, &a, &c);
    sum += a + c;
    sq += a * a + c * c;
  }
  EXPECT_NEAR(sum / n, 0.0, 0.03);
  EXPECT_NEAR(sq / n, 1.0, 0.03);
}

TEST(Moves, FreeMovesAndBlockedMovesStay) {
  Grid g({"...", ".#.", "..."});
  int r, c;
  moved_cell(g.o.data(), g.H, g.W, 0, 0, 0, &r, &c);  // stay
  EXPECT_EQ(r, 0);
  EXPECT_EQ(c, 0);
  moved_cell(g.o.data(), g.H, g.W, 1, 0, 0, &r, &c);  // up: off the grid
  EXPECT_EQ(r, 0);
  EXPECT_EQ(c, 0);
  moved_cell(g.o.data(), g.H, g.W, 3, 0, 0, &r, &c);  // left: off the grid
  EXPECT_EQ(r, 0);
  EXPECT_EQ(c, 0);
  moved_cell(g.o.data(), g.H, g.W, 2, 0, 0, &r, &c);  // down
  EXPECT_EQ(r, 1);
  EXPECT_EQ(c, 0);
  moved_cell(g.o.data(), g.H, g.W, 4, 0, 0, &r, &c);  // right
  EXPECT_EQ(r, 0);
  EXPECT_EQ(c, 1);
  moved_cell(g.o.data(), g.H, g.W, 4, 1, 0, &r, &c);  // right into the obstacle
  EXPECT_EQ(r, 1);
  EXPECT_EQ(c, 0);
  moved_cell(g.o.data(), g.H, g.W, 2, 0, 1, &r, &c);  // down into the obstacle
  EXPECT_EQ(r, 0);
  EXPECT_EQ(c, 1);
  moved_cell(g.o.data(), g.H, g.W, 2, 2, 2, &r, &c);  // down off the bottom
  EXPECT_EQ(r, 2);
  EXPECT_EQ(c, 2);
  moved_cell(g.o.data(), g.H, g.W, 4, 2, 2, &r, &c);  // right off the side
  EXPECT_EQ(r, 2);
  EXPECT_EQ(c, 2);
  EXPECT_FALSE(is_valid_action(-1));
  EXPECT_FALSE(is_valid_action(5));
  EXPECT_TRUE(is_valid_action(4));
}

TEST(Visibility, BlockedBehindAnObstacle) {
  Grid g({".....", "..#..", "....."});
  EXPECT_FALSE(visible(g.o.data(), g.W, 1, 0, 1, 4));  // straight through (1,2)
  EXPECT_TRUE(visible(g.o.data(), g.W, 1, 0, 1, 1));
  EXPECT_TRUE(visible(g.o.data(), g.W, 0, 0, 0, 4));                // along the free top row
  EXPECT_TRUE(visible(g.o.data(), g.W, 1, 0, 1, 2));                // the obstacle cell itself is "visible"...
  EXPECT_FALSE(in_fov(g.o.data(), g.H, g.W, 7, true, 1, 0, 1, 2));  // ...but never in the FOV
}

TEST(Visibility, PassesBetweenObstaclesTouchingAtACorner) {
  Grid g({"#.", ".#"});
  // Walk (1,0) -> (0,1) steps diagonally between (0,0) and (1,1): visible (SPEC 5).
  EXPECT_TRUE(visible(g.o.data(), g.W, 1, 0, 0, 1));
  EXPECT_TRUE(visible(g.o.data(), g.W, 0, 1, 1, 0));
}

TEST(Visibility, IsNotSymmetric) {
  // (0,0) -> (1,2) first steps along the row to (0,1); (1,2) -> (0,0) first steps to (1,1).
  Grid k({".#.", "..."});
  EXPECT_FALSE(visible(k.o.data(), k.W, 0, 0, 1, 2));  // passes (0,1), an obstacle
  EXPECT_TRUE(visible(k.o.data(), k.W, 1, 2, 0, 0));   // passes (1,1), free
}

TEST(Visibility, FovClipsAtTheGridEdgeAndRange) {
  Grid g({".....", ".....", "....."});
  const int l = 1;
  int count = 0;
  for (int r = -2; r < 5; ++r) {
    for (int c = -2; c < 7; ++c) count += in_fov(g.o.data(), g.H, g.W, l, true, 0, 0, r, c);
  }
  EXPECT_EQ(count, 4);  // (0,0),(0,1),(1,0),(1,1): the rest of the 3x3 window is off the grid
  EXPECT_FALSE(in_fov(g.o.data(), g.H, g.W, l, true, 0, 0, 0, 2));  // beyond l
  EXPECT_TRUE(in_fov(g.o.data(), g.H, g.W, 2, true, 0, 0, 2, 2));
}

TEST(Visibility, FovTableAgreesWithInFov) {
  Grid g({"..........", "...##.....", "..#....#..", "......#...", ".#........", "....#....."});
  for (bool los : {true, false}) {
    for (int l : {1, 2, 3}) {
      std::vector<uint32_t> mask(fov_words(2 * l + 1));
      for (int pr = 0; pr < g.H; ++pr) {
        for (int pc = 0; pc < g.W; ++pc) {
          fov_mask(g.o.data(), g.H, g.W, l, los, pr, pc, mask.data());
          for (int dr = -l - 1; dr <= l + 1; ++dr) {
            for (int dc = -l - 1; dc <= l + 1; ++dc) {
              ASSERT_EQ(fov_test(mask.data(), l, dr, dc),
                        in_fov(g.o.data(), g.H, g.W, l, los, pr, pc, pr + dr, pc + dc))
                  << "p=(" << pr << "," << pc << ") d=(" << dr << "," << dc << ") l=" << l << " los=" << los;
            }
          }
        }
      }
    }
  }
}

TEST(Graph, AdjacencyIsEuclideanWithinRho) {
  const int32_t pos[] = {0, 0, 3, 4, 6, 8};  // distances 5 and 5, 10
  EXPECT_EQ(adjacency_row(pos, 3, 0, 25), 0b010u);
  EXPECT_EQ(adjacency_row(pos, 3, 1, 25), 0b101u);
  EXPECT_EQ(adjacency_row(pos, 3, 0, 24), 0u);
  EXPECT_EQ(adjacency_row(pos, 3, 0, 100), 0b110u);
}

TEST(Graph, MultiHopLocalization) {
  // Anchor 0 at col 0; auxiliaries at cols 2, 4, 6 (chain with rho = 2) and one at col 20.
  const int32_t pos[] = {0, 0, 0, 2, 0, 4, 0, 6, 0, 20};
  const uint32_t loc = localized_mask(pos, 5, 0b1u, 4);
  EXPECT_EQ(loc, 0b01111u);
  // Break the chain in the middle: agents beyond the gap lose localization.
  const int32_t broken[] = {0, 0, 0, 2, 0, 5, 0, 7, 0, 20};
  EXPECT_EQ(localized_mask(broken, 5, 0b1u, 4), 0b00011u);
  // Second anchor at the far end localizes its own component.
  EXPECT_EQ(localized_mask(broken, 5, 0b10001u, 4), 0b10011u);
  uint32_t adj[5];
  for (int i = 0; i < 5; ++i) adj[i] = adjacency_row(pos, 5, i, 4);
  EXPECT_EQ(component_of(adj, 5, 3), 0b01111u);
  EXPECT_EQ(component_of(adj, 5, 4), 0b10000u);
}

TEST(Kalman, DisconnectedGrowsCovarianceAndDeadReckons) {
  float mu[2] = {5.0f, 5.0f}, S[4] = {0, 0, 0, 0};
  kalman_step(mu, S, 1, 0, false, 6, 5, 0.0f, 0.0f, 0.0f, 0.0f);
  EXPECT_FLOAT_EQ(mu[0], 6.0f);
  EXPECT_FLOAT_EQ(mu[1], 5.0f);
  EXPECT_FLOAT_EQ(S[0], 0.5f);
  EXPECT_FLOAT_EQ(S[3], 0.5f);
  EXPECT_FLOAT_EQ(S[1], 0.0f);
  kalman_step(mu, S, 0, -1, false, 6, 4, 0.25f, -0.5f, 0.0f, 0.0f);
  EXPECT_FLOAT_EQ(mu[0], 6.25f);
  EXPECT_FLOAT_EQ(mu[1], 3.5f);
  EXPECT_FLOAT_EQ(S[0], 1.0f);
  kalman_step(mu, S, 0, 0, false, 6, 4, 0.0f, 0.0f, 0.0f, 0.0f);
  EXPECT_FLOAT_EQ(S[0], 1.5f);
  EXPECT_FLOAT_EQ(S[3], 1.5f);
}

TEST(Kalman, ConnectedUpdatePullsToTheMeasurement) {
  // After 3 disconnected steps: S = 1.5 I, mu off by (0.25, -0.5).
  float mu[2] = {6.25f, 3.5f}, S[4] = {1.5f, 0, 0, 1.5f};
  // Localized step, u = 0, no process noise, measurement noise (0.01, 0).
  kalman_step(mu, S, 0, 0, true, 6, 4, 0.0f, 0.0f, 0.01f, 0.0f);
  // Sigma_bar = 2.0; K = 2 / 2.0001; mu = mb + K (z - mb).
  const double k = 2.0 / 2.0001;
  EXPECT_NEAR(mu[0], 6.25 + k * (6.01 - 6.25), 1e-5);
  EXPECT_NEAR(mu[1], 3.5 + k * (4.0 - 3.5), 1e-5);
  // Sigma = Q (Sbar + Q)^-1 Sbar = 1e-4 * 2 / 2.0001.
  EXPECT_NEAR(S[0], 1e-4 * 2.0 / 2.0001, 1e-10);
  EXPECT_NEAR(S[3], 1e-4 * 2.0 / 2.0001, 1e-10);
  EXPECT_EQ(S[1], 0.0f);
  // Next localized step from that covariance: Sbar = 0.5 + 9.9995e-5.
  const double s0 = 1e-4 * 2.0 / 2.0001, sb = s0 + 0.5;
  kalman_step(mu, S, 1, 0, true, 7, 4, 0.0f, 0.0f, 0.0f, 0.0f);
  EXPECT_NEAR(S[0], 1e-4 * sb / (sb + 1e-4), 1e-10);
  EXPECT_GT(S[0], 0.0f);
}

TEST(Penalty, DecayCapAndStaleness) {
  EXPECT_EQ(decayed(0.0f, 1.0f, 400.0f), -1.0f);
  EXPECT_EQ(decayed(-399.0f, 1.0f, 400.0f), -400.0f);
  EXPECT_EQ(decayed(-400.0f, 1.0f, 400.0f), -400.0f);
  EXPECT_EQ(decayed(-399.5f, 1.0f, 400.0f), -400.0f);
  EXPECT_EQ(decayed(-1.0f, 2.5f, 400.0f), -3.5f);
  EXPECT_EQ(staleness(-200.0f, 400.0f), 0.5f);
  EXPECT_FALSE(std::signbit(staleness(0.0f, 400.0f)));
  EXPECT_FALSE(std::signbit(staleness(-0.0f, 400.0f)));
  EXPECT_EQ(staleness(-400.0f, 400.0f), 1.0f);
}

// SPEC 8, channel 1. most_taps: the most source cells that one destination interval
// [i s/d, (i+1) s/d) overlaps by more than OpenCV's 1e-3, counted by hand (e.g. 23 -> 7,
// scale 3.286: [9.857, 13.143) meets cells 9..13, five taps; 48 -> 15, scale 3.2: every
// interval meets four cells, one fewer than the bound ceil(3.2) + 1).
TEST(InterArea, TapsSumToOneAndCoverTheSource) {
  struct Case {
    int s, d, most_taps;
  };
  for (const Case& k : std::vector<Case>{
           {30, 15, 2}, {30, 11, 4}, {30, 13, 4}, {17, 7, 4}, {23, 7, 5}, {64, 15, 6}, {48, 15, 4}, {15, 15, 1}}) {
    const int s = k.s, d = k.d;
    std::vector<AreaTap> taps;
    const int mt = area_tap_table(s, d, &taps);
    EXPECT_EQ(mt, k.most_taps) << s << "->" << d;
    EXPECT_GE(area_tap_bound(s, d), k.most_taps) << s << "->" << d;
    std::vector<double> cover(s, 0.0);
    for (int i = 0; i < d; ++i) {
      double sum = 0;
      for (int k = 0; k < mt; ++k) {
        sum += taps[i * mt + k].weight;
        if (taps[i * mt + k].weight > 0) {
          ASSERT_GE(taps[i * mt + k].src, 0);
          ASSERT_LT(taps[i * mt + k].src, s);
          cover[taps[i * mt + k].src] += taps[i * mt + k].weight * s / d;
        }
      }
      EXPECT_NEAR(sum, 1.0, 1e-6) << s << "->" << d << " index " << i;
    }
    for (int x = 0; x < s; ++x) EXPECT_NEAR(cover[x], 1.0, 1e-5) << s << "->" << d << " src " << x;
  }
}

// SPEC 8, channel 1: the weight of source cell x in destination index i is INTER_AREA's,
// overlap([x, x + 1), [i s/d, (i+1) s/d)) / (s/d), zero below OpenCV's 1e-3 overlap.
TEST(InterArea, TapWeightsAreTheOverlapsOverTheScale) {
  // By hand, 30 -> 11 (scale 30/11): index 0 covers [0, 2.727): cells 0, 1 whole, 0.727 of
  // cell 2: weights 11/30, 11/30, 8/30. Index 1 covers [2.727, 5.455): 3/30, 11/30, 11/30, 5/30.
  std::vector<AreaTap> t;
  const int mt = area_tap_table(30, 11, &t);
  ASSERT_EQ(mt, 4);
  const int src0[] = {0, 1, 2}, src1[] = {2, 3, 4, 5};
  const double w0[] = {11.0 / 30, 11.0 / 30, 8.0 / 30}, w1[] = {3.0 / 30, 11.0 / 30, 11.0 / 30, 5.0 / 30};
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(t[k].src, src0[k]);
    EXPECT_NEAR(t[k].weight, w0[k], 1e-6);
  }
  EXPECT_EQ(t[3].weight, 0.0f);  // index 0 uses three of the four taps
  for (int k = 0; k < 4; ++k) {
    EXPECT_EQ(t[mt + k].src, src1[k]);
    EXPECT_NEAR(t[mt + k].weight, w1[k], 1e-6);
  }
  // More sizes (12 -> 9 is Observations.WindowAsWideAsTheMap), against the overlap formula.
  for (auto [s, d] : std::vector<std::pair<int, int>>{{30, 15}, {30, 11}, {17, 7}, {23, 7}, {64, 15}, {12, 9}}) {
    std::vector<AreaTap> taps;
    const int n = area_tap_table(s, d, &taps);
    const double scale = static_cast<double>(s) / d;
    for (int i = 0; i < d; ++i) {
      std::vector<double> got(s, 0.0);
      for (int k = 0; k < n; ++k) {
        if (taps[i * n + k].weight > 0) got[taps[i * n + k].src] += taps[i * n + k].weight;
      }
      for (int x = 0; x < s; ++x) {
        const double overlap = std::min<double>(x + 1, (i + 1) * scale) - std::max<double>(x, i * scale);
        const double want = overlap > 1e-3 ? overlap / scale : 0.0;
        EXPECT_NEAR(got[x], want, 1e-6) << s << "->" << d << " index " << i << " src " << x;
      }
    }
  }
}

}  // namespace
}  // namespace galopp
