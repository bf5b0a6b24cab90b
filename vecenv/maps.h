// Maps (SPEC 1, 9): file maps (ASCII, PGM, PNG), the shipped reference maps, the random
// rectangle generator and the map pool uploaded once per run.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "vecenv/config.h"

namespace galopp {

struct GridMap {
  std::string name;
  int height = 0, width = 0;
  std::vector<uint8_t> obstacles;  // [H, W], 1 = obstacle

  int free_cells() const;
  bool free_space_connected() const;  // 4-connectivity of the free cells
};

// The largest side of a PGM or PNG map file (a header that declares more is refused before any
// pixel is allocated).
constexpr int kMaxMapSide = 4096;

// ASCII: one line per row, '#' obstacle, '.' free (trailing '\r' and blank last line allowed).
GridMap parse_ascii_map(const std::string& text, const std::string& name);
// Binary (P5) or ASCII (P2) PGM; pixel < 128 (of maxval 255, scaled otherwise) is an obstacle.
GridMap parse_pgm_map(const std::string& bytes, const std::string& name);
// PNG (any bit depth or colour type, read as 8-bit grey; alpha ignored); sides in [1, 4096],
// checked on the IHDR header before decoding. Decoding needs OpenCV: without it a ValueError.
GridMap parse_png_map(const std::string& bytes, const std::string& name);
// A map file by extension (.txt, .pgm, .png; .png needs OpenCV).
GridMap load_map_file(const std::string& path);
// Directory of the shipped maps: $GALOPP_MAPS_DIR, else the source tree's maps/.
std::string maps_dir();
// The shipped map names: the .txt files of maps_dir(), sorted.
std::vector<std::string> shipped_maps();
// A shipped map name (open_room, two_room, four_room, small_room) or a path.
GridMap resolve_map(const std::string& spec);
// Rejects maps that break SPEC 1 (not 4-connected, fewer free cells than agents) and
// windows larger than the map (SPEC 11), naming the map and the reason.
void check_map(const GridMap& map, const EnvConfig& cfg);
// Random rectangles map number `index` of the pool for `seed` (SPEC 9).
GridMap random_map(int height, int width, double density, uint64_t seed, int index);

// Pool of P maps of one size, as flat host arrays matching EnvPtrs' pool fields.
struct MapPool {
  int size = 0, height = 0, width = 0;
  std::vector<std::string> names;   // [P]
  std::vector<uint8_t> obstacles;   // [P, H, W]
  std::vector<float> decay;         // [P, H, W]
  std::vector<int32_t> free_cells;  // [P, H*W], padded with -1
  std::vector<int32_t> free_count;  // [P]
  std::vector<uint32_t> fov;        // [P, H*W, fov_words(g)] FOV table (kernels/rules.h)
};

MapPool build_map_pool(const EnvConfig& cfg, uint64_t seed);

}  // namespace galopp
