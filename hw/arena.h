// The flying arena: the simulator's H x W grid laid over a box of real space, and the
// geometry the executor's safety checks need (geofence, separation, closest approach).
//
// Frames. World (metres): the positioning system's frame (Lighthouse / mocap), z up.
// Grid: cell (r, c) of SPEC 1, row 0 at the top. The grid covers the arena's floor
// rectangle [origin.x, origin.x + size_x] x [origin.y, origin.y + size_y]: column c grows
// with +x, row r grows with -y (row 0 is the far, +y edge, as the map file is drawn), so
//     x = origin.x + (c + 0.5) * size_x / W,   y = origin.y + size_y - (r + 0.5) * size_y / H.
// Drone i flies at height_m(i) = flight_height_m + i * layer_step_m: with a layer step
// above the vertical separation radius, drones may share a grid cell (the simulator allows
// it, SPEC 2) and stay apart.
#pragma once

#include <Eigen/Core>

#include <array>
#include <string>
#include <vector>

namespace galopp::hw {

struct ArenaConfig {
  double size_x_m = 3.5, size_y_m = 3.0, size_z_m = 2.0;  // the paper's arena
  Eigen::Vector3d origin_m = Eigen::Vector3d::Zero();     // world position of the floor's min corner
  int rows = 30, cols = 30;                               // the env's H x W
  double flight_height_m = 0.5;                           // drone 0's altitude
  double layer_step_m = 0.5;                              // drone i flies layer_step_m * i higher
  // Geofence: the arena box shrunk by this margin on every side (the ceiling included);
  // the floor side is open down to the ground for take-off and landing.
  double geofence_margin_m = 0.03;  // under half a cell: every cell centre stays inside
  // Separation: two drones conflict when ((dx^2 + dy^2) / r_xy^2 + dz^2 / r_z^2) < 1, an
  // ellipsoid taller than wide because of the downwash under a Crazyflie.
  double separation_xy_m = 0.25, separation_z_m = 0.45;

  // Validates every field and that num_drones layers fit under the geofence's ceiling;
  // `where` names the source in the message.
  void validate(int num_drones, const std::string& where) const;
};

struct Cell {
  int r = 0, c = 0;
  bool operator==(const Cell& o) const { return r == o.r && c == o.c; }
  bool operator!=(const Cell& o) const { return !(*this == o); }
};

class Arena {
 public:
  Arena() : Arena(ArenaConfig{}) {}
  explicit Arena(const ArenaConfig& cfg);
  const ArenaConfig& config() const { return cfg_; }

  double cell_x_m() const { return cfg_.size_x_m / cfg_.cols; }
  double cell_y_m() const { return cfg_.size_y_m / cfg_.rows; }
  double height_m(int drone) const { return cfg_.flight_height_m + drone * cfg_.layer_step_m; }

  // Centre of cell (r, c) at drone `drone`'s altitude.
  Eigen::Vector3d cell_to_world(const Cell& cell, int drone) const;
  // The cell under a measured position, clamped to the grid (a drone a hair outside the
  // floor rectangle snaps to the border cell; the geofence, not the snap, judges it).
  Cell snap(const Eigen::Vector3d& p) const;
  // Distance from the position to its snapped cell's centre in the floor plane.
  double snap_error_m(const Eigen::Vector3d& p) const;

  bool inside_grid(const Cell& c) const { return c.r >= 0 && c.r < cfg_.rows && c.c >= 0 && c.c < cfg_.cols; }
  // Inside the geofence box (floor side open down to z = 0 minus the margin).
  bool inside_geofence(const Eigen::Vector3d& p) const;
  // How far outside the geofence box a position is (0 inside; infinity for NaN).
  double outside_geofence_m(const Eigen::Vector3d& p) const;
  // Ellipsoidal separation metric: < 1 is a conflict.
  double separation(const Eigen::Vector3d& a, const Eigen::Vector3d& b) const;
  // Drones i moving a[i] -> b[i] on a common time law s(t) in [0, 1] (every go_to of a
  // round has the same duration, so the firmware's planner moves all on the same s):
  // the minimum over s of the separation metric between two of them, in closed form.
  double min_separation_on_moves(const Eigen::Vector3d& a0, const Eigen::Vector3d& b0, const Eigen::Vector3d& a1,
                                 const Eigen::Vector3d& b1) const;

 private:
  ArenaConfig cfg_;
  Eigen::Vector3d fence_lo_, fence_hi_;
};

}  // namespace galopp::hw
