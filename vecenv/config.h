// EnvConfig: every parameter of SPEC.md with the paper's defaults. Loaded from YAML and from
// `key=value` overrides (the CLI's --set), validated at load: unknown keys and out-of-range
// values are errors naming the key, the value, the allowed range and the source.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace galopp {

struct EnvConfig {
  // World and maps (SPEC 1, 9).
  std::string map = "open_room";  // shipped map name, a map file (.txt/.pgm/.png), "random" or "rooms"
  int random_height = 30;         // size of generated maps (random, rooms)
  int random_width = 30;
  double obstacle_density = 0.2;  // target obstacle fraction of random maps, [0.05, 0.40]
  // Floor plans (map: rooms, vecenv/floor_plan.h), in cells, walls excluded.
  int room_side_min = 4;   // shortest side of a room, [2, 64]
  int room_side_max = 12;  // longest side of a room, [2 room_side_min + 1, 256]
  int door_width = 2;      // [1, room_side_min]
  int corridor_width = 2;  // [1, 16]
  int pool_size = 0;       // maps in the pool; 0: 1 for a fixed map, 1024 for generated maps
  // Team (SPEC 2).
  int num_agents = 4;   // N, 2..32
  int num_anchors = 2;  // K, 1..N: agents 0..K-1 are anchors
  // Sensing and communication (SPEC 3, 5).
  int sensing_range = 7;     // l: window g = 2l + 1
  double comm_range = 20.0;  // rho, cells (Euclidean, through obstacles)
  bool line_of_sight = true;
  // Penalties (SPEC 6).
  double decay = 1.0;                         // Delta per step on every free cell, > 0
  double rmax = 400.0;                        // cap of staleness, > 0
  std::string map_sharing = "decentralized";  // or "centralized"
  // Episodes (SPEC 7, 10).
  int episode_length = 1000;        // T
  std::string spawn = "connected";  // or "uniform"

  // Sets one key from its text form; `source` names where it came from (file, --set).
  void set(const std::string& key, const std::string& value, const std::string& source);
  // Applies "key=value" overrides.
  void apply_overrides(const std::vector<std::string>& overrides, const std::string& source);
  // Range checks of single values and of their combinations that need no map.
  void validate(const std::string& source) const;
  // Loads the env keys of a YAML file: at its top level (beside an optional train:
  // section) or under env:. Unknown sections and keys are errors naming the file.
  static EnvConfig from_yaml_file(const std::string& path);
  static EnvConfig from_yaml_string(const std::string& text, const std::string& source);

  int window() const { return 2 * sensing_range + 1; }
  int comm_range_sq() const;
  bool random_maps() const { return map == "random"; }  // the rectangles of SPEC 9
  bool floor_plans() const { return map == "rooms"; }   // vecenv/floor_plan.h
  // Maps made from the seed into a pool of random_height x random_width maps, not read from a file.
  bool generated_maps() const { return random_maps() || floor_plans(); }
  int effective_pool_size() const { return pool_size > 0 ? pool_size : (generated_maps() ? 1024 : 1); }
  // "key: value" lines, each prefixed by indent.
  std::string to_yaml(const std::string& indent = "") const;
  static std::vector<std::string> keys();
};

}  // namespace galopp
