#include "hw/crtp.h"

#include <cmath>
#include <cstring>

#include "common/errors.h"

namespace galopp::hw::crtp {

// ---- little-endian helpers (byte by byte: correct on any host) --------------------------
void put_u16(std::vector<uint8_t>& out, uint16_t v) {
  out.push_back(static_cast<uint8_t>(v));
  out.push_back(static_cast<uint8_t>(v >> 8));
}
void put_u32(std::vector<uint8_t>& out, uint32_t v) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<uint8_t>(v >> (8 * i)));
}
void put_f32(std::vector<uint8_t>& out, float v) {
  uint32_t bits;
  std::memcpy(&bits, &v, 4);
  put_u32(out, bits);
}
uint16_t get_u16(const uint8_t* p) { return static_cast<uint16_t>(p[0] | p[1] << 8); }
uint32_t get_u32(const uint8_t* p) {
  return static_cast<uint32_t>(p[0]) | static_cast<uint32_t>(p[1]) << 8 | static_cast<uint32_t>(p[2]) << 16 |
         static_cast<uint32_t>(p[3]) << 24;
}
float get_f32(const uint8_t* p) {
  const uint32_t bits = get_u32(p);
  float v;
  std::memcpy(&v, &bits, 4);
  return v;
}

namespace {

Packet make(uint8_t port, uint8_t channel, std::vector<uint8_t> data) { return Packet{port, channel, std::move(data)}; }

float half_to_float(uint16_t h) {
  const int sign = h >> 15, exp = (h >> 10) & 0x1F, mant = h & 0x3FF;
  double v;
  if (exp == 0) {
    v = std::ldexp(mant, -24);
  } else if (exp == 31) {
    v = mant ? NAN : INFINITY;
  } else {
    v = std::ldexp(mant + 1024, exp - 25);
  }
  return static_cast<float>(sign ? -v : v);
}

uint16_t float_to_half(float f) {  // round to nearest; only for the simulator's own values
  if (std::isnan(f)) return 0x7E00;
  const uint16_t sign = std::signbit(f) ? 0x8000 : 0;
  const double a = std::fabs(f);
  if (a >= 65520.0) return sign | 0x7C00;
  if (a < std::ldexp(1.0, -14)) return sign | static_cast<uint16_t>(std::lround(a * std::ldexp(1.0, 24)));
  int e;
  const double m = std::frexp(a, &e);  // a = m 2^e, m in [0.5, 1)
  long mant = std::lround((m * 2 - 1) * 1024);
  int exp = e - 1 + 15;
  if (mant == 1024) mant = 0, ++exp;
  return sign | static_cast<uint16_t>(exp << 10) | static_cast<uint16_t>(mant);
}

std::vector<uint8_t> hl_takeoff_land(uint8_t command, float height_m, float duration_s, uint8_t group_mask,
                                     float yaw_rad, bool use_current_yaw) {
  std::vector<uint8_t> d{command, group_mask};
  put_f32(d, height_m);
  put_f32(d, yaw_rad);
  d.push_back(use_current_yaw ? 1 : 0);
  put_f32(d, duration_s);
  return d;
}

}  // namespace

// ---- packet ----------------------------------------------------------------------------
std::vector<uint8_t> Packet::encode() const {
  if (port > 15 || channel > 3)
    throw ValueError("CRTP packet: port " + std::to_string(port) + " / channel " + std::to_string(channel) +
                     " out of range (port 0..15, channel 0..3)");
  if (data.size() > static_cast<size_t>(kMaxPayload))
    throw ValueError("CRTP packet on port " + std::to_string(port) + ": payload of " + std::to_string(data.size()) +
                     " bytes, at most " + std::to_string(kMaxPayload));
  std::vector<uint8_t> out;
  out.reserve(1 + data.size());
  out.push_back(header());
  out.insert(out.end(), data.begin(), data.end());
  return out;
}

std::optional<Packet> Packet::decode(const uint8_t* bytes, size_t size) {
  if (size < 1 || size > static_cast<size_t>(1 + kMaxPayload)) return std::nullopt;
  Packet p;
  p.port = bytes[0] >> 4;
  p.channel = bytes[0] & 0x03;
  p.data.assign(bytes + 1, bytes + size);
  return p;
}

std::string error_name(uint8_t code) {
  switch (code) {
    case kOk:
      return "ok";
    case kENOENT:
      return "ENOENT (no such entry)";
    case kE2BIG:
      return "E2BIG (block too large)";
    case kENOMEM:
      return "ENOMEM (no room for another block or operation)";
    case kEEXIST:
      return "EEXIST (block already exists)";
    case kEINVAL:
      return "EINVAL (invalid argument)";
    default:
      return "error " + std::to_string(code);
  }
}

// ---- link ------------------------------------------------------------------------------
Packet null_packet() { return make(kPortLink, 3, {}); }
Packet echo(const std::vector<uint8_t>& payload) { return make(kPortLink, 0, payload); }
Packet link_source_request() { return make(kPortLink, 1, {0}); }
Packet link_source_reply() {
  static const char kMagic[] = "Bitcraze Crazyflie";
  std::vector<uint8_t> d(kMaxPayload, 0);
  std::memcpy(d.data(), kMagic, sizeof kMagic - 1);
  return make(kPortLink, 1, d);
}
bool is_link_source_reply(const Packet& p) {
  static const char kMagic[] = "Bitcraze Crazyflie";
  return p.port == kPortLink && p.channel == 1 && p.data.size() >= sizeof kMagic - 1 &&
         std::memcmp(p.data.data(), kMagic, sizeof kMagic - 1) == 0;
}

// ---- platform --------------------------------------------------------------------------
Packet protocol_version_request() { return make(kPortPlatform, 1, {kVersionGetProtocol}); }
Packet protocol_version_reply(uint8_t version) { return make(kPortPlatform, 1, {kVersionGetProtocol, version}); }
std::optional<int> decode_protocol_version(const Packet& p) {
  if (p.port != kPortPlatform || p.channel != 1 || p.data.size() < 2 || p.data[0] != kVersionGetProtocol)
    return std::nullopt;
  return p.data[1];
}
Packet version_string_reply(uint8_t command, const std::string& text) {
  std::vector<uint8_t> d{command};
  d.insert(d.end(), text.begin(), text.begin() + std::min<size_t>(text.size(), kMaxPayload - 1));
  return make(kPortPlatform, 1, d);
}

// ---- high-level commander ----------------------------------------------------------------
Packet takeoff(float height_m, float duration_s, uint8_t group_mask, float yaw_rad, bool use_current_yaw) {
  return make(kPortHighLevel, 0,
              hl_takeoff_land(kHlTakeoff2, height_m, duration_s, group_mask, yaw_rad, use_current_yaw));
}
Packet land(float height_m, float duration_s, uint8_t group_mask, float yaw_rad, bool use_current_yaw) {
  return make(kPortHighLevel, 0, hl_takeoff_land(kHlLand2, height_m, duration_s, group_mask, yaw_rad, use_current_yaw));
}
Packet stop(uint8_t group_mask) { return make(kPortHighLevel, 0, {kHlStop, group_mask}); }

Packet go_to(int protocol_version, float x_m, float y_m, float z_m, float yaw_rad, float duration_s, bool relative,
             bool linear, uint8_t group_mask) {
  const bool v2 = protocol_version >= kGoTo2MinProtocol;
  if (linear && !v2)
    throw ValueError("go_to: linear = true needs CRTP protocol version >= " + std::to_string(kGoTo2MinProtocol) +
                     ", the Crazyflie reports " + std::to_string(protocol_version));
  std::vector<uint8_t> d{v2 ? kHlGoTo2 : kHlGoTo, group_mask, static_cast<uint8_t>(relative ? 1 : 0)};
  if (v2) d.push_back(linear ? 1 : 0);
  for (float v : {x_m, y_m, z_m, yaw_rad, duration_s}) put_f32(d, v);
  return make(kPortHighLevel, 0, d);
}

std::optional<HighLevel> decode_high_level(const Packet& p) {
  if (p.port != kPortHighLevel || p.channel != 0 || p.data.empty()) return std::nullopt;
  const uint8_t* d = p.data.data();
  const size_t n = p.data.size();
  HighLevel h;
  h.command = d[0];
  switch (d[0]) {
    case kHlStop:
    case kHlSetGroupMask:
      if (n != 2) return std::nullopt;
      h.group_mask = d[1];
      return h;
    case kHlTakeoff:
    case kHlLand:  // deprecated {mask, height, duration}
      if (n != 10) return std::nullopt;
      h.group_mask = d[1];
      h.z = get_f32(d + 2);
      h.duration_s = get_f32(d + 6);
      h.use_current_yaw = true;
      return h;
    case kHlTakeoff2:
    case kHlLand2:
      if (n != 15) return std::nullopt;
      h.group_mask = d[1];
      h.z = get_f32(d + 2);
      h.yaw = get_f32(d + 6);
      h.use_current_yaw = d[10] != 0;
      h.duration_s = get_f32(d + 11);
      return h;
    case kHlGoTo:
    case kHlGoTo2: {
      const bool v2 = d[0] == kHlGoTo2;
      if (n != (v2 ? 24u : 23u)) return std::nullopt;
      h.group_mask = d[1];
      h.relative = d[2] != 0;
      const uint8_t* f = d + (v2 ? 4 : 3);
      if (v2) h.linear = d[3] != 0;
      h.x = get_f32(f);
      h.y = get_f32(f + 4);
      h.z = get_f32(f + 8);
      h.yaw = get_f32(f + 12);
      h.duration_s = get_f32(f + 16);
      return h;
    }
    default:
      return std::nullopt;
  }
}

// ---- TOC ---------------------------------------------------------------------------------
Packet toc_info_request(uint8_t port) { return make(port, 0, {kTocGetInfoV2}); }
Packet toc_item_request(uint8_t port, uint16_t index) {
  std::vector<uint8_t> d{kTocGetItemV2};
  put_u16(d, index);
  return make(port, 0, d);
}
Packet toc_info_reply(uint8_t port, const TocInfo& info) {
  std::vector<uint8_t> d{kTocGetInfoV2};
  put_u16(d, info.count);
  put_u32(d, info.crc);
  if (port == kPortLog) {
    d.push_back(info.max_packets);
    d.push_back(info.max_ops);
  }
  return make(port, 0, d);
}
Packet toc_item_reply(uint8_t port, const TocItem& item) {
  std::vector<uint8_t> d{kTocGetItemV2};
  put_u16(d, item.index);
  d.push_back(item.type);
  d.insert(d.end(), item.group.begin(), item.group.end());
  d.push_back(0);
  d.insert(d.end(), item.name.begin(), item.name.end());
  d.push_back(0);
  if (d.size() > static_cast<size_t>(kMaxPayload))
    throw ValueError("TOC item '" + item.full_name() + "': group and name too long for one packet");
  return make(port, 0, d);
}
std::optional<TocInfo> decode_toc_info(const Packet& p, uint8_t port) {
  if (p.port != port || p.channel != 0 || p.data.size() < 7 || p.data[0] != kTocGetInfoV2) return std::nullopt;
  TocInfo info;
  info.count = get_u16(&p.data[1]);
  info.crc = get_u32(&p.data[3]);
  if (p.data.size() >= 9) {
    info.max_packets = p.data[7];
    info.max_ops = p.data[8];
  }
  return info;
}
std::optional<TocItem> decode_toc_item(const Packet& p, uint8_t port) {
  if (p.port != port || p.channel != 0 || p.data.size() < 4 || p.data[0] != kTocGetItemV2) return std::nullopt;
  TocItem item;
  item.index = get_u16(&p.data[1]);
  item.type = p.data[3];
  size_t i = 4;
  auto read_string = [&](std::string& s) {
    while (i < p.data.size() && p.data[i] != 0) s.push_back(static_cast<char>(p.data[i++]));
    if (i >= p.data.size()) return false;
    ++i;  // the terminating zero
    return true;
  };
  if (!read_string(item.group) || !read_string(item.name)) return std::nullopt;
  return item;
}

// ---- log ------------------------------------------------------------------------------------
int log_type_size(uint8_t type) {
  switch (type) {
    case kLogUint8:
    case kLogInt8:
      return 1;
    case kLogUint16:
    case kLogInt16:
    case kLogFP16:
      return 2;
    case kLogUint32:
    case kLogInt32:
    case kLogFloat:
      return 4;
    default:
      return 0;
  }
}

Packet log_create_block_v2(uint8_t block_id, const std::vector<LogVariable>& vars) {
  std::vector<uint8_t> d{kLogCreateBlockV2, block_id};
  for (const auto& v : vars) {
    d.push_back(v.type & 0x0F);
    put_u16(d, v.toc_index);
  }
  if (d.size() > static_cast<size_t>(kMaxPayload))
    throw ValueError("log block " + std::to_string(block_id) + ": " + std::to_string(vars.size()) +
                     " variables do not fit one create packet (at most 9)");
  return make(kPortLog, 1, d);
}
Packet log_start_block(uint8_t block_id, uint8_t period_10ms) {
  return make(kPortLog, 1, {kLogStartBlock, block_id, period_10ms});
}
Packet log_stop_block(uint8_t block_id) { return make(kPortLog, 1, {kLogStopBlock, block_id}); }
Packet log_delete_block(uint8_t block_id) { return make(kPortLog, 1, {kLogDeleteBlock, block_id}); }
Packet log_reset() { return make(kPortLog, 1, {kLogReset}); }
Packet log_control_reply(const LogControlReply& r) { return make(kPortLog, 1, {r.command, r.block_id, r.result}); }
std::optional<LogControlReply> decode_log_control_reply(const Packet& p) {
  if (p.port != kPortLog || p.channel != 1 || p.data.size() < 3) return std::nullopt;
  return LogControlReply{p.data[0], p.data[1], p.data[2]};
}

Packet log_data(uint8_t block_id, uint32_t timestamp_ms, const std::vector<uint8_t>& values) {
  std::vector<uint8_t> d{block_id, static_cast<uint8_t>(timestamp_ms), static_cast<uint8_t>(timestamp_ms >> 8),
                         static_cast<uint8_t>(timestamp_ms >> 16)};
  d.insert(d.end(), values.begin(), values.end());
  return make(kPortLog, 2, d);
}
std::optional<LogData> decode_log_data(const Packet& p) {
  if (p.port != kPortLog || p.channel != 2 || p.data.size() < 4) return std::nullopt;
  LogData out;
  out.block_id = p.data[0];
  out.timestamp_ms = p.data[1] | p.data[2] << 8 | p.data[3] << 16;
  out.values.assign(p.data.begin() + 4, p.data.end());
  return out;
}

std::optional<std::vector<double>> decode_log_values(const std::vector<uint8_t>& types,
                                                     const std::vector<uint8_t>& values) {
  std::vector<double> out;
  size_t i = 0;
  for (uint8_t t : types) {
    const int size = log_type_size(t);
    if (size == 0 || i + size > values.size()) return std::nullopt;
    const uint8_t* b = values.data() + i;
    switch (t) {
      case kLogUint8:
        out.push_back(b[0]);
        break;
      case kLogInt8:
        out.push_back(static_cast<int8_t>(b[0]));
        break;
      case kLogUint16:
        out.push_back(get_u16(b));
        break;
      case kLogInt16:
        out.push_back(static_cast<int16_t>(get_u16(b)));
        break;
      case kLogUint32:
        out.push_back(get_u32(b));
        break;
      case kLogInt32:
        out.push_back(static_cast<int32_t>(get_u32(b)));
        break;
      case kLogFloat:
        out.push_back(get_f32(b));
        break;
      case kLogFP16:
        out.push_back(half_to_float(get_u16(b)));
        break;
    }
    i += size;
  }
  if (i != values.size()) return std::nullopt;
  return out;
}

void append_log_value(std::vector<uint8_t>& out, uint8_t type, double value) {
  switch (type) {
    case kLogUint8:
    case kLogInt8:
      out.push_back(static_cast<uint8_t>(static_cast<int64_t>(value)));
      break;
    case kLogUint16:
    case kLogInt16:
      put_u16(out, static_cast<uint16_t>(static_cast<int64_t>(value)));
      break;
    case kLogUint32:
    case kLogInt32:
      put_u32(out, static_cast<uint32_t>(static_cast<int64_t>(value)));
      break;
    case kLogFloat:
      put_f32(out, static_cast<float>(value));
      break;
    case kLogFP16:
      put_u16(out, float_to_half(static_cast<float>(value)));
      break;
    default:
      throw ValueError("log value: unknown log type " + std::to_string(type) + " (expected 1..8)");
  }
}

// ---- localization ---------------------------------------------------------------------------
Packet external_position(float x_m, float y_m, float z_m) {
  std::vector<uint8_t> d;
  for (float v : {x_m, y_m, z_m}) put_f32(d, v);
  return make(kPortLocalization, 0, d);
}
std::optional<std::array<float, 3>> decode_external_position(const Packet& p) {
  if (p.port != kPortLocalization || p.channel != 0 || p.data.size() != 12) return std::nullopt;
  return std::array<float, 3>{get_f32(&p.data[0]), get_f32(&p.data[4]), get_f32(&p.data[8])};
}

// ---- param --------------------------------------------------------------------------------
int param_type_size(uint8_t type) {
  switch (type & 0x0F) {
    case kParamInt8:
    case kParamUint8:
      return 1;
    case kParamInt16:
    case kParamUint16:
      return 2;
    case kParamInt32:
    case kParamUint32:
    case kParamFloat:
      return 4;
    default:
      return 0;
  }
}
Packet param_read_request(uint16_t id) {
  std::vector<uint8_t> d;
  put_u16(d, id);
  return make(kPortParam, 1, d);
}
Packet param_read_reply(uint16_t id, uint8_t result, const std::vector<uint8_t>& value) {
  std::vector<uint8_t> d;
  put_u16(d, id);
  d.push_back(result);
  d.insert(d.end(), value.begin(), value.end());
  return make(kPortParam, 1, d);
}
Packet param_write_request(uint16_t id, const std::vector<uint8_t>& value) {
  std::vector<uint8_t> d;
  put_u16(d, id);
  d.insert(d.end(), value.begin(), value.end());
  return make(kPortParam, 2, d);
}
Packet param_write_reply(uint16_t id, const std::vector<uint8_t>& value) {
  Packet p = param_write_request(id, value);
  return p;
}

// ---- memory ---------------------------------------------------------------------------------
Packet mem_count_request() { return make(kPortMem, 0, {kMemInfoCount}); }
Packet mem_count_reply(uint8_t count) { return make(kPortMem, 0, {kMemInfoCount, count}); }
std::optional<int> decode_mem_count(const Packet& p) {
  if (p.port != kPortMem || p.channel != 0 || p.data.size() < 2 || p.data[0] != kMemInfoCount) return std::nullopt;
  return p.data[1];
}

}  // namespace galopp::hw::crtp
