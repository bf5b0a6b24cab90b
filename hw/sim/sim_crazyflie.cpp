#include "hw/sim/sim_crazyflie.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>
#include <Eigen/Core>

#include <csignal>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <random>
#include <sstream>

#include "hw/crazyflie.h"
#include "hw/crtp.h"

namespace galopp::hw {
namespace {

using namespace crtp;

struct TocEntry {
  std::string group, name;
  uint8_t type;
};

// Log variables the simulated drone exposes (indices are the TOC ids).
const std::vector<TocEntry>& log_toc() {
  static const std::vector<TocEntry> toc{
      {"stateEstimate", "x", kLogFloat},  {"stateEstimate", "y", kLogFloat},  {"stateEstimate", "z", kLogFloat},
      {"stateEstimate", "vx", kLogFloat}, {"stateEstimate", "vy", kLogFloat}, {"stateEstimate", "vz", kLogFloat},
      {"pm", "vbat", kLogFloat},          {"pm", "state", kLogInt8},          {"pm", "batteryLevel", kLogUint8},
  };
  return toc;
}
const std::vector<TocEntry>& param_toc() {
  static const std::vector<TocEntry> toc{
      {"commander", "enHighLevel", kParamUint8},
      {"stabilizer", "estimator", kParamUint8},
      {"stabilizer", "controller", kParamUint8},
      {"kalman", "resetEstimation", kParamUint8},
  };
  return toc;
}
constexpr uint32_t kLogTocCrc = 0x6A1F0001, kParamTocCrc = 0x6A1F0002;
constexpr int kMaxBlocks = 16, kMaxOps = 128;

struct LogBlock {
  std::vector<std::pair<int, uint8_t>> vars;  // (TOC index, wire type)
  int bytes = 0;
  double period_s = 0;
  double next_s = 0;
  bool started = false;
};

enum class Mode { kLanded, kFlying };

struct Drone {
  int index = 0;
  int fd = -1;
  sockaddr_in client{};
  bool have_client = false;
  Mode mode = Mode::kLanded;
  Eigen::Vector3d pos = Eigen::Vector3d::Zero(), vel = Eigen::Vector3d::Zero();
  Eigen::Vector3d sp = Eigen::Vector3d::Zero();  // planner setpoint
  Eigen::Vector3d plan_from, plan_to;
  double plan_t0 = 0, plan_duration = 0;
  bool landing = false;
  double vbat = 4.15;
  double first_takeoff_s = -1;
  double stall_after_s = -1;
  double jump_after_s = -1;
  Eigen::Vector3d jump = Eigen::Vector3d::Zero();
  double low_battery_after_s = -1, low_battery_v = 0;
  bool low_battery_logged = false;
  int lands_to_lose = 0;  // land commands still to be lost on the way (--lose-lands)
  std::map<uint8_t, LogBlock> blocks;
  std::vector<uint8_t> params{1, 2, 1, 0};
  int64_t external_positions = 0;
};

}  // namespace

class Drones {
 public:
  explicit Drones(const SimOptions& o) : opt_(o), rng_(o.seed), t0_(now_s()) {
    if (!o.command_log.empty()) log_.open(o.command_log);
    for (int i = 0; i < o.drones; ++i) {
      Drone d;
      d.index = i;
      d.pos = Eigen::Vector3d(0.5 + 0.6 * i, 0.4, 0);
      d.fd = socket(AF_INET, SOCK_DGRAM, 0);
      sockaddr_in a{};
      a.sin_family = AF_INET;
      a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
      a.sin_port = htons(static_cast<uint16_t>(o.base_port + i));
      if (d.fd < 0 || bind(d.fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0)
        throw std::runtime_error("galopp-cfsim: cannot bind 127.0.0.1:" + std::to_string(o.base_port + i));
      drones_.push_back(d);
    }
    parse_faults();
  }

  void run(const volatile std::sig_atomic_t& stop) {
    const double dt = 0.005;
    double next_tick = now_s();
    std::cerr << "galopp-cfsim: " << opt_.drones << " drones on udp://127.0.0.1:" << opt_.base_port << ".."
              << opt_.base_port + opt_.drones - 1 << ", protocol " << opt_.protocol << "\n";
    while (!stop) {
      std::vector<pollfd> fds;
      for (auto& d : drones_) fds.push_back({d.fd, POLLIN, 0});
      const double wait = std::max(0.0, next_tick - now_s());
      poll(fds.data(), fds.size(), static_cast<int>(wait * 1000));
      for (size_t i = 0; i < drones_.size(); ++i)
        if (fds[i].revents & POLLIN) receive(drones_[i]);
      const double t = now_s();
      if (t >= next_tick) {
        for (auto& d : drones_) step(d, dt, t);
        next_tick += dt;
        if (next_tick < t) next_tick = t + dt;  // fell behind: do not spin to catch up
      }
    }
    for (auto& d : drones_) close(d.fd);
  }

 private:
  double since_start() const { return now_s() - t0_; }
  bool stalled(const Drone& d, double t) const {
    return d.stall_after_s >= 0 && d.first_takeoff_s >= 0 && t - d.first_takeoff_s >= d.stall_after_s;
  }
  bool dropped() { return opt_.drop > 0 && std::uniform_real_distribution<double>(0, 1)(rng_) < opt_.drop; }

  void event(const Drone& d, const std::string& what, const std::string& fields = "") {
    if (!log_) return;
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.4f", since_start());
    log_ << "{\"t\": " << buf << ", \"drone\": " << d.index << ", \"event\": \"" << what << "\"" << fields << "}\n";
    log_.flush();
  }

  void parse_faults() {
    for (const auto& s : opt_.stall) {
      int i;
      double t;
      if (std::sscanf(s.c_str(), "%d:%lf", &i, &t) != 2 || i < 0 || i >= opt_.drones)
        throw std::invalid_argument("--stall '" + s + "': expected drone:seconds with drone in 0.." +
                                    std::to_string(opt_.drones - 1));
      drones_[i].stall_after_s = t;
    }
    for (const auto& s : opt_.jump) {
      int i;
      double t, x, y, z;
      if (std::sscanf(s.c_str(), "%d:%lf:%lf,%lf,%lf", &i, &t, &x, &y, &z) != 5 || i < 0 || i >= opt_.drones)
        throw std::invalid_argument("--jump '" + s + "': expected drone:seconds:dx,dy,dz");
      drones_[i].jump_after_s = t;
      drones_[i].jump = Eigen::Vector3d(x, y, z);
    }
    for (const auto& s : opt_.low_battery) {
      int i;
      double t, v;
      if (std::sscanf(s.c_str(), "%d:%lf:%lf", &i, &t, &v) != 3 || i < 0 || i >= opt_.drones || !(v >= 0 && v < 5))
        throw std::invalid_argument("--low-battery '" + s + "': expected drone:seconds:volts with volts in [0, 5)");
      drones_[i].low_battery_after_s = t;
      drones_[i].low_battery_v = v;
    }
    for (const auto& s : opt_.lose_lands) {
      int i, n;
      if (std::sscanf(s.c_str(), "%d:%d", &i, &n) != 2 || i < 0 || i >= opt_.drones || n < 0)
        throw std::invalid_argument("--lose-lands '" + s + "': expected drone:count with drone in 0.." +
                                    std::to_string(opt_.drones - 1));
      drones_[i].lands_to_lose = n;
    }
    if (!opt_.start.empty()) {
      std::stringstream ss(opt_.start);
      std::string item;
      for (int i = 0; std::getline(ss, item, ';'); ++i) {
        double x, y;
        if (i >= opt_.drones || std::sscanf(item.c_str(), "%lf,%lf", &x, &y) != 2)
          throw std::invalid_argument("--start '" + opt_.start + "': expected x,y;x,y;... for at most " +
                                      std::to_string(opt_.drones) + " drones");
        drones_[i].pos = Eigen::Vector3d(x, y, 0);
      }
    }
  }

  void send(Drone& d, const Packet& p) {
    if (!d.have_client || dropped()) return;
    const auto bytes = p.encode();
    sendto(d.fd, bytes.data(), bytes.size(), 0, reinterpret_cast<sockaddr*>(&d.client), sizeof d.client);
  }

  void receive(Drone& d) {
    uint8_t buf[64];
    sockaddr_in from{};
    socklen_t len = sizeof from;
    const ssize_t n = recvfrom(d.fd, buf, sizeof buf, 0, reinterpret_cast<sockaddr*>(&from), &len);
    if (n <= 0 || stalled(d, now_s()) || dropped()) return;
    d.client = from;
    d.have_client = true;
    if (auto p = Packet::decode(buf, static_cast<size_t>(n))) dispatch(d, *p);
  }

  void dispatch(Drone& d, const Packet& p) {
    switch (p.port) {
      case kPortLink:
        if (p.channel == 0)
          send(d, p);  // echo
        else if (p.channel == 1)
          send(d, link_source_reply());  // source
        else if (p.channel == 3)
          send(d, null_packet());  // answer a poll / a scan
        return;
      case kPortPlatform:
        return platform(d, p);
      case kPortLog:
        return log_port(d, p);
      case kPortParam:
        return param_port(d, p);
      case kPortMem:
        if (p.channel == 0 && !p.data.empty() && p.data[0] == kMemInfoCount) send(d, mem_count_reply(0));
        return;
      case kPortHighLevel:
        return high_level(d, p);
      case kPortLocalization:
        if (decode_external_position(p)) ++d.external_positions;
        return;
      default:
        return;  // commander setpoints, console: ignored
    }
  }

  void platform(Drone& d, const Packet& p) {
    if (p.data.empty()) return;
    if (p.channel == 1) {
      if (p.data[0] == kVersionGetProtocol) send(d, protocol_version_reply(static_cast<uint8_t>(opt_.protocol)));
      if (p.data[0] == kVersionGetFirmware) send(d, version_string_reply(kVersionGetFirmware, "galopp-cfsim"));
      if (p.data[0] == kVersionGetDeviceType)
        send(d, version_string_reply(kVersionGetDeviceType, "CF2.1 (galopp-cfsim)"));
    } else if (p.channel == 0 && p.data[0] == 1 && p.data.size() >= 2) {
      send(d, Packet{kPortPlatform, 0, {1, 1, static_cast<uint8_t>(p.data[1] != 0)}});  // arm: success
    }
  }

  void toc(Drone& d, const Packet& p, uint8_t port, const std::vector<TocEntry>& entries, uint32_t crc) {
    if (p.data.empty()) return;
    if (p.data[0] == kTocGetInfoV2) {
      send(d, toc_info_reply(port, TocInfo{static_cast<uint16_t>(entries.size()), crc, kMaxBlocks, kMaxOps}));
    } else if (p.data[0] == kTocGetItemV2 && p.data.size() >= 3) {
      const uint16_t i = get_u16(&p.data[1]);
      if (i < entries.size()) {
        send(d, toc_item_reply(port, TocItem{i, entries[i].type, entries[i].group, entries[i].name}));
      } else {
        std::vector<uint8_t> out{kTocGetItemV2};
        put_u16(out, i);
        send(d, Packet{port, 0, out});  // out of range: the id alone
      }
    }
  }

  void log_port(Drone& d, const Packet& p) {
    if (p.channel == 0) return toc(d, p, kPortLog, log_toc(), kLogTocCrc);
    if (p.channel != 1 || p.data.empty()) return;
    const uint8_t cmd = p.data[0];
    const uint8_t id = p.data.size() > 1 ? p.data[1] : 0;
    auto reply = [&](uint8_t result) { send(d, log_control_reply({cmd, id, result})); };
    switch (cmd) {
      case kLogCreateBlockV2:
      case kLogAppendBlockV2: {
        if (p.data.size() < 2 || (p.data.size() - 2) % 3 != 0) return reply(kEINVAL);
        auto it = d.blocks.find(id);
        if (cmd == kLogCreateBlockV2 && it != d.blocks.end()) return reply(kEEXIST);
        if (cmd == kLogAppendBlockV2 && it == d.blocks.end()) return reply(kENOENT);
        if (cmd == kLogCreateBlockV2 && d.blocks.size() >= kMaxBlocks) return reply(kENOMEM);
        LogBlock b = cmd == kLogAppendBlockV2 ? it->second : LogBlock{};
        for (size_t k = 2; k + 2 < p.data.size(); k += 3) {
          const uint8_t type = p.data[k] & 0x0F;
          const uint16_t var = get_u16(&p.data[k + 1]);
          if (var >= log_toc().size() || log_type_size(type) == 0) return reply(kENOENT);
          b.vars.push_back({var, type});
          b.bytes += log_type_size(type);
        }
        if (b.bytes > kLogMaxPayload) return reply(kE2BIG);
        d.blocks[id] = b;
        return reply(kOk);
      }
      case kLogDeleteBlock:
        return reply(d.blocks.erase(id) ? kOk : kENOENT);
      case kLogStartBlock: {
        auto it = d.blocks.find(id);
        if (it == d.blocks.end()) return reply(kENOENT);
        if (p.data.size() < 3 || p.data[2] == 0) return reply(kEINVAL);
        it->second.period_s = p.data[2] * 0.01;
        it->second.next_s = now_s();
        it->second.started = true;
        return reply(kOk);
      }
      case kLogStopBlock: {
        auto it = d.blocks.find(id);
        if (it == d.blocks.end()) return reply(kENOENT);
        it->second.started = false;
        return reply(kOk);
      }
      case kLogReset:
        d.blocks.clear();
        return reply(kOk);
      default:
        return reply(kEINVAL);  // v1 block commands are not simulated
    }
  }

  void param_port(Drone& d, const Packet& p) {
    if (p.channel == 0) return toc(d, p, kPortParam, param_toc(), kParamTocCrc);
    if ((p.channel != 1 && p.channel != 2) || p.data.size() < 2) return;
    const uint16_t id = get_u16(&p.data[0]);
    if (id >= d.params.size()) {
      if (p.channel == 1) send(d, param_read_reply(id, kENOENT, {}));
      return;
    }
    if (p.channel == 2 && p.data.size() >= 3) d.params[id] = p.data[2];
    if (p.channel == 1)
      send(d, param_read_reply(id, kOk, {d.params[id]}));
    else
      send(d, param_write_reply(id, {d.params[id]}));
  }

  void plan(Drone& d, const Eigen::Vector3d& goal, double duration) {
    d.plan_from = d.sp;
    d.plan_to = goal;
    d.plan_t0 = now_s();
    d.plan_duration = std::max(duration, 1e-3);
  }

  void high_level(Drone& d, const Packet& p) {
    const auto h = decode_high_level(p);
    if (!h) return;
    char f[160];
    std::snprintf(f, sizeof f, ", \"command\": %d, \"x\": %.4f, \"y\": %.4f, \"z\": %.4f, \"duration\": %.3f",
                  h->command, h->x, h->y, h->z, h->duration_s);
    switch (h->command) {
      case kHlTakeoff:
      case kHlTakeoff2:
        event(d, "takeoff", f);
        if (d.first_takeoff_s < 0) d.first_takeoff_s = now_s();
        if (d.mode == Mode::kLanded) d.sp = d.pos;
        d.mode = Mode::kFlying;
        d.landing = false;
        plan(d, Eigen::Vector3d(d.sp.x(), d.sp.y(), h->z), h->duration_s);
        return;
      case kHlLand:
      case kHlLand2:
        if (d.lands_to_lose > 0) {  // lost on the way: the drone never sees it
          --d.lands_to_lose;
          event(d, "land_lost", f);
          return;
        }
        event(d, "land", f);
        if (d.mode != Mode::kFlying) return;
        d.landing = true;
        plan(d, Eigen::Vector3d(d.sp.x(), d.sp.y(), h->z), h->duration_s);
        return;
      case kHlStop:
        event(d, "stop", f);
        if (d.mode == Mode::kFlying && d.pos.z() == 0) event(d, "landed");  // else when it hits the floor
        d.mode = Mode::kLanded;                                             // motors off
        d.landing = false;
        return;
      case kHlGoTo:
      case kHlGoTo2: {
        event(d, "go_to", f);
        if (d.mode != Mode::kFlying) return;  // the planner does not fly a landed drone
        const Eigen::Vector3d goal = Eigen::Vector3d(h->x, h->y, h->z) + (h->relative ? d.sp : Eigen::Vector3d::Zero());
        d.landing = false;
        plan(d, goal, h->duration_s);
        return;
      }
      default:
        return;
    }
  }

  void step(Drone& d, double dt, double t) {
    // ---- flight model ----
    if (d.mode == Mode::kFlying) {
      const double tau = std::clamp((t - d.plan_t0) / d.plan_duration, 0.0, 1.0);
      const double s = tau * tau * tau * (10 - 15 * tau + 6 * tau * tau);  // minimum jerk
      d.sp = d.plan_from + s * (d.plan_to - d.plan_from);
      Eigen::Vector3d v = (d.sp - d.pos) / 0.05;
      if (v.norm() > opt_.max_speed_m_s) v *= opt_.max_speed_m_s / v.norm();
      d.vel = v;
      d.pos += v * dt;
      d.vbat -= opt_.battery_drain_v_s * dt;
      if (d.low_battery_after_s >= 0 && t - d.first_takeoff_s >= d.low_battery_after_s) {
        d.vbat = std::min(d.vbat, d.low_battery_v);  // the sag persists
        if (!d.low_battery_logged) event(d, "low_battery");
        d.low_battery_logged = true;
      }
      if (d.landing && tau >= 1 && d.pos.z() < 0.02) {
        d.mode = Mode::kLanded;
        d.landing = false;
        d.pos.z() = 0;
        event(d, "landed");
      }
    } else {
      d.vel.setZero();
      if (d.pos.z() > 0) {  // motors off: drop
        d.pos.z() = std::max(0.0, d.pos.z() - 2.0 * dt);
        if (d.pos.z() == 0) event(d, "landed");
      }
    }
    d.pos.z() = std::max(0.0, d.pos.z());
    // ---- log blocks ----
    if (stalled(d, t)) return;
    for (auto& [id, b] : d.blocks) {
      if (!b.started || t < b.next_s) continue;
      b.next_s += b.period_s;
      if (b.next_s < t) b.next_s = t + b.period_s;
      std::vector<uint8_t> values;
      for (const auto& [var, type] : b.vars) append_log_value(values, type, value(d, var, t));
      send(d, log_data(id, static_cast<uint32_t>(since_start() * 1000) & 0xFFFFFF, values));
    }
  }

  double value(Drone& d, int var, double t) {
    std::normal_distribution<double> noise(0, opt_.noise_m);
    Eigen::Vector3d est = d.pos;
    if (d.jump_after_s >= 0 && d.first_takeoff_s >= 0 && t - d.first_takeoff_s >= d.jump_after_s) est += d.jump;
    switch (var) {
      case 0:
      case 1:
      case 2:
        return est[var] + (opt_.noise_m > 0 ? noise(rng_) : 0);
      case 3:
      case 4:
      case 5:
        return d.vel[var - 3];
      case 6:
        return d.vbat;
      case 7:
        return d.mode == Mode::kFlying ? 0 : 1;
      case 8:
        return std::clamp((d.vbat - 3.0) / 1.2 * 100, 0.0, 100.0);
      default:
        return 0;
    }
  }

  SimOptions opt_;
  std::mt19937_64 rng_;
  double t0_;
  std::vector<Drone> drones_;
  std::ofstream log_;
};

SimulatedCrazyflies::SimulatedCrazyflies(const SimOptions& options) : drones_(std::make_unique<Drones>(options)) {}
SimulatedCrazyflies::~SimulatedCrazyflies() = default;
void SimulatedCrazyflies::run(const volatile std::sig_atomic_t& stop) { drones_->run(stop); }

}  // namespace galopp::hw
