// libFuzzer: the PGM (P2/P5) image map parser.
#include <cstdint>
#include <string>

#include "common/errors.h"
#include "vecenv/maps.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    const galopp::GridMap m = galopp::parse_pgm_map(std::string(reinterpret_cast<const char*>(data), size), "fuzz");
    (void)m.free_space_connected();
  } catch (const galopp::ValueError&) {
  }
  return 0;
}
