#include "train/archive_io.h"

#include <array>
#include <cstdint>
#include <sstream>

#include "common/errors.h"
#include "common/files.h"

namespace galopp {
namespace {

uint32_t crc32(const char* data, size_t n) {
  static const std::array<uint32_t, 256> table = [] {
    std::array<uint32_t, 256> t{};
    for (uint32_t i = 0; i < 256; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  uint32_t c = 0xFFFFFFFFu;
  for (size_t i = 0; i < n; ++i) c = table[(c ^ static_cast<uint8_t>(data[i])) & 0xFF] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

// Little-endian fields of the zip records; 0 past the end (then a size check fails).
struct Bytes {
  const std::string& b;
  uint64_t get(uint64_t at, int width) const {
    if (at + width > b.size()) return 0;
    uint64_t v = 0;
    for (int i = width - 1; i >= 0; --i) v = (v << 8) | static_cast<uint8_t>(b[at + i]);
    return v;
  }
};

}  // namespace

std::string archive_problem(const std::string& bytes) {
  const Bytes z{bytes};
  // The end of central directory record: in the last 22 + 65535 bytes.
  if (bytes.size() < 22) return "too short for a torch archive (" + std::to_string(bytes.size()) + " bytes)";
  int64_t eocd = -1;
  const int64_t lowest = std::max<int64_t>(0, static_cast<int64_t>(bytes.size()) - 22 - 65535);
  for (int64_t at = static_cast<int64_t>(bytes.size()) - 22; at >= lowest; --at) {
    if (z.get(at, 4) == 0x06054b50) {
      eocd = at;
      break;
    }
  }
  if (eocd < 0) return "no zip end record: truncated, or not a torch archive";
  uint64_t entries = z.get(eocd + 10, 2), cd = z.get(eocd + 16, 4);
  if (entries == 0xFFFF || cd == 0xFFFFFFFF) {  // zip64: the locator just before the end record
    const int64_t loc = eocd - 20;
    if (loc < 0 || z.get(loc, 4) != 0x07064b50) return "zip64 archive without its locator";
    const uint64_t rec = z.get(loc + 8, 8);
    if (z.get(rec, 4) != 0x06064b50) return "zip64 end record missing";
    entries = z.get(rec + 32, 8);
    cd = z.get(rec + 48, 8);
  }
  if (entries == 0) return "an empty archive";
  uint64_t at = cd;
  for (uint64_t i = 0; i < entries; ++i) {
    if (z.get(at, 4) != 0x02014b50) return "central directory entry " + std::to_string(i) + " is damaged";
    const uint64_t method = z.get(at + 10, 2), crc = z.get(at + 16, 4), name_len = z.get(at + 28, 2),
                   extra_len = z.get(at + 30, 2), comment_len = z.get(at + 32, 2);
    uint64_t size = z.get(at + 20, 4), local = z.get(at + 42, 4);
    const std::string name = bytes.substr(std::min<uint64_t>(at + 46, bytes.size()), name_len);
    // zip64 sizes and offsets in the extra field (id 1), in the order of the fields that overflow.
    for (uint64_t e = at + 46 + name_len; e + 4 <= at + 46 + name_len + extra_len;) {
      const uint64_t id = z.get(e, 2), len = z.get(e + 2, 2);
      if (id == 1) {
        uint64_t f = e + 4;
        if (z.get(at + 24, 4) == 0xFFFFFFFF) f += 8;  // the uncompressed size first
        if (size == 0xFFFFFFFF) size = z.get(f, 8), f += 8;
        if (local == 0xFFFFFFFF) local = z.get(f, 8);
      }
      e += 4 + len;
    }
    if (method != 0 && method != 8) {
      return "member " + name + " has compression method " + std::to_string(method) + ", not a torch archive's";
    }
    if (z.get(local, 4) != 0x04034b50) return "member " + name + "'s local header is damaged";
    const uint64_t data = local + 30 + z.get(local + 26, 2) + z.get(local + 28, 2);
    if (data + size > bytes.size()) return "member " + name + " is cut short (truncated file)";
    // Stored members (the tensors: nearly all of the bytes) are checked here; the few deflated ones
    // (the archive's code records) are checked by the inflater when LibTorch reads them.
    if (method == 0 && crc32(bytes.data() + data, size) != crc)
      return "member " + name + " fails its CRC-32 check (corrupted bytes)";
    at += 46 + name_len + extra_len + comment_len;
  }
  return "";
}

void save_archive(torch::serialize::OutputArchive& archive, const std::string& path) {
  std::ostringstream out;
  archive.save_to(out);
  atomic_write_text(path, out.str());
}

void load_archive(torch::serialize::InputArchive& archive, const std::string& path, const torch::Device& device,
                  const std::string& what) {
  if (!file_exists(path)) throw ValueError(what + " file '" + path + "' does not exist");
  std::string bytes;
  try {
    bytes = read_file(path);
  } catch (const std::runtime_error& e) {
    throw ValueError(what + " " + e.what());
  }
  const std::string problem = archive_problem(bytes);
  if (!problem.empty()) throw ValueError(what + " file '" + path + "' is refused: " + problem);
  std::istringstream in(bytes);
  try {
    archive.load_from(in, device);
  } catch (const c10::Error& e) {
    throw ValueError(what + " file '" + path + "' cannot be read: " + first_line(e.what_without_backtrace()));
  }
}

}  // namespace galopp
