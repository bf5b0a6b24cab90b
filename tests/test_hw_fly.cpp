// End to end: the executor flies three simulated Crazyflies (galopp-cfsim, a separate
// process on UDP) with the GS baseline, 1 anchor + 2 auxiliaries, through take-off, 100
// grid steps and landing; and the fault cases: 20% packet loss both ways, a drone that
// stops answering, a position jump, a go_to outside the geofence.
//
// Every test runs on its own port block so that ctest -j can run them side by side.
#include <gtest/gtest.h>

#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <thread>

#include "hw/executor.h"

extern char** environ;

namespace galopp::hw {
namespace {

struct CfSim {
  pid_t pid = -1;
  std::string log_path;
  CfSim(int port, const std::string& name, std::vector<std::string> extra) {
    log_path = (std::filesystem::temp_directory_path() / ("galopp_cfsim_" + name + ".jsonl")).string();
    std::vector<std::string> args{GALOPP_CFSIM_PATH,    "--drones",      "3",     "--port",
                                  std::to_string(port), "--command-log", log_path};
    args.insert(args.end(), extra.begin(), extra.end());
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    EXPECT_EQ(posix_spawn(&pid, argv[0], nullptr, nullptr, argv.data(), environ), 0);
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
  }
  ~CfSim() {
    if (pid > 0) {
      kill(pid, SIGTERM);
      waitpid(pid, nullptr, 0);
    }
  }
  std::vector<nlohmann::json> events() const {
    std::vector<nlohmann::json> out;
    std::ifstream in(log_path);
    for (std::string line; std::getline(in, line);) out.push_back(nlohmann::json::parse(line));
    return out;
  }
};

EnvConfig three_drones() {
  EnvConfig cfg;  // open_room, 30 x 30
  cfg.num_agents = 3;
  cfg.num_anchors = 1;
  return cfg;
}

SafetyLimits o_limits() { return SafetyLimits{}; }

ExecutorOptions options(int port) {
  ExecutorOptions o;
  for (int i = 0; i < 3; ++i) o.uris.push_back("udp://127.0.0.1:" + std::to_string(port + i));
  o.steps = 100;
  o.seed = 0;
  o.limits.max_speed_m_s = 1.0;
  o.limits.min_leg_duration_s = 0.5;
  o.limits.takeoff_duration_s = 1.0;
  o.limits.land_duration_s = 1.0;
  o.limits.arrival_timeout_s = 1.0;
  // A loaded 2-core CI machine can leave the executor unscheduled for more than the
  // default 0.5 s (seen under parallel ctest): the tests' watchdog allows 2 s.
  o.limits.watchdog_s = 2.0;
  o.verbose = false;
  return o;
}

// The simulator's prediction, independently of the executor: the same env, seed and
// policy stepped alone; the cells at grid steps 0, 10, ..., 100.
std::vector<std::vector<Cell>> predicted_cells(const EnvConfig& cfg, uint64_t seed, int steps, int every) {
  VecEnv env(cfg, 1, seed, torch::kCPU, 1);
  env.reset();
  const PolicyFn gs = baseline_policy(kBaselineGS);
  std::vector<std::vector<Cell>> out;
  auto snap = [&] {
    const auto p = env.buffer(Buffer::kPosition).accessor<int32_t, 3>();
    std::vector<Cell> c;
    for (int i = 0; i < cfg.num_agents; ++i) c.push_back({p[0][i][0], p[0][i][1]});
    out.push_back(c);
  };
  snap();
  for (int t = 1; t <= steps; ++t) {
    gs(env);
    env.step();
    if (t % every == 0) snap();
  }
  return out;
}

void expect_all_landed(const CfSim& sim, const std::vector<int>& drones) {
  for (int d : drones) {
    bool landed = false;
    for (const auto& e : sim.events())
      if (e["drone"] == d && e["event"] == "landed") landed = true;
    EXPECT_TRUE(landed) << "drone " << d << " never landed";
  }
}

// The last takeoff-relative time a drone landed, from the simulator's own log.
double landed_at(const CfSim& sim, int drone) {
  double t = -1;
  for (const auto& e : sim.events())
    if (e["drone"] == drone && e["event"] == "landed") t = e["t"];
  return t;
}
double first_takeoff_at(const CfSim& sim, int drone) {
  for (const auto& e : sim.events())
    if (e["drone"] == drone && e["event"] == "takeoff") return e["t"];
  return -1;
}

void fly_and_check_prediction(int port, const std::string& name, std::vector<std::string> sim_args) {
  CfSim sim(port, name, sim_args);
  const EnvConfig cfg = three_drones();
  Executor exec(cfg, baseline_policy(kBaselineGS), options(port));
  const FlightResult r = exec.run();
  ASSERT_TRUE(r.completed) << r.abort_reason;
  EXPECT_EQ(r.grid_steps, 100);
  const auto expected = predicted_cells(cfg, 0, 100, 10);
  ASSERT_EQ(r.legs.size(), expected.size());  // leg 0 (spawn) + 10 legs
  for (size_t k = 0; k < r.legs.size(); ++k) {
    EXPECT_EQ(r.legs[k].grid_step, static_cast<int>(10 * k));
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ(r.legs[k].predicted[i], expected[k][i]) << "leg " << k << " drone " << i;
      EXPECT_EQ(r.legs[k].flown[i], expected[k][i]) << "leg " << k << " drone " << i << ": flew to ("
                                                    << r.legs[k].flown[i].r << ", " << r.legs[k].flown[i].c << ")";
    }
  }
  EXPECT_EQ(r.mismatches, 0);
  expect_all_landed(sim, {0, 1, 2});
  // Each drone's last commands: land, then stop (motors off) once on the ground.
  for (int d = 0; d < 3; ++d) {
    std::vector<std::string> commands;
    for (const auto& e : sim.events())
      if (e["drone"] == d && e.contains("command")) commands.push_back(e["event"]);
    ASSERT_GE(commands.size(), 3u) << d;
    EXPECT_EQ(commands.front(), "takeoff") << d;
    EXPECT_EQ(commands.back(), "stop") << d;
    EXPECT_NE(std::find(commands.begin(), commands.end(), "land"), commands.end()) << d;
  }
}

TEST(Fly, ThreeDronesGsHundredStepsMatchThePrediction) { fly_and_check_prediction(19860, "nominal", {}); }

TEST(Fly, TwentyPercentPacketLossBothWays) {
  fly_and_check_prediction(19870, "loss", {"--drop", "0.2", "--seed", "5"});
}

TEST(Fly, StalledDroneLandsEveryoneWithinTheBound) {
  const int port = 19880;
  CfSim sim(port, "stall", {"--stall", "1:4"});  // drone 1 goes silent 4 s after take-off
  ExecutorOptions o = options(port);
  Executor exec(three_drones(), baseline_policy(kBaselineGS), o);
  const FlightResult r = exec.run();
  EXPECT_FALSE(r.completed);
  EXPECT_NE(r.abort_reason.find("watchdog: drone 1"), std::string::npos) << r.abort_reason;
  EXPECT_EQ(r.silent_drones, std::vector<int>({1}));
  EXPECT_LE(r.landed_s - r.abort_s, r.landing_bound_s);
  // From the simulator's clock: the fault at take-off + 4 s, detection within the watchdog,
  // then everyone who answers on the ground within the bound.
  const double fault = first_takeoff_at(sim, 1) + 4.0;
  for (int d : {0, 2}) {
    const double t = landed_at(sim, d);
    ASSERT_GT(t, fault) << d;
    EXPECT_LE(t - fault, o.limits.watchdog_s + r.landing_bound_s) << "drone " << d;
  }
  std::cerr << "stall: landed " << r.landed_s - r.abort_s << " s after the abort (bound " << r.landing_bound_s
            << " s)\n";
}

TEST(Fly, PositionJumpIsRejectedAndLandsEveryone) {
  const int port = 19890;
  CfSim sim(port, "jump", {"--jump", "2:4:0.5,0,0"});
  Executor exec(three_drones(), baseline_policy(kBaselineGS), options(port));
  const FlightResult r = exec.run();
  EXPECT_FALSE(r.completed);
  EXPECT_GE(r.rejected_readings, o_limits().max_rejected_readings);
  EXPECT_NE(r.abort_reason.find("readings: drone 2"), std::string::npos) << r.abort_reason;
  // Detected within a few readings of the jump (4 s after drone 2's take-off).
  EXPECT_LT(r.abort_s, r.legs.empty() ? 1e9 : r.legs.back().t_s + 3.0);
  EXPECT_LE(r.landed_s - r.abort_s, r.landing_bound_s);
  expect_all_landed(sim, {0, 1, 2});  // the jumped drone still answers: it gets its land
  // No go_to was computed from a jumped reading: every leg's measurements were accepted ones.
  for (const auto& leg : r.legs) EXPECT_LT((leg.measured[2] - leg.target[2]).norm(), 0.1);
}

TEST(Fly, GoToOutsideTheGeofenceIsNeverSent) {
  const int port = 19900;
  // A fence 0.6 m inside the walls: the GS agents reach border cells outside it.
  CfSim sim(port, "fence", {"--start", "1.0,1.0;1.6,1.0;2.2,1.0"});
  ExecutorOptions o = options(port);
  o.arena.geofence_margin_m = 0.6;
  o.arena.flight_height_m = 0.4;
  o.arena.layer_step_m = 0.45;
  Executor exec(three_drones(), baseline_policy(kBaselineGS), o);
  const FlightResult r = exec.run();
  EXPECT_FALSE(r.completed);
  EXPECT_NE(r.abort_reason.find("geofence"), std::string::npos) << r.abort_reason;
  EXPECT_GE(r.go_to_refused, 1);
  ArenaConfig fence_cfg = o.arena;
  const Arena fence(fence_cfg);
  int go_tos = 0;
  for (const auto& e : sim.events())
    if (e["event"] == "go_to") {
      ++go_tos;
      const Eigen::Vector3d p(e["x"].get<double>(), e["y"].get<double>(), e["z"].get<double>());
      EXPECT_TRUE(fence.inside_geofence(p)) << e.dump();
    }
  EXPECT_GT(go_tos, 0);
  expect_all_landed(sim, {0, 1, 2});
}

}  // namespace
}  // namespace galopp::hw
