// Simulated Crazyflies speaking UDP CRTP (the galopp-cfsim program, apps/galopp_cfsim.cpp,
// and any test that needs drones): drone i listens on 127.0.0.1:base_port + i.
// What it implements, from the firmware's documented packet layouts (hw/crtp.h):
//   link 15        echo, source ("Bitcraze Crazyflie"), null packets answered with a null
//   platform 13    protocol version, firmware version, device type; arm request
//   log 5          TOC v2, reset, create (v2) / append (v2) / delete / start / stop blocks,
//                  log data at each block's period; errors ENOENT, EEXIST, E2BIG, ENOMEM
//   param 2        TOC v2, read and write (v2) of a few parameters
//   memory 4       memory count (none): enough for the client's connection sequence
//   high-level 8   takeoff (1, 7), land (2, 8), stop (3), go_to (4, 12)
//   localization 6 external position (accepted and counted)
// Flight model: the high-level planner moves the setpoint from where it is to the goal on a
// minimum-jerk profile over the command's duration; the drone follows the setpoint with a
// 50 ms first-order lag and never faster than --max-speed. Landing ends with motors off
// below 2 cm; stop cuts the motors (the simulated drone drops to the floor).
// Faults for the executor's tests: --drop (each packet in either direction), --stall (a
// drone stops answering), --jump (a drone's position estimate jumps), --low-battery (a
// drone's battery voltage sags and stays low), all timed from the drone's first takeoff
// command.
#pragma once

#include <csignal>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace galopp::hw {

struct SimOptions {
  int drones = 3;
  int base_port = 19850;
  int protocol = 10;
  double drop = 0;
  double max_speed_m_s = 1.5;
  double noise_m = 0.002;
  double battery_drain_v_s = 0.002;
  uint64_t seed = 1;
  std::string start;                     // "x,y;x,y;..." in metres
  std::vector<std::string> stall;        // "drone:t"
  std::vector<std::string> jump;         // "drone:t:dx,dy,dz"
  std::vector<std::string> low_battery;  // "drone:t:volts"
  std::vector<std::string> lose_lands;   // "drone:count"
  std::string command_log;
};

class Drones;

class SimulatedCrazyflies {
 public:
  // Binds every drone's port (throws naming the port it cannot bind).
  explicit SimulatedCrazyflies(const SimOptions& options);
  ~SimulatedCrazyflies();
  // Answers packets and steps the flight model every 5 ms until stop is set (a signal handler's flag).
  void run(const volatile std::sig_atomic_t& stop);

 private:
  std::unique_ptr<Drones> drones_;
};

}  // namespace galopp::hw
