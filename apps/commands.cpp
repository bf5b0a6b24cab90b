#include "apps/commands.h"

#include <fmt/chrono.h>
#include <fmt/format.h>

#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <iostream>

#include "common/errors.h"
#include "common/files.h"

#ifdef GALOPP_WITH_CUDA
#include <cuda_runtime.h>
#endif

namespace galopp::cli {
namespace {

std::string run_capture(const std::string& cmd) {
  std::string out;
  if (FILE* f = popen(cmd.c_str(), "r")) {
    char buf[256];
    while (fgets(buf, sizeof buf, f)) out += buf;
    pclose(f);
  }
  while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
  return out;
}

}  // namespace

std::string git_commit() {
  if (const char* c = std::getenv("GALOPP_COMMIT")) return c;
  const std::string c =
      run_capture(std::string("bash '") + GALOPP_SOURCE_DIR + "/scripts/source_commit.sh' 2>/dev/null");
  return c.empty() ? "unknown" : c;
}

std::string today() {
  const std::time_t now = std::time(nullptr);
  return fmt::format("{:%Y-%m-%d}", *std::gmtime(&now));
}

std::string card_name(const torch::Device& device) {
#ifdef GALOPP_WITH_CUDA
  if (device.is_cuda()) {
    cudaDeviceProp prop{};
    if (cudaGetDeviceProperties(&prop, device.index() < 0 ? 0 : device.index()) == cudaSuccess) return prop.name;
  }
#endif
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  }
  return "unknown cpu";
}

torch::Device parse_device(const std::string& s) {
  try {
    return torch::Device(s);
  } catch (const std::exception&) {
    throw ValueError("--device '" + s + "': expected cpu or cuda[:index]");
  }
}

void ConfigArgs::add(CLI::App* app) {
  command = app->get_name();
  app->add_option("--config", path, "YAML config file (env keys at the top level or under env:)")
      ->check(CLI::ExistingFile);
  app->add_option("--set", overrides,
                  command == "train" ? "Config override key=value (env or train key; repeatable)"
                                     : "Config override key=value (env key; repeatable)");
}

EnvConfig ConfigArgs::load() const {
  EnvConfig cfg = path.empty() ? EnvConfig{} : EnvConfig::from_yaml_file(path);
  cfg.apply_overrides(split_overrides(overrides, command).env, "--set");
  return cfg;
}

TrainConfig ConfigArgs::load_train() const {
  TrainConfig cfg = path.empty() ? TrainConfig{} : TrainConfig::from_yaml_file(path);
  cfg.apply_overrides(split_overrides(overrides, command).train, "--set");
  return cfg;
}

void write_json(const std::string& path, const nlohmann::json& j) {
  if (path.empty()) return;
  if (!parent_directory(path).empty()) make_directories(parent_directory(path));
  atomic_write_text(path, j.dump(2) + "\n");
  std::cerr << "wrote " << path << "\n";
}

}  // namespace galopp::cli
