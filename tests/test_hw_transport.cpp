// Transports: UDP framing over loopback (one CRTP packet per datagram, no checksum) and
// the Crazyradio framing without a radio (URI, safelink counters, ack status).
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include "hw/transport.h"
#include "common/errors.h"

namespace galopp::hw {
namespace {

using Bytes = std::vector<uint8_t>;

// A bare UDP server socket on an ephemeral loopback port.
struct Peer {
  int fd = -1;
  int port = 0;
  sockaddr_in client{};
  Peer() {
    fd = socket(AF_INET, SOCK_DGRAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
    socklen_t len = sizeof a;
    getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
    port = ntohs(a.sin_port);
  }
  ~Peer() { close(fd); }
  Bytes recv_datagram() {
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, 2000) <= 0) return {};
    uint8_t buf[64];
    socklen_t len = sizeof client;
    const ssize_t n = recvfrom(fd, buf, sizeof buf, 0, reinterpret_cast<sockaddr*>(&client), &len);
    return Bytes(buf, buf + std::max<ssize_t>(n, 0));
  }
  void reply(const Bytes& b) { sendto(fd, b.data(), b.size(), 0, reinterpret_cast<sockaddr*>(&client), sizeof client); }
};

TEST(UdpTransport, OnePacketPerDatagramBothWays) {
  Peer peer;
  auto t = open_transport("udp://127.0.0.1:" + std::to_string(peer.port));
  EXPECT_EQ(t->uri(), "udp://127.0.0.1:" + std::to_string(peer.port));
  t->send(crtp::protocol_version_request());
  EXPECT_EQ(peer.recv_datagram(), Bytes({0xDD, 0x00}));  // header + payload, nothing else
  t->send(crtp::takeoff(1.0f, 2.0f));
  EXPECT_EQ(peer.recv_datagram(), crtp::takeoff(1.0f, 2.0f).encode());
  // Null packets are swallowed; malformed (empty) datagrams dropped; the next real one returned.
  peer.reply({0xFF});
  peer.reply({0xF3, 0x01});
  peer.reply({0xDD, 0x00, 0x0A});
  const auto p = t->receive(1.0);
  ASSERT_TRUE(p);
  EXPECT_EQ(crtp::decode_protocol_version(*p), 10);
  EXPECT_FALSE(t->receive(0.05));  // nothing more: times out
}

TEST(UdpTransport, BadUris) {
  EXPECT_THROW(open_transport("udp://127.0.0.1"), ValueError);
  EXPECT_THROW(open_transport("udp://127.0.0.1:0"), ValueError);
  EXPECT_THROW(open_transport("tcp://127.0.0.1:19850"), ValueError);
  EXPECT_THROW(open_transport("radio://0/200/2M"), ValueError);  // channel out of range
}

TEST(RadioFraming, ParseUri) {
  const auto u = radio::parse_uri("radio://0/80/2M/E7E7E7E701");
  EXPECT_EQ(u.device, 0);
  EXPECT_EQ(u.channel, 80);
  EXPECT_EQ(u.rate, radio::DataRate::k2M);
  EXPECT_EQ(u.address, (std::array<uint8_t, 5>{0xE7, 0xE7, 0xE7, 0xE7, 0x01}));
  const auto d = radio::parse_uri("radio://1/10/250K");
  EXPECT_EQ(d.device, 1);
  EXPECT_EQ(d.rate, radio::DataRate::k250K);
  EXPECT_EQ(d.address, (std::array<uint8_t, 5>{0xE7, 0xE7, 0xE7, 0xE7, 0xE7}));  // the default address
  EXPECT_THROW(radio::parse_uri("radio://0/80/3M"), ValueError);
  EXPECT_THROW(radio::parse_uri("radio://0/80/2M/E7E7"), ValueError);
}

TEST(RadioFraming, SafelinkCounters) {
  radio::Safelink s;
  const Bytes go = crtp::go_to(10, 1, 1, 1, 0, 2).encode();  // header 0x8C: link bits 11
  EXPECT_EQ(s.frame(go)[0], 0x80);                           // up 0, down 0
  EXPECT_TRUE(std::equal(go.begin() + 1, go.end(), s.frame(go).begin() + 1));
  // Acked, empty ack payload: only the uplink counter flips.
  s.on_ack(true, {});
  EXPECT_EQ(s.up, 1);
  EXPECT_EQ(s.down, 0);
  EXPECT_EQ(s.frame(go)[0], 0x88);
  // Acked with a downlink packet whose down bit matches: both flip.
  s.on_ack(true, {0x5E & 0xF3, 1, 2});
  EXPECT_EQ(s.up, 0);
  EXPECT_EQ(s.down, 1);
  EXPECT_EQ(s.frame(go)[0], 0x84);
  // A repeated downlink packet (down bit no longer matches) is not counted twice.
  s.on_ack(true, {0x5E & 0xF3, 1, 2});
  EXPECT_EQ(s.down, 1);
  // No ack: nothing changes (the packet is resent as is).
  s.on_ack(false, {});
  EXPECT_EQ(s.up, 1);
  EXPECT_EQ(radio::safelink_enable_request(), Bytes({0xFF, 0x05, 0x01}));
}

TEST(RadioFraming, AckStatus) {
  const Bytes in{0x31, 0xDD, 0x00, 0x0A};  // ack, 3 retries, a protocol version reply
  const auto a = radio::decode_ack(in.data(), in.size());
  ASSERT_TRUE(a);
  EXPECT_TRUE(a->acked);
  EXPECT_FALSE(a->power_detector);
  EXPECT_EQ(a->retries, 3);
  EXPECT_EQ(crtp::decode_protocol_version(*crtp::Packet::decode(a->payload)), 10);
  const Bytes lost{0xF2};
  const auto b = radio::decode_ack(lost.data(), lost.size());
  EXPECT_FALSE(b->acked);
  EXPECT_TRUE(b->power_detector);
  EXPECT_EQ(b->retries, 15);
  EXPECT_FALSE(radio::decode_ack(nullptr, 0));
}

}  // namespace
}  // namespace galopp::hw
