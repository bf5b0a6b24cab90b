// Arena geometry: hand-computed cell centres, snapping, geofence and separation.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "hw/arena.h"
#include "common/errors.h"

namespace galopp::hw {
namespace {

TEST(Arena, CellCentresOfThePapersArena) {
  Arena a{ArenaConfig{}};  // 3.5 x 3.0 m over 30 x 30: cells 0.11667 x 0.1 m
  EXPECT_NEAR(a.cell_x_m(), 3.5 / 30, 1e-12);
  EXPECT_NEAR(a.cell_y_m(), 0.1, 1e-12);
  // Row 0 is the +y edge; column 0 the -x edge.
  const Eigen::Vector3d p00 = a.cell_to_world({0, 0}, 0);
  EXPECT_NEAR(p00.x(), 3.5 / 60, 1e-12);
  EXPECT_NEAR(p00.y(), 2.95, 1e-12);
  EXPECT_NEAR(p00.z(), 0.5, 1e-12);
  const Eigen::Vector3d p = a.cell_to_world({29, 29}, 2);
  EXPECT_NEAR(p.x(), 3.5 - 3.5 / 60, 1e-12);
  EXPECT_NEAR(p.y(), 0.05, 1e-12);
  EXPECT_NEAR(p.z(), 1.5, 1e-12);  // layer 2: 0.5 + 2 * 0.5
}

TEST(Arena, OriginShiftsEverything) {
  ArenaConfig cfg;
  cfg.origin_m = {-1.75, -1.5, 0};  // a Lighthouse frame centred on the arena
  Arena a{cfg};
  const Eigen::Vector3d p = a.cell_to_world({15, 15}, 0);
  EXPECT_NEAR(p.x(), -1.75 + 15.5 * 3.5 / 30, 1e-12);
  EXPECT_NEAR(p.y(), -1.5 + 3.0 - 15.5 * 0.1, 1e-12);
  EXPECT_EQ(a.snap(p), (Cell{15, 15}));
}

TEST(Arena, SnapInvertsCellToWorldAndClamps) {
  Arena a{ArenaConfig{}};
  for (int r = 0; r < 30; ++r)
    for (int c = 0; c < 30; ++c) {
      EXPECT_EQ(a.snap(a.cell_to_world({r, c}, 1)), (Cell{r, c}));
      EXPECT_NEAR(a.snap_error_m(a.cell_to_world({r, c}, 1)), 0, 1e-9);
    }
  // 4 cm off the centre of (10, 10) in +x stays in the cell (half width 5.8 cm).
  EXPECT_EQ(a.snap(a.cell_to_world({10, 10}, 0) + Eigen::Vector3d(0.04, 0, 0)), (Cell{10, 10}));
  EXPECT_EQ(a.snap(a.cell_to_world({10, 10}, 0) + Eigen::Vector3d(0.07, 0, 0)), (Cell{10, 11}));
  // +y is up the rows.
  EXPECT_EQ(a.snap(a.cell_to_world({10, 10}, 0) + Eigen::Vector3d(0, 0.1, 0)), (Cell{9, 10}));
  EXPECT_EQ(a.snap({-0.3, 5.0, 1.0}), (Cell{0, 0}));
  EXPECT_EQ(a.snap({9.0, -1.0, 1.0}), (Cell{29, 29}));
}

TEST(Arena, Geofence) {
  Arena a{ArenaConfig{}};  // margin 0.03 m
  EXPECT_TRUE(a.inside_geofence({1.0, 1.0, 1.0}));
  EXPECT_TRUE(a.inside_geofence({1.0, 1.0, 0.0}));  // the ground: take-off and landing
  EXPECT_FALSE(a.inside_geofence({0.02, 1.0, 1.0}));
  EXPECT_FALSE(a.inside_geofence({3.48, 1.0, 1.0}));
  EXPECT_FALSE(a.inside_geofence({1.0, 2.98, 1.0}));
  EXPECT_FALSE(a.inside_geofence({1.0, 1.0, 1.98}));
  EXPECT_FALSE(a.inside_geofence({NAN, 1.0, 1.0}));
  EXPECT_EQ(a.outside_geofence_m({1.0, 1.0, 1.0}), 0.0);
  EXPECT_NEAR(a.outside_geofence_m({-0.97, 1.0, 1.0}), 1.0, 1e-12);              // 1 m beyond x = 0.03
  EXPECT_NEAR(a.outside_geofence_m({3.47 + 0.3, 2.97 + 0.4, 1.0}), 0.5, 1e-12);  // a corner: 3-4-5
  EXPECT_TRUE(std::isinf(a.outside_geofence_m({NAN, 0, 0})));
  // Every cell centre of every layer of 3 drones is inside with the default margin.
  for (int r = 0; r < 30; ++r)
    for (int c = 0; c < 30; ++c)
      for (int d = 0; d < 3; ++d) EXPECT_TRUE(a.inside_geofence(a.cell_to_world({r, c}, d)));
}

TEST(Arena, ValidateNamesTheField) {
  ArenaConfig cfg;
  EXPECT_NO_THROW(cfg.validate(3, "test"));
  try {
    cfg.validate(4, "arena.yaml");  // layers 0.5, 1.0, 1.5, 2.0 > ceiling 1.97
    FAIL();
  } catch (const ValueError& e) {
    EXPECT_NE(std::string(e.what()).find("arena.yaml"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("drone 3"), std::string::npos);
  }
  cfg.size_x_m = -1;
  EXPECT_THROW(cfg.validate(1, "t"), ValueError);
  cfg = ArenaConfig{};
  cfg.flight_height_m = 0.1;
  EXPECT_THROW(cfg.validate(1, "t"), ValueError);
}

TEST(Arena, SeparationEllipsoid) {
  Arena a{ArenaConfig{}};  // r_xy 0.25, r_z 0.45
  EXPECT_NEAR(a.separation({0, 0, 0}, {0.25, 0, 0}), 1.0, 1e-12);
  EXPECT_NEAR(a.separation({0, 0, 0}, {0, 0, 0.45}), 1.0, 1e-12);
  // Same cell, adjacent layers (0.5 m apart): separated.
  EXPECT_GT(a.separation(a.cell_to_world({3, 3}, 0), a.cell_to_world({3, 3}, 1)), 1.0);
  // Same layer, neighbouring cells: a conflict.
  EXPECT_LT(a.separation(a.cell_to_world({3, 3}, 0), a.cell_to_world({3, 4}, 0)), 1.0);
}

TEST(Arena, ClosestApproachOfSimultaneousMoves) {
  Arena a{ArenaConfig{}};
  // Head-on swap at the same height: they meet half way.
  EXPECT_NEAR(a.min_separation_on_moves({0, 0, 1}, {1, 0, 1}, {1, 0, 1}, {0, 0, 1}), 0.0, 1e-12);
  // Parallel moves 0.5 m apart: constant 2.0.
  EXPECT_NEAR(a.min_separation_on_moves({0, 0, 1}, {1, 0, 1}, {0, 0.5, 1}, {1, 0.5, 1}), 2.0, 1e-12);
  // Crossing at different heights 0.5 m apart: the vertical term alone, 0.5 / 0.45.
  EXPECT_NEAR(a.min_separation_on_moves({0, 0, 1}, {1, 1, 1}, {1, 0, 1.5}, {0, 1, 1.5}), 0.5 / 0.45, 1e-12);
  // The closed form equals a dense sampling of s on random moves.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0, 2);
  for (int k = 0; k < 200; ++k) {
    Eigen::Vector3d a0(u(rng), u(rng), u(rng)), b0(u(rng), u(rng), u(rng)), a1(u(rng), u(rng), u(rng)),
        b1(u(rng), u(rng), u(rng));
    double best = 1e9;
    for (int i = 0; i <= 10000; ++i) {
      const double s = i / 10000.0;
      best = std::min(best, a.separation(a0 + s * (b0 - a0), a1 + s * (b1 - a1)));
    }
    EXPECT_NEAR(a.min_separation_on_moves(a0, b0, a1, b1), best, 1e-4);
    EXPECT_LE(a.min_separation_on_moves(a0, b0, a1, b1), best + 1e-12);
  }
}

}  // namespace
}  // namespace galopp::hw
