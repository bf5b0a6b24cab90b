#include "vecenv/config.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <sstream>

#include "vecenv/errors.h"

namespace galopp {
namespace {

std::string where(const std::string& source) { return source.empty() ? "" : " (from " + source + ")"; }

[[noreturn]] void bad_value(const std::string& key, const std::string& value,
                            const std::string& expected, const std::string& source) {
  throw ValueError("config key '" + key + "' = '" + value + "'" + where(source) + ": expected " +
                   expected);
}

int parse_int(const std::string& key, const std::string& v, const std::string& source) {
  char* end = nullptr;
  const long x = std::strtol(v.c_str(), &end, 10);
  if (v.empty() || *end != '\0' || x < INT32_MIN || x > INT32_MAX) bad_value(key, v, "an integer", source);
  return static_cast<int>(x);
}

double parse_double(const std::string& key, const std::string& v, const std::string& source) {
  char* end = nullptr;
  const double x = std::strtod(v.c_str(), &end);
  if (v.empty() || *end != '\0' || !std::isfinite(x)) bad_value(key, v, "a finite number", source);
  return x;
}

bool parse_bool(const std::string& key, const std::string& v, const std::string& source) {
  if (v == "true" || v == "1" || v == "on" || v == "yes") return true;
  if (v == "false" || v == "0" || v == "off" || v == "no") return false;
  bad_value(key, v, "true or false", source);
}

std::string parse_choice(const std::string& key, const std::string& v,
                         const std::vector<std::string>& choices, const std::string& source) {
  for (const auto& c : choices) {
    if (v == c) return v;
  }
  std::string list;
  for (const auto& c : choices) list += (list.empty() ? "" : " or ") + c;
  bad_value(key, v, list, source);
}

template <class T>
std::string text(const T& x) {
  std::ostringstream os;
  os << x;
  return os.str();
}

// One row per key: how to set it from text and how to print it.
struct KeySpec {
  const char* key;
  std::function<void(EnvConfig&, const std::string&, const std::string&)> set;
  std::function<std::string(const EnvConfig&)> get;
};

#define GALOPP_INT_KEY(name) \
  {#name, [](EnvConfig& c, const std::string& v, const std::string& s) { c.name = parse_int(#name, v, s); }, \
   [](const EnvConfig& c) { return text(c.name); }}
#define GALOPP_DOUBLE_KEY(name) \
  {#name, [](EnvConfig& c, const std::string& v, const std::string& s) { c.name = parse_double(#name, v, s); }, \
   [](const EnvConfig& c) { return text(c.name); }}

const std::vector<KeySpec>& key_specs() {
  static const std::vector<KeySpec> specs = {
      {"map", [](EnvConfig& c, const std::string& v, const std::string&) { c.map = v; },
       [](const EnvConfig& c) { return c.map; }},
      GALOPP_INT_KEY(random_height),
      GALOPP_INT_KEY(random_width),
      GALOPP_DOUBLE_KEY(obstacle_density),
      GALOPP_INT_KEY(pool_size),
      GALOPP_INT_KEY(num_agents),
      GALOPP_INT_KEY(num_anchors),
      GALOPP_INT_KEY(sensing_range),
      GALOPP_DOUBLE_KEY(comm_range),
      {"line_of_sight",
       [](EnvConfig& c, const std::string& v, const std::string& s) { c.line_of_sight = parse_bool("line_of_sight", v, s); },
       [](const EnvConfig& c) { return std::string(c.line_of_sight ? "true" : "false"); }},
      GALOPP_DOUBLE_KEY(decay),
      GALOPP_DOUBLE_KEY(rmax),
      {"map_sharing",
       [](EnvConfig& c, const std::string& v, const std::string& s) {
         c.map_sharing = parse_choice("map_sharing", v, {"decentralized", "centralized"}, s);
       },
       [](const EnvConfig& c) { return c.map_sharing; }},
      GALOPP_INT_KEY(episode_length),
      {"spawn",
       [](EnvConfig& c, const std::string& v, const std::string& s) {
         c.spawn = parse_choice("spawn", v, {"connected", "uniform"}, s);
       },
       [](const EnvConfig& c) { return c.spawn; }},
  };
  return specs;
}

#undef GALOPP_INT_KEY
#undef GALOPP_DOUBLE_KEY

void check_range(const std::string& key, double value, double lo, double hi,
                 const std::string& source) {
  if (!(value >= lo && value <= hi)) {
    bad_value(key, text(value), "a value in [" + text(lo) + ", " + text(hi) + "]", source);
  }
}

}  // namespace

std::vector<std::string> EnvConfig::keys() {
  std::vector<std::string> out;
  for (const auto& k : key_specs()) out.push_back(k.key);
  return out;
}

void EnvConfig::set(const std::string& key, const std::string& value, const std::string& source) {
  for (const auto& k : key_specs()) {
    if (key == k.key) {
      k.set(*this, value, source);
      return;
    }
  }
  std::string known;
  for (const auto& k : key_specs()) known += (known.empty() ? "" : ", ") + std::string(k.key);
  throw ValueError("unknown config key '" + key + "'" + where(source) + "; known keys: " + known);
}

void EnvConfig::apply_overrides(const std::vector<std::string>& overrides, const std::string& source) {
  for (const auto& kv : overrides) {
    const auto eq = kv.find('=');
    if (eq == std::string::npos || eq == 0) {
      throw ValueError("override '" + kv + "'" + where(source) + ": expected key=value");
    }
    set(kv.substr(0, eq), kv.substr(eq + 1), source);
  }
  validate(source);
}

int EnvConfig::comm_range_sq() const {
  // Squared cell distances are integers: d^2 <= rho^2 iff d^2 <= floor(rho^2).
  return static_cast<int>(std::floor(comm_range * comm_range));
}

void EnvConfig::validate(const std::string& source) const {
  if (map.empty()) bad_value("map", map, "a map name, a map file or 'random'", source);
  check_range("random_height", random_height, 3, 1024, source);
  check_range("random_width", random_width, 3, 1024, source);
  check_range("obstacle_density", obstacle_density, 0.05, 0.40, source);
  check_range("pool_size", pool_size, 0, 1 << 20, source);
  check_range("num_agents", num_agents, 2, 32, source);
  check_range("num_anchors", num_anchors, 1, num_agents, source);
  check_range("sensing_range", sensing_range, 1, 64, source);
  check_range("comm_range", comm_range, 0.0, 4096.0, source);
  check_range("decay", decay, 1e-6, 1e6, source);
  check_range("rmax", rmax, 1e-6, 1e7, source);
  check_range("episode_length", episode_length, 1, 1 << 30, source);
}

namespace {

EnvConfig from_node(const YAML::Node& root, const std::string& source) {
  EnvConfig cfg;
  if (!root || root.IsNull()) return cfg;
  YAML::Node node = root;
  if (root.IsMap() && root["env"]) node = root["env"];
  if (!node.IsMap()) throw ValueError("config " + source + ": expected a mapping of key: value");
  for (const auto& kv : node) {
    const std::string key = kv.first.as<std::string>();
    if (!kv.second.IsScalar()) {
      throw ValueError("config key '" + key + "'" + where(source) + ": expected a scalar value");
    }
    cfg.set(key, kv.second.as<std::string>(), source);
  }
  cfg.validate(source);
  return cfg;
}

}  // namespace

EnvConfig EnvConfig::from_yaml_string(const std::string& text_in, const std::string& source) {
  YAML::Node root;
  try {
    root = YAML::Load(text_in);
  } catch (const YAML::Exception& ex) {
    throw ValueError("config " + source + " is not valid YAML: " + ex.what());
  }
  return from_node(root, source);
}

EnvConfig EnvConfig::from_yaml_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ValueError("config file '" + path + "' cannot be read");
  std::stringstream ss;
  ss << in.rdbuf();
  return from_yaml_string(ss.str(), path);
}

std::string EnvConfig::to_yaml() const {
  std::string out;
  for (const auto& k : key_specs()) out += std::string(k.key) + ": " + k.get(*this) + "\n";
  return out;
}

}  // namespace galopp
