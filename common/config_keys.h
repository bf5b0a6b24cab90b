// Typed key tables for configs loaded from YAML and `key=value` overrides: one row per key
// says how to parse it from text and how to print it. Shared by EnvConfig and TrainConfig
// so that every config reports errors the same way (key, value, expected, source).
#pragma once

#include <functional>
#include <string>
#include <utility>
#include <vector>

namespace galopp::config {

[[noreturn]] void bad_value(const std::string& key, const std::string& value, const std::string& expected,
                            const std::string& source);
int parse_int(const std::string& key, const std::string& v, const std::string& source);
int64_t parse_int64(const std::string& key, const std::string& v, const std::string& source);
double parse_double(const std::string& key, const std::string& v, const std::string& source);
bool parse_bool(const std::string& key, const std::string& v, const std::string& source);
std::string parse_choice(const std::string& key, const std::string& v, const std::vector<std::string>& choices,
                         const std::string& source);
void check_range(const std::string& key, double value, double lo, double hi, const std::string& source);
std::string text(double x);
std::string where(const std::string& source);

// The scalar key: value pairs of a config document: env keys (at the top level, or under
// `env:`) and train keys (under `train:`). Errors naming the source: malformed YAML,
// non-mappings, non-scalar values, a top-level mapping other than env: and train: (an
// unknown section, e.g. `trian:`), and env keys both at the top level and under env:.
// env_keys tells an env key with a non-scalar value from an unknown section.
struct YamlSections {
  std::vector<std::pair<std::string, std::string>> env, train;
};
YamlSections yaml_sections(const std::string& text, const std::string& source,
                           const std::vector<std::string>& env_keys);
std::string read_text_file(const std::string& path, const std::string& what);

template <class Config>
struct Key {
  const char* name;
  std::function<void(Config&, const std::string& value, const std::string& source)> set;
  std::function<std::string(const Config&)> get;
};

[[noreturn]] void throw_unknown_key(const std::string& key, const std::string& source, const std::string& section,
                                    const std::string& known);

template <class Config>
void set_key(const std::vector<Key<Config>>& keys, Config& cfg, const std::string& key, const std::string& value,
             const std::string& source, const std::string& section) {
  for (const auto& k : keys) {
    if (key == k.name) {
      k.set(cfg, value, source);
      return;
    }
  }
  std::string known;
  for (const auto& k : keys) known += (known.empty() ? "" : ", ") + std::string(k.name);
  throw_unknown_key(key, source, section, known);
}

// "key=value" -> key, value; an error naming the override and its source otherwise.
void split_override(const std::string& kv, const std::string& source, std::string* key, std::string* value);

// Applies "key=value" overrides through Config::set, then Config::validate.
template <class Config>
void apply_overrides(Config& cfg, const std::vector<std::string>& overrides, const std::string& source) {
  for (const auto& kv : overrides) {
    std::string key, value;
    split_override(kv, source, &key, &value);
    cfg.set(key, value, source);
  }
  cfg.validate(source);
}

template <class Config>
std::string to_yaml(const std::vector<Key<Config>>& keys, const Config& cfg, const std::string& indent = "") {
  std::string out;
  for (const auto& k : keys) out += indent + std::string(k.name) + ": " + k.get(cfg) + "\n";
  return out;
}

// Rows for plain fields. (Not formatted: clang-format takes the stringified #name at the
// start of a continued line for a directive.)
// clang-format off
#define GALOPP_KEY_INT(Cfg, name)                                                                              \
  galopp::config::Key<Cfg> {                                                                                   \
    #name, [](Cfg& c, const std::string& v, const std::string& s) { c.name = galopp::config::parse_int(#name, v, s); }, \
        [](const Cfg& c) { return std::to_string(c.name); }                                                   \
  }
#define GALOPP_KEY_INT64(Cfg, name)                                                                            \
  galopp::config::Key<Cfg> {                                                                                   \
    #name, [](Cfg& c, const std::string& v, const std::string& s) { c.name = galopp::config::parse_int64(#name, v, s); }, \
        [](const Cfg& c) { return std::to_string(c.name); }                                                   \
  }
#define GALOPP_KEY_DOUBLE(Cfg, name)                                                                           \
  galopp::config::Key<Cfg> {                                                                                   \
    #name, [](Cfg& c, const std::string& v, const std::string& s) { c.name = galopp::config::parse_double(#name, v, s); }, \
        [](const Cfg& c) { return galopp::config::text(c.name); }                                             \
  }
#define GALOPP_KEY_BOOL(Cfg, name)                                                                             \
  galopp::config::Key<Cfg> {                                                                                   \
    #name, [](Cfg& c, const std::string& v, const std::string& s) { c.name = galopp::config::parse_bool(#name, v, s); }, \
        [](const Cfg& c) { return std::string(c.name ? "true" : "false"); }                                   \
  }
#define GALOPP_KEY_STRING(Cfg, name)                                                                           \
  galopp::config::Key<Cfg> {                                                                                   \
    #name, [](Cfg& c, const std::string& v, const std::string&) { c.name = v; },                              \
        [](const Cfg& c) { return c.name; }                                                                   \
  }
#define GALOPP_KEY_CHOICE(Cfg, name, ...)                                                                      \
  galopp::config::Key<Cfg> {                                                                                   \
    #name,                                                                                                     \
        [](Cfg& c, const std::string& v, const std::string& s) {                                              \
          c.name = galopp::config::parse_choice(#name, v, {__VA_ARGS__}, s);                                   \
        },                                                                                                     \
        [](const Cfg& c) { return c.name; }                                                                   \
  }
// clang-format on

// The "key: value" lines of a flat YAML text, as EnvConfig::to_yaml and TrainConfig::to_yaml
// write them (a checkpoint's saved configs), in their order.
std::vector<std::pair<std::string, std::string>> yaml_lines(const std::string& text);

}  // namespace galopp::config
