#include "vecenv/config.h"

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <utility>

#include "common/config_keys.h"
#include "common/errors.h"

namespace galopp {
namespace {

using config::bad_value;
using config::check_range;
using config::where;

const std::vector<config::Key<EnvConfig>>& key_specs() {
  static const std::vector<config::Key<EnvConfig>> specs = {
      GALOPP_KEY_STRING(EnvConfig, map),
      GALOPP_KEY_INT(EnvConfig, random_height),
      GALOPP_KEY_INT(EnvConfig, random_width),
      GALOPP_KEY_DOUBLE(EnvConfig, obstacle_density),
      GALOPP_KEY_INT(EnvConfig, room_side_min),
      GALOPP_KEY_INT(EnvConfig, room_side_max),
      GALOPP_KEY_INT(EnvConfig, door_width),
      GALOPP_KEY_INT(EnvConfig, corridor_width),
      GALOPP_KEY_INT(EnvConfig, pool_size),
      GALOPP_KEY_INT(EnvConfig, num_agents),
      GALOPP_KEY_INT(EnvConfig, num_anchors),
      GALOPP_KEY_INT(EnvConfig, sensing_range),
      GALOPP_KEY_DOUBLE(EnvConfig, comm_range),
      GALOPP_KEY_BOOL(EnvConfig, line_of_sight),
      GALOPP_KEY_DOUBLE(EnvConfig, decay),
      GALOPP_KEY_DOUBLE(EnvConfig, rmax),
      GALOPP_KEY_CHOICE(EnvConfig, map_sharing, "decentralized", "centralized"),
      GALOPP_KEY_INT(EnvConfig, episode_length),
      GALOPP_KEY_CHOICE(EnvConfig, spawn, "connected", "uniform"),
  };
  return specs;
}

}  // namespace

std::vector<std::string> EnvConfig::keys() {
  std::vector<std::string> out;
  for (const auto& k : key_specs()) out.push_back(k.name);
  return out;
}

void EnvConfig::set(const std::string& key, const std::string& value, const std::string& source) {
  config::set_key(key_specs(), *this, key, value, source, "env");
}

void EnvConfig::apply_overrides(const std::vector<std::string>& overrides, const std::string& source) {
  config::apply_overrides(*this, overrides, source);
}

int EnvConfig::comm_range_sq() const {
  // Squared cell distances are integers: d^2 <= rho^2 iff d^2 <= floor(rho^2).
  return static_cast<int>(std::floor(comm_range * comm_range));
}

void EnvConfig::validate(const std::string& source) const {
  if (map.empty()) bad_value("map", map, "a map name, a map file, 'random' or 'rooms'", source);
  check_range("random_height", random_height, 3, 1024, source);
  check_range("random_width", random_width, 3, 1024, source);
  check_range("obstacle_density", obstacle_density, 0.05, 0.40, source);
  // Floor plans: a side longer than room_side_max is split by a wall into two rooms of at
  // least room_side_min, and a door fits the shortest side.
  check_range("room_side_min", room_side_min, 2, 64, source);
  if (room_side_max < 2 * room_side_min + 1 || room_side_max > 256) {
    bad_value("room_side_max", std::to_string(room_side_max),
              "a value in [2 room_side_min + 1 = " + std::to_string(2 * room_side_min + 1) +
                  ", 256] (a longer side is split by a wall into two rooms of at least room_side_min)",
              source);
  }
  if (door_width < 1 || door_width > room_side_min) {
    bad_value("door_width", std::to_string(door_width),
              "a value in [1, room_side_min = " + std::to_string(room_side_min) + "]", source);
  }
  check_range("corridor_width", corridor_width, 1, 16, source);
  if (floor_plans()) {
    // The first corridor crosses the shorter side with a row of rooms on either side.
    const int need = 2 * room_side_min + corridor_width + 2;
    for (const auto& [key, side] :
         {std::pair<const char*, int>{"random_height", random_height}, {"random_width", random_width}}) {
      if (side < need) {
        bad_value(key, std::to_string(side),
                  "at least 2 room_side_min + corridor_width + 2 = " + std::to_string(need) +
                      " for map: rooms (a corridor with a row of rooms on either side)",
                  source);
      }
    }
  }
  check_range("pool_size", pool_size, 0, 1 << 20, source);
  check_range("num_agents", num_agents, 2, 32, source);
  check_range("num_anchors", num_anchors, 1, num_agents, source);
  check_range("sensing_range", sensing_range, 1, 64, source);
  check_range("comm_range", comm_range, 0.0, 4096.0, source);
  check_range("decay", decay, 1e-6, 1e6, source);
  check_range("rmax", rmax, 1e-6, 1e7, source);
  check_range("episode_length", episode_length, 1, 1 << 30, source);
}

EnvConfig EnvConfig::from_yaml_string(const std::string& text_in, const std::string& source) {
  EnvConfig cfg;
  for (const auto& [key, value] : config::yaml_sections(text_in, source, keys()).env) cfg.set(key, value, source);
  cfg.validate(source);
  return cfg;
}

EnvConfig EnvConfig::from_yaml_file(const std::string& path) {
  return from_yaml_string(config::read_text_file(path, "config file"), path);
}

std::string EnvConfig::to_yaml(const std::string& indent) const { return config::to_yaml(key_specs(), *this, indent); }

}  // namespace galopp
