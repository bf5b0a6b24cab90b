#include "hw/executor.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <iostream>
#include <thread>

#include "common/errors.h"
#include "common/files.h"

namespace galopp::hw {

namespace {

// A reading may move at most max_jump_m + max_plausible_speed * min(dt, kJumpWindow_s)
// from the last accepted one: the window is capped so that a persistent jump stays
// rejected (and the watchdog fires) instead of being accepted once enough time passed.
constexpr double kJumpWindow_s = 0.1;

std::string vec(const Eigen::Vector3d& p) { return fmt::format("({:.3f}, {:.3f}, {:.3f})", p.x(), p.y(), p.z()); }

}  // namespace

void SafetyLimits::validate(const Arena& arena, const std::string& where) const {
  auto positive = [&](double v, const char* name) {
    if (!(std::isfinite(v) && v > 0)) throw ValueError(fmt::format("{}: {} = {}, expected > 0", where, name, v));
  };
  positive(max_speed_m_s, "max_speed_m_s");
  positive(min_leg_duration_s, "min_leg_duration_s");
  positive(takeoff_duration_s, "takeoff_duration_s");
  positive(land_duration_s, "land_duration_s");
  positive(arrival_timeout_s, "arrival_timeout_s");
  positive(watchdog_s, "watchdog_s");
  positive(max_jump_m, "max_jump_m");
  positive(max_plausible_speed_m_s, "max_plausible_speed_m_s");
  positive(landed_height_m, "landed_height_m");
  if (max_speed_m_s > 2.0)
    throw ValueError(fmt::format("{}: max_speed_m_s = {}, expected <= 2 m/s indoors", where, max_speed_m_s));
  const double half_cell = 0.5 * std::min(arena.cell_x_m(), arena.cell_y_m());
  if (!(arrival_tolerance_m > 0 && arrival_tolerance_m < half_cell))
    throw ValueError(fmt::format(
        "{}: arrival_tolerance_m = {}, expected in (0, {:.4f}) (half a cell: arrived must mean in the cell)", where,
        arrival_tolerance_m, half_cell));
  if (command_copies < 1 || command_copies > 5)
    throw ValueError(fmt::format("{}: command_copies = {}, expected 1..5", where, command_copies));
  if (max_rejected_readings < 1)
    throw ValueError(fmt::format("{}: max_rejected_readings = {}, expected >= 1", where, max_rejected_readings));
  if (resend_tries < 0 || battery_readings < 1)
    throw ValueError(fmt::format("{}: resend_tries = {} (>= 0), battery_readings = {} (>= 1)", where, resend_tries,
                                 battery_readings));
  if (!(min_battery_v >= 0 && min_battery_v < 4.2))
    throw ValueError(fmt::format("{}: min_battery_v = {}, expected in [0, 4.2) V", where, min_battery_v));
  if (!(fence_slack_m >= 0))
    throw ValueError(fmt::format("{}: fence_slack_m = {}, expected >= 0", where, fence_slack_m));
}

Executor::Executor(const EnvConfig& env_cfg, PolicyFn policy, ExecutorOptions options)
    : env_cfg_(env_cfg), policy_(std::move(policy)), opt_(std::move(options)) {
  // ---- validation at the boundary ----
  const int n = env_cfg_.num_agents;
  env_ = std::make_unique<VecEnv>(env_cfg_, 1, opt_.seed, torch::kCPU, 1);
  const EnvDims& dims = env_->dims();
  opt_.arena.rows = dims.height;  // the arena is laid over the env's grid
  opt_.arena.cols = dims.width;
  opt_.arena.validate(n, "fly: arena");
  arena_ = Arena(opt_.arena);
  opt_.limits.validate(arena_, "fly: safety limits");
  if (!opt_.dry_run && static_cast<int>(opt_.uris.size()) != n)
    throw ValueError(fmt::format("fly: {} URIs for {} agents (num_agents): one drone per agent", opt_.uris.size(), n));
  if (opt_.steps < 1 || opt_.steps >= dims.episode_length)
    throw ValueError(fmt::format("fly: --steps {}, expected 1..{} (below the episode length T = {})", opt_.steps,
                                 dims.episode_length - 1, dims.episode_length));
  if (opt_.steps_per_waypoint < 1)
    throw ValueError(fmt::format("fly: steps_per_waypoint = {}, expected >= 1", opt_.steps_per_waypoint));
  home_.assign(n, Eigen::Vector3d::Constant(NAN));
  accepted_.assign(n, Eigen::Vector3d::Constant(NAN));
  accepted_s_.assign(n, -1);
  seen_packets_.assign(n, 0);
  low_battery_.assign(n, 0);
  rejected_run_.assign(n, 0);
  flying_.assign(n, false);
}

Executor::~Executor() = default;

void Executor::note(const std::string& msg) const {
  if (opt_.verbose) std::cerr << fmt::format("[fly {:7.2f}s] {}\n", now_s() - t0_, msg);
}

std::vector<Cell> Executor::cells() const {
  const auto pos = env_->buffer(Buffer::kPosition).accessor<int32_t, 3>();
  std::vector<Cell> out;
  for (int i = 0; i < env_cfg_.num_agents; ++i) out.push_back({pos[0][i][0], pos[0][i][1]});
  return out;
}

std::vector<Cell> Executor::simulate(int steps) {
  for (int k = 0; k < steps; ++k) {
    policy_(*env_);
    env_->step();
  }
  result_.grid_steps += steps;
  return cells();
}

// ---- readings and safety ------------------------------------------------------------------
void Executor::accept_readings() {
  const double t = now_s();
  const auto& lim = opt_.limits;
  for (size_t i = 0; i < drones_.size(); ++i) {
    const DroneState& s = drones_[i]->state();
    if (s.log_packets == seen_packets_[i]) continue;
    seen_packets_[i] = s.log_packets;
    const Eigen::Vector3d& p = s.position;
    bool ok = p.allFinite() && std::isfinite(s.vbat_v);
    if (ok && accepted_[i].allFinite()) {
      const double allowed = lim.max_jump_m + lim.max_plausible_speed_m_s * std::min(t - accepted_s_[i], kJumpWindow_s);
      ok = (p - accepted_[i]).norm() <= allowed;
    }
    if (!ok) {
      ++rejected_run_[i];
      if (result_.rejected_readings++ % 25 == 0)
        note(fmt::format("drone {}: reading {} rejected (NaN or a jump from {})", i, vec(p), vec(accepted_[i])));
      continue;
    }
    rejected_run_[i] = 0;
    accepted_[i] = p;
    accepted_s_[i] = t;
    low_battery_[i] = s.vbat_v < lim.min_battery_v ? low_battery_[i] + 1 : 0;
  }
}

void Executor::check() {
  if (aborting_) return;
  const auto& lim = opt_.limits;
  if (opt_.stop && opt_.stop->load()) {
    result_.interrupted = true;
    throw Abort("interrupted (Ctrl-C)");
  }
  const double t = now_s();
  for (size_t i = 0; i < drones_.size(); ++i) {
    if (t - accepted_s_[i] > lim.watchdog_s)
      throw Abort(fmt::format("watchdog: drone {} ({}) has had no valid position for {:.2f} s (> {} s)", i,
                              drones_[i]->uri(), t - accepted_s_[i], lim.watchdog_s));
    if (rejected_run_[i] >= lim.max_rejected_readings)
      throw Abort(fmt::format("readings: drone {} reported {}, a jump from {} ({} readings in a row rejected)", i,
                              vec(drones_[i]->state().position), vec(accepted_[i]), rejected_run_[i]));
    if (low_battery_[i] >= lim.battery_readings)
      throw Abort(fmt::format("battery: drone {} at {:.2f} V, under {} V for {} readings", i,
                              drones_[i]->state().vbat_v, lim.min_battery_v, low_battery_[i]));
    if (flying_[i] && arena_.outside_geofence_m(accepted_[i]) > lim.fence_slack_m)
      throw Abort(fmt::format("geofence: drone {} measured at {}, {:.2f} m outside the fence", i, vec(accepted_[i]),
                              arena_.outside_geofence_m(accepted_[i])));
  }
}

template <typename Pred>
bool Executor::wait(double seconds, Pred done) {
  const double deadline = now_s() + seconds;
  while (true) {
    for (auto& d : drones_) d->poll(0);
    accept_readings();
    check();
    if (done()) return true;
    if (now_s() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
}

bool Executor::arrived(int i, const Eigen::Vector3d& target) const {
  return accepted_[i].allFinite() && (accepted_[i] - target).norm() <= opt_.limits.arrival_tolerance_m;
}

// ---- legs ------------------------------------------------------------------------------------
void Executor::send_go_to(int i, const Eigen::Vector3d& target, double duration_s) {
  if (!arena_.inside_geofence(target)) {
    ++result_.go_to_refused;
    throw Abort(
        fmt::format("geofence: drone {}'s target {} is outside the fence; the go_to was not sent", i, vec(target)));
  }
  for (int k = 0; k < opt_.limits.command_copies; ++k) drones_[i]->go_to(target, duration_s);
  ++result_.go_to_sent;
}

double Executor::fly_leg(const std::vector<Eigen::Vector3d>& targets) {
  const int n = static_cast<int>(targets.size());
  const auto& lim = opt_.limits;
  for (int i = 0; i < n; ++i)
    if (!arena_.inside_geofence(targets[i])) {
      ++result_.go_to_refused;
      throw Abort(fmt::format("geofence: drone {}'s target {} is outside the fence; no go_to of this leg was sent", i,
                              vec(targets[i])));
    }
  std::vector<Eigen::Vector3d> from = accepted_;
  double longest = 0;
  for (int i = 0; i < n; ++i) longest = std::max(longest, (targets[i] - from[i]).norm());
  const double duration = std::max(lim.min_leg_duration_s, longest / lim.max_speed_m_s);
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j) {
      const double sep = arena_.min_separation_on_moves(from[i], targets[i], from[j], targets[j]);
      if (sep < 1)
        throw Abort(fmt::format(
            "separation: drones {} and {} would come to {:.2f} of the separation ellipsoid on this leg", i, j, sep));
    }
  for (int i = 0; i < n; ++i) send_go_to(i, targets[i], duration);
  auto all_there = [&] {
    for (int i = 0; i < n; ++i)
      if (!arrived(i, targets[i])) return false;
    return true;
  };
  if (wait(duration + lim.arrival_timeout_s, all_there)) return duration;
  for (int attempt = 1; attempt <= lim.resend_tries; ++attempt) {
    for (int i = 0; i < n; ++i) {
      if (arrived(i, targets[i])) continue;
      // The others hold their targets: the laggard's move must clear them standing still.
      for (int j = 0; j < n; ++j)
        if (j != i && arena_.min_separation_on_moves(accepted_[i], targets[i], accepted_[j], accepted_[j]) < 1)
          throw Abort(fmt::format("separation: resending drone {}'s go_to would pass too close to drone {}", i, j));
      const double d = std::max(lim.min_leg_duration_s, (targets[i] - accepted_[i]).norm() / lim.max_speed_m_s);
      note(fmt::format("drone {} not at {} (at {}): go_to resent ({}/{})", i, vec(targets[i]), vec(accepted_[i]),
                       attempt, lim.resend_tries));
      send_go_to(i, targets[i], d);
    }
    if (wait(lim.min_leg_duration_s + lim.arrival_timeout_s, all_there)) return duration;
  }
  for (int i = 0; i < n; ++i)
    if (!arrived(i, targets[i]))
      throw Abort(fmt::format("tracking: drone {} did not reach {} (at {}) after {} resends", i, vec(targets[i]),
                              vec(accepted_[i]), lim.resend_tries));
  return duration;
}

// ---- sequences -----------------------------------------------------------------------------
void Executor::connect_all() {
  for (size_t i = 0; i < opt_.uris.size(); ++i) {
    drones_.push_back(std::make_unique<Crazyflie>(open_transport(opt_.uris[i]), opt_.client));
    drones_.back()->connect();
    accepted_s_[i] = now_s();  // the watchdog counts from the connection
    note(fmt::format("drone {} connected: {} (protocol {}, {} log variables)", i, opt_.uris[i],
                     drones_.back()->protocol_version(), drones_.back()->log_toc().size()));
  }
}

void Executor::land_all(bool emergency) {
  aborting_ = emergency;
  const int n = static_cast<int>(drones_.size());
  const auto& lim = opt_.limits;
  // Blind redundancy: no reply confirms a command.
  const int repeats = emergency ? std::max(3, lim.command_copies) : lim.command_copies;
  auto silent = [&](int i) { return now_s() - accepted_s_[i] > lim.watchdog_s; };
  // 1. Home, each at its own layer.
  std::vector<Eigen::Vector3d> targets(n);
  double longest = 0;
  for (int i = 0; i < n; ++i) {
    targets[i] = Eigen::Vector3d(home_[i].x(), home_[i].y(), opt_.arena.origin_m.z() + arena_.height_m(i));
    if (flying_[i] && accepted_[i].allFinite()) longest = std::max(longest, (targets[i] - accepted_[i]).norm());
  }
  const double duration = std::max(lim.min_leg_duration_s, longest / lim.max_speed_m_s);
  for (int r = 0; r < repeats; ++r)
    for (int i = 0; i < n; ++i)
      if (flying_[i]) drones_[i]->go_to(targets[i], duration);
  wait(duration + lim.arrival_timeout_s, [&] {
    for (int i = 0; i < n; ++i)
      if (flying_[i] && !silent(i) && !arrived(i, targets[i])) return false;
    return true;
  });
  // 2. Land, lowest layer first: nobody descends through a hovering drone's downwash.
  for (int i = 0; i < n; ++i) {
    if (!flying_[i]) continue;
    // Every copy of a land can be lost on a lossy link (seen at 20% loss: the drone still
    // at flight height after the wait): land again, up to kLandAttempts times, before
    // giving up on it.
    constexpr int kLandAttempts = 3;
    bool down = false;
    for (int attempt = 0; attempt < kLandAttempts && !down && !silent(i); ++attempt) {
      if (attempt > 0) note(fmt::format("drone {} not down yet at z = {:.3f}: land again", i, accepted_[i].z()));
      for (int r = 0; r < repeats; ++r) drones_[i]->land(opt_.arena.origin_m.z(), lim.land_duration_s);
      down = wait(lim.land_duration_s + lim.arrival_timeout_s,
                  [&] { return silent(i) || accepted_[i].z() - opt_.arena.origin_m.z() < lim.landed_height_m; });
    }
    if (silent(i)) {
      result_.silent_drones.push_back(i);
      note(fmt::format("drone {} is silent: land sent blind (no stop: it may still be in the air)", i));
    } else if (down) {
      // On the ground: let the planner finish, then cut the motors (the high-level land
      // leaves them idling).
      wait(0.3, [] { return false; });
      for (int r = 0; r < repeats + 1; ++r) drones_[i]->stop();
    } else {
      drones_[i]->land(opt_.arena.origin_m.z(), lim.land_duration_s);
      note(fmt::format("drone {} not down after {} lands of {:.1f} s each at z = {:.3f}", i, kLandAttempts,
                       lim.land_duration_s + lim.arrival_timeout_s, accepted_[i].z()));
    }
    flying_[i] = false;
  }
}

// ---- logs ------------------------------------------------------------------------------------
void Executor::log_leg(const LegRecord& r) {
  result_.legs.push_back(r);
  if (flight_log_.empty()) return;
  std::string rows;
  for (size_t i = 0; i < r.predicted.size(); ++i) {
    rows += fmt::format("{:.3f},{},{},{},{},{},{},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{},{},{:.3f},{:.3f}\n",
                        r.t_s, r.leg, r.grid_step, i,
                        static_cast<int>(i) < env_cfg_.num_anchors ? "anchor" : "auxiliary", r.predicted[i].r,
                        r.predicted[i].c, r.target[i].x(), r.target[i].y(), r.target[i].z(), r.measured[i].x(),
                        r.measured[i].y(), r.measured[i].z(), r.flown[i].r, r.flown[i].c, r.vbat[i], r.duration_s);
  }
  // A log that cannot be written does not stop a team in the air: it is said once, and the
  // flight goes on without it.
  try {
    append_text(flight_log_, rows);
  } catch (const std::exception& e) {
    std::cerr << "galopp-fly: " << e.what() << ": the flight goes on without its log\n";
    flight_log_.clear();
  }
}

void Executor::write_summary() {
  if (opt_.summary.empty()) return;
  nlohmann::json legs = nlohmann::json::array();
  for (const auto& l : result_.legs) {
    nlohmann::json pred = nlohmann::json::array(), flown = nlohmann::json::array();
    for (size_t i = 0; i < l.predicted.size(); ++i) {
      pred.push_back({l.predicted[i].r, l.predicted[i].c});
      flown.push_back({l.flown[i].r, l.flown[i].c});
    }
    legs.push_back({{"leg", l.leg},
                    {"grid_step", l.grid_step},
                    {"duration_s", l.duration_s},
                    {"predicted", pred},
                    {"flown", flown}});
  }
  const nlohmann::json j = {{"completed", result_.completed},
                            {"interrupted", result_.interrupted},
                            {"abort_reason", result_.abort_reason},
                            {"grid_steps", result_.grid_steps},
                            {"mismatches", result_.mismatches},
                            {"abort_s", result_.abort_s},
                            {"landed_s", result_.landed_s},
                            {"landing_bound_s", result_.landing_bound_s},
                            {"silent_drones", result_.silent_drones},
                            {"rejected_readings", result_.rejected_readings},
                            {"go_to_sent", result_.go_to_sent},
                            {"go_to_refused", result_.go_to_refused},
                            {"uris", opt_.uris},
                            {"map", env_cfg_.map},
                            {"num_agents", env_cfg_.num_agents},
                            {"num_anchors", env_cfg_.num_anchors},
                            {"steps", opt_.steps},
                            {"seed", opt_.seed},
                            {"legs", legs}};
  if (!parent_directory(opt_.summary).empty()) make_directories(parent_directory(opt_.summary));
  atomic_write_text(opt_.summary, j.dump(1) + "\n");
}

// ---- the flight --------------------------------------------------------------------------------
FlightResult Executor::dry_run() {
  const int n = env_cfg_.num_agents;
  std::vector<Cell> c = cells();
  std::vector<Eigen::Vector3d> prev(n);
  for (int i = 0; i < n; ++i) prev[i] = arena_.cell_to_world(c[i], i);
  std::cout << "leg,grid_step,drone,role,r,c,x,y,z,duration_s,geofence\n";
  auto print = [&](int leg, int step, const std::vector<Cell>& cells_now, const std::vector<Eigen::Vector3d>& from) {
    double longest = 0;
    std::vector<Eigen::Vector3d> t(n);
    for (int i = 0; i < n; ++i) {
      t[i] = arena_.cell_to_world(cells_now[i], i);
      longest = std::max(longest, (t[i] - from[i]).norm());
    }
    const double duration = std::max(opt_.limits.min_leg_duration_s, longest / opt_.limits.max_speed_m_s);
    for (int i = 0; i < n; ++i) {
      const bool inside = arena_.inside_geofence(t[i]);
      result_.go_to_refused += !inside;
      std::cout << fmt::format("{},{},{},{},{},{},{:.3f},{:.3f},{:.3f},{:.2f},{}\n", leg, step, i,
                               i < env_cfg_.num_anchors ? "anchor" : "auxiliary", cells_now[i].r, cells_now[i].c,
                               t[i].x(), t[i].y(), t[i].z(), duration,
                               inside ? "inside" : "OUTSIDE: would not be sent");
    }
    return t;
  };
  prev = print(0, 0, c, prev);
  for (int leg = 1, step = 0; step < opt_.steps; ++leg) {
    const int k = std::min(opt_.steps_per_waypoint, opt_.steps - step);
    c = simulate(k);
    step += k;
    prev = print(leg, step, c, prev);
  }
  result_.completed = result_.go_to_refused == 0;
  if (!result_.completed) result_.abort_reason = "dry run: some targets are outside the geofence";
  return result_;
}

FlightResult Executor::run() {
  t0_ = now_s();
  // Episode 0 of the seed (the VecEnv's constructor reset to it; a restart does not advance
  // the episode counter): the evaluation's episode 0, the one `galopp.render --seed` draws.
  env_->restart_episodes();
  if (opt_.dry_run) return dry_run();
  if (!opt_.flight_log.empty()) {
    if (!parent_directory(opt_.flight_log).empty()) make_directories(parent_directory(opt_.flight_log));
    atomic_write_text(opt_.flight_log,
                      "t_s,leg,grid_step,drone,role,predicted_r,predicted_c,target_x,target_y,target_z,measured_x,"
                      "measured_y,measured_z,flown_r,flown_c,vbat_v,leg_duration_s\n");
    flight_log_ = opt_.flight_log;
  }
  const int n = env_cfg_.num_agents;
  const auto& lim = opt_.limits;
  // Before take-off a failure needs no landing: connection and first readings.
  connect_all();
  auto all_read = [&] {
    for (int i = 0; i < n; ++i)
      if (!accepted_[i].allFinite()) return false;
    return true;
  };
  try {
    wait(lim.watchdog_s * 0.9, all_read);
    if (!all_read()) throw Abort("no position from every drone after connecting");
    for (int i = 0; i < n; ++i) {
      home_[i] = accepted_[i];
      const Eigen::Vector3d above = home_[i] + Eigen::Vector3d(0, 0, arena_.height_m(i));
      if (!arena_.inside_geofence(above))
        throw Abort(
            fmt::format("geofence: drone {} stands at {}, outside the fence: not taking off", i, vec(home_[i])));
    }
  } catch (const Abort& e) {
    result_.abort_reason = e.what();
    note("abort before take-off: " + result_.abort_reason);
    write_summary();
    return result_;
  }

  double longest_home = std::hypot(opt_.arena.size_x_m, opt_.arena.size_y_m);
  result_.landing_bound_s = std::max(lim.min_leg_duration_s, longest_home / lim.max_speed_m_s) + lim.arrival_timeout_s +
                            n * (lim.land_duration_s + lim.arrival_timeout_s) + 0.5;
  try {
    // Take-off, every drone to its layer above where it stands.
    std::vector<Eigen::Vector3d> up(n);
    for (int i = 0; i < n; ++i) {
      up[i] = Eigen::Vector3d(home_[i].x(), home_[i].y(), opt_.arena.origin_m.z() + arena_.height_m(i));
      for (int k = 0; k < lim.command_copies; ++k) drones_[i]->takeoff(up[i].z(), lim.takeoff_duration_s);
      flying_[i] = true;
    }
    note("take-off");
    auto all_up = [&] {
      for (int i = 0; i < n; ++i)
        if (std::abs(accepted_[i].z() - up[i].z()) > lim.arrival_tolerance_m) return false;
      return true;
    };
    for (int attempt = 0; !wait(lim.takeoff_duration_s + lim.arrival_timeout_s, all_up); ++attempt) {
      if (attempt >= lim.resend_tries) throw Abort("take-off: not every drone reached its layer");
      for (int i = 0; i < n; ++i)
        if (std::abs(accepted_[i].z() - up[i].z()) > lim.arrival_tolerance_m)
          for (int k = 0; k < lim.command_copies; ++k) drones_[i]->takeoff(up[i].z(), lim.takeoff_duration_s);
    }
    // Leg 0 to the simulator's spawn cells, then every steps_per_waypoint-th cell.
    std::vector<Cell> predicted = cells();
    for (int leg = 0, step = 0;; ++leg) {
      std::vector<Eigen::Vector3d> targets(n);
      for (int i = 0; i < n; ++i) targets[i] = arena_.cell_to_world(predicted[i], i);
      LegRecord rec;
      rec.leg = leg;
      rec.grid_step = step;
      rec.duration_s = fly_leg(targets);
      rec.t_s = now_s() - t0_;
      rec.predicted = predicted;
      rec.target = targets;
      for (int i = 0; i < n; ++i) {
        rec.measured.push_back(accepted_[i]);
        rec.flown.push_back(arena_.snap(accepted_[i]));
        rec.vbat.push_back(drones_[i]->state().vbat_v);
        if (rec.flown[i] != predicted[i]) ++result_.mismatches;
      }
      log_leg(rec);
      note(fmt::format("leg {} done: grid step {} ({:.2f} s)", leg, step, rec.duration_s));
      if (step >= opt_.steps) break;
      const int k = std::min(opt_.steps_per_waypoint, opt_.steps - step);
      predicted = simulate(k);
      step += k;
    }
    note("landing");
    land_all(false);
    result_.completed = true;
  } catch (const Abort& e) {
    result_.abort_reason = e.what();
    result_.abort_s = now_s() - t0_;
    note("ABORT: " + result_.abort_reason + "; landing everyone");
    land_all(true);
    result_.landed_s = now_s() - t0_;
  }
  write_summary();
  return result_;
}

}  // namespace galopp::hw
