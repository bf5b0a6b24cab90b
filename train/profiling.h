// Where an update's time goes: phase clocks (train key profile) and one update under the
// torch (Kineto) profiler (train key trace_update).
#pragma once

#include <torch/torch.h>

#include <chrono>
#include <functional>
#include <string>

#include "train/run_log.h"

namespace galopp {

// Wall time of phases; with `exact`, the device is synchronized at each boundary.
struct PhaseClock {
  bool exact, cuda;
  std::chrono::steady_clock::time_point last = std::chrono::steady_clock::now();
  double lap() {
    if (exact && cuda) torch::cuda::synchronize();
    const auto now = std::chrono::steady_clock::now();
    const double s = std::chrono::duration<double>(now - last).count();
    last = now;
    return s;
  }
};

// Runs update() under the profiler (CUDA activity too when cuda) and, when write, writes
// run_dir/trace_update_<k>.json (a chrome trace) and run_dir/kernels_update_<k>.txt (tables
// of where the time went: by CUDA kernel, device time, no nesting; by CPU op, inclusive
// times, so nested ops count in their parents too), k the update's number.
UpdateLog traced_update(const std::function<UpdateLog()>& update, const std::string& run_dir, bool cuda, bool write);

}  // namespace galopp
