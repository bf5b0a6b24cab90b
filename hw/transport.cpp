#include "hw/transport.h"

#include <arpa/inet.h>
#include <netdb.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <regex>

#include "common/errors.h"

#ifdef GALOPP_HAVE_LIBUSB
#include <libusb-1.0/libusb.h>

#include <deque>
#include <map>
#include <mutex>
#endif

namespace galopp::hw {

// ---- UDP -----------------------------------------------------------------------------
UdpTransport::UdpTransport(const std::string& host, int port) : uri_("udp://" + host + ":" + std::to_string(port)) {
  if (port <= 0 || port > 65535) throw ValueError(uri_ + ": port " + std::to_string(port) + ", expected 1..65535");
  addrinfo hints{}, *res = nullptr;
  hints.ai_family = AF_INET;
  hints.ai_socktype = SOCK_DGRAM;
  if (getaddrinfo(host.c_str(), std::to_string(port).c_str(), &hints, &res) != 0 || !res)
    throw ValueError(uri_ + ": cannot resolve host '" + host + "'");
  fd_ = socket(AF_INET, SOCK_DGRAM, 0);
  if (fd_ < 0 || connect(fd_, res->ai_addr, res->ai_addrlen) != 0) {
    freeaddrinfo(res);
    throw std::runtime_error(uri_ + ": socket: " + std::strerror(errno));
  }
  freeaddrinfo(res);
}

UdpTransport::~UdpTransport() {
  if (fd_ >= 0) close(fd_);
}

void UdpTransport::send(const crtp::Packet& p) {
  const auto bytes = p.encode();
  // A connected UDP socket reports ECONNREFUSED when nothing listens; the link is then as
  // silent as a lost radio, which the watchdog handles.
  (void)::send(fd_, bytes.data(), bytes.size(), MSG_DONTWAIT);
}

std::optional<crtp::Packet> UdpTransport::receive(double timeout_s) {
  using clock = std::chrono::steady_clock;
  const auto deadline = clock::now() + std::chrono::duration<double>(timeout_s);
  uint8_t buf[64];
  while (true) {
    const double left = std::chrono::duration<double>(deadline - clock::now()).count();
    pollfd pfd{fd_, POLLIN, 0};
    const int ready = poll(&pfd, 1, left > 0 ? static_cast<int>(left * 1000 + 0.999) : 0);
    if (ready <= 0) return std::nullopt;
    const ssize_t n = recv(fd_, buf, sizeof buf, MSG_DONTWAIT);
    if (n > 0) {
      auto p = crtp::Packet::decode(buf, static_cast<size_t>(n));
      if (p && !p->is_null()) return p;
    }
    if (left <= 0) return std::nullopt;
  }
}

// ---- Crazyradio framing ---------------------------------------------------------------------
namespace radio {

RadioUri parse_uri(const std::string& uri) {
  static const std::regex re(R"(radio://(\d+)/(\d+)/(250K|1M|2M)(?:/([0-9A-Fa-f]{10}))?)");
  std::smatch m;
  if (!std::regex_match(uri, m, re))
    throw ValueError("'" + uri +
                     "': expected radio://<dongle>/<channel 0..125>/<250K|1M|2M>[/<address, 10 hex digits>]");
  RadioUri out;
  out.device = std::stoi(m[1]);
  out.channel = std::stoi(m[2]);
  if (out.channel > 125) throw ValueError("'" + uri + "': channel " + m[2].str() + ", expected 0..125");
  out.rate = m[3] == "250K" ? DataRate::k250K : m[3] == "1M" ? DataRate::k1M : DataRate::k2M;
  if (m[4].matched) {
    const std::string a = m[4];
    for (int i = 0; i < 5; ++i) out.address[i] = static_cast<uint8_t>(std::stoi(a.substr(2 * i, 2), nullptr, 16));
  }
  return out;
}

std::vector<uint8_t> Safelink::frame(const std::vector<uint8_t>& packet) const {
  std::vector<uint8_t> out = packet;
  if (!out.empty()) out[0] = static_cast<uint8_t>((out[0] & 0xF3) | up << 3 | down << 2);
  return out;
}

void Safelink::on_ack(bool acked, const std::vector<uint8_t>& ack_payload) {
  if (acked && !ack_payload.empty() && (ack_payload[0] & 0x04) == (down << 2)) down ^= 1;
  if (acked) up ^= 1;
}

const std::vector<uint8_t>& safelink_enable_request() {
  static const std::vector<uint8_t> kRequest{0xFF, 0x05, 0x01};
  return kRequest;
}

std::optional<Ack> decode_ack(const uint8_t* bytes, size_t size) {
  if (size < 1) return std::nullopt;
  Ack a;
  a.acked = bytes[0] & 0x01;
  a.power_detector = bytes[0] & 0x02;
  a.retries = bytes[0] >> 4;
  a.payload.assign(bytes + 1, bytes + size);
  return a;
}

}  // namespace radio

#ifdef GALOPP_HAVE_LIBUSB
namespace {

// One dongle, shared by every drone on it: each exchange first tunes the dongle to the
// drone's channel, rate and address (the Crazyswarm way of flying several on one radio).
class Crazyradio {
 public:
  static std::shared_ptr<Crazyradio> open(int index) {
    static std::mutex mu;
    static std::map<int, std::weak_ptr<Crazyradio>> open_radios;
    std::lock_guard<std::mutex> lock(mu);
    if (auto r = open_radios[index].lock()) return r;
    auto r = std::shared_ptr<Crazyradio>(new Crazyradio(index));
    open_radios[index] = r;
    return r;
  }
  ~Crazyradio() {
    if (handle_) {
      libusb_release_interface(handle_, 0);
      libusb_close(handle_);
    }
    if (ctx_) libusb_exit(ctx_);
  }

  // One radio exchange with the drone of `uri`: the frame out, the ack back.
  std::optional<radio::Ack> exchange(const radio::RadioUri& uri, const std::vector<uint8_t>& frame) {
    std::lock_guard<std::mutex> lock(mu_);
    tune(uri);
    int sent = 0;
    if (libusb_bulk_transfer(handle_, radio::kEndpointOut, const_cast<uint8_t*>(frame.data()),
                             static_cast<int>(frame.size()), &sent, 1000) != 0)
      return std::nullopt;
    uint8_t in[64];
    int got = 0;
    if (libusb_bulk_transfer(handle_, radio::kEndpointIn, in, sizeof in, &got, 1000) != 0) return std::nullopt;
    return radio::decode_ack(in, static_cast<size_t>(got));
  }

 private:
  explicit Crazyradio(int index) {
    if (libusb_init(&ctx_) != 0) throw std::runtime_error("libusb_init failed");
    libusb_device** list = nullptr;
    const ssize_t n = libusb_get_device_list(ctx_, &list);
    int seen = 0;
    for (ssize_t i = 0; i < n && !handle_; ++i) {
      libusb_device_descriptor d{};
      if (libusb_get_device_descriptor(list[i], &d) != 0) continue;
      if (d.idVendor == radio::kVendorId && d.idProduct == radio::kProductId && seen++ == index)
        if (libusb_open(list[i], &handle_) != 0) handle_ = nullptr;
    }
    libusb_free_device_list(list, 1);
    if (!handle_)
      throw std::runtime_error("Crazyradio " + std::to_string(index) +
                               " not found (USB 1915:7777; see docs/HARDWARE.md for udev rules)");
    libusb_set_configuration(handle_, 1);
    if (libusb_claim_interface(handle_, 0) != 0) throw std::runtime_error("Crazyradio: cannot claim its USB interface");
    vendor(radio::kAckEnable, 1, {});
    vendor(radio::kSetRadioArc, 3, {});
  }
  void vendor(uint8_t request, uint16_t value, std::vector<uint8_t> data) {
    libusb_control_transfer(handle_, 0x40, request, value, 0, data.data(), static_cast<uint16_t>(data.size()), 1000);
  }
  void tune(const radio::RadioUri& u) {
    if (u.channel != channel_) vendor(radio::kSetRadioChannel, static_cast<uint16_t>(channel_ = u.channel), {});
    if (static_cast<int>(u.rate) != rate_)
      vendor(radio::kSetDataRate, static_cast<uint16_t>(rate_ = static_cast<int>(u.rate)), {});
    if (u.address != address_) {
      address_ = u.address;
      vendor(radio::kSetRadioAddress, 0, std::vector<uint8_t>(address_.begin(), address_.end()));
    }
  }

  libusb_context* ctx_ = nullptr;
  libusb_device_handle* handle_ = nullptr;
  std::mutex mu_;
  int channel_ = -1, rate_ = -1;
  std::array<uint8_t, 5> address_{};
};

// The radio is polled: the drone can only answer in the ack of something we send, so
// receive() sends the queued packets (or null packets) until a downlink packet comes.
class RadioTransport : public Transport {
 public:
  explicit RadioTransport(const std::string& uri)
      : uri_(uri), cfg_(radio::parse_uri(uri)), radio_(Crazyradio::open(cfg_.device)) {
    for (int i = 0; i < 10 && !safelink_on_; ++i) {
      auto ack = radio_->exchange(cfg_, radio::safelink_enable_request());
      safelink_on_ = ack && ack->acked && ack->payload == radio::safelink_enable_request();
    }
  }
  void send(const crtp::Packet& p) override { queue_.push_back(p.encode()); }
  std::optional<crtp::Packet> receive(double timeout_s) override {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    do {
      const std::vector<uint8_t> out = queue_.empty() ? crtp::null_packet().encode() : queue_.front();
      const auto frame = safelink_on_ ? link_.frame(out) : out;
      auto ack = radio_->exchange(cfg_, frame);
      if (ack && ack->acked) {
        if (!queue_.empty()) queue_.pop_front();  // unacked packets stay queued and are resent
        if (safelink_on_) link_.on_ack(true, ack->payload);
        if (auto p = crtp::Packet::decode(ack->payload); p && !p->is_null()) return p;
      }
    } while (std::chrono::steady_clock::now() < deadline);
    return std::nullopt;
  }
  std::string uri() const override { return uri_; }

 private:
  std::string uri_;
  radio::RadioUri cfg_;
  std::shared_ptr<Crazyradio> radio_;
  std::deque<std::vector<uint8_t>> queue_;
  radio::Safelink link_;
  bool safelink_on_ = false;
};

}  // namespace
#endif

std::unique_ptr<Transport> open_transport(const std::string& uri) {
  static const std::regex udp(R"(udp://([^:/]+):(\d+))");
  std::smatch m;
  if (std::regex_match(uri, m, udp)) return std::make_unique<UdpTransport>(m[1], std::stoi(m[2]));
  if (uri.rfind("radio://", 0) == 0) {
#ifdef GALOPP_HAVE_LIBUSB
    return std::make_unique<RadioTransport>(uri);
#else
    radio::parse_uri(uri);  // a malformed URI is still reported as such
    throw ValueError("'" + uri +
                     "': this build has no Crazyradio support (libusb-1.0 was not found at configure time)");
#endif
  }
  throw ValueError("'" + uri + "': expected udp://host:port or radio://dongle/channel/rate[/address]");
}

}  // namespace galopp::hw
