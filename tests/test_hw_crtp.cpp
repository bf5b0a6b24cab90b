// CRTP codec: every command byte-exact against packets written out by hand from the
// firmware's documented layouts (header = port << 4 | 0b11 << 2 | channel; fields packed,
// little-endian). Float constants: 1.0f = 0x3F800000, 0.5f = 0x3F000000, 2.0f =
// 0x40000000, 1.5f = 0x3FC00000, -1.0f = 0xBF800000, 0.25f = 0x3E800000, 3.0f = 0x40400000.
#include <gtest/gtest.h>

#include <cmath>

#include "hw/crtp.h"
#include "common/errors.h"

namespace galopp::hw::crtp {
namespace {

using Bytes = std::vector<uint8_t>;

TEST(Crtp, HeaderLayout) {
  EXPECT_EQ((Packet{kPortHighLevel, 0, {}}.header()), 0x8C);
  EXPECT_EQ((Packet{kPortPlatform, 1, {}}.header()), 0xDD);
  EXPECT_EQ((Packet{kPortLog, 2, {}}.header()), 0x5E);
  EXPECT_EQ(null_packet().encode(), Bytes({0xFF}));
  EXPECT_TRUE(null_packet().is_null());
  // The link bits are ignored on decode: 0xF3 and 0xFF are both the null packet.
  const auto p = Packet::decode(Bytes{0xF3});
  ASSERT_TRUE(p);
  EXPECT_TRUE(p->is_null());
}

TEST(Crtp, DecodeRejectsMalformedDatagrams) {
  EXPECT_FALSE(Packet::decode(Bytes{}));
  EXPECT_FALSE(Packet::decode(Bytes(32, 0)));  // 1 + 31 bytes: one too many
  EXPECT_TRUE(Packet::decode(Bytes(31, 0)));
  Packet big{kPortLink, 0, Bytes(31, 0)};
  EXPECT_THROW(big.encode(), ValueError);
  EXPECT_THROW((Packet{16, 0, {}}.encode()), ValueError);
}

TEST(Crtp, LinkEchoAndSource) {
  EXPECT_EQ(echo({1, 2, 3}).encode(), Bytes({0xFC, 1, 2, 3}));
  EXPECT_EQ(link_source_request().encode(), Bytes({0xFD, 0}));
  const Packet src = link_source_reply();
  EXPECT_EQ(src.data.size(), 30u);
  EXPECT_EQ(std::string(src.data.begin(), src.data.begin() + 18), "Bitcraze Crazyflie");
  EXPECT_EQ(src.data[18], 0);
  EXPECT_TRUE(is_link_source_reply(src));
  EXPECT_FALSE(is_link_source_reply(echo({'B'})));
}

TEST(Crtp, PlatformProtocolVersion) {
  EXPECT_EQ(protocol_version_request().encode(), Bytes({0xDD, 0x00}));
  EXPECT_EQ(protocol_version_reply(10).encode(), Bytes({0xDD, 0x00, 0x0A}));
  EXPECT_EQ(decode_protocol_version(*Packet::decode(Bytes{0xDD, 0x00, 0x07})), 7);
  EXPECT_FALSE(decode_protocol_version(*Packet::decode(Bytes{0xDD, 0x01, 0x07})));  // firmware version reply
  EXPECT_FALSE(decode_protocol_version(*Packet::decode(Bytes{0xDD, 0x00})));        // truncated
  EXPECT_EQ(version_string_reply(kVersionGetFirmware, "ab").encode(), Bytes({0xDD, 0x01, 'a', 'b'}));
}

TEST(Crtp, HighLevelTakeoffLandStop) {
  // TAKEOFF_2 (7): mask 0, height 1.0, yaw 0, useCurrentYaw 1, duration 2.0.
  EXPECT_EQ(takeoff(1.0f, 2.0f).encode(),
            Bytes({0x8C, 0x07, 0x00, 0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x40}));
  // LAND_2 (8): mask 3, height 0.0, yaw 1.5, useCurrentYaw 0, duration 3.0.
  EXPECT_EQ(land(0.0f, 3.0f, 3, 1.5f, false).encode(),
            Bytes({0x8C, 0x08, 0x03, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xC0, 0x3F, 0x00, 0x00, 0x00, 0x40, 0x40}));
  EXPECT_EQ(stop().encode(), Bytes({0x8C, 0x03, 0x00}));
  EXPECT_EQ(stop(5).encode(), Bytes({0x8C, 0x03, 0x05}));
}

TEST(Crtp, HighLevelGoToVersionChoice) {
  // Protocol 7: GO_TO (4) {mask, relative, x, y, z, yaw, duration} = 23 bytes.
  const Bytes v1{0x8C, 0x04, 0x00, 0x00,   //
                 0x00, 0x00, 0x80, 0x3F,   // x 1.0
                 0x00, 0x00, 0x00, 0x3F,   // y 0.5
                 0x00, 0x00, 0xC0, 0x3F,   // z 1.5
                 0x00, 0x00, 0x00, 0x00,   // yaw 0
                 0x00, 0x00, 0x00, 0x40};  // duration 2.0
  EXPECT_EQ(go_to(7, 1.0f, 0.5f, 1.5f, 0.0f, 2.0f).encode(), v1);
  // Protocol 8 and later: GO_TO_2 (12) adds `linear` after `relative` = 24 bytes.
  const Bytes v2{0x8C, 0x0C, 0x00, 0x01, 0x01,  // mask 0, relative 1, linear 1
                 0x00, 0x00, 0x80, 0xBF,        // x -1.0
                 0x00, 0x00, 0x80, 0x3E,        // y 0.25
                 0x00, 0x00, 0x80, 0x3F,        // z 1.0
                 0x00, 0x00, 0x00, 0x3F,        // yaw 0.5
                 0x00, 0x00, 0x40, 0x40};       // duration 3.0
  EXPECT_EQ(go_to(8, -1.0f, 0.25f, 1.0f, 0.5f, 3.0f, true, true).encode(), v2);
  EXPECT_EQ(go_to(10, 0, 0, 0, 0, 1).data[0], kHlGoTo2);
  EXPECT_THROW(go_to(7, 0, 0, 0, 0, 1, false, true), ValueError);  // linear before protocol 8
}

TEST(Crtp, HighLevelDecodeRoundTrip) {
  for (int version : {7, 8}) {
    const auto h = decode_high_level(go_to(version, 1.25f, -0.5f, 0.75f, 0.1f, 2.5f));
    ASSERT_TRUE(h) << version;
    EXPECT_EQ(h->command, version >= 8 ? kHlGoTo2 : kHlGoTo);
    EXPECT_FLOAT_EQ(h->x, 1.25f);
    EXPECT_FLOAT_EQ(h->y, -0.5f);
    EXPECT_FLOAT_EQ(h->z, 0.75f);
    EXPECT_FLOAT_EQ(h->duration_s, 2.5f);
  }
  const auto t = decode_high_level(takeoff(0.6f, 1.5f));
  ASSERT_TRUE(t);
  EXPECT_EQ(t->command, kHlTakeoff2);
  EXPECT_FLOAT_EQ(t->z, 0.6f);
  EXPECT_TRUE(t->use_current_yaw);
  // Deprecated TAKEOFF (1) {mask, height, duration} is still understood by the simulator.
  const auto old =
      decode_high_level(*Packet::decode(Bytes{0x8C, 0x01, 0x00, 0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x00, 0x40}));
  ASSERT_TRUE(old);
  EXPECT_FLOAT_EQ(old->z, 1.0f);
  EXPECT_FLOAT_EQ(old->duration_s, 2.0f);
  // Wrong sizes and unknown commands are rejected, never half-read.
  EXPECT_FALSE(decode_high_level(*Packet::decode(Bytes{0x8C, 0x0C, 0x00})));
  EXPECT_FALSE(decode_high_level(*Packet::decode(Bytes{0x8C, 0x63, 0x00})));
  EXPECT_FALSE(decode_high_level(echo({kHlStop, 0})));
}

TEST(Crtp, LogTocV2) {
  EXPECT_EQ(toc_info_request(kPortLog).encode(), Bytes({0x5C, 0x03}));
  EXPECT_EQ(toc_item_request(kPortLog, 0x0102).encode(), Bytes({0x5C, 0x02, 0x02, 0x01}));
  EXPECT_EQ(toc_item_request(kPortParam, 5).encode(), Bytes({0x2C, 0x02, 0x05, 0x00}));
  const Packet info = toc_info_reply(kPortLog, TocInfo{300, 0xDEADBEEF, 16, 128});
  EXPECT_EQ(info.encode(), Bytes({0x5C, 0x03, 0x2C, 0x01, 0xEF, 0xBE, 0xAD, 0xDE, 0x10, 0x80}));
  const auto d = decode_toc_info(info, kPortLog);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->count, 300);
  EXPECT_EQ(d->crc, 0xDEADBEEFu);
  EXPECT_EQ(d->max_packets, 16);
  EXPECT_EQ(d->max_ops, 128);
  // Param TOC info carries no max_packets / max_ops.
  EXPECT_EQ(toc_info_reply(kPortParam, TocInfo{2, 1, 0, 0}).encode(),
            Bytes({0x2C, 0x03, 0x02, 0x00, 0x01, 0x00, 0x00, 0x00}));

  const Packet item = toc_item_reply(kPortLog, TocItem{3, kLogFloat, "pm", "vbat"});
  EXPECT_EQ(item.encode(), Bytes({0x5C, 0x02, 0x03, 0x00, 0x07, 'p', 'm', 0, 'v', 'b', 'a', 't', 0}));
  const auto it = decode_toc_item(item, kPortLog);
  ASSERT_TRUE(it);
  EXPECT_EQ(it->index, 3);
  EXPECT_EQ(it->type, kLogFloat);
  EXPECT_EQ(it->full_name(), "pm.vbat");
  // A name without its terminating zero is malformed.
  EXPECT_FALSE(decode_toc_item(*Packet::decode(Bytes{0x5C, 0x02, 0x03, 0x00, 0x07, 'p', 'm', 0, 'v'}), kPortLog));
  EXPECT_FALSE(decode_toc_item(item, kPortParam));  // wrong port
}

TEST(Crtp, LogBlockControl) {
  const Packet create = log_create_block_v2(1, {{kLogFloat, 0x0010}, {kLogFloat, 0x0011}, {kLogFP16, 0x0102}});
  EXPECT_EQ(create.encode(), Bytes({0x5D, 0x06, 0x01, 0x07, 0x10, 0x00, 0x07, 0x11, 0x00, 0x08, 0x02, 0x01}));
  EXPECT_EQ(log_start_block(1, 2).encode(), Bytes({0x5D, 0x03, 0x01, 0x02}));
  EXPECT_EQ(log_stop_block(1).encode(), Bytes({0x5D, 0x04, 0x01}));
  EXPECT_EQ(log_delete_block(4).encode(), Bytes({0x5D, 0x02, 0x04}));
  EXPECT_EQ(log_reset().encode(), Bytes({0x5D, 0x05}));
  EXPECT_THROW(log_create_block_v2(1, std::vector<LogVariable>(10)), ValueError);  // 2 + 30 bytes

  const auto ok = decode_log_control_reply(*Packet::decode(Bytes{0x5D, 0x06, 0x01, 0x00}));
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->command, kLogCreateBlockV2);
  EXPECT_EQ(ok->block_id, 1);
  EXPECT_EQ(ok->result, kOk);
  const auto err = decode_log_control_reply(log_control_reply({kLogCreateBlockV2, 1, kEEXIST}));
  ASSERT_TRUE(err);
  EXPECT_EQ(err->result, 17);
  EXPECT_EQ(error_name(err->result), "EEXIST (block already exists)");
  EXPECT_EQ(error_name(kENOENT), "ENOENT (no such entry)");
  EXPECT_EQ(error_name(kE2BIG), "E2BIG (block too large)");
  EXPECT_EQ(error_name(99), "error 99");
  EXPECT_FALSE(decode_log_control_reply(*Packet::decode(Bytes{0x5D, 0x06, 0x01})));
}

TEST(Crtp, LogDataDecoding) {
  // Block 1 at t = 0x012345 ms: stateEstimate.x/y/z = 1.0, 0.5, -1.0, pm.vbat = 3.0.
  const Bytes wire{0x5E, 0x01, 0x45, 0x23, 0x01,  //
                   0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x00, 0x3F, 0x00, 0x00, 0x80, 0xBF, 0x00, 0x00, 0x40, 0x40};
  const auto d = decode_log_data(*Packet::decode(wire));
  ASSERT_TRUE(d);
  EXPECT_EQ(d->block_id, 1);
  EXPECT_EQ(d->timestamp_ms, 0x012345u);
  const auto v = decode_log_values({kLogFloat, kLogFloat, kLogFloat, kLogFloat}, d->values);
  ASSERT_TRUE(v);
  EXPECT_EQ(*v, std::vector<double>({1.0, 0.5, -1.0, 3.0}));
  EXPECT_EQ(log_data(1, 0x012345, d->values).encode(), wire);
  // Sizes must agree exactly.
  EXPECT_FALSE(decode_log_values({kLogFloat, kLogFloat}, d->values));
  EXPECT_FALSE(decode_log_values({kLogFloat, kLogFloat, kLogFloat, kLogFloat, kLogUint8}, d->values));
  // Other types: uint8 200, int16 -2, fp16 1.5 (0x3E00), uint32 70000.
  std::vector<uint8_t> vals;
  append_log_value(vals, kLogUint8, 200);
  append_log_value(vals, kLogInt16, -2);
  append_log_value(vals, kLogFP16, 1.5);
  append_log_value(vals, kLogUint32, 70000);
  EXPECT_EQ(vals, Bytes({0xC8, 0xFE, 0xFF, 0x00, 0x3E, 0x70, 0x11, 0x01, 0x00}));
  EXPECT_EQ(*decode_log_values({kLogUint8, kLogInt16, kLogFP16, kLogUint32}, vals),
            std::vector<double>({200, -2, 1.5, 70000}));
}

TEST(Crtp, ExternalPosition) {
  EXPECT_EQ(external_position(1.0f, 0.5f, 2.0f).encode(),
            Bytes({0x6C, 0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x00, 0x3F, 0x00, 0x00, 0x00, 0x40}));
  const auto p = decode_external_position(external_position(0.25f, -1.0f, 3.0f));
  ASSERT_TRUE(p);
  EXPECT_EQ(*p, (std::array<float, 3>{0.25f, -1.0f, 3.0f}));
  EXPECT_FALSE(decode_external_position(echo(Bytes(12, 0))));
}

TEST(Crtp, ParamAndMemory) {
  EXPECT_EQ(param_read_request(0x0203).encode(), Bytes({0x2D, 0x03, 0x02}));
  EXPECT_EQ(param_read_reply(1, kOk, {0x01}).encode(), Bytes({0x2D, 0x01, 0x00, 0x00, 0x01}));
  EXPECT_EQ(param_write_request(1, {0x02}).encode(), Bytes({0x2E, 0x01, 0x00, 0x02}));
  EXPECT_EQ(param_type_size(kParamUint8 | kParamReadOnly), 1);
  EXPECT_EQ(param_type_size(kParamFloat), 4);
  EXPECT_EQ(mem_count_request().encode(), Bytes({0x4C, 0x01}));
  EXPECT_EQ(mem_count_reply(0).encode(), Bytes({0x4C, 0x01, 0x00}));
  EXPECT_EQ(decode_mem_count(mem_count_reply(2)), 2);
}

}  // namespace
}  // namespace galopp::hw::crtp
