// The client side of one Crazyflie over a Transport: the connection sequence (protocol
// version, log table of contents, one log block streaming stateEstimate.x/y/z and
// pm.vbat), the high-level commander's commands chosen by the protocol version, and the
// latest streamed state. Requests that expect a reply are retried (the link may drop
// packets); commands that have none are sent once and confirmed by the executor from the
// streamed position.
#pragma once

#include <Eigen/Core>

#include <functional>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "hw/crtp.h"
#include "hw/transport.h"

namespace galopp::hw {

struct LinkError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Seconds on the steady clock (the executor's and the watchdog's time base).
double now_s();

struct ClientOptions {
  double reply_timeout_s = 0.1;  // per try
  int tries = 20;                // per request: 20 tries survive heavy loss
  uint8_t log_period_10ms = 2;   // 20 ms: 50 readings per second
  uint8_t log_block_id = 1;
};

struct DroneState {
  Eigen::Vector3d position = Eigen::Vector3d::Constant(NAN);  // latest stateEstimate, m
  double vbat_v = NAN;
  double last_rx_s = -1;   // any packet
  double last_log_s = -1;  // the position stream
  uint32_t log_timestamp_ms = 0;
  int64_t log_packets = 0;
};

class Crazyflie {
 public:
  Crazyflie(std::unique_ptr<Transport> transport, ClientOptions options = {});

  // The connection sequence; LinkError names the step and the URI when a step gets no
  // valid answer within its tries.
  void connect();
  int protocol_version() const { return protocol_version_; }
  const std::vector<crtp::TocItem>& log_toc() const { return log_toc_; }

  // Drains the packets that arrived, waiting at most timeout_s for the first.
  void poll(double timeout_s = 0);
  const DroneState& state() const { return state_; }
  std::string uri() const { return transport_->uri(); }

  void takeoff(double height_m, double duration_s);
  void land(double height_m, double duration_s);
  void go_to(const Eigen::Vector3d& target_m, double duration_s);
  void stop();
  void send(const crtp::Packet& p) { transport_->send(p); }

 private:
  // Sends `request` until a reply matching `match` comes; other packets are handled as
  // they arrive. LinkError after options_.tries.
  crtp::Packet request(const crtp::Packet& req, const std::function<bool(const crtp::Packet&)>& match,
                       const std::string& step);
  void handle(const crtp::Packet& p);

  std::unique_ptr<Transport> transport_;
  ClientOptions options_;
  int protocol_version_ = -1;
  std::vector<crtp::TocItem> log_toc_;
  std::vector<uint8_t> block_types_;  // types of the streamed block's variables
  bool streaming_ = false;
  DroneState state_;
};

}  // namespace galopp::hw
