// Helpers shared by the tests: small maps on disk, placing agents, buffer snapshots, temp dirs.
#pragma once

#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <fstream>
#include <string>
#include <utility>
#include <vector>

#include "tests/test_errors.h"
#include "common/errors.h"
#include "common/files.h"
#include "vecenv/vec_env.h"

namespace galopp::testing {

// Whether this build has the CUDA backend and the machine a CUDA device (GPU tests skip without).
inline bool have_cuda() {
#ifdef GALOPP_WITH_CUDA
  return torch::cuda::is_available();
#else
  return false;
#endif
}

// An empty directory galopp_<name> under the test temp dir (removed first if present).
inline std::string temp_dir(const std::string& name) {
  const std::string d = std::string(::testing::TempDir()) + "/galopp_" + name;
  remove_tree(d);
  make_directories(d);
  return d;
}

// The file name carries the process id: ctest runs each test in its own process, in
// parallel, and two tests writing one path raced (seen: "map ... is empty").
inline std::string write_map(const std::string& name, const std::vector<std::string>& rows) {
  const std::string path = std::string(::testing::TempDir()) + "/" + name + "_" + std::to_string(::getpid()) + ".txt";
  std::ofstream out(path);
  for (const auto& r : rows) out << r << "\n";
  return path;
}

inline std::vector<std::string> open_rows(int h, int w) { return std::vector<std::string>(h, std::string(w, '.')); }

inline EnvConfig small_config(const std::string& map_path, int n, int k, int l, double rho) {
  EnvConfig c;
  c.map = map_path;
  c.num_agents = n;
  c.num_anchors = k;
  c.sensing_range = l;
  c.comm_range = rho;
  return c;
}

// Puts env e's agents on the given cells with a fresh filter (as a reset would) and
// recomputes nothing else: the next step moves from there.
inline void place(VecEnv& env, int e, const std::vector<std::pair<int, int>>& cells) {
  auto pos = env.buffer(Buffer::kPosition);
  auto st = env.buffer(Buffer::kState);
  for (size_t i = 0; i < cells.size(); ++i) {
    pos[e][i][0] = cells[i].first;
    pos[e][i][1] = cells[i].second;
    st[e][i] = torch::tensor({float(cells[i].first), float(cells[i].second), 0.f, 0.f, 0.f, 0.f});
  }
}

// place() in every env of the batch at once.
inline void place_all(VecEnv& env, const std::vector<std::pair<int, int>>& cells) {
  auto pos = env.buffer(Buffer::kPosition);
  auto st = env.buffer(Buffer::kState);
  for (size_t i = 0; i < cells.size(); ++i) {
    const int64_t a = static_cast<int64_t>(i);
    pos.select(1, a).select(1, 0).fill_(cells[i].first);
    pos.select(1, a).select(1, 1).fill_(cells[i].second);
    st.select(1, a).copy_(
        torch::tensor({float(cells[i].first), float(cells[i].second), 0.f, 0.f, 0.f, 0.f}).expand({env.num_envs(), 6}));
  }
}

// Upper 0.1% point of the chi-square distribution with df degrees of freedom, by the
// Wilson-Hilferty approximation; slightly above the exact value (scipy.stats.chi2.ppf(0.999,
// df): df 4: 18.72 vs 18.47, df 6: 22.68 vs 22.46, df 23: 49.85 vs 49.73, df 503: 606.76 vs
// 606.74).
inline double chi2_critical_p001(int df) {
  const double z = 3.090232306;  // standard normal upper 0.1% point
  const double k = df, a = 2.0 / (9.0 * k);
  const double c = 1.0 - a + z * std::sqrt(a);
  return k * c * c * c;
}

// Pearson's statistic sum (observed - expected)^2 / expected.
inline double pearson(const std::vector<double>& observed, const std::vector<double>& expected) {
  double chi = 0;
  for (size_t k = 0; k < observed.size(); ++k) {
    chi += (observed[k] - expected[k]) * (observed[k] - expected[k]) / expected[k];
  }
  return chi;
}

inline torch::Tensor actions_of(const VecEnv& env, const std::vector<int>& per_agent) {
  auto a = torch::tensor(std::vector<int32_t>(per_agent.begin(), per_agent.end()), torch::kInt32);
  return a.unsqueeze(0).repeat({env.num_envs(), 1}).contiguous();
}

inline std::vector<torch::Tensor> snapshot(const VecEnv& env) {
  std::vector<torch::Tensor> out;
  for (int b = 0; b < static_cast<int>(Buffer::kCount); ++b) out.push_back(env.buffer(static_cast<Buffer>(b)).clone());
  return out;
}

// Name of the first buffer that differs, or "".
inline std::string first_difference(const std::vector<torch::Tensor>& a, const std::vector<torch::Tensor>& b) {
  for (size_t k = 0; k < a.size(); ++k) {
    if (!torch::equal(a[k], b[k])) return buffer_name(static_cast<Buffer>(k));
  }
  return "";
}

// Max over agents of the agent maps equals the ground truth (SPEC 7 invariant).
inline bool invariant_holds(const VecEnv& env) {
  return torch::equal(std::get<0>(env.buffer(Buffer::kAgentMaps).max(1)), env.buffer(Buffer::kPenalty));
}

}  // namespace galopp::testing
