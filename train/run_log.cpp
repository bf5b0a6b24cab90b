#include "train/run_log.h"

#include <nlohmann/json.hpp>

#include <fstream>
#include <sstream>

#include "common/files.h"

namespace galopp {

namespace {

const std::string kProgressHeader =
    "update,env_steps,sps,episodes,episode_return,disconnection_pct,policy_loss,value_loss,entropy,approx_kl,"
    "clipfrac,explained_variance,grad_norm,lr,env_s,inference_s,learn_s\n";

// Keeps the rows of a log (progress.csv when csv_file, else metrics.jsonl) up to update
// `updates`. The CSV header is written anew: a run killed before its first flush leaves an
// empty file. The trimmed log replaces the old one by rename, so a kill here tears nothing.
void trim_log(const std::string& path, bool csv_file, int64_t updates) {
  std::ifstream in(path);
  std::string line, kept = csv_file ? kProgressHeader : "";
  while (std::getline(in, line)) {
    if (csv_file && line.rfind("update,", 0) == 0) continue;  // the header
    int64_t u = -1;
    try {
      u = csv_file ? std::stoll(line.substr(0, line.find(',')))
                   : nlohmann::json::parse(line).at("update").get<int64_t>();
    } catch (const std::exception&) {
      continue;  // a torn last line
    }
    if (u <= updates) kept += line + "\n";
  }
  atomic_write_text(path, kept);
}

}  // namespace

RunLog::RunLog(const EnvConfig& env_cfg, const TrainConfig& cfg, bool write, bool resume, int64_t updates) {
  const std::string& dir = cfg.run_dir;
  if (write) atomic_write_text(dir + "/config.yaml", "env:\n" + env_cfg.to_yaml("  ") + "train:\n" + cfg.to_yaml("  "));
  const bool fresh = !(resume && file_exists(dir + "/progress.csv"));
  if (!fresh && write) {
    trim_log(dir + "/progress.csv", true, updates);
    trim_log(dir + "/metrics.jsonl", false, updates);
  }
  if (!write) return;
  csv_ = dir + "/progress.csv";
  jsonl_ = dir + "/metrics.jsonl";
  if (fresh) {
    atomic_write_text(csv_, kProgressHeader);
    atomic_write_text(jsonl_, "");
  }
}

void RunLog::append(const UpdateLog& l) {
  if (csv_.empty()) return;  // not the writing rank
  std::ostringstream csv;
  csv << l.update << "," << l.env_steps << "," << l.sps << "," << l.episodes << ","
      << (l.episodes ? std::to_string(l.episode_return) : "") << ","
      << (l.episodes ? std::to_string(l.disconnection_pct) : "") << "," << l.policy_loss << "," << l.value_loss << ","
      << l.entropy << "," << l.approx_kl << "," << l.clipfrac << "," << l.explained_variance << "," << l.grad_norm
      << "," << l.lr << "," << l.env_s << "," << l.inference_s << "," << l.learn_s << "\n";
  append_text(csv_, csv.str());
  nlohmann::json j = {{"update", l.update},
                      {"env_steps", l.env_steps},
                      {"sps", l.sps},
                      {"policy_loss", l.policy_loss},
                      {"value_loss", l.value_loss},
                      {"entropy", l.entropy},
                      {"approx_kl", l.approx_kl},
                      {"clipfrac", l.clipfrac},
                      {"explained_variance", l.explained_variance},
                      {"grad_norm", l.grad_norm},
                      {"lr", l.lr},
                      {"env_s", l.env_s},
                      {"inference_s", l.inference_s},
                      {"learn_s", l.learn_s}};
  if (l.episodes) {
    j["episode_return"] = l.episode_return;
    j["disconnection_pct"] = l.disconnection_pct;
  }
  append_text(jsonl_, j.dump() + "\n");
}

}  // namespace galopp
