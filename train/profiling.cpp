#include "train/profiling.h"

#include <fmt/format.h>
#include <torch/csrc/autograd/profiler_kineto.h>

#include <algorithm>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <vector>

#include "common/files.h"

namespace galopp {

namespace {

struct Total {
  double ns = 0;
  int64_t count = 0;
};

// The 40 largest entries of m as a markdown table (% of total_ns).
std::string time_table(const std::map<std::string, Total>& m, const char* title, double total_ns) {
  std::vector<std::pair<std::string, Total>> rows(m.begin(), m.end());
  std::sort(rows.begin(), rows.end(), [](const auto& a, const auto& b) { return a.second.ns > b.second.ns; });
  std::string out = fmt::format("{}\n| ms | % | calls | us/call | name |\n|---|---|---|---|---|\n", title);
  for (size_t i = 0; i < rows.size() && i < 40; ++i) {
    const auto& [name, t] = rows[i];
    out += fmt::format("| {:.2f} | {:.1f} | {} | {:.1f} | {} |\n", t.ns / 1e6,
                       total_ns > 0 ? 100.0 * t.ns / total_ns : 0.0, t.count,
                       t.ns / 1e3 / std::max<int64_t>(1, t.count), name.substr(0, 120));
  }
  return out;
}

}  // namespace

UpdateLog traced_update(const std::function<UpdateLog()>& update, const std::string& run_dir, bool cuda, bool write) {
  namespace prof = torch::autograd::profiler;
  using torch::profiler::impl::ActivityType;
  // Input shapes and FLOP counts travel in the trace, so that each kernel can be tied to the op
  // that launched it and its shapes (bench/update_kernels.py builds the roofline table from it).
  const torch::profiler::impl::ProfilerConfig config(torch::profiler::impl::ProfilerState::KINETO,
                                                     /*report_input_shapes=*/true, /*profile_memory=*/false,
                                                     /*with_stack=*/false, /*with_flops=*/true);
  std::set<ActivityType> activities = {ActivityType::CPU};
  if (cuda) activities.insert(ActivityType::CUDA);
  prof::prepareProfiler(config, activities);
  prof::enableProfiler(config, activities);
  const auto start = std::chrono::steady_clock::now();
  UpdateLog log;
  try {
    log = update();
  } catch (...) {
    prof::disableProfiler();
    throw;
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  auto result = prof::disableProfiler();
  if (!write) return log;
  const std::string stem = run_dir + "/trace_update_" + std::to_string(log.update);
  atomic_write(stem + ".json", [&](const std::string& tmp) { result->save(tmp); });
  std::map<std::string, Total> gpu, cpu;
  double gpu_ns = 0;
  for (const auto& e : result->events()) {
    const bool on_gpu = e.deviceType() == c10::DeviceType::CUDA;
    auto& t = (on_gpu ? gpu : cpu)[e.name()];
    t.ns += static_cast<double>(e.durationNs());
    ++t.count;
    if (on_gpu) gpu_ns += static_cast<double>(e.durationNs());
  }
  std::ostringstream out;
  out << fmt::format(
      "update {} traced: wall {:.3f} s (env {:.3f}, inference {:.3f}, learn {:.3f}); CUDA kernel time {:.3f} s "
      "in {} distinct kernels\n\n",
      log.update, wall, log.env_s, log.inference_s, log.learn_s, gpu_ns / 1e9, gpu.size());
  if (!gpu.empty()) out << time_table(gpu, "## CUDA kernels (device time)", gpu_ns) << "\n";
  out << time_table(cpu, "## CPU ops (inclusive time, nested ops counted in their parents)", wall * 1e9);
  atomic_write_text(run_dir + "/kernels_update_" + std::to_string(log.update) + ".txt", out.str());
  return log;
}

}  // namespace galopp
