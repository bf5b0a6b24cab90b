#include "train/checkpoint.h"

#include <c10/core/DeviceGuard.h>

#include <map>

#include "common/config_keys.h"
#include "common/errors.h"
#include "common/files.h"
#include "train/archive_io.h"

namespace galopp {

namespace {
// What load_policy needs to rebuild the network:
// [N, g, H, W, T, shared_actor, actor_concat, mask_blocked, last_action, hidden1, hidden2].
torch::Tensor shape_tensor(const NetShape& s) {
  return torch::tensor({int64_t(s.num_agents), int64_t(s.window), int64_t(s.height), int64_t(s.width),
                        int64_t(s.episode_length), int64_t(s.shared_actor), int64_t(s.actor_concat),
                        int64_t(s.mask_blocked), int64_t(s.last_action), int64_t(s.hidden1), int64_t(s.hidden2)},
                       torch::kInt64);
}

// The inverse of shape_tensor. Entries absent in older files keep NetShape's defaults (no
// actor_concat, mask_blocked, last_action; the paper's hidden widths).
NetShape shape_of(const torch::Tensor& t) {
  const torch::Tensor shape = t.cpu();
  const auto at = [&](int64_t i) { return shape[i].item<int64_t>(); };
  NetShape s;
  s.num_agents = static_cast<int>(at(0));
  s.window = static_cast<int>(at(1));
  s.height = static_cast<int>(at(2));
  s.width = static_cast<int>(at(3));
  s.episode_length = static_cast<int>(at(4));
  s.shared_actor = at(5) != 0;
  s.actor_concat = shape.numel() > 6 && at(6) != 0;
  s.mask_blocked = shape.numel() > 7 && at(7) != 0;
  s.last_action = shape.numel() > 8 && at(8) != 0;
  if (shape.numel() > 10) {
    s.hidden1 = static_cast<int>(at(9));
    s.hidden2 = static_cast<int>(at(10));
  }
  return s;
}
}  // namespace

void save_checkpoint(Trainer& t, const std::string& path) {
  const c10::DeviceGuard guard(t.device());
  if (t.episode_step() != 0) throw std::logic_error("checkpoints are taken at episode boundaries");
  torch::serialize::OutputArchive archive, model, optim;
  t.net()->save(model);
  t.optimizer().save(optim);
  archive.write("model", model);
  archive.write("optimizer", optim);
  archive.write("value_mean", t.value_norm().mean);
  archive.write("value_var", t.value_norm().var);
  archive.write("value_count", t.value_norm().count);
  archive.write("counters", torch::tensor({t.env_steps(), t.updates()}, torch::kInt64));
  archive.write("rng_state", t.generator().get_state());
  // Envs run in lock step, so one episode counter describes every env of every rank; a
  // resume may use another number of ranks.
  archive.write("env_episode", t.env().buffer(Buffer::kEpisode).max().cpu());
  archive.write("env_episodes_done", t.env().buffer(Buffer::kEpisodesDone).max().cpu());
  archive.write("env_config", c10::IValue(t.env_config().to_yaml()));
  archive.write("train_config", c10::IValue(t.config().to_yaml()));
  archive.write("shape", shape_tensor(t.net()->shape()));
  save_archive(archive, path);
}

namespace {

// A saved config's "key: value" lines by key.
std::map<std::string, std::string> yaml_map(const std::string& text) {
  const auto lines = config::yaml_lines(text);
  return {lines.begin(), lines.end()};
}

std::string join(const std::vector<std::string>& parts, const std::string& sep) {
  std::string out;
  for (const auto& p : parts) out += (out.empty() ? "" : sep) + p;
  return out;
}

[[noreturn]] void refuse_checkpoint(const std::string& path, const std::string& what, const std::string& saved,
                                    const std::string& run) {
  throw ValueError("checkpoint " + path + " is of another run: " + what + " = " + saved + " in the checkpoint, " + run +
                   " in this run");
}

}  // namespace

void load_checkpoint(Trainer& t, const std::string& path) {
  const c10::DeviceGuard guard(t.device());
  torch::serialize::InputArchive archive, model, optim;
  load_archive(archive, path, t.device(), "checkpoint");
  try {
    // The run must be the checkpoint's: the same env config, team shape and env count.
    {
      c10::IValue env_yaml, train_yaml;
      archive.read("env_config", env_yaml);
      archive.read("train_config", train_yaml);
      const auto differ = env_config_differences(env_yaml.toStringRef(), t.env_config());
      if (!differ.empty()) {
        throw ValueError("checkpoint " + path + " is of another run: its env config differs (" + join(differ, "; ") +
                         ")");
      }
      torch::Tensor shape;
      archive.read("shape", shape);
      const NetShape saved = shape_of(shape), &s = t.net()->shape();
      const int64_t saved_shape[] = {saved.num_agents, saved.window,         saved.height,
                                     saved.width,      saved.episode_length, int(saved.shared_actor),
                                     saved.hidden1,    saved.hidden2};
      const int64_t run_shape[] = {s.num_agents,        s.window,  s.height, s.width, s.episode_length,
                                   int(s.shared_actor), s.hidden1, s.hidden2};
      const char* names[] = {"num_agents",     "window",       "height",  "width",
                             "episode_length", "shared_actor", "hidden1", "hidden2"};
      for (int i = 0; i < 8; ++i) {
        if (saved_shape[i] != run_shape[i]) {
          refuse_checkpoint(path, std::string("network ") + names[i], std::to_string(saved_shape[i]),
                            std::to_string(run_shape[i]));
        }
      }
      const auto saved_envs = yaml_map(train_yaml.toStringRef())["num_envs"];
      if (saved_envs != std::to_string(t.config().num_envs)) {
        refuse_checkpoint(path, "num_envs", saved_envs, std::to_string(t.config().num_envs));
      }
    }
    archive.read("model", model);
    t.net()->load(model);
    archive.read("optimizer", optim);
    t.optimizer().load(optim);
    torch::Tensor mean, var, count;
    archive.read("value_mean", mean);
    archive.read("value_var", var);
    archive.read("value_count", count);
    t.value_norm().mean.copy_(mean);
    t.value_norm().var.copy_(var);
    t.value_norm().count.copy_(count);
    torch::Tensor counters, rng, episode, episodes_done;
    archive.read("counters", counters);
    archive.read("rng_state", rng);
    archive.read("env_episode", episode);
    archive.read("env_episodes_done", episodes_done);
    counters = counters.cpu();
    t.generator().set_state(rng.cpu());
    t.env().buffer(Buffer::kEpisode).fill_(episode.item<int64_t>());
    t.env().buffer(Buffer::kEpisodesDone).fill_(episodes_done.item<int64_t>());
    t.resume_at(counters[0].item<int64_t>(), counters[1].item<int64_t>());
  } catch (const c10::Error& e) {  // a sound archive that is not a galopp checkpoint
    throw ValueError("checkpoint file '" + path + "' is not a galopp checkpoint: " + first_line(e.what_without_backtrace()));
  }
}

void export_policy(Trainer& t, const std::string& path) {
  const c10::DeviceGuard guard(t.device());
  torch::serialize::OutputArchive archive, model;
  t.net()->save(model);
  archive.write("model", model);
  archive.write("shape", shape_tensor(t.net()->shape()));
  archive.write("env_config", c10::IValue(t.env_config().to_yaml()));
  save_archive(archive, path);
}

GaloppNet load_policy(const std::string& path, const torch::Device& device) {
  torch::serialize::InputArchive archive, model;
  load_archive(archive, path, device, "policy");
  try {
    torch::Tensor shape;
    archive.read("shape", shape);
    GaloppNet net(shape_of(shape));
    archive.read("model", model);
    net->load(model);
    net->to(device);
    net->eval();
    return net;
  } catch (const c10::Error& e) {  // a sound archive that is not a galopp policy
    throw ValueError("policy file '" + path + "' is not a galopp policy: " + first_line(e.what_without_backtrace()));
  }
}

std::string recorded_env_config(const std::string& path) {
  torch::serialize::InputArchive archive;
  load_archive(archive, path, torch::kCPU, "policy");
  c10::IValue yaml;
  if (!archive.try_read("env_config", yaml) || !yaml.isString()) return "";
  return yaml.toStringRef();
}

std::vector<std::string> env_config_differences(const std::string& recorded_yaml, const EnvConfig& cfg) {
  const auto recorded = yaml_map(recorded_yaml);
  std::vector<std::string> out;
  for (const auto& [key, value] : yaml_map(cfg.to_yaml())) {
    const auto it = recorded.find(key);
    if (it != recorded.end() && it->second != value) out.push_back(key + ": " + it->second + " (trained) vs " + value + " (here)");
  }
  return out;
}

void check_policy_env_config(const std::string& what, const std::string& recorded_yaml, const EnvConfig& cfg,
                             const std::string& allow) {
  const auto differ = env_config_differences(recorded_yaml, cfg);
  if (differ.empty()) return;
  throw ValueError(what + " was trained for another env config: " + join(differ, "; ") + " (" + allow +
                   " evaluates it anyway)");
}

}  // namespace galopp
