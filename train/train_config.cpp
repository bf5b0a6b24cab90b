#include "train/train_config.h"

#include <algorithm>

#include "common/config_keys.h"
#include "common/errors.h"
#include "vecenv/config.h"

namespace galopp {
namespace {

const std::vector<config::Key<TrainConfig>>& key_specs() {
  using C = TrainConfig;
  static const std::vector<config::Key<C>> specs = {
      GALOPP_KEY_INT64(C, total_env_steps),
      GALOPP_KEY_INT(C, num_envs),
      GALOPP_KEY_INT(C, rollout_steps),
      GALOPP_KEY_BOOL(C, stagger_episodes),
      GALOPP_KEY_DOUBLE(C, gamma),
      GALOPP_KEY_DOUBLE(C, gae_lambda),
      GALOPP_KEY_DOUBLE(C, reward_scale),
      GALOPP_KEY_DOUBLE(C, reward_tail_coef),
      GALOPP_KEY_BOOL(C, value_norm),
      GALOPP_KEY_INT(C, value_norm_window),
      GALOPP_KEY_BOOL(C, popart),
      GALOPP_KEY_BOOL(C, advantage_norm),
      GALOPP_KEY_DOUBLE(C, lr),
      GALOPP_KEY_CHOICE(C, lr_schedule, "linear", "constant"),
      GALOPP_KEY_DOUBLE(C, clip),
      GALOPP_KEY_DOUBLE(C, value_clip),
      GALOPP_KEY_DOUBLE(C, entropy_coef),
      GALOPP_KEY_CHOICE(C, entropy_schedule, "constant", "linear"),
      GALOPP_KEY_DOUBLE(C, entropy_coef_final),
      GALOPP_KEY_DOUBLE(C, value_coef),
      GALOPP_KEY_DOUBLE(C, max_grad_norm),
      GALOPP_KEY_INT(C, epochs),
      GALOPP_KEY_INT(C, minibatches),
      GALOPP_KEY_BOOL(C, shared_actor),
      GALOPP_KEY_CHOICE(C, actor_input, "gcn", "concat"),
      GALOPP_KEY_CHOICE(C, action_mask, "none", "blocked"),
      GALOPP_KEY_BOOL(C, actor_last_action),
      GALOPP_KEY_INT(C, hidden1),
      GALOPP_KEY_INT(C, hidden2),
      GALOPP_KEY_CHOICE(C, precision, "fp32", "tf32", "bf16"),
      GALOPP_KEY_BOOL(C, cudnn_benchmark),
      GALOPP_KEY_CHOICE(C, conv, "auto", "direct", "dense"),
      GALOPP_KEY_CHOICE(C, gcn_mix, "auto", "bmm", "broadcast"),
      GALOPP_KEY_BOOL(C, gemm_padding),
      GALOPP_KEY_BOOL(C, split_k_grads),
      GALOPP_KEY_CHOICE(C, cuda_graph, "off", "rollout", "all"),
      GALOPP_KEY_BOOL(C, eval_cuda_graph),
      GALOPP_KEY_CHOICE(C, adam, "foreach", "fused"),
      {"seed",
       [](C& c, const std::string& v, const std::string& s) {
         c.seed = static_cast<uint64_t>(config::parse_int64("seed", v, s));
       },
       [](const C& c) { return std::to_string(c.seed); }},
      GALOPP_KEY_CHOICE(C, device, "auto", "cpu", "cuda"),
      GALOPP_KEY_INT(C, num_threads),
      GALOPP_KEY_STRING(C, run_dir),
      GALOPP_KEY_INT(C, checkpoint_every_episodes),
      GALOPP_KEY_INT(C, eval_episodes),
      GALOPP_KEY_INT64(C, eval_every),
      GALOPP_KEY_INT(C, eval_mark_episodes),
      GALOPP_KEY_BOOL(C, keep_best),
      GALOPP_KEY_INT64(C, validation_seed),
      GALOPP_KEY_INT(C, validation_episodes),
      GALOPP_KEY_BOOL(C, keep_best_guard),
      GALOPP_KEY_BOOL(C, keep_best_guard_staleness),
      GALOPP_KEY_CHOICE(C, tensorboard, "auto", "on", "off"),
      GALOPP_KEY_BOOL(C, profile),
      GALOPP_KEY_INT(C, trace_update),
  };
  return specs;
}

}  // namespace

void TrainConfig::set(const std::string& key, const std::string& value, const std::string& source) {
  config::set_key(key_specs(), *this, key, value, source, "train");
}

void TrainConfig::apply_overrides(const std::vector<std::string>& overrides, const std::string& source) {
  config::apply_overrides(*this, overrides, source);
}

void TrainConfig::validate(const std::string& source) const {
  using config::check_range;
  check_range("total_env_steps", static_cast<double>(total_env_steps), 1, 1e13, source);
  check_range("num_envs", num_envs, 1, 1 << 22, source);
  check_range("rollout_steps", rollout_steps, 1, 100000, source);
  check_range("gamma", gamma, 0.0, 1.0, source);
  check_range("gae_lambda", gae_lambda, 0.0, 1.0, source);
  check_range("reward_scale", reward_scale, 0.0, 1e6, source);
  check_range("reward_tail_coef", reward_tail_coef, 0.0, 100.0, source);
  check_range("value_norm_window", value_norm_window, 0, 1 << 30, source);
  if (popart && !value_norm) {
    throw ValueError(source +
                     ": popart rescales the critic's output for the value normalizer; it needs value_norm: true");
  }
  check_range("lr", lr, 0.0, 1.0, source);
  check_range("clip", clip, 1e-6, 10.0, source);
  check_range("value_clip", value_clip, 0.0, 1e6, source);
  check_range("entropy_coef", entropy_coef, 0.0, 100.0, source);
  check_range("entropy_coef_final", entropy_coef_final, 0.0, 100.0, source);
  check_range("value_coef", value_coef, 0.0, 100.0, source);
  // Gradients are clipped to this norm; 0 would zero every gradient.
  if (!(max_grad_norm > 0 && max_grad_norm <= 1e6)) {
    config::bad_value("max_grad_norm", config::text(max_grad_norm), "a value in (0, 1e+06]", source);
  }
  check_range("epochs", epochs, 1, 1000, source);
  // Every sample of a rollout is in exactly one minibatch of an epoch.
  const int64_t batch = static_cast<int64_t>(num_envs) * rollout_steps;
  check_range("minibatches", minibatches, 1, static_cast<double>(batch), source);
  if (batch % minibatches != 0) {
    throw ValueError("minibatches = " + std::to_string(minibatches) + config::where(source) +
                     ": must divide rollout_steps x num_envs = " + std::to_string(rollout_steps) + " x " +
                     std::to_string(num_envs) + " = " + std::to_string(batch) +
                     " (the remainder would be left out of every epoch)");
  }
  check_range("hidden1", hidden1, 1, 1 << 16, source);
  check_range("hidden2", hidden2, 1, 1 << 16, source);
  check_range("num_threads", num_threads, 0, 4096, source);
  check_range("checkpoint_every_episodes", checkpoint_every_episodes, 0, 1 << 30, source);
  check_range("eval_episodes", eval_episodes, 0, 1 << 20, source);
  check_range("eval_every", static_cast<double>(eval_every), 0, 1e13, source);
  check_range("eval_mark_episodes", eval_mark_episodes, 0, 1 << 20, source);
  check_range("validation_episodes", validation_episodes, 0, 1 << 20, source);
  check_range("trace_update", trace_update, 0, 1 << 30, source);
  if (keep_best && eval_every <= 0) {
    throw ValueError(source + ": keep_best selects among the marks of eval_every, which is 0: set eval_every > 0 " +
                     "or keep_best: false");
  }
  if (keep_best && validation_seed <= 0) {
    throw ValueError("validation_seed = " + std::to_string(validation_seed) + config::where(source) +
                     ": must be > 0 (env seed 0 is the final evaluation's episodes, which must not choose the policy)");
  }
  if (cuda_graph == "all" && adam != "fused") {
    throw ValueError(
        source + ": cuda_graph: all captures the optimizer step too and needs adam: fused (got adam: " + adam + ")");
  }
}

TrainConfig TrainConfig::from_yaml_string(const std::string& text, const std::string& source) {
  // The whole document is checked: a train key where env keys go is an error too.
  const auto env_keys = EnvConfig::keys();
  const auto sections = config::yaml_sections(text, source, env_keys);
  for (const auto& kv : sections.env) {
    if (std::find(env_keys.begin(), env_keys.end(), kv.first) == env_keys.end()) {
      throw ValueError("unknown env config key '" + kv.first + "'" + config::where(source) +
                       ": env keys stand at the top level or under env:, train keys under train:");
    }
  }
  TrainConfig cfg;
  for (const auto& [key, value] : sections.train) cfg.set(key, value, source);
  cfg.validate(source);
  return cfg;
}

TrainConfig TrainConfig::from_yaml_file(const std::string& path) {
  return from_yaml_string(config::read_text_file(path, "config file"), path);
}

std::string TrainConfig::to_yaml(const std::string& indent) const {
  return config::to_yaml(key_specs(), *this, indent);
}

SplitOverrides split_overrides(const std::vector<std::string>& overrides, const std::string& command) {
  SplitOverrides out;
  const auto env_keys = EnvConfig::keys();
  std::vector<std::string> train_keys;
  for (const auto& k : key_specs()) train_keys.push_back(k.name);
  auto has = [](const std::vector<std::string>& keys, const std::string& key) {
    return std::find(keys.begin(), keys.end(), key) != keys.end();
  };
  auto list = [](const std::vector<std::string>& keys) {
    std::string s;
    for (const auto& k : keys) s += (s.empty() ? "" : ", ") + k;
    return s;
  };
  const std::string source = "--set of galopp " + command;
  const bool trains = command == "train";
  for (const auto& kv : overrides) {
    std::string key, value;
    config::split_override(kv, source, &key, &value);
    if (has(env_keys, key)) {
      out.env.push_back(kv);
    } else if (has(train_keys, key) && trains) {
      out.train.push_back(kv);
    } else if (has(train_keys, key)) {
      throw ValueError("--set " + kv + ": '" + key + "' is a train key, which galopp " + command +
                       " does not use (only galopp train does); env keys: " + list(env_keys));
    } else {
      throw ValueError("--set " + kv + ": unknown key '" + key + "' for galopp " + command +
                       "; env keys: " + list(env_keys) + (trains ? "; train keys: " + list(train_keys) : ""));
    }
  }
  return out;
}

void check_run_shape(const TrainConfig& cfg, int episode_length, int world) {
  if (cfg.num_envs % world != 0) {
    throw ValueError("num_envs = " + std::to_string(cfg.num_envs) +
                     " must be a multiple of WORLD_SIZE = " + std::to_string(world));
  }
  if (episode_length % cfg.rollout_steps != 0) {
    throw ValueError("rollout_steps = " + std::to_string(cfg.rollout_steps) + " must divide episode_length = " +
                     std::to_string(episode_length) + " (updates align with episode boundaries)");
  }
}

double learner_reward_scale(const TrainConfig& cfg, const std::vector<int>& free_cells, const std::string& map) {
  const auto [fewest, most] = std::minmax_element(free_cells.begin(), free_cells.end());
  if (cfg.reward_scale == 0 && *fewest != *most) {
    throw ValueError("reward_scale = 0 (1 / free cells) needs maps of one free-cell count; map = " + map +
                     " gives a pool of " + std::to_string(free_cells.size()) + " maps with " + std::to_string(*fewest) +
                     " to " + std::to_string(*most) +
                     " free cells: set reward_scale (e.g. 1 / the mean free-cell count)");
  }
  return cfg.reward_scale > 0 ? cfg.reward_scale : 1.0 / free_cells.front();
}

}  // namespace galopp
