// libFuzzer: the ASCII map parser and the map checks on whatever it accepts.
#include <cstdint>
#include <string>

#include "common/errors.h"
#include "vecenv/maps.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    const galopp::GridMap m = galopp::parse_ascii_map(std::string(reinterpret_cast<const char*>(data), size), "fuzz");
    galopp::EnvConfig cfg;
    cfg.num_agents = 2;
    cfg.sensing_range = 1;
    galopp::check_map(m, cfg);
  } catch (const galopp::ValueError&) {
  }
  return 0;
}
