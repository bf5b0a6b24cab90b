// galopp-fly: fly a trained policy (or a baseline) on Crazyflies with the paper's loop
// (hw/executor.h). A separate executable beside `galopp` so that the CLI everyone edits
// stays free of the hardware side.
//
//   galopp-fly --checkpoint runs/x/policy.pt --uris udp://127.0.0.1:19850,udp://127.0.0.1:19851,...
//   galopp-fly --policy gs --set num_agents=3 --set num_anchors=1 --uris radio://0/80/2M/E7E7E7E701,...
//   galopp-fly ... --dry-run          # print the targets, connect to nothing
//
// Exit status: 0 flew every step and landed; 3 aborted (a safety check fired, everyone
// landed); 130 Ctrl-C (everyone landed; a second Ctrl-C does not cut the landing short);
// 2 bad input; 4 link error before take-off.
#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include <atomic>
#include <csignal>
#include <iostream>
#include <sstream>

#include "common/errors.h"
#include "hw/executor.h"
#include "train/checkpoint.h"
#include "train/learned_policy.h"

namespace {

std::atomic<bool> g_stop{false};
void on_sigint(int) { g_stop = true; }

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, sep);)
    if (!item.empty()) out.push_back(item);
  return out;
}

Eigen::Vector3d parse_vec3(const std::string& s, const std::string& flag) {
  const auto parts = split(s, ',');
  if (parts.size() != 3) throw galopp::ValueError(flag + " '" + s + "': expected x,y,z in metres");
  return {std::stod(parts[0]), std::stod(parts[1]), std::stod(parts[2])};
}

}  // namespace

int main(int argc, char** argv) {
  using namespace galopp;
  using namespace galopp::hw;
  CLI::App app{"galopp-fly: the paper's hardware loop on Crazyflies (see docs/HARDWARE.md)"};
  std::string config_path, policy_name = "galopp", checkpoint, uris, size = "3.5,3.0,2.0", origin = "0,0,0";
  std::vector<std::string> overrides;
  ExecutorOptions opt;
  SafetyLimits& lim = opt.limits;
  ArenaConfig& arena = opt.arena;
  bool quiet = false;
  app.add_option("--config", config_path, "YAML env config (the one the policy was trained with)");
  app.add_option("--set", overrides, "Env config override key=value (repeatable)");
  app.add_option("--policy", policy_name, "galopp (the checkpoint's argmax policy), galopp-sampled, rs, rsec or gs");
  app.add_option("--checkpoint", checkpoint, "policy.pt or checkpoint.pt for --policy galopp");
  app.add_option("--uris", uris, "Comma-separated drone URIs, agent order (anchors first)");
  app.add_option("--steps", opt.steps, "Grid steps to fly");
  app.add_option("--steps-per-waypoint", opt.steps_per_waypoint, "Grid steps per go_to (the paper: 10)");
  app.add_option("--seed", opt.seed, "Simulator seed (spawn cells, baseline draws)");
  app.add_flag("--dry-run", opt.dry_run, "Print the targets as CSV; connect to nothing");
  bool allow_config_mismatch = false;
  app.add_flag("--allow-config-mismatch", allow_config_mismatch,
               "Fly the policy on an env config other than the one it was trained for (map, team, window, ...)");
  app.add_option("--flight-log", opt.flight_log, "CSV flight log, one row per drone per leg");
  app.add_option("--summary", opt.summary, "JSON summary: legs, predicted and flown cells, abort reason");
  app.add_flag("--quiet", quiet, "No progress lines");
  app.add_option("--arena-size", size, "Arena x,y,z in metres");
  app.add_option("--origin", origin, "World position of the arena's floor corner (x min, y min), metres");
  app.add_option("--height", arena.flight_height_m, "Drone 0's flight height, m");
  app.add_option("--layer-step", arena.layer_step_m, "Each next drone flies this much higher, m");
  app.add_option("--geofence-margin", arena.geofence_margin_m, "Geofence: the arena shrunk by this, m");
  app.add_option("--separation-xy", arena.separation_xy_m, "Horizontal separation radius, m");
  app.add_option("--separation-z", arena.separation_z_m, "Vertical separation radius, m");
  app.add_option("--max-speed", lim.max_speed_m_s, "Speed limit of every go_to, m/s");
  app.add_option("--min-leg", lim.min_leg_duration_s, "Shortest go_to duration, s");
  app.add_option("--takeoff-duration", lim.takeoff_duration_s, "s");
  app.add_option("--land-duration", lim.land_duration_s, "s");
  app.add_option("--arrival-timeout", lim.arrival_timeout_s, "Wait beyond a leg's duration before resending, s");
  app.add_option("--watchdog", lim.watchdog_s, "Land everyone when a drone has no valid position for this long, s");
  app.add_option("--min-battery", lim.min_battery_v, "Land everyone under this battery voltage, V");
  app.add_option("--max-jump", lim.max_jump_m, "Reject readings that jump farther than this, m");
  CLI11_PARSE(app, argc, argv);
  opt.verbose = !quiet;
  try {
    EnvConfig cfg = config_path.empty() ? EnvConfig{} : EnvConfig::from_yaml_file(config_path);
    cfg.apply_overrides(overrides, "--set");
    const Eigen::Vector3d s = parse_vec3(size, "--arena-size");
    arena.size_x_m = s.x();
    arena.size_y_m = s.y();
    arena.size_z_m = s.z();
    arena.origin_m = parse_vec3(origin, "--origin");
    opt.uris = split(uris, ',');
    PolicyFn policy;
    if (policy_name == "galopp" || policy_name == "galopp-sampled") {
      if (checkpoint.empty()) throw ValueError("--policy " + policy_name + " needs --checkpoint (a policy.pt)");
      if (!allow_config_mismatch) {
        check_policy_env_config("policy " + checkpoint, recorded_env_config(checkpoint), cfg, "--allow-config-mismatch");
      }
      policy = learned_policy(load_policy(checkpoint, torch::kCPU), policy_name == "galopp-sampled");
    } else {
      policy = baseline_policy(parse_baseline(policy_name));
    }
    opt.stop = &g_stop;
    std::signal(SIGINT, on_sigint);
    Executor exec(cfg, policy, opt);
    const FlightResult r = exec.run();
    std::cerr << fmt::format(
        "fly: {} | {} grid steps, {} legs, {} flown cells != predicted | {} go_to sent, {} refused{}\n",
        r.completed ? "completed" : "ABORTED: " + r.abort_reason, r.grid_steps, r.legs.size(), r.mismatches,
        r.go_to_sent, r.go_to_refused,
        r.abort_s >= 0 ? fmt::format(" | landed {:.2f} s after the abort (bound {:.2f} s)", r.landed_s - r.abort_s,
                                     r.landing_bound_s)
                       : "");
    // 130 = 128 + SIGINT, the shell's code for a command ended by Ctrl-C: here it still
    // landed everyone first.
    return r.completed ? 0 : r.interrupted ? 130 : 3;
  } catch (const LinkError& e) {
    std::cerr << "fly: link: " << e.what() << "\n";
    return 4;
  } catch (const std::exception& e) {
    std::cerr << "fly: " << e.what() << "\n";
    return 2;
  }
}
