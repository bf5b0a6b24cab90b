#include "vecenv/maps.h"

#include <dirent.h>

#include <algorithm>
#include <cstdint>
#include <fstream>
#include <sstream>

#include "common/errors.h"
#include "kernels/rules.h"
#include "vecenv/floor_plan.h"

#ifdef GALOPP_HAVE_OPENCV
#include <opencv2/imgcodecs.hpp>
#endif

namespace galopp {

int GridMap::free_cells() const {
  int n = 0;
  for (uint8_t o : obstacles) n += o == 0;
  return n;
}

bool GridMap::free_space_connected() const {
  const int C = height * width;
  int start = -1;
  for (int i = 0; i < C && start < 0; ++i) {
    if (!obstacles[i]) start = i;
  }
  if (start < 0) return false;
  std::vector<uint8_t> seen(C, 0);
  std::vector<int> stack = {start};
  seen[start] = 1;
  int reached = 0;
  while (!stack.empty()) {
    const int cell = stack.back();
    stack.pop_back();
    ++reached;
    const int r = cell / width, c = cell % width;
    const int nr[4] = {r - 1, r + 1, r, r}, nc[4] = {c, c, c - 1, c + 1};
    for (int k = 0; k < 4; ++k) {
      if (is_free(obstacles.data(), height, width, nr[k], nc[k]) && !seen[nr[k] * width + nc[k]]) {
        seen[nr[k] * width + nc[k]] = 1;
        stack.push_back(nr[k] * width + nc[k]);
      }
    }
  }
  return reached == free_cells();
}

GridMap parse_ascii_map(const std::string& text, const std::string& name) {
  GridMap map;
  map.name = name;
  std::istringstream in(text);
  std::string line;
  int row = 0;
  std::vector<std::string> rows;
  while (std::getline(in, line)) {
    ++row;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    rows.push_back(line);
  }
  while (!rows.empty() && rows.back().empty()) rows.pop_back();
  if (rows.empty()) throw ValueError("map '" + name + "' is empty");
  map.height = static_cast<int>(rows.size());
  map.width = static_cast<int>(rows[0].size());
  if (map.width == 0) throw ValueError("map '" + name + "': line 1 is empty");
  for (int r = 0; r < map.height; ++r) {
    if (static_cast<int>(rows[r].size()) != map.width) {
      throw ValueError("map '" + name + "': line " + std::to_string(r + 1) + " has " + std::to_string(rows[r].size()) +
                       " characters, line 1 has " + std::to_string(map.width));
    }
    for (int c = 0; c < map.width; ++c) {
      const char ch = rows[r][c];
      if (ch != '#' && ch != '.') {
        throw ValueError("map '" + name + "': line " + std::to_string(r + 1) + " column " + std::to_string(c + 1) +
                         " holds '" + std::string(1, ch) + "'; expected '#' (obstacle) or '.' (free)");
      }
      map.obstacles.push_back(ch == '#');
    }
  }
  return map;
}

namespace {

// Next whitespace-separated PGM header token, skipping '#' comments.
std::string pgm_token(const std::string& b, size_t* pos, const std::string& name) {
  while (*pos < b.size()) {
    if (b[*pos] == '#') {
      while (*pos < b.size() && b[*pos] != '\n') ++*pos;
    } else if (std::isspace(static_cast<unsigned char>(b[*pos]))) {
      ++*pos;
    } else {
      break;
    }
  }
  const size_t start = *pos;
  while (*pos < b.size() && !std::isspace(static_cast<unsigned char>(b[*pos]))) ++*pos;
  if (start == *pos) throw ValueError("map '" + name + "': truncated PGM header");
  return b.substr(start, *pos - start);
}

int pgm_int(const std::string& tok, const std::string& what, const std::string& name, int lo, int hi) {
  char* end = nullptr;
  const long v = std::strtol(tok.c_str(), &end, 10);
  if (*end != '\0' || v < lo || v > hi) {
    throw ValueError("map '" + name + "': PGM " + what + " '" + tok + "' not in [" + std::to_string(lo) + ", " +
                     std::to_string(hi) + "]");
  }
  return static_cast<int>(v);
}

GridMap from_pixels(const std::vector<int>& px, int h, int w, int maxval, const std::string& name) {
  GridMap map;
  map.name = name;
  map.height = h;
  map.width = w;
  map.obstacles.resize(static_cast<size_t>(h) * w);
  for (size_t i = 0; i < map.obstacles.size(); ++i) {
    map.obstacles[i] = px[i] * 255 < 128 * maxval;  // pixel < 128 on the 8-bit scale
  }
  return map;
}

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ValueError("map file '" + path + "' cannot be read");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

}  // namespace

GridMap parse_pgm_map(const std::string& b, const std::string& name) {
  size_t pos = 0;
  const std::string magic = pgm_token(b, &pos, name);
  if (magic != "P5" && magic != "P2") {
    throw ValueError("map '" + name + "': not a PGM file (magic '" + magic.substr(0, 8) + "')");
  }
  const int w = pgm_int(pgm_token(b, &pos, name), "width", name, 1, kMaxMapSide);
  const int h = pgm_int(pgm_token(b, &pos, name), "height", name, 1, kMaxMapSide);
  const int maxval = pgm_int(pgm_token(b, &pos, name), "maxval", name, 1, 65535);
  std::vector<int> px(static_cast<size_t>(w) * h);
  if (magic == "P2") {
    for (auto& p : px) p = pgm_int(pgm_token(b, &pos, name), "pixel", name, 0, maxval);
    return from_pixels(px, h, w, maxval, name);
  }
  ++pos;  // the single whitespace after maxval
  const size_t bytes_per = maxval > 255 ? 2 : 1;
  if (pos > b.size() || b.size() - pos < px.size() * bytes_per) {
    throw ValueError("map '" + name + "': PGM data holds " + std::to_string(pos > b.size() ? 0 : b.size() - pos) +
                     " bytes, expected " + std::to_string(px.size() * bytes_per));
  }
  for (size_t i = 0; i < px.size(); ++i) {
    const auto* d = reinterpret_cast<const unsigned char*>(b.data() + pos + i * bytes_per);
    px[i] = bytes_per == 2 ? (d[0] << 8 | d[1]) : d[0];
    if (px[i] > maxval) {
      throw ValueError("map '" + name + "': PGM pixel " + std::to_string(px[i]) + " above maxval " +
                       std::to_string(maxval));
    }
  }
  return from_pixels(px, h, w, maxval, name);
}

GridMap parse_png_map(const std::string& b, const std::string& name) {
  static const char kSignature[] = "\x89PNG\r\n\x1a\n";
  if (b.size() < 8 || b.compare(0, 8, kSignature, 8) != 0) {
    throw ValueError("map '" + name + "': not a PNG file (no PNG signature)");
  }
  // The IHDR chunk comes first: length (4 bytes), "IHDR", width and height (big-endian).
  if (b.size() < 24 || b.compare(12, 4, "IHDR") != 0) {
    throw ValueError("map '" + name + "': PNG truncated before its IHDR header");
  }
  const auto be32 = [&b](size_t at) {
    uint32_t v = 0;
    for (size_t i = 0; i < 4; ++i) v = v << 8 | static_cast<unsigned char>(b[at + i]);
    return v;
  };
  const uint32_t w = be32(16), h = be32(20);
  for (const auto& [what, v] : {std::pair<const char*, uint32_t>{"width", w}, {"height", h}}) {
    if (v < 1 || v > static_cast<uint32_t>(kMaxMapSide)) {
      throw ValueError("map '" + name + "': PNG " + what + " " + std::to_string(v) + " not in [1, " +
                       std::to_string(kMaxMapSide) + "]");
    }
  }
#ifdef GALOPP_HAVE_OPENCV
  const cv::Mat bytes(1, static_cast<int>(b.size()), CV_8U, const_cast<char*>(b.data()));
  cv::Mat img;
  try {
    img = cv::imdecode(bytes, cv::IMREAD_GRAYSCALE | cv::IMREAD_IGNORE_ORIENTATION);
  } catch (const cv::Exception& e) {
    throw ValueError("map '" + name + "': not a readable PNG image (" + e.what() + ")");
  }
  if (img.empty() || img.type() != CV_8U || img.rows != static_cast<int>(h) || img.cols != static_cast<int>(w)) {
    throw ValueError("map '" + name + "': not a readable PNG image");
  }
  std::vector<int> px(img.total());
  for (int r = 0; r < img.rows; ++r) {
    for (int c = 0; c < img.cols; ++c) px[static_cast<size_t>(r) * img.cols + c] = img.at<uint8_t>(r, c);
  }
  return from_pixels(px, img.rows, img.cols, 255, name);
#else
  throw ValueError("map '" + name + "': PNG maps need a build with OpenCV; use .pgm or .txt");
#endif
}

GridMap load_map_file(const std::string& path) {
  if (ends_with(path, ".txt")) return parse_ascii_map(read_file(path), path);
  if (ends_with(path, ".pgm")) return parse_pgm_map(read_file(path), path);
  if (ends_with(path, ".png")) return parse_png_map(read_file(path), path);
  throw ValueError("map file '" + path + "': unknown format; expected .txt, .pgm or .png");
}

std::string maps_dir() {
  if (const char* env = std::getenv("GALOPP_MAPS_DIR")) return env;
#ifdef GALOPP_SOURCE_MAPS_DIR
  return GALOPP_SOURCE_MAPS_DIR;
#else
  return "maps";
#endif
}

std::vector<std::string> shipped_maps() {
  std::vector<std::string> names;
  if (DIR* dir = opendir(maps_dir().c_str())) {
    while (const dirent* e = readdir(dir)) {
      const std::string file = e->d_name;
      if (file.size() > 4 && file.compare(file.size() - 4, 4, ".txt") == 0)
        names.push_back(file.substr(0, file.size() - 4));
    }
    closedir(dir);
  }
  std::sort(names.begin(), names.end());
  return names;
}

GridMap resolve_map(const std::string& spec) {
  if (spec.find('/') == std::string::npos && spec.find('.') == std::string::npos) {
    const std::string path = maps_dir() + "/" + spec + ".txt";
    std::ifstream probe(path);
    if (!probe) {
      std::string shipped;
      for (const auto& name : shipped_maps()) shipped += (shipped.empty() ? "" : ", ") + name;
      throw ValueError("map '" + spec + "': no shipped map of that name in " + maps_dir() + " (shipped: " +
                       (shipped.empty() ? "none" : shipped) + "; or give a file path, 'random' or 'rooms')");
    }
    GridMap m = load_map_file(path);
    m.name = spec;
    return m;
  }
  return load_map_file(spec);
}

void check_map(const GridMap& map, const EnvConfig& cfg) {
  if (!map.free_space_connected()) {
    throw ValueError("map '" + map.name + "' rejected: its free space is not 4-connected");
  }
  if (map.free_cells() < cfg.num_agents) {
    throw ValueError("map '" + map.name + "' rejected: " + std::to_string(map.free_cells()) +
                     " free cells for num_agents = " + std::to_string(cfg.num_agents));
  }
  if (cfg.window() > map.height || cfg.window() > map.width) {
    throw ValueError("sensing_range = " + std::to_string(cfg.sensing_range) +
                     " gives window g = " + std::to_string(cfg.window()) + " larger than map '" + map.name + "' (" +
                     std::to_string(map.height) + " x " + std::to_string(map.width) +
                     "); need g <= height and g <= width");
  }
}

GridMap random_map(int height, int width, double density, uint64_t seed, int index) {
  constexpr int kMaxAttempts = 10000;
  for (int attempt = 0; attempt < kMaxAttempts; ++attempt) {
    GridMap map;
    map.name = "random#" + std::to_string(index);
    map.height = height;
    map.width = width;
    map.obstacles.assign(static_cast<size_t>(height) * width, 0);
    int filled = 0;
    uint32_t draw = 0;
    while (filled < density * height * width) {
      const U4 b =
          random_bits(seed, static_cast<uint32_t>(index), static_cast<uint32_t>(attempt), draw++, 0, kPurposeMapGen);
      const int h = 2 + static_cast<int>(uniform_index(b.x, 8));  // sides in [2, 9]
      const int w = 2 + static_cast<int>(uniform_index(b.y, 8));
      if (h > height || w > width) continue;
      const int r0 = static_cast<int>(uniform_index(b.z, height - h + 1));
      const int c0 = static_cast<int>(uniform_index(b.w, width - w + 1));
      for (int r = r0; r < r0 + h; ++r) {
        for (int c = c0; c < c0 + w; ++c) {
          filled += map.obstacles[r * width + c] == 0;
          map.obstacles[r * width + c] = 1;
        }
      }
    }
    if (map.free_space_connected()) return map;
  }
  throw ValueError("random map: no 4-connected " + std::to_string(height) + " x " + std::to_string(width) +
                   " map at obstacle_density = " + std::to_string(density) + " in " + std::to_string(kMaxAttempts) +
                   " attempts");
}

MapPool build_map_pool(const EnvConfig& cfg, uint64_t seed) {
  MapPool pool;
  pool.size = cfg.effective_pool_size();
  std::vector<GridMap> maps;
  if (cfg.random_maps()) {
    for (int i = 0; i < pool.size; ++i) {
      maps.push_back(random_map(cfg.random_height, cfg.random_width, cfg.obstacle_density, seed, i));
    }
  } else if (cfg.floor_plans()) {
    for (int i = 0; i < pool.size; ++i) maps.push_back(floor_plan(cfg, seed, i).map);
  } else {
    maps.assign(pool.size, resolve_map(cfg.map));
  }
  pool.height = maps[0].height;
  pool.width = maps[0].width;
  const int C = pool.height * pool.width;
  for (const auto& m : maps) {
    check_map(m, cfg);
    pool.names.push_back(m.name);
    pool.obstacles.insert(pool.obstacles.end(), m.obstacles.begin(), m.obstacles.end());
    int n = 0;
    for (int i = 0; i < C; ++i) {
      pool.decay.push_back(m.obstacles[i] ? 0.0f : static_cast<float>(cfg.decay));
      if (!m.obstacles[i]) pool.free_cells.push_back(i), ++n;
    }
    pool.free_cells.insert(pool.free_cells.end(), C - n, -1);
    pool.free_count.push_back(n);
    const int words = fov_words(cfg.window());
    const size_t base = pool.fov.size();
    pool.fov.resize(base + static_cast<size_t>(C) * words);
    for (int i = 0; i < C; ++i) {
      fov_mask(m.obstacles.data(), pool.height, pool.width, cfg.sensing_range, cfg.line_of_sight, i / pool.width,
               i % pool.width, pool.fov.data() + base + static_cast<size_t>(i) * words);
    }
  }
  return pool;
}

}  // namespace galopp
