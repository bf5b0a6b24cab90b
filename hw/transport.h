// Transports carry CRTP packets between the executor and one Crazyflie, behind one
// interface:
//   udp://host:port   one CRTP packet per datagram (header byte + payload, no checksum):
//                     the convention of software-in-the-loop Crazyflies and of the Python
//                     client's udp:// driver; galopp-cfsim serves it.
//   radio://dev/channel/rate/address   a Crazyradio PA over USB (libusb-1.0). Built only
//                     when libusb is found (GALOPP_HAVE_LIBUSB). Its framing (URI, safelink
//                     bits, ack status) is unit-tested; it has NOT been used with a radio.
#pragma once

#include <sys/types.h>

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "hw/crtp.h"

namespace galopp::hw {

class Transport {
 public:
  virtual ~Transport() = default;
  // Sends without waiting for an answer; a lost packet is the caller's to detect.
  virtual void send(const crtp::Packet& p) = 0;
  // The next packet from the drone, waiting at most timeout_s (0: poll); nullopt when none
  // came. Null packets are swallowed here, never returned.
  virtual std::optional<crtp::Packet> receive(double timeout_s) = 0;
  virtual std::string uri() const = 0;
};

// Opens the transport a URI names; ValueError for a malformed URI or an unknown scheme
// (radio:// without libusb says so).
std::unique_ptr<Transport> open_transport(const std::string& uri);

class UdpTransport : public Transport {
 public:
  UdpTransport(const std::string& host, int port);
  ~UdpTransport() override;
  void send(const crtp::Packet& p) override;
  std::optional<crtp::Packet> receive(double timeout_s) override;
  std::string uri() const override { return uri_; }

 private:
  int fd_ = -1;
  std::string uri_;
};

// ---- Crazyradio framing (pure functions: unit-tested without hardware) -------------------
namespace radio {

constexpr uint16_t kVendorId = 0x1915, kProductId = 0x7777;
// Vendor control requests (bmRequestType 0x40, host to device).
constexpr uint8_t kSetRadioChannel = 0x01, kSetRadioAddress = 0x02, kSetDataRate = 0x03, kSetRadioPower = 0x04,
                  kSetRadioArd = 0x05, kSetRadioArc = 0x06, kAckEnable = 0x10;
constexpr uint8_t kEndpointOut = 0x01, kEndpointIn = 0x81;

enum class DataRate : uint8_t { k250K = 0, k1M = 1, k2M = 2 };

struct RadioUri {
  int device = 0;    // dongle index
  int channel = 80;  // 0..125 (2400 + channel MHz)
  DataRate rate = DataRate::k2M;
  std::array<uint8_t, 5> address{0xE7, 0xE7, 0xE7, 0xE7, 0xE7};  // most significant byte first
};
// radio://0/80/2M[/E7E7E7E7E7]; ValueError naming the part that is wrong.
RadioUri parse_uri(const std::string& uri);

// Safelink: the radio link's two one-bit counters ride in the CRTP header's link bits
// (bit 3: uplink, bit 2: downlink) so that a lost ack neither drops a downlink packet nor
// duplicates an uplink one. Enabled by the exchange [0xFF, 0x05, 0x01] echoed back.
struct Safelink {
  int up = 0, down = 0;
  // The bytes to send: the packet with its header's link bits replaced by the counters.
  std::vector<uint8_t> frame(const std::vector<uint8_t>& packet) const;
  // Advances the counters after an exchange (ack, and the ack payload's header if any).
  void on_ack(bool acked, const std::vector<uint8_t>& ack_payload);
};
const std::vector<uint8_t>& safelink_enable_request();  // {0xFF, 0x05, 0x01}

// The dongle's answer to one bulk OUT: status byte (bit 0 ack received, bit 1 power
// detector, bits 4..7 retries) then the drone's ack payload (a CRTP packet, maybe empty).
struct Ack {
  bool acked = false, power_detector = false;
  int retries = 0;
  std::vector<uint8_t> payload;
};
std::optional<Ack> decode_ack(const uint8_t* bytes, size_t size);

}  // namespace radio

}  // namespace galopp::hw
