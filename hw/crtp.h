// CRTP, the Crazyflie's packet protocol: a codec for the subset the executor and the
// simulated Crazyflie (galopp-cfsim) speak, written from the firmware's documented packet
// layouts (docs/functional-areas/crtp/*.md and the packed structs of the high-level
// commander, bitcraze/crazyflie-firmware). Both directions are encoded and decoded: the
// executor builds requests and decodes replies, galopp-cfsim does the reverse.
//
// Wire format: one header byte, then at most 30 payload bytes, every multi-byte field
// little-endian and packed (no padding):
//
//     bit  7 6 5 4 | 3 2  | 1 0
//          port    | link | channel
//
// The two link bits are reserved; like the Python client we send them set (0b11), which
// the firmware ignores and the legacy bootloader needs. Decoding ignores them. Port 15
// channel 3 is the null packet (header 0xFF), used by radios to poll downlink data.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace galopp::hw::crtp {

constexpr int kMaxPayload = 30;  // CRTP_MAX_DATA_SIZE

enum Port : uint8_t {
  kPortConsole = 0,
  kPortParam = 2,
  kPortCommander = 3,
  kPortMem = 4,
  kPortLog = 5,
  kPortLocalization = 6,
  kPortSetpointGeneric = 7,
  kPortHighLevel = 8,
  kPortPlatform = 13,
  kPortLink = 15,
};

struct Packet {
  uint8_t port = 0;           // 0..15
  uint8_t channel = 0;        // 0..3
  std::vector<uint8_t> data;  // payload, at most kMaxPayload bytes

  uint8_t header() const { return static_cast<uint8_t>((port & 0x0F) << 4 | 0x0C | (channel & 0x03)); }
  bool is_null() const { return port == kPortLink && channel == 3; }
  // Header byte then payload: one UDP datagram, one radio packet. Throws ValueError when
  // the payload is longer than kMaxPayload or port/channel are out of range.
  std::vector<uint8_t> encode() const;
  // From the wire: at least the header byte, at most 1 + kMaxPayload bytes; nullopt
  // otherwise (a malformed datagram is dropped, never trusted).
  static std::optional<Packet> decode(const uint8_t* bytes, size_t size);
  static std::optional<Packet> decode(const std::vector<uint8_t>& bytes) { return decode(bytes.data(), bytes.size()); }
  bool operator==(const Packet& o) const { return port == o.port && channel == o.channel && data == o.data; }
};

// Firmware result codes (crtp_error_numbers.md: C errno values; 0 is success).
constexpr uint8_t kOk = 0, kENOENT = 2, kE2BIG = 7, kENOMEM = 12, kEEXIST = 17, kEINVAL = 22;
std::string error_name(uint8_t code);  // "ENOENT (no such entry)", "error 99" when unknown

// ---- link port 15 ---------------------------------------------------------------------
Packet null_packet();                              // 15:3, no payload
Packet echo(const std::vector<uint8_t>& payload);  // 15:0, sent back unaltered
Packet link_source_request();                      // 15:1 [0]
Packet link_source_reply();                        // 15:1 "Bitcraze Crazyflie" + zeros
bool is_link_source_reply(const Packet& p);        // protocol version >= 1 firmware

// ---- platform port 13, version channel 1 ----------------------------------------------
constexpr uint8_t kVersionGetProtocol = 0, kVersionGetFirmware = 1, kVersionGetDeviceType = 2;
Packet protocol_version_request();               // 13:1 [0]
Packet protocol_version_reply(uint8_t version);  // 13:1 [0, version]
std::optional<int> decode_protocol_version(const Packet& p);
Packet version_string_reply(uint8_t command, const std::string& text);  // firmware / device type

// ---- high-level commander port 8, channel 0 -------------------------------------------
// Command ids of the firmware's TrajectoryCommand_e. TAKEOFF (1) and LAND (2) were
// removed from the firmware after August 2023; we send the _2 forms, as the Python
// client does to every firmware. GO_TO_2 (adds `linear`) needs protocol version >= 8.
enum HighLevelCommand : uint8_t {
  kHlSetGroupMask = 0,
  kHlTakeoff = 1,
  kHlLand = 2,
  kHlStop = 3,
  kHlGoTo = 4,
  kHlTakeoff2 = 7,
  kHlLand2 = 8,
  kHlGoTo2 = 12,
};
constexpr int kGoTo2MinProtocol = 8;
constexpr uint8_t kAllGroups = 0;

// struct data_takeoff_2 / data_land_2 {u8 groupMask; f32 height; f32 yaw; bool
// useCurrentYaw; f32 duration} (14 bytes after the command byte).
Packet takeoff(float height_m, float duration_s, uint8_t group_mask = kAllGroups, float yaw_rad = 0,
               bool use_current_yaw = true);
Packet land(float height_m, float duration_s, uint8_t group_mask = kAllGroups, float yaw_rad = 0,
            bool use_current_yaw = true);
Packet stop(uint8_t group_mask = kAllGroups);  // struct data_stop {u8 groupMask}
// Protocol >= 8: GO_TO_2 {u8 groupMask; u8 relative; u8 linear; f32 x, y, z, yaw; f32
// duration}; older: GO_TO {u8 groupMask; u8 relative; f32 x, y, z, yaw; f32 duration}.
// `linear` on a protocol below 8 is a ValueError (the firmware cannot honour it).
Packet go_to(int protocol_version, float x_m, float y_m, float z_m, float yaw_rad, float duration_s,
             bool relative = false, bool linear = false, uint8_t group_mask = kAllGroups);

// A decoded high-level command (the simulated Crazyflie's side). Fields a command does not
// carry stay at their defaults.
struct HighLevel {
  uint8_t command = 0;
  uint8_t group_mask = 0;
  float x = 0, y = 0, z = 0, yaw = 0;  // go_to target; takeoff/land height in z
  float duration_s = 0;
  bool relative = false, linear = false, use_current_yaw = false;
};
// nullopt for another port/channel, an unsupported command or a payload of the wrong size.
std::optional<HighLevel> decode_high_level(const Packet& p);

// ---- TOC access (log port 5 and param port 2, channel 0), v2 commands ---------------------
constexpr uint8_t kTocGetItem = 0, kTocGetInfo = 1, kTocGetItemV2 = 2, kTocGetInfoV2 = 3;
constexpr int kTocV2MinProtocol = 4;  // the Python client uses the v2 TOC from protocol 4

struct TocInfo {
  uint16_t count = 0;
  uint32_t crc = 0;
  uint8_t max_packets = 0, max_ops = 0;  // log port only (param: absent, read as 0)
};
struct TocItem {
  uint16_t index = 0;
  uint8_t type = 0;  // log: LogType; param: ParamType bits
  std::string group, name;
  std::string full_name() const { return group + "." + name; }
};
Packet toc_info_request(uint8_t port);                  // [3]
Packet toc_item_request(uint8_t port, uint16_t index);  // [2, index u16]
// Log: [3, count u16, crc u32, max_packets u8, max_ops u8]; param: [3, count u16, crc u32].
Packet toc_info_reply(uint8_t port, const TocInfo& info);
Packet toc_item_reply(uint8_t port, const TocItem& item);  // [2, index u16, type, group\0, name\0]
std::optional<TocInfo> decode_toc_info(const Packet& p, uint8_t port);
std::optional<TocItem> decode_toc_item(const Packet& p, uint8_t port);

// ---- log port 5: control channel 1, data channel 2 ---------------------------------------
enum LogType : uint8_t {
  kLogUint8 = 1,
  kLogUint16 = 2,
  kLogUint32 = 3,
  kLogInt8 = 4,
  kLogInt16 = 5,
  kLogInt32 = 6,
  kLogFloat = 7,
  kLogFP16 = 8,
};
int log_type_size(uint8_t type);  // bytes; 0 for an unknown type
enum LogControl : uint8_t {
  kLogCreateBlock = 0,
  kLogAppendBlock = 1,
  kLogDeleteBlock = 2,
  kLogStartBlock = 3,
  kLogStopBlock = 4,
  kLogReset = 5,
  kLogCreateBlockV2 = 6,
  kLogAppendBlockV2 = 7,
};
constexpr int kLogMaxPayload = 26;  // after block id and the 3-byte timestamp

struct LogVariable {
  uint8_t type = kLogFloat;  // type sent in the log data (low nibble of the ops byte)
  uint16_t toc_index = 0;
};
// [6, block, (type u8, index u16)...]: at most 9 variables per packet.
Packet log_create_block_v2(uint8_t block_id, const std::vector<LogVariable>& vars);
Packet log_start_block(uint8_t block_id, uint8_t period_10ms);  // [3, block, period in 10 ms]
Packet log_stop_block(uint8_t block_id);                        // [4, block]
Packet log_delete_block(uint8_t block_id);                      // [2, block]
Packet log_reset();                                             // [5]

struct LogControlReply {
  uint8_t command = 0, block_id = 0, result = 0;  // result: kOk or an errno
};
Packet log_control_reply(const LogControlReply& r);  // [command, block, result]
std::optional<LogControlReply> decode_log_control_reply(const Packet& p);

struct LogData {
  uint8_t block_id = 0;
  uint32_t timestamp_ms = 0;  // 24 bits on the wire, ms since the copter started
  std::vector<uint8_t> values;
};
Packet log_data(uint8_t block_id, uint32_t timestamp_ms, const std::vector<uint8_t>& values);
std::optional<LogData> decode_log_data(const Packet& p);
// The block's values in order, widened to double; nullopt when the sizes disagree.
std::optional<std::vector<double>> decode_log_values(const std::vector<uint8_t>& types,
                                                     const std::vector<uint8_t>& values);
void append_log_value(std::vector<uint8_t>& out, uint8_t type, double value);

// ---- localization port 6, channel 0: external position {f32 x, y, z} -------------------
Packet external_position(float x_m, float y_m, float z_m);
std::optional<std::array<float, 3>> decode_external_position(const Packet& p);

// ---- param port 2: read channel 1, write channel 2 (v2: 16-bit ids) ----------------------
enum ParamType : uint8_t {  // low nibble of the TOC type byte; 0x40 read-only, 0x10 extended
  kParamInt8 = 0x00,
  kParamInt16 = 0x01,
  kParamInt32 = 0x02,
  kParamFloat = 0x06,
  kParamUint8 = 0x08,
  kParamUint16 = 0x09,
  kParamUint32 = 0x0A,
};
constexpr uint8_t kParamReadOnly = 0x40;
int param_type_size(uint8_t type);
Packet param_read_request(uint16_t id);                                                   // 2:1 [id u16]
Packet param_read_reply(uint16_t id, uint8_t result, const std::vector<uint8_t>& value);  // [id, result, value]
Packet param_write_request(uint16_t id, const std::vector<uint8_t>& value);               // 2:2 [id, value]
Packet param_write_reply(uint16_t id, const std::vector<uint8_t>& value);                 // echoes the value

// ---- memory port 4, info channel 0 --------------------------------------------------------
constexpr uint8_t kMemInfoCount = 1, kMemInfoDetails = 2;
Packet mem_count_request();             // [1]
Packet mem_count_reply(uint8_t count);  // [1, count]
std::optional<int> decode_mem_count(const Packet& p);

// Little-endian packing helpers (exposed for tests and galopp-cfsim).
void put_u16(std::vector<uint8_t>& out, uint16_t v);
void put_u32(std::vector<uint8_t>& out, uint32_t v);
void put_f32(std::vector<uint8_t>& out, float v);
uint16_t get_u16(const uint8_t* p);
uint32_t get_u32(const uint8_t* p);
float get_f32(const uint8_t* p);

}  // namespace galopp::hw::crtp
