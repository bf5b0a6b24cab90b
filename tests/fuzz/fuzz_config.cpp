// libFuzzer: the YAML config loader (env and train sections share the same key tables).
#include <cstdint>
#include <string>

#include "vecenv/config.h"
#include "common/errors.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    const galopp::EnvConfig c =
        galopp::EnvConfig::from_yaml_string(std::string(reinterpret_cast<const char*>(data), size), "fuzz");
    (void)c.to_yaml();
  } catch (const galopp::ValueError&) {
  }
  return 0;
}
