// CPU vs CUDA differential runs, CUDA graph capture and the device-side error word.
// Skipped where torch sees no CUDA device (CI); run on the GPU machine by
// scripts/gpu.sh test. GALOPP_DIFF_STEPS overrides the 10,000 steps per variant.
#include <cstdlib>

#include "tests/test_util.h"
#include "vecenv/backend.h"
#include "vecenv/evaluate.h"

#ifdef GALOPP_WITH_CUDA
#include <ATen/cuda/CUDAGraph.h>
#include <c10/cuda/CUDAGuard.h>
#include <c10/cuda/CUDAStream.h>
#endif

namespace galopp {
namespace {

using namespace galopp::testing;

#define SKIP_WITHOUT_CUDA() \
  if (!have_cuda()) GTEST_SKIP() << "no CUDA device: differential tests run on the GPU machine"

int env_int(const char* name, int fallback) {
  const char* s = std::getenv(name);
  return s && *s ? std::atoi(s) : fallback;
}
int diff_steps() { return env_int("GALOPP_DIFF_STEPS", 10000); }

// Buffers with an agent dimension at index 1.
bool has_agent_dim(Buffer b) {
  switch (b) {
    case Buffer::kObs:
    case Buffer::kState:
    case Buffer::kAdjacency:
    case Buffer::kLocalized:
    case Buffer::kIsAnchor:
    case Buffer::kPosition:
    case Buffer::kFinalObs:
    case Buffer::kFinalState:
    case Buffer::kFinalAdjacency:
    case Buffer::kFinalLocalized:
    case Buffer::kActions:
    case Buffer::kAgentMaps:
      return true;
    default:
      return false;
  }
}

// "" when equal (within tolerance for floats from transcendental functions), else the first
// (env, agent, field) that differs.
std::string compare(Buffer b, const torch::Tensor& cpu, const torch::Tensor& gpu_on_cpu) {
  torch::Tensor bad;
  if (b == Buffer::kState || b == Buffer::kFinalState) {
    // [mu_r, mu_c, S00, S01, S10, S11]: 1e-5 relative; mu also passes within 1e-4 cells
    // absolute (SPEC 11). Sigma has no absolute slack: a localized Sigma is ~1e-4 itself.
    auto tol = 1e-5 * cpu.abs();
    tol.narrow(-1, 0, 2).clamp_min_(1e-4);
    bad = (cpu - gpu_on_cpu).abs() > tol;
  } else if (b == Buffer::kObs || b == Buffer::kFinalObs) {
    bad = (cpu - gpu_on_cpu).abs() > 1e-6;  // SPEC 8
  } else if (b == Buffer::kActions) {
    return "";  // compared separately, before stepping
  } else {
    bad = cpu != gpu_on_cpu;
  }
  if (!bad.any().item<bool>()) return "";
  auto idx = bad.nonzero()[0];
  std::string where = "env " + std::to_string(idx[0].item<int64_t>());
  if (has_agent_dim(b)) where += ", agent " + std::to_string(idx[1].item<int64_t>());
  auto flat_cpu = cpu.flatten(), flat_gpu = gpu_on_cpu.flatten();
  const int64_t k = bad.flatten().nonzero()[0].item<int64_t>();
  return where + ", field " + buffer_name(b) + " (cpu " + std::to_string(flat_cpu[k].item<double>()) + ", cuda " +
         std::to_string(flat_gpu[k].item<double>()) + ")";
}

std::string compare_all(const VecEnv& cpu, const VecEnv& gpu, bool cheap_only) {
  static const Buffer cheap[] = {Buffer::kPosition, Buffer::kAdjacency, Buffer::kLocalized, Buffer::kReward,
                                 Buffer::kDone,     Buffer::kT,         Buffer::kMapId};
  if (cheap_only) {
    for (Buffer b : cheap) {
      const std::string d = compare(b, cpu.buffer(b), gpu.buffer(b).cpu());
      if (!d.empty()) return d;
    }
    return "";
  }
  for (int k = 0; k < static_cast<int>(Buffer::kCount); ++k) {
    const Buffer b = static_cast<Buffer>(k);
    const std::string d = compare(b, cpu.buffer(b), gpu.buffer(b).cpu());
    if (!d.empty()) return d;
  }
  return "";
}

struct Variant {
  std::string name;
  EnvConfig cfg;
  std::string policy;  // random, rs, rsec, gs
};

void PrintTo(const Variant& v, std::ostream* os) { *os << v.name << " (" << v.policy << ")"; }

void run_differential(const Variant& v, int envs, int steps) {
  // GALOPP_DIFF_THREADS: CPU threads of the reference (0: all cores; set it when shards of
  // the suite run side by side, as scripts/gpu.sh test does).
  VecEnv cpu(v.cfg, envs, 1234, torch::kCPU, env_int("GALOPP_DIFF_THREADS", 0)), gpu(v.cfg, envs, 1234, torch::kCUDA);
  ASSERT_EQ(compare_all(cpu, gpu, false), "") << v.name << " after reset";
  torch::manual_seed(99);
  for (int t = 1; t <= steps; ++t) {
    if (v.policy == "random") {
      auto a = torch::randint(0, kNumActions, {envs, v.cfg.num_agents}, torch::kInt32);
      cpu.step(a);
      gpu.step(a.to(torch::kCUDA));
    } else {
      const Baseline kind = parse_baseline(v.policy);
      cpu.baseline_actions(kind);
      gpu.baseline_actions(kind);
      const auto ga = gpu.actions().cpu();
      if (!torch::equal(cpu.actions(), ga)) {
        auto idx = (cpu.actions() != ga).nonzero()[0];
        FAIL() << v.name << ": first difference at step " << t << ", env " << idx[0].item<int64_t>() << ", agent "
               << idx[1].item<int64_t>() << ", field actions (" << v.policy << ")";
      }
      cpu.step();
      gpu.step();
    }
    const bool full = t % 64 == 0 || t == steps;
    const std::string d = compare_all(cpu, gpu, !full);
    ASSERT_EQ(d, "") << v.name << ": first difference at step " << t << ", " << d;
  }
  gpu.check_errors();
}

std::vector<Variant> variants() {
  std::vector<Variant> out;
  auto with = [](auto f) {
    EnvConfig c;
    f(c);
    return c;
  };
  for (const char* p : {"random", "rs", "rsec", "gs"}) out.push_back({std::string("paper_") + p, EnvConfig{}, p});
  out.push_back({"centralized_two_room", with([](EnvConfig& c) {
                   c.map = "two_room";
                   c.map_sharing = "centralized";
                 }),
                 "random"});
  out.push_back({"no_los_four_room_gs", with([](EnvConfig& c) {
                   c.map = "four_room";
                   c.line_of_sight = false;
                 }),
                 "gs"});
  out.push_back({"l5_open_rsec", with([](EnvConfig& c) {
                   c.sensing_range = 5;
                   c.comm_range = 8;
                 }),
                 "rsec"});
  out.push_back({"l6_four_room", with([](EnvConfig& c) {
                   c.map = "four_room";
                   c.sensing_range = 6;
                   c.comm_range = 6;
                 }),
                 "random"});
  const char* maps[] = {"open_room", "two_room", "four_room"};
  int k = 0;
  for (int n = 2; n <= 5; ++n) {
    for (int anchors = 1; anchors <= n; ++anchors, ++k) {
      out.push_back({"N" + std::to_string(n) + "_K" + std::to_string(anchors) + "_" + maps[k % 3],
                     with([&](EnvConfig& c) {
                       c.map = maps[k % 3];
                       c.num_agents = n;
                       c.num_anchors = anchors;
                       c.comm_range = 7;
                       c.spawn = k % 2 ? "uniform" : "connected";
                       c.episode_length = 300 + 100 * (k % 4);
                     }),
                     k % 3 == 0 ? "rs" : "random"});
    }
  }
  out.push_back({"random_maps_uniform_rs", with([](EnvConfig& c) {
                   c.map = "random";
                   c.pool_size = 64;
                   c.spawn = "uniform";
                   c.comm_range = 6;
                   c.episode_length = 200;
                 }),
                 "rs"});
  out.push_back({"random_maps_dense_gs", with([](EnvConfig& c) {
                   c.map = "random";
                   c.pool_size = 32;
                   c.obstacle_density = 0.35;
                   c.episode_length = 250;
                 }),
                 "gs"});
  out.push_back({"random_maps_rsec_l5", with([](EnvConfig& c) {
                   c.map = "random";
                   c.pool_size = 16;
                   c.sensing_range = 5;
                   c.comm_range = 5;
                   c.num_agents = 5;
                   c.num_anchors = 2;
                 }),
                 "rsec"});
  return out;
}

class Differential : public ::testing::TestWithParam<Variant> {};

TEST_P(Differential, CpuAndCudaAgree) {
  SKIP_WITHOUT_CUDA();
  run_differential(GetParam(), 256, diff_steps());
}

INSTANTIATE_TEST_SUITE_P(Variants, Differential, ::testing::ValuesIn(variants()),
                         [](const auto& info) { return info.param.name; });

// Every step kernel the backend offers (GALOPP_CUDA_STEP) against the CPU, on a few
// variants for GALOPP_VARIANT_STEPS steps (default 400, across an episode end).
#ifdef GALOPP_WITH_CUDA
TEST(Cuda, EveryStepKernelVariantAgreesWithTheCpu) {
  SKIP_WITHOUT_CUDA();
  const auto all = variants();
  const char* picks[] = {"paper_gs", "centralized_two_room", "N5_K2_two_room", "random_maps_rsec_l5"};
  const char* before = std::getenv("GALOPP_CUDA_STEP");
  const std::string saved = before ? before : "";
  for (const std::string& kernel : cuda_step_variants()) {
    setenv("GALOPP_CUDA_STEP", kernel.c_str(), 1);
    for (const char* pick : picks) {
      for (const Variant& v : all) {
        if (v.name != pick) continue;
        Variant short_run = v;
        short_run.cfg.episode_length = 300;
        SCOPED_TRACE("step kernel " + kernel + ", " + v.name);
        // 61 envs on the first: a warp kernel's last block holds fewer envs than warps.
        run_differential(short_run, pick == picks[0] ? 61 : 64, env_int("GALOPP_VARIANT_STEPS", 400));
      }
    }
  }
  if (before)
    setenv("GALOPP_CUDA_STEP", saved.c_str(), 1);
  else
    unsetenv("GALOPP_CUDA_STEP");
  EXPECT_THROW(
      {
        setenv("GALOPP_CUDA_STEP", "no_such_kernel", 1);
        VecEnv bad(EnvConfig{}, 1, 0, torch::kCUDA);
      },
      std::invalid_argument);
  if (before)
    setenv("GALOPP_CUDA_STEP", saved.c_str(), 1);
  else
    unsetenv("GALOPP_CUDA_STEP");
}

// A staged kernel whose images [N, C] exceed shared memory (6 agents x 100 x 100 cells x 4 B
// = 240 KB > 227 KB) runs the global-memory kernel instead, with the same results.
TEST(Cuda, StagedKernelFallsBackWhenImagesDoNotFitInSharedMemory) {
  SKIP_WITHOUT_CUDA();
  Variant v{"large_random_maps", EnvConfig{}, "gs"};
  v.cfg.map = "random";
  v.cfg.random_height = 100;
  v.cfg.random_width = 100;
  v.cfg.pool_size = 4;
  v.cfg.num_agents = 6;
  v.cfg.num_anchors = 2;
  v.cfg.episode_length = 120;
  run_differential(v, 32, env_int("GALOPP_VARIANT_STEPS", 400) / 2);
}
#endif

TEST(Cuda, InvalidActionIsRaisedAtTheNextCheckAndItsEnvIsNotStepped) {
  SKIP_WITHOUT_CUDA();
  VecEnv env(EnvConfig{}, 4, 3, torch::kCUDA);
  auto a = torch::zeros({4, 4}, torch::dtype(torch::kInt32).device(torch::kCUDA));
  env.step(a);
  const auto before = env.buffer(Buffer::kPenalty).clone();
  a[2][1] = 7;
  env.step(a);  // returns without synchronizing
  try {
    env.check_errors();
    FAIL() << "no error raised";
  } catch (const ValueError& e) {
    EXPECT_NE(std::string(e.what()).find("action 7 of env 2, agent 1"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(torch::equal(env.buffer(Buffer::kPenalty)[2], before[2]));    // env 2 untouched
  EXPECT_FALSE(torch::equal(env.buffer(Buffer::kPenalty)[0], before[0]));   // others stepped
  EXPECT_NO_THROW(env.check_errors());                                      // cleared
  EXPECT_THROW(env.step(torch::zeros({4, 4}, torch::kInt32)), ValueError);  // host tensor
}

// reset(mask) on the device selects the same envs as on the CPU, and the two backends go
// on agreeing while their episodes end at different steps.
TEST(Cuda, PartialResetAgreesWithTheCpu) {
  SKIP_WITHOUT_CUDA();
  EnvConfig c;
  c.map = "random";
  c.pool_size = 8;
  c.episode_length = 40;
  c.comm_range = 6;
  VecEnv cpu(c, 16, 5), gpu(c, 16, 5, torch::kCUDA);
  const auto mask = torch::arange(16) % 3 == 1;
  for (int t = 1; t <= 100; ++t) {
    if (t % 15 == 0) {
      cpu.reset(mask);
      gpu.reset(mask.to(torch::kCUDA));
      ASSERT_EQ(compare_all(cpu, gpu, false), "") << "after the reset at step " << t;
    }
    cpu.baseline_actions(kBaselineGS);
    gpu.step(cpu.actions().to(torch::kCUDA));
    cpu.step();
    ASSERT_EQ(compare_all(cpu, gpu, t % 10 != 0), "") << "step " << t;
  }
  EXPECT_THROW(gpu.reset(mask), ValueError);  // a host mask for a device env
  gpu.check_errors();
}

TEST(Cuda, BaselineAndStepCaptureInACudaGraph) {
  SKIP_WITHOUT_CUDA();
#ifdef GALOPP_WITH_CUDA
  EnvConfig c;
  c.episode_length = 40;
  VecEnv eager(c, 64, 5, torch::kCUDA), graphed(c, 64, 5, torch::kCUDA);
  auto stream = c10::cuda::getStreamFromPool();
  at::cuda::CUDAGraph graph;
  {
    c10::cuda::CUDAStreamGuard guard(stream);
    graph.capture_begin();
    try {
      for (int k = 0; k < 10; ++k) {
        graphed.baseline_actions(kBaselineGS);
        graphed.step();
      }
    } catch (...) {
      graph.capture_end();  // leave no stream capturing behind for the tests that follow
      throw;
    }
    graph.capture_end();
  }
  // Capture records without running: the graphed env is still at its reset state.
  EXPECT_EQ(graphed.buffer(Buffer::kT).max().item<int>(), 0);
  for (int rep = 0; rep < 9; ++rep) {
    graph.replay();
    for (int k = 0; k < 10; ++k) {
      eager.baseline_actions(kBaselineGS);
      eager.step();
    }
  }
  torch::cuda::synchronize();
  EXPECT_EQ(first_difference(snapshot(eager), snapshot(graphed)), "");
  EXPECT_GT(eager.buffer(Buffer::kEpisodesDone).min().item<int>(), 0);  // crossed auto-resets
#endif
}

}  // namespace
}  // namespace galopp
