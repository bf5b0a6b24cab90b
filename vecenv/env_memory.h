// What a VecEnv allocates, known before it allocates: a config too large for the memory it
// would run in is refused with the estimate instead of failing inside an allocation.
#pragma once

#include <cstdint>

#include "vecenv/config.h"

namespace galopp {

struct EnvMemory {
  int64_t buffers = 0;  // the env's state and output buffers ([E, ...], on its device)
  int64_t pool = 0;     // the map pool and its FOV tables (built on the host, then uploaded)
  int64_t total() const { return buffers + pool; }
};

// The bytes of a VecEnv of cfg with num_envs envs on a height x width map.
EnvMemory estimate_env_memory(const EnvConfig& cfg, int num_envs, int height, int width);

// Free bytes where the env would live: the device's free memory for CUDA, the host's
// MemAvailable (/proc/meminfo) for the CPU; -1 when unknown (nothing is refused then).
int64_t free_memory_bytes(bool cuda, int device_index);

}  // namespace galopp
