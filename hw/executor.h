// The paper's hardware loop: the simulator (a one-env VecEnv, so the policy sees exactly
// the observations it was trained on) steps the policy; every `steps_per_waypoint`-th grid
// step (10) each drone's cell becomes its go_to target; the real positions are read back,
// snapped to cells and checked against the simulator's prediction before the next leg.
//
// The real positions do not feed back into the simulator (the VecEnv has no API to set
// positions): a drone that does not reach its target cell within the arrival tolerance is
// re-sent its go_to, then the flight is aborted and everyone lands.
//
// Safety, checked on every poll of every drone (hw/executor.cpp, `Executor::check`):
//   geofence      no go_to outside Arena::inside_geofence is ever sent; a measured position
//                 outside it (plus fence_slack_m) aborts
//   separation    every leg's simultaneous moves keep the ellipsoidal separation >= 1 at
//                 their closest approach (Arena::min_separation_on_moves), else abort
//   speed limit   a leg lasts max(min_leg_duration_s, longest move / max_speed_m_s)
//   readings      NaN or a jump (farther from the last accepted reading than max_jump_m +
//                 max_plausible_speed_m_s * min(dt, 0.1 s)) is rejected, not used; a
//                 run of max_rejected_readings rejections aborts (a jump that persists)
//   watchdog      a drone without an accepted reading for watchdog_s aborts (link silent,
//                 drone silent, or readings rejected)
//   battery       battery_readings consecutive readings under min_battery_v abort
//   Ctrl-C        the stop flag aborts (FlightResult::interrupted; galopp-fly exits 130)
// Abort: every drone (silent ones too, blindly) is sent home at its own layer and landed,
// lowest layer first. Normal end: the same sequence. Every drone that answers is on the
// ground within FlightResult::landing_bound_s of the abort.
#pragma once

#include <atomic>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "hw/arena.h"
#include "hw/crazyflie.h"
#include "vecenv/evaluate.h"

namespace galopp::hw {

struct SafetyLimits {
  double max_speed_m_s = 0.5;  // the speed limit of every go_to
  double min_leg_duration_s = 1.0;
  double takeoff_duration_s = 2.0, land_duration_s = 2.0;
  double arrival_tolerance_m = 0.04;  // < half a cell: arrived means in the target cell
  double arrival_timeout_s = 2.0;     // beyond a leg's duration, before a resend
  int resend_tries = 3;
  double watchdog_s = 0.5;
  double max_jump_m = 0.2;
  double max_plausible_speed_m_s = 1.5;  // with max_jump_m: at most 0.35 m between readings
  // Every high-level command is sent this many times back to back: none is acknowledged,
  // and a repeated go_to / land only replans the same goal a few ms later.
  int command_copies = 2;
  int max_rejected_readings = 5;  // consecutive rejections of one drone: a jump that persists
  double min_battery_v = 3.3;
  int battery_readings = 10;
  double fence_slack_m = 0.15;  // measured positions may overshoot the fence this much
  double landed_height_m = 0.05;

  void validate(const Arena& arena, const std::string& where) const;
};

struct ExecutorOptions {
  std::vector<std::string> uris;  // one per agent, agent i = drone i
  int steps = 100;                // grid steps to fly, < the episode length
  int steps_per_waypoint = 10;
  uint64_t seed = 0;       // the simulator's env seed (spawn, baselines' draws)
  bool dry_run = false;    // print the targets, connect to nothing
  std::string flight_log;  // CSV, one row per drone per leg
  std::string summary;     // JSON
  ArenaConfig arena;
  SafetyLimits limits;
  ClientOptions client;
  const std::atomic<bool>* stop = nullptr;  // set by SIGINT
  bool verbose = true;
};

struct LegRecord {
  int leg = 0, grid_step = 0;
  double duration_s = 0, t_s = 0;
  std::vector<Cell> predicted, flown;  // per drone
  std::vector<Eigen::Vector3d> target, measured;
  std::vector<double> vbat;
};

struct FlightResult {
  bool completed = false;    // flew every step and landed normally
  bool interrupted = false;  // aborted by the stop flag (Ctrl-C)
  std::string abort_reason;  // empty when completed
  int grid_steps = 0;        // simulator steps whose legs were flown
  int mismatches = 0;        // legs x drones where the flown cell != the predicted one
  std::vector<LegRecord> legs;
  double abort_s = -1;         // since the start of the flight
  double landed_s = -1;        // every answering drone on the ground
  double landing_bound_s = 0;  // the stated bound on landed_s - abort_s when the land commands arrive;
                               // each land sent again (every copy lost) adds land_duration_s +
                               // arrival_timeout_s for that drone (at most 2 more per drone)
  std::vector<int> silent_drones;
  int64_t rejected_readings = 0;
  int go_to_sent = 0, go_to_refused = 0;
};

class Executor {
 public:
  Executor(const EnvConfig& env_cfg, PolicyFn policy, ExecutorOptions options);
  ~Executor();
  FlightResult run();

 private:
  struct Abort : std::runtime_error {
    using std::runtime_error::runtime_error;
  };
  // The simulator's cells for the next leg: steps the env, returns its positions.
  std::vector<Cell> simulate(int steps);
  std::vector<Cell> cells() const;
  FlightResult dry_run();
  void connect_all();
  // Polls every drone for up to `seconds`, running the safety checks; stops early once
  // `done` holds. Throws Abort.
  template <typename Pred>
  bool wait(double seconds, Pred done);
  void check();
  void accept_readings();
  bool arrived(int i, const Eigen::Vector3d& target) const;
  // Sends the leg (checked: geofence, separation, speed limit) and waits for arrival,
  // resending to laggards. Throws Abort.
  double fly_leg(const std::vector<Eigen::Vector3d>& targets);
  void send_go_to(int i, const Eigen::Vector3d& target, double duration_s);
  // Home at each layer, then land lowest layer first; `emergency` skips nothing but never
  // throws (every failure there is logged and the sequence goes on).
  void land_all(bool emergency);
  void log_leg(const LegRecord& r);
  void write_summary();
  void note(const std::string& msg) const;

  EnvConfig env_cfg_;
  PolicyFn policy_;
  ExecutorOptions opt_;
  Arena arena_;
  std::unique_ptr<VecEnv> env_;
  std::vector<std::unique_ptr<Crazyflie>> drones_;
  std::vector<Eigen::Vector3d> home_, accepted_;
  std::vector<double> accepted_s_;
  std::vector<int64_t> seen_packets_;
  std::vector<int> low_battery_, rejected_run_;
  std::vector<bool> flying_;
  FlightResult result_;
  double t0_ = 0;
  bool aborting_ = false;
  std::string flight_log_;  // the flight log's path while it is written (empty: none)
};

}  // namespace galopp::hw
