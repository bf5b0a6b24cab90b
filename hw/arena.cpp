#include "hw/arena.h"

#include <algorithm>
#include <cmath>

#include "common/errors.h"

namespace galopp::hw {

namespace {

void require(bool ok, const std::string& where, const std::string& what) {
  if (!ok) throw ValueError(where + ": " + what);
}

std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

}  // namespace

void ArenaConfig::validate(int num_drones, const std::string& where) const {
  for (auto [name, v] :
       {std::pair<const char*, double>{"size_x_m", size_x_m}, {"size_y_m", size_y_m}, {"size_z_m", size_z_m}})
    require(std::isfinite(v) && v > 0 && v <= 100, where,
            std::string(name) + " = " + num(v) + ", expected in (0, 100] m");
  require(origin_m.allFinite(), where, "origin_m must be finite");
  require(rows >= 1 && cols >= 1, where,
          "grid " + std::to_string(rows) + " x " + std::to_string(cols) + ", expected >= 1 x 1");
  require(std::isfinite(geofence_margin_m) && geofence_margin_m >= 0 &&
              2 * geofence_margin_m < std::min(size_x_m, size_y_m),
          where, "geofence_margin_m = " + num(geofence_margin_m) + ", expected >= 0 and under half the arena's width");
  require(std::isfinite(separation_xy_m) && separation_xy_m > 0, where,
          "separation_xy_m = " + num(separation_xy_m) + ", expected > 0");
  require(std::isfinite(separation_z_m) && separation_z_m > 0, where,
          "separation_z_m = " + num(separation_z_m) + ", expected > 0");
  require(std::isfinite(flight_height_m) && flight_height_m >= 0.2, where,
          "flight_height_m = " + num(flight_height_m) + ", expected >= 0.2 m (out of the ground effect)");
  require(std::isfinite(layer_step_m) && layer_step_m >= 0, where,
          "layer_step_m = " + num(layer_step_m) + ", expected >= 0");
  const double top = flight_height_m + std::max(0, num_drones - 1) * layer_step_m;
  require(top <= size_z_m - geofence_margin_m, where,
          "the top layer (drone " + std::to_string(num_drones - 1) + ") flies at " + num(top) +
              " m, above the geofence's ceiling at " + num(size_z_m - geofence_margin_m) +
              " m: lower flight_height_m or layer_step_m");
}

Arena::Arena(const ArenaConfig& cfg) : cfg_(cfg) {
  const Eigen::Vector3d m(cfg.geofence_margin_m, cfg.geofence_margin_m, cfg.geofence_margin_m);
  fence_lo_ = cfg.origin_m + m;
  fence_lo_.z() = cfg.origin_m.z() - cfg.geofence_margin_m;  // open to the ground
  fence_hi_ = cfg.origin_m + Eigen::Vector3d(cfg.size_x_m, cfg.size_y_m, cfg.size_z_m) - m;
}

Eigen::Vector3d Arena::cell_to_world(const Cell& cell, int drone) const {
  return cfg_.origin_m +
         Eigen::Vector3d((cell.c + 0.5) * cell_x_m(), cfg_.size_y_m - (cell.r + 0.5) * cell_y_m(), height_m(drone));
}

Cell Arena::snap(const Eigen::Vector3d& p) const {
  const Eigen::Vector3d q = p - cfg_.origin_m;
  const int c = static_cast<int>(std::floor(q.x() / cell_x_m()));
  const int r = static_cast<int>(std::floor((cfg_.size_y_m - q.y()) / cell_y_m()));
  return Cell{std::clamp(r, 0, cfg_.rows - 1), std::clamp(c, 0, cfg_.cols - 1)};
}

double Arena::snap_error_m(const Eigen::Vector3d& p) const {
  const Eigen::Vector3d centre = cell_to_world(snap(p), 0);
  return (p - centre).head<2>().norm();
}

bool Arena::inside_geofence(const Eigen::Vector3d& p) const {
  return p.allFinite() && (p.array() >= fence_lo_.array()).all() && (p.array() <= fence_hi_.array()).all();
}

double Arena::outside_geofence_m(const Eigen::Vector3d& p) const {
  if (!p.allFinite()) return INFINITY;
  const Eigen::Vector3d below = (fence_lo_ - p).cwiseMax(0.0), above = (p - fence_hi_).cwiseMax(0.0);
  return (below + above).norm();
}

double Arena::separation(const Eigen::Vector3d& a, const Eigen::Vector3d& b) const {
  const Eigen::Vector3d d = a - b;
  const Eigen::Vector3d scaled(d.x() / cfg_.separation_xy_m, d.y() / cfg_.separation_xy_m, d.z() / cfg_.separation_z_m);
  return scaled.norm();
}

double Arena::min_separation_on_moves(const Eigen::Vector3d& a0, const Eigen::Vector3d& b0, const Eigen::Vector3d& a1,
                                      const Eigen::Vector3d& b1) const {
  // Relative position d(s) = (a0 - a1) + s ((b0 - a0) - (b1 - a1)), in the scaled metric a
  // quadratic in s: its minimum on [0, 1] is at the clamped vertex.
  const Eigen::Vector3d w(1 / cfg_.separation_xy_m, 1 / cfg_.separation_xy_m, 1 / cfg_.separation_z_m);
  const Eigen::Vector3d d0 = (a0 - a1).cwiseProduct(w);
  const Eigen::Vector3d v = ((b0 - a0) - (b1 - a1)).cwiseProduct(w);
  const double vv = v.squaredNorm();
  const double s = vv > 0 ? std::clamp(-d0.dot(v) / vv, 0.0, 1.0) : 0.0;
  return (d0 + s * v).norm();
}

}  // namespace galopp::hw
