// galopp-maps: the map pool of an env config (--config, --set, --seed as a run makes it) as
// ASCII map files, the format parse_ascii_map reads, with a summary line per map and a
// summary.csv. No torch: it links galopp_core only.
#include <CLI/CLI.hpp>

#include <algorithm>
#include <cstdio>
#include <iostream>
#include <stdexcept>
#include <string>
#include <vector>

#include "common/errors.h"
#include "common/files.h"
#include "vecenv/config.h"
#include "vecenv/floor_plan.h"
#include "vecenv/maps.h"

namespace {

using galopp::EnvConfig;
using galopp::GridMap;

std::string ascii(const GridMap& m) {
  std::string text;
  text.reserve(static_cast<size_t>(m.height) * (m.width + 1));
  for (int r = 0; r < m.height; ++r) {
    for (int c = 0; c < m.width; ++c) text += m.obstacles[static_cast<size_t>(r) * m.width + c] ? '#' : '.';
    text += '\n';
  }
  return text;
}

// "rooms#12" -> "rooms_0012.txt"; a file map keeps its base name.
std::string file_name(const std::string& name) {
  const size_t hash = name.find('#');
  if (hash == std::string::npos) {
    const std::string base = name.substr(name.find_last_of('/') + 1);
    return base.substr(0, base.find('.')) + ".txt";
  }
  char index[16];
  std::snprintf(index, sizeof index, "%04d", std::stoi(name.substr(hash + 1)));
  return name.substr(0, hash) + "_" + index + ".txt";
}

struct Stat {
  double lo = 1e300, hi = -1e300, sum = 0;
  int n = 0;
  void add(double x) { lo = std::min(lo, x), hi = std::max(hi, x), sum += x, ++n; }
  std::string text(const char* format) const {
    char buf[96];
    std::snprintf(buf, sizeof buf, format, lo, sum / n, hi);
    return buf;
  }
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"galopp-maps: the map pool of an env config as ASCII map files ('#' wall, '.' free)"};
  std::string config_path, out_dir;
  std::vector<std::string> overrides;
  uint64_t seed = 1;
  int count = 0;
  app.add_option("--config", config_path, "YAML config file (its env keys; a train: section is ignored)")
      ->check(CLI::ExistingFile);
  app.add_option("--set", overrides, "Env config override key=value (repeatable), e.g. map=rooms");
  app.add_option("--seed", seed, "Env seed of the pool (a training run's pool: its train seed)")
      ->check(CLI::Validator(
          [](std::string& v) { return v.find('-') == std::string::npos ? std::string() : "expected an integer >= 0"; },
          "SEED >= 0"))
      ->capture_default_str();
  app.add_option("--count", count, "Maps of the pool to make, from index 0 (0: the whole pool)")
      ->check(CLI::Range(0, 1 << 20))
      ->capture_default_str();
  app.add_option("--out", out_dir, "Write each map as <name>.txt (rooms_0000.txt, ...) and summary.csv here");
  CLI11_PARSE(app, argc, argv);
  try {
    EnvConfig cfg = config_path.empty() ? EnvConfig{} : EnvConfig::from_yaml_file(config_path);
    cfg.apply_overrides(overrides, "--set");
    const int pool = cfg.effective_pool_size();
    if (count > pool) {
      throw galopp::ValueError("--count " + std::to_string(count) + " exceeds the pool's " + std::to_string(pool) +
                               " maps (pool_size)");
    }
    // A fixed map's pool holds one map P times: it is shown once.
    const int n = !cfg.generated_maps() ? 1 : (count > 0 ? count : pool);
    if (!out_dir.empty()) galopp::make_directories(out_dir);
    std::string csv = "name,file,height,width,free_cells,free_fraction,rooms,corridors,doors\n";
    Stat free_fraction, rooms;
    for (int i = 0; i < n; ++i) {
      GridMap m;
      std::string plan_columns = ",,";
      std::string plan_text;
      if (cfg.floor_plans()) {
        const galopp::FloorPlan plan = galopp::floor_plan(cfg, seed, i);
        m = plan.map;
        rooms.add(static_cast<double>(plan.rooms.size()));
        plan_columns = std::to_string(plan.rooms.size()) + "," + std::to_string(plan.corridors.size()) + "," +
                       std::to_string(plan.doors);
        plan_text = "  rooms " + std::to_string(plan.rooms.size()) + "  corridors " +
                    std::to_string(plan.corridors.size()) + "  doors " + std::to_string(plan.doors);
      } else if (cfg.random_maps()) {
        m = galopp::random_map(cfg.random_height, cfg.random_width, cfg.obstacle_density, seed, i);
      } else {
        m = galopp::resolve_map(cfg.map);
      }
      galopp::check_map(m, cfg);  // as build_map_pool does
      const double frac = static_cast<double>(m.free_cells()) / (static_cast<double>(m.height) * m.width);
      free_fraction.add(frac);
      const std::string file = file_name(m.name);
      if (!out_dir.empty()) {
        // Written, then read back through the parser that map files go through.
        const std::string path = out_dir + "/" + file;
        galopp::atomic_write_text(path, ascii(m));
        if (galopp::parse_ascii_map(galopp::read_file(path), path).obstacles != m.obstacles) {
          throw std::runtime_error(path + ": the map read back differs from the map written");
        }
      }
      char line[160];
      std::snprintf(line, sizeof line, "%-12s %d x %d  free %.3f (%d cells)", m.name.c_str(), m.height, m.width, frac,
                    m.free_cells());
      std::cout << line << plan_text << "\n";
      char frac_text[32];
      std::snprintf(frac_text, sizeof frac_text, "%.4f", frac);
      csv += m.name + "," + file + "," + std::to_string(m.height) + "," + std::to_string(m.width) + "," +
             std::to_string(m.free_cells()) + "," + frac_text + "," + plan_columns + "\n";
    }
    std::cout << n << " map(s), seed " << seed << ": free fraction "
              << free_fraction.text("min %.3f mean %.3f max %.3f")
              << (rooms.n > 0 ? "; rooms " + rooms.text("min %.0f mean %.2f max %.0f") : "") << "\n";
    if (!out_dir.empty()) {
      galopp::atomic_write_text(out_dir + "/summary.csv", csv);
      std::cerr << "wrote " << n << " map(s) and summary.csv to " << out_dir << "\n";
    }
  } catch (const std::exception& e) {
    std::cerr << "galopp-maps: " << e.what() << "\n";
    return 2;
  }
  return 0;
}
