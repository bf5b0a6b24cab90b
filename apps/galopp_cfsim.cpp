// galopp-cfsim: simulated Crazyflies speaking UDP CRTP, one process for several drones
// (drone i on port base + i, the ports the Python client's udp:// scan probes). The drones
// are hw/sim/sim_crazyflie.h's; this is their command line.
#include <CLI/CLI.hpp>

#include <csignal>
#include <iostream>

#include "hw/sim/sim_crazyflie.h"

namespace {
volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }
}  // namespace

int main(int argc, char** argv) {
  galopp::hw::SimOptions o;
  CLI::App app{"galopp-cfsim: simulated Crazyflies over UDP CRTP (drone i on port base + i)"};
  app.add_option("--drones", o.drones, "Number of simulated drones")->check(CLI::Range(1, 10));
  app.add_option("--port", o.base_port, "UDP port of drone 0 (the Python client scans 19850..19859)");
  app.add_option("--protocol", o.protocol, "CRTP protocol version reported (>= 8: go_to v2)")
      ->check(CLI::Range(1, 255));
  app.add_option("--drop", o.drop, "Probability of dropping each packet, in and out")->check(CLI::Range(0.0, 0.9));
  app.add_option("--max-speed", o.max_speed_m_s, "Flight model's speed bound, m/s")->check(CLI::PositiveNumber);
  app.add_option("--noise", o.noise_m, "Std of the position estimate's noise, m")->check(CLI::Range(0.0, 0.1));
  app.add_option("--battery-drain", o.battery_drain_v_s, "Battery voltage drop in flight, V/s")
      ->check(CLI::Range(0.0, 1.0));
  app.add_option("--seed", o.seed, "Random seed (drops, noise)");
  app.add_option("--start", o.start, "Start positions 'x,y;x,y;...' in metres (default x = 0.5 + 0.6 i, y = 0.4)");
  app.add_option("--stall", o.stall, "'drone:seconds': the drone stops answering that long after its first takeoff");
  app.add_option("--jump", o.jump,
                 "'drone:seconds:dx,dy,dz': its position estimate jumps that long after its first takeoff");
  app.add_option("--low-battery", o.low_battery,
                 "'drone:seconds:volts': its battery reads at most that voltage from that long after its first "
                 "takeoff");
  app.add_option("--lose-lands", o.lose_lands,
                 "'drone:count': the drone's first count land commands are lost on the way (every copy counts)");
  app.add_option("--command-log", o.command_log, "Write every high-level command and landing as JSON lines");
  CLI11_PARSE(app, argc, argv);
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  try {
    galopp::hw::SimulatedCrazyflies sim(o);
    sim.run(g_stop);
  } catch (const std::exception& e) {
    std::cerr << e.what() << "\n";
    return 2;
  }
  return 0;
}
