#include "hw/crazyflie.h"

#include <chrono>

namespace galopp::hw {

double now_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

Crazyflie::Crazyflie(std::unique_ptr<Transport> transport, ClientOptions options)
    : transport_(std::move(transport)), options_(options) {}

crtp::Packet Crazyflie::request(const crtp::Packet& req, const std::function<bool(const crtp::Packet&)>& match,
                                const std::string& step) {
  for (int attempt = 0; attempt < options_.tries; ++attempt) {
    transport_->send(req);
    const double deadline = now_s() + options_.reply_timeout_s;
    for (double left = options_.reply_timeout_s; left > 0; left = deadline - now_s()) {
      auto p = transport_->receive(left);
      if (!p) break;
      state_.last_rx_s = now_s();
      if (match(*p)) return *p;
      handle(*p);
    }
  }
  throw LinkError(transport_->uri() + ": no answer to the " + step + " after " + std::to_string(options_.tries) +
                  " tries of " + std::to_string(options_.reply_timeout_s) + " s");
}

void Crazyflie::connect() {
  using namespace crtp;
  // 1. Protocol version (platform port): decides the go_to and TOC command versions.
  const Packet v = request(
      protocol_version_request(), [](const Packet& p) { return decode_protocol_version(p).has_value(); },
      "protocol version query");
  protocol_version_ = *decode_protocol_version(v);
  if (protocol_version_ < kTocV2MinProtocol)
    throw LinkError(uri() + ": CRTP protocol version " + std::to_string(protocol_version_) +
                    "; the executor needs >= " + std::to_string(kTocV2MinProtocol) +
                    " (v2 log TOC); update the Crazyflie's firmware");

  // 2. Log reset, as every client does first: blocks survive a lost link on the drone.
  request(
      log_reset(),
      [](const Packet& p) {
        auto r = decode_log_control_reply(p);
        return r && r->command == kLogReset;
      },
      "log reset");

  // 3. Log TOC (v2), item by item.
  const Packet info_p = request(
      toc_info_request(kPortLog), [](const Packet& p) { return decode_toc_info(p, kPortLog).has_value(); },
      "log TOC info");
  const TocInfo info = *decode_toc_info(info_p, kPortLog);
  log_toc_.clear();
  for (uint16_t i = 0; i < info.count; ++i) {
    const Packet item_p = request(
        toc_item_request(kPortLog, i),
        [i](const Packet& p) {
          auto it = decode_toc_item(p, kPortLog);
          return it && it->index == i;
        },
        "log TOC item " + std::to_string(i));
    log_toc_.push_back(*decode_toc_item(item_p, kPortLog));
  }

  // 4. One block with the position estimate and the battery voltage.
  std::vector<LogVariable> vars;
  block_types_.clear();
  for (const char* name : {"stateEstimate.x", "stateEstimate.y", "stateEstimate.z", "pm.vbat"}) {
    const TocItem* found = nullptr;
    for (const auto& it : log_toc_)
      if (it.full_name() == name) found = &it;
    if (!found) throw LinkError(uri() + ": log variable '" + name + "' is not in the drone's log TOC");
    const uint8_t type = found->type & 0x0F;
    vars.push_back({type, found->index});
    block_types_.push_back(type);
  }
  const uint8_t id = options_.log_block_id;
  const Packet created = request(
      log_create_block_v2(id, vars),
      [id](const Packet& p) {
        auto r = decode_log_control_reply(p);
        return r && r->command == kLogCreateBlockV2 && r->block_id == id;
      },
      "log block creation");
  const uint8_t result = decode_log_control_reply(created)->result;
  // EEXIST: our first create went through and its reply was lost; the block is ours.
  if (result != kOk && result != kEEXIST) throw LinkError(uri() + ": log block creation failed: " + error_name(result));
  const Packet started = request(
      log_start_block(id, options_.log_period_10ms),
      [id](const Packet& p) {
        auto r = decode_log_control_reply(p);
        return r && r->command == kLogStartBlock && r->block_id == id;
      },
      "log block start");
  if (decode_log_control_reply(started)->result != kOk)
    throw LinkError(uri() + ": log block start failed: " + error_name(decode_log_control_reply(started)->result));
  streaming_ = true;
}

void Crazyflie::handle(const crtp::Packet& p) {
  if (!streaming_) return;
  const auto d = crtp::decode_log_data(p);
  if (!d || d->block_id != options_.log_block_id) return;
  const auto values = crtp::decode_log_values(block_types_, d->values);
  if (!values) return;  // a block of another layout: not ours
  state_.position = Eigen::Vector3d((*values)[0], (*values)[1], (*values)[2]);
  state_.vbat_v = (*values)[3];
  state_.log_timestamp_ms = d->timestamp_ms;
  state_.last_log_s = now_s();
  ++state_.log_packets;
}

void Crazyflie::poll(double timeout_s) {
  for (auto p = transport_->receive(timeout_s); p; p = transport_->receive(0)) {
    state_.last_rx_s = now_s();
    handle(*p);
  }
}

void Crazyflie::takeoff(double height_m, double duration_s) {
  transport_->send(crtp::takeoff(static_cast<float>(height_m), static_cast<float>(duration_s)));
}
void Crazyflie::land(double height_m, double duration_s) {
  transport_->send(crtp::land(static_cast<float>(height_m), static_cast<float>(duration_s)));
}
void Crazyflie::go_to(const Eigen::Vector3d& t, double duration_s) {
  transport_->send(crtp::go_to(protocol_version_, static_cast<float>(t.x()), static_cast<float>(t.y()),
                               static_cast<float>(t.z()), 0.0f, static_cast<float>(duration_s)));
}
void Crazyflie::stop() { transport_->send(crtp::stop()); }

}  // namespace galopp::hw
