// End to end: the executor flies three simulated Crazyflies (galopp-cfsim, a separate
// process on UDP) with the GS baseline, 1 anchor + 2 auxiliaries, through take-off, 100
// grid steps and landing; the same with a policy trained by `galopp train`; and the fault
// cases: 20% packet loss both ways, a drone that stops answering, a position jump, a go_to
// outside the geofence, a leg that would break the separation, a low battery, Ctrl-C to
// galopp-fly.
//
// Every test runs on its own port block so that ctest -j can run them side by side.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <fstream>
#include <sstream>
#include <thread>

#include "hw/executor.h"
#include "train/checkpoint.h"
#include "train/learned_policy.h"
#include "common/files.h"

extern char** environ;

namespace galopp::hw {
namespace {

// POSIX file helpers (common/files.h), not std::filesystem: libtorch.so interposes its own.
std::string temp_path(const std::string& name) {
  const char* dir = getenv("TMPDIR");
  return std::string(dir && *dir ? dir : "/tmp") + "/" + name;
}

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// A child process with stdout and stderr to `output_path` (when given).
struct Process {
  pid_t pid = -1;
  bool reaped = false;
  int status = 0;
  Process(std::vector<std::string> args, const std::string& output_path = "") {
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    if (!output_path.empty()) {
      posix_spawn_file_actions_addopen(&actions, 1, output_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      posix_spawn_file_actions_adddup2(&actions, 1, 2);
    }
    EXPECT_EQ(posix_spawn(&pid, argv[0], &actions, nullptr, argv.data(), environ), 0) << args[0];
    posix_spawn_file_actions_destroy(&actions);
  }
  Process(const Process&) = delete;
  Process& operator=(const Process&) = delete;
  // The exit code, -1 if it was killed by a signal or is still running after timeout_s.
  int wait_exit(double timeout_s) {
    for (double t = 0; !reaped && t < timeout_s; t += 0.05) {
      if (waitpid(pid, &status, WNOHANG) == pid) reaped = true;
      if (!reaped) std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return reaped && WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }
  ~Process() {
    if (pid > 0 && !reaped) {
      kill(pid, SIGTERM);
      waitpid(pid, nullptr, 0);
    }
  }
};

struct CfSim {
  std::string log_path;
  std::unique_ptr<Process> proc;
  CfSim(int port, const std::string& name, std::vector<std::string> extra) {
    log_path = temp_path("galopp_cfsim_" + name + ".jsonl");
    std::vector<std::string> args{GALOPP_CFSIM_PATH,    "--drones",      "3",     "--port",
                                  std::to_string(port), "--command-log", log_path};
    args.insert(args.end(), extra.begin(), extra.end());
    proc = std::make_unique<Process>(args);
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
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
  o.verbose = getenv("GALOPP_TEST_VERBOSE") != nullptr;
  return o;
}

// The simulator's prediction, independently of the executor: the same env, seed and
// policy stepped alone; the cells at grid steps 0, 10, ..., 100.
std::vector<std::vector<Cell>> predicted_cells(const EnvConfig& cfg, uint64_t seed, int steps, int every,
                                               PolicyFn policy = baseline_policy(kBaselineGS)) {
  VecEnv env(cfg, 1, seed, torch::kCPU, 1);  // at episode 0, the flight's
  std::vector<std::vector<Cell>> out;
  auto snap = [&] {
    const auto p = env.buffer(Buffer::kPosition).accessor<int32_t, 3>();
    std::vector<Cell> c;
    for (int i = 0; i < cfg.num_agents; ++i) c.push_back({p[0][i][0], p[0][i][1]});
    out.push_back(c);
  };
  snap();
  for (int t = 1; t <= steps; ++t) {
    policy(env);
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

// Every copy of drone 1's first land is lost on the way: the executor sees it still at flight
// height, lands it again, and cuts its motors once it is down (before, it gave up after one
// wait and left the motors idling; seen under 20% packet loss).
TEST(Fly, ALostLandIsSentAgainAndTheMotorsStop) {
  const int port = 19960;
  ExecutorOptions o = options(port);
  CfSim sim(port, "lost_land", {"--lose-lands", "1:" + std::to_string(o.limits.command_copies)});
  o.steps = 20;
  Executor exec(three_drones(), baseline_policy(kBaselineGS), o);
  const FlightResult r = exec.run();
  ASSERT_TRUE(r.completed) << r.abort_reason;
  expect_all_landed(sim, {0, 1, 2});
  std::vector<std::string> commands;
  for (const auto& e : sim.events())
    if (e["drone"] == 1 && e.contains("command")) commands.push_back(e["event"]);
  EXPECT_EQ(std::count(commands.begin(), commands.end(), "land_lost"), o.limits.command_copies);
  const auto first_land = std::find(commands.begin(), commands.end(), "land");
  ASSERT_NE(first_land, commands.end());
  EXPECT_LT(std::find(commands.begin(), commands.end(), "land_lost"), first_land);  // lost, then sent again
  ASSERT_FALSE(commands.empty());
  EXPECT_EQ(commands.back(), "stop");
}

TEST(Fly, LowBatteryLandsEveryone) {
  const int port = 19910;
  CfSim sim(port, "battery", {"--low-battery", "2:7:3.1"});  // drone 2 reads 3.1 V from take-off + 7 s
  ExecutorOptions o = options(port);
  Executor exec(three_drones(), baseline_policy(kBaselineGS), o);
  const FlightResult r = exec.run();
  EXPECT_FALSE(r.completed);
  EXPECT_NE(r.abort_reason.find("battery: drone 2 at 3.1"), std::string::npos) << r.abort_reason;
  ASSERT_FALSE(r.legs.empty());
  EXPECT_GT(r.legs[0].vbat[2], 4.0);  // before the sag
  EXPECT_LT(r.legs.size(), 11u);
  EXPECT_LE(r.landed_s - r.abort_s, r.landing_bound_s);
  // From the simulator's clock: everyone on the ground after the sag, within a detection
  // allowance (battery_readings readings of 20 ms, under the watchdog) plus the bound.
  double sag = -1;
  for (const auto& e : sim.events())
    if (e["drone"] == 2 && e["event"] == "low_battery") sag = e["t"];
  ASSERT_GT(sag, 0);
  for (int d : {0, 1, 2}) {
    const double t = landed_at(sim, d);
    EXPECT_GT(t, sag) << d;
    EXPECT_LE(t - sag, o.limits.watchdog_s + r.landing_bound_s) << "drone " << d;
  }
}

// Everyone stays for the first `wait_steps` grid steps; then the anchor and auxiliary 1
// head for the cell halfway between them (columns first) and stay there; auxiliary 2 stays.
// Actions: 0 stay, 1 up (r-1), 2 down (r+1), 3 left (c-1), 4 right (c+1).
PolicyFn meet_after(int wait_steps) {
  struct State {
    int step = 0;
    Cell meet;
  };
  auto st = std::make_shared<State>();
  return [st, wait_steps](VecEnv& env) {
    const auto p = env.buffer(Buffer::kPosition).accessor<int32_t, 3>();
    auto a = env.buffer(Buffer::kActions).accessor<int32_t, 2>();
    if (st->step == wait_steps) st->meet = {(p[0][0][0] + p[0][1][0]) / 2, (p[0][0][1] + p[0][1][1]) / 2};
    for (int i = 0; i < 3; ++i) a[0][i] = 0;
    if (st->step++ < wait_steps) return;
    for (int i : {0, 1}) {
      const int r = p[0][i][0], c = p[0][i][1], tr = st->meet.r, tc = st->meet.c;
      a[0][i] = c > tc ? 3 : c < tc ? 4 : r > tr ? 1 : r < tr ? 2 : 0;
    }
  };
}

TEST(Fly, LegThatBreaksTheSeparationIsNotSent) {
  const int port = 19920;
  // Seed 0 spawns the anchor at (4, 28), auxiliary 1 at (9, 25), auxiliary 2 at (25, 20).
  // The drones stand south of their spawn cells, so that leg 0 (all moving north) keeps
  // them apart.
  CfSim sim(port, "separation", {"--start", "3.33,1.55;2.98,1.05;2.39,0.2"});
  ExecutorOptions o = options(port);
  // Layers 0.3 m apart, under the 0.45 m vertical separation radius: drones of neighbouring
  // layers must also keep apart horizontally (sqrt(1 - (0.3 / 0.45)^2) * 0.25 = 0.19 m).
  o.arena.layer_step_m = 0.3;
  const EnvConfig cfg = three_drones();
  Executor exec(cfg, meet_after(10), o);
  const FlightResult r = exec.run();
  EXPECT_FALSE(r.completed);
  EXPECT_NE(r.abort_reason.find("separation: drones 0 and 1"), std::string::npos) << r.abort_reason;
  // Legs 0 (to the spawn cells) and 1 (everyone stays) fly; leg 2 brings both into cell
  // (6, 26) and is refused.
  const auto expected = predicted_cells(cfg, 0, 20, 10, meet_after(10));
  EXPECT_EQ(expected[0], (std::vector<Cell>{{4, 28}, {9, 25}, {25, 20}}));
  EXPECT_EQ(expected[2][0], (Cell{6, 26}));
  EXPECT_EQ(expected[2][1], (Cell{6, 26}));
  ASSERT_EQ(r.legs.size(), 2u);
  EXPECT_EQ(r.legs[1].flown, expected[1]);
  EXPECT_EQ(r.go_to_sent, 2 * 3);  // legs 0 and 1; none of leg 2
  const Arena arena(o.arena);
  for (const auto& leg : r.legs)
    for (int i = 0; i < 3; ++i)
      for (int j = i + 1; j < 3; ++j)
        EXPECT_GE(arena.separation(leg.measured[i], leg.measured[j]), 1.0) << "leg " << leg.leg << " " << i << j;
  // The simulated drones never received leg 2's targets.
  for (int i : {0, 1}) {
    const Eigen::Vector3d refused = arena.cell_to_world(expected[2][i], i);
    for (const auto& e : sim.events())
      if (e["drone"] == i && e["event"] == "go_to") {
        const Eigen::Vector3d p(e["x"].get<double>(), e["y"].get<double>(), e["z"].get<double>());
        EXPECT_GT((p - refused).norm(), 1e-3) << e.dump();
      }
  }
  expect_all_landed(sim, {0, 1, 2});
  EXPECT_LE(r.landed_s - r.abort_s, r.landing_bound_s);
}

// galopp-fly's flags for the limits of options() above, on the port block.
std::vector<std::string> fly_args(int port) {
  std::vector<std::string> args{
      GALOPP_FLY_PATH, "--quiet", "--uris",
      fmt::format("udp://127.0.0.1:{},udp://127.0.0.1:{},udp://127.0.0.1:{}", port, port + 1, port + 2)};
  const std::vector<std::pair<std::string, std::string>> limits{{"--max-speed", "1"},        {"--min-leg", "0.5"},
                                                                {"--takeoff-duration", "1"}, {"--land-duration", "1"},
                                                                {"--arrival-timeout", "1"},  {"--watchdog", "2"}};
  for (const auto& [flag, value] : limits) args.insert(args.end(), {flag, value});
  return args;
}

TEST(Fly, CtrlCToGaloppFlyLandsEveryone) {
  const int port = 19930;
  CfSim sim(port, "sigint", {});
  const std::string dir = temp_path("galopp_fly_sigint");
  remove_tree(dir);
  make_directories(dir);
  const std::string csv = dir + "/flight.csv", summary = dir + "/summary.json", out = dir + "/out.txt";
  std::vector<std::string> args = fly_args(port);
  for (const char* a : {"--policy", "gs", "--set", "num_agents=3", "--set", "num_anchors=1", "--steps", "100"})
    args.push_back(a);
  args.insert(args.end(), {"--flight-log", csv, "--summary", summary});
  Process fly(args, out);
  // Ctrl-C once leg 2 is logged (header + 3 legs x 3 drones), a second one 0.3 s later,
  // while it lands: the landing goes on.
  auto rows = [&] {
    std::ifstream in(csv);
    return std::count(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>(), '\n');
  };
  for (double t = 0; rows() < 1 + 3 * 3 && t < 60; t += 0.02)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  ASSERT_GE(rows(), 1 + 3 * 3) << read_text(out);
  ASSERT_EQ(kill(fly.pid, SIGINT), 0);
  const double interrupted_at = now_s();
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  kill(fly.pid, SIGINT);
  const int code = fly.wait_exit(60);
  const double exited_after = now_s() - interrupted_at;
  const std::string text = read_text(out);
  EXPECT_EQ(code, 130) << text;
  EXPECT_NE(text.find("ABORTED: interrupted (Ctrl-C)"), std::string::npos) << text;
  const auto j = nlohmann::json::parse(read_text(summary));
  EXPECT_FALSE(j["completed"].get<bool>());
  EXPECT_TRUE(j["interrupted"].get<bool>());
  EXPECT_EQ(j["abort_reason"], "interrupted (Ctrl-C)");
  EXPECT_GE(j["legs"].size(), 3u);
  EXPECT_LT(j["legs"].size(), 11u);
  EXPECT_LE(j["landed_s"].get<double>() - j["abort_s"].get<double>(), j["landing_bound_s"].get<double>());
  EXPECT_LE(exited_after, 2.0 + j["landing_bound_s"].get<double>());
  // Everyone landed the clean way: land, then stop (motors off) once on the ground.
  expect_all_landed(sim, {0, 1, 2});
  for (int d = 0; d < 3; ++d) {
    std::vector<std::string> commands;
    for (const auto& e : sim.events())
      if (e["drone"] == d && e.contains("command")) commands.push_back(e["event"]);
    ASSERT_FALSE(commands.empty()) << d;
    EXPECT_EQ(commands.back(), "stop") << d;
    EXPECT_NE(std::find(commands.begin(), commands.end(), "land"), commands.end()) << d;
  }
}

// A policy trained by the CLI (`galopp train`, a few hundred env-steps on the fly team's
// config), flown by galopp-fly from its run directory (policy.pt, config.yaml): 100 grid
// steps whose flown cells equal the same policy stepped alone in this process. Flown
// twice: argmax (the paper's; this barely trained net sends the auxiliaries to a wall and
// keeps them there) and sampled with the env's policy noise (every drone moves on most legs).
TEST(Fly, TrainedPolicyHundredStepsMatchThePrediction) {
  const int port = 19940;
  const std::string run = temp_path("galopp_fly_trained");
  remove_tree(run);
  {
    Process train({GALOPP_PATH, "train",
                   "--config",  GALOPP_SOURCE_DIR "/configs/open_room.yaml",
                   "--set",     "num_agents=3",
                   "--set",     "num_anchors=1",
                   "--set",     "num_envs=2",
                   "--set",     "rollout_steps=50",
                   "--set",     "total_env_steps=300",
                   "--set",     "epochs=1",
                   "--set",     "minibatches=1",
                   "--set",     "device=cpu",
                   "--set",     "keep_best=false",  // one mark: nothing to choose, no validations
                   "--set",     "run_dir=" + run,
                   "--no-eval", "--quiet"},
                  run + ".train.txt");
    ASSERT_EQ(train.wait_exit(300), 0) << read_text(run + ".train.txt");
  }
  const std::string policy_pt = run + "/policy.pt", config = run + "/config.yaml";
  ASSERT_TRUE(file_exists(policy_pt));
  const EnvConfig cfg = EnvConfig::from_yaml_file(config);
  ASSERT_EQ(cfg.num_agents, 3);
  ASSERT_EQ(cfg.num_anchors, 1);
  for (const std::string policy : {"galopp", "galopp-sampled"}) {
    SCOPED_TRACE(policy);
    const std::string summary = run + "/" + policy + ".json", out = run + "/" + policy + ".txt";
    CfSim sim(port, "trained_" + policy, {});
    std::vector<std::string> args = fly_args(port);
    args.insert(args.end(), {"--policy", policy, "--checkpoint", policy_pt, "--config", config, "--steps", "100",
                             "--summary", summary});
    {
      Process fly(args, out);
      ASSERT_EQ(fly.wait_exit(150), 0) << read_text(out);
    }
    const auto j = nlohmann::json::parse(read_text(summary));
    ASSERT_TRUE(j["completed"].get<bool>()) << j["abort_reason"];
    EXPECT_EQ(j["grid_steps"], 100);
    EXPECT_EQ(j["mismatches"], 0);
    const auto expected =
        predicted_cells(cfg, 0, 100, 10, learned_policy(load_policy(policy_pt, torch::kCPU), policy != "galopp"));
    ASSERT_EQ(j["legs"].size(), expected.size());
    int moves = 0;
    for (size_t k = 0; k < expected.size(); ++k)
      for (int i = 0; i < 3; ++i) {
        const Cell pred{j["legs"][k]["predicted"][i][0], j["legs"][k]["predicted"][i][1]};
        const Cell flown{j["legs"][k]["flown"][i][0], j["legs"][k]["flown"][i][1]};
        EXPECT_EQ(pred, expected[k][i]) << "leg " << k << " drone " << i;
        EXPECT_EQ(flown, expected[k][i]) << "leg " << k << " drone " << i;
        if (k > 0 && expected[k][i] != expected[k - 1][i]) ++moves;
      }
    // Argmax: at least leg 1 moves; sampled: most of the 30 drone-legs.
    EXPECT_GE(moves, policy == "galopp" ? 1 : 15) << "the trained policy hardly moved a drone";
    expect_all_landed(sim, {0, 1, 2});
  }
}

}  // namespace
}  // namespace galopp::hw
