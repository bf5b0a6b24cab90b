// libFuzzer: the PNG image map parser (its header check, then OpenCV's decoder).
#include <cstdint>
#include <string>

#include "common/errors.h"
#include "vecenv/maps.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    const galopp::GridMap m = galopp::parse_png_map(std::string(reinterpret_cast<const char*>(data), size), "fuzz");
    if (m.height < 1 || m.height > galopp::kMaxMapSide || m.width < 1 || m.width > galopp::kMaxMapSide ||
        m.obstacles.size() != static_cast<size_t>(m.height) * m.width) {
      __builtin_trap();  // a map the header check should have refused
    }
    (void)m.free_space_connected();
  } catch (const galopp::ValueError&) {
  }
  return 0;
}
