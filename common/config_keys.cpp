#include "common/config_keys.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <sstream>

#include <yaml-cpp/yaml.h>

#include <fstream>
#include <map>

#include "common/errors.h"

namespace galopp::config {

std::string where(const std::string& source) { return source.empty() ? "" : " (from " + source + ")"; }

std::string text(double x) {
  std::ostringstream os;
  os << x;
  return os.str();
}

void bad_value(const std::string& key, const std::string& value, const std::string& expected,
               const std::string& source) {
  throw ValueError("config key '" + key + "' = '" + value + "'" + where(source) + ": expected " + expected);
}

void throw_unknown_key(const std::string& key, const std::string& source, const std::string& section,
                       const std::string& known) {
  throw ValueError("unknown " + section + " config key '" + key + "'" + where(source) + "; known keys: " + known);
}

int64_t parse_int64(const std::string& key, const std::string& v, const std::string& source) {
  char* end = nullptr;
  errno = 0;
  const long long x = std::strtoll(v.c_str(), &end, 10);
  if (v.empty() || *end != '\0' || errno == ERANGE) bad_value(key, v, "an integer", source);
  return x;
}

int parse_int(const std::string& key, const std::string& v, const std::string& source) {
  const int64_t x = parse_int64(key, v, source);
  if (x < INT32_MIN || x > INT32_MAX) bad_value(key, v, "a 32-bit integer", source);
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

std::string parse_choice(const std::string& key, const std::string& v, const std::vector<std::string>& choices,
                         const std::string& source) {
  for (const auto& c : choices) {
    if (v == c) return v;
  }
  std::string list;
  for (const auto& c : choices) list += (list.empty() ? "" : " or ") + c;
  bad_value(key, v, list, source);
}

void check_range(const std::string& key, double value, double lo, double hi, const std::string& source) {
  if (!(value >= lo && value <= hi))
    bad_value(key, text(value), "a value in [" + text(lo) + ", " + text(hi) + "]", source);
}

namespace {

using Pairs = std::vector<std::pair<std::string, std::string>>;

// A key given twice in one mapping (YAML keeps the last silently): refused with both lines.
void check_unique(std::map<std::string, int>& seen, const std::string& key, const YAML::Node& node,
                  const std::string& source) {
  const int line = node.Mark().line + 1;
  const auto [it, fresh] = seen.emplace(key, line);
  if (!fresh) {
    throw ValueError("config " + source + ": key '" + key + "' is given twice (lines " + std::to_string(it->second) +
                     " and " + std::to_string(line) + ")");
  }
}

// The key: value pairs of one section's mapping (null: none).
void read_section(const YAML::Node& node, const std::string& section, const std::string& source, Pairs* out) {
  if (node.IsNull()) return;
  if (!node.IsMap())
    throw ValueError("config " + source + ": section '" + section + "' must be a mapping of key: value");
  std::map<std::string, int> seen;
  for (const auto& kv : node) {
    if (!kv.first.IsScalar()) {
      throw ValueError("config " + source + ": section '" + section + "' has a key that is not a plain name");
    }
    const std::string key = kv.first.as<std::string>();
    check_unique(seen, key, kv.first, source);
    if (!kv.second.IsScalar())
      throw ValueError("config key '" + key + "'" + where(source) + ": expected a scalar value");
    out->emplace_back(key, kv.second.as<std::string>());
  }
}

}  // namespace

YamlSections yaml_sections(const std::string& text_in, const std::string& source,
                           const std::vector<std::string>& env_keys) {
  YAML::Node root;
  try {
    root = YAML::Load(text_in);
  } catch (const YAML::Exception& ex) {
    throw ValueError("config " + source + " is not valid YAML: " + ex.what());
  }
  YamlSections out;
  if (!root || root.IsNull()) return out;
  if (!root.IsMap()) throw ValueError("config " + source + ": expected a mapping of key: value");
  Pairs top;
  bool env_section = false;
  try {
    std::map<std::string, int> seen;
    for (const auto& kv : root) {
      if (!kv.first.IsScalar()) throw ValueError("config " + source + ": a top-level key is not a plain name");
      const std::string key = kv.first.as<std::string>();
      check_unique(seen, key, kv.first, source);
      if (key == "env" || key == "train") {
        env_section = env_section || key == "env";
        read_section(kv.second, key, source, key == "env" ? &out.env : &out.train);
      } else if (kv.second.IsMap() && std::find(env_keys.begin(), env_keys.end(), key) == env_keys.end()) {
        throw ValueError("config " + source + ": unknown section '" + key +
                         "'; the sections are env and train (env keys may also stand at the top level)");
      } else if (!kv.second.IsScalar()) {
        throw ValueError("config key '" + key + "'" + where(source) + ": expected a scalar value");
      } else {
        top.emplace_back(key, kv.second.as<std::string>());
      }
    }
  } catch (const YAML::Exception& ex) {
    throw ValueError("config " + source + ": " + ex.what());
  }
  if (env_section && !top.empty()) {
    throw ValueError("config " + source + ": key '" + top.front().first +
                     "' at the top level beside an env: section; env keys go in one place (under env:)");
  }
  if (!env_section) out.env = std::move(top);
  return out;
}

void split_override(const std::string& kv, const std::string& source, std::string* key, std::string* value) {
  const auto eq = kv.find('=');
  if (eq == std::string::npos || eq == 0)
    throw ValueError("override '" + kv + "'" + where(source) + ": expected key=value");
  *key = kv.substr(0, eq);
  *value = kv.substr(eq + 1);
}

std::string read_text_file(const std::string& path, const std::string& what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ValueError(what + " '" + path + "' cannot be read");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::vector<std::pair<std::string, std::string>> yaml_lines(const std::string& text) {
  std::vector<std::pair<std::string, std::string>> out;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    const auto colon = line.find(": ");
    if (colon != std::string::npos) out.emplace_back(line.substr(0, colon), line.substr(colon + 2));
  }
  return out;
}

}  // namespace galopp::config
