// EnvConfig loading and validation; map files, the shipped maps, random maps, floor plans, the pool.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <string>

#include "common/errors.h"
#include "tests/test_errors.h"
#include "vecenv/config.h"
#include "vecenv/floor_plan.h"
#include "vecenv/maps.h"

#ifdef GALOPP_HAVE_OPENCV
#include <opencv2/imgcodecs.hpp>
#endif

namespace galopp {
namespace {

using testing::error_of;

std::string temp_file(const std::string& name, const std::string& content) {
  const std::string path = std::string(::testing::TempDir()) + "/" + name;
  std::ofstream(path, std::ios::binary) << content;
  return path;
}

TEST(Config, PaperDefaults) {
  const EnvConfig c;
  EXPECT_EQ(c.map, "open_room");
  EXPECT_EQ(c.num_agents, 4);
  EXPECT_EQ(c.num_anchors, 2);
  EXPECT_EQ(c.sensing_range, 7);
  EXPECT_EQ(c.window(), 15);
  EXPECT_EQ(c.comm_range, 20.0);
  EXPECT_EQ(c.comm_range_sq(), 400);
  EXPECT_EQ(c.decay, 1.0);
  EXPECT_EQ(c.rmax, 400.0);
  EXPECT_EQ(c.episode_length, 1000);
  EXPECT_EQ(c.map_sharing, "decentralized");
  EXPECT_TRUE(c.line_of_sight);
  EXPECT_EQ(c.spawn, "connected");
  EXPECT_NO_THROW(c.validate("defaults"));
}

TEST(Config, LoadsYamlTopLevelAndEnvSection) {
  const auto a = EnvConfig::from_yaml_string("num_agents: 5\nnum_anchors: 1\nmap: two_room\n", "a.yaml");
  EXPECT_EQ(a.num_agents, 5);
  EXPECT_EQ(a.num_anchors, 1);
  EXPECT_EQ(a.map, "two_room");
  const auto b = EnvConfig::from_yaml_string("env:\n  line_of_sight: false\n  comm_range: 7.5\ntrain: {}\n", "b.yaml");
  EXPECT_FALSE(b.line_of_sight);
  EXPECT_EQ(b.comm_range_sq(), 56);
  const auto c = EnvConfig::from_yaml_file(temp_file("c.yaml", "spawn: uniform\nmap_sharing: centralized\n"));
  EXPECT_EQ(c.spawn, "uniform");
  EXPECT_EQ(c.map_sharing, "centralized");
  // Round trip through to_yaml.
  const auto d = EnvConfig::from_yaml_string(a.to_yaml(), "round trip");
  EXPECT_EQ(d.to_yaml(), a.to_yaml());
}

TEST(Config, UnknownKeyNamesKeyAndSource) {
  const std::string msg = error_of([] { EnvConfig::from_yaml_string("num_agentz: 3\n", "my.yaml"); });
  EXPECT_NE(msg.find("num_agentz"), std::string::npos) << msg;
  EXPECT_NE(msg.find("my.yaml"), std::string::npos) << msg;
  EXPECT_NE(msg.find("num_agents"), std::string::npos) << msg;  // lists the known keys
  EnvConfig c;
  const std::string m2 = error_of([&] { c.apply_overrides({"sensing_rang=3"}, "--set"); });
  EXPECT_NE(m2.find("sensing_rang"), std::string::npos) << m2;
  EXPECT_NE(m2.find("--set"), std::string::npos) << m2;
}

TEST(Config, OutOfRangeValuesNameValueAndRange) {
  struct Case {
    std::string yaml, key, value;
  };
  for (const auto& k : std::vector<Case>{{"comm_range: -1", "comm_range", "-1"},
                                         {"num_agents: 3\nnum_anchors: 4", "num_anchors", "4"},
                                         {"num_agents: 1", "num_agents", "1"},
                                         {"num_agents: 33", "num_agents", "33"},
                                         {"sensing_range: 0", "sensing_range", "0"},
                                         {"decay: 0", "decay", "0"},
                                         {"rmax: -5", "rmax", "-5"},
                                         {"episode_length: 0", "episode_length", "0"},
                                         {"obstacle_density: 0.9", "obstacle_density", "0.9"},
                                         {"map_sharing: shared", "map_sharing", "shared"},
                                         {"spawn: anywhere", "spawn", "anywhere"},
                                         {"line_of_sight: maybe", "line_of_sight", "maybe"},
                                         {"num_agents: four", "num_agents", "four"},
                                         {"num_agents: 4.5", "num_agents", "4.5"}}) {
    const std::string msg = error_of([&] { EnvConfig::from_yaml_string(k.yaml, "cfg.yaml"); });
    EXPECT_NE(msg.find(k.key), std::string::npos) << k.yaml << " -> " << msg;
    EXPECT_NE(msg.find(k.value), std::string::npos) << k.yaml << " -> " << msg;
    EXPECT_NE(msg.find("cfg.yaml"), std::string::npos) << k.yaml << " -> " << msg;
  }
}

TEST(Config, MalformedYamlIsAnError) {
  EXPECT_NE(error_of([] { EnvConfig::from_yaml_string("num_agents: [1, 2", "bad.yaml"); }).find("bad.yaml"),
            std::string::npos);
  EXPECT_NE(error_of([] { EnvConfig::from_yaml_string("- 1\n- 2\n", "list.yaml"); }).find("mapping"),
            std::string::npos);
  EXPECT_NE(error_of([] { EnvConfig::from_yaml_string("num_agents: {a: 1}\n", "nest.yaml"); }).find("scalar"),
            std::string::npos);
  EXPECT_NE(error_of([] { EnvConfig::from_yaml_file("/nonexistent/galopp.yaml"); }).find("cannot be read"),
            std::string::npos);
  EnvConfig c;
  EXPECT_NE(error_of([&] { c.apply_overrides({"novalue"}, "--set"); }).find("key=value"), std::string::npos);
}

// YAML keeps the last of a duplicated key silently; galopp refuses it, naming the key and both
// lines, at the top level and inside a section.
TEST(Config, ADuplicatedKeyIsRefusedNamingBothLines) {
  const std::string top =
      error_of([] { EnvConfig::from_yaml_string("num_agents: 3\nmap: open_room\nnum_agents: 4\n", "dup.yaml"); });
  for (const char* part : {"dup.yaml", "'num_agents'", "lines 1 and 3"})
    EXPECT_NE(top.find(part), std::string::npos) << top;
  const std::string section =
      error_of([] { EnvConfig::from_yaml_string("env:\n  map: two_room\n  map: four_room\n", "sec.yaml"); });
  for (const char* part : {"sec.yaml", "'map'", "lines 2 and 3"})
    EXPECT_NE(section.find(part), std::string::npos) << section;
  EXPECT_EQ(error_of([] { EnvConfig::from_yaml_string("env:\n  map: two_room\ntrain:\n  lr: 0.1\n", "ok.yaml"); }), "");
}

// Regression tests for inputs found by tests/fuzz (fuzz_config): a non-scalar key used to
// escape as a yaml-cpp exception instead of a ValueError.
TEST(Config, FuzzFoundInputsAreValueErrors) {
  for (const std::string input : {std::string("[_]:"), std::string("{a: 1}: 2"), std::string("env:\n  [x]: 1")}) {
    const std::string msg = error_of([&] { EnvConfig::from_yaml_string(input, "fuzz.yaml"); });
    EXPECT_NE(msg.find("fuzz.yaml"), std::string::npos) << input << " -> '" << msg << "'";
  }
}

TEST(Maps, ShippedReferenceMaps) {
  for (const char* name : {"open_room", "two_room", "four_room"}) {
    const GridMap m = resolve_map(name);
    EXPECT_EQ(m.height, 30) << name;
    EXPECT_EQ(m.width, 30) << name;
    EXPECT_TRUE(m.free_space_connected()) << name;
  }
  // Free cells counted by hand from the files ('.' characters).
  EXPECT_EQ(resolve_map("open_room").free_cells(), 761);
  EXPECT_EQ(resolve_map("two_room").free_cells(), 688);
  EXPECT_EQ(resolve_map("four_room").free_cells(), 812);
  EXPECT_NE(error_of([] { resolve_map("five_room"); }).find("five_room"), std::string::npos);
}

// The unknown-map error lists every map shipped in the maps directory.
TEST(Maps, UnknownMapErrorListsEveryShippedMap) {
  const std::string msg = error_of([] { resolve_map("five_room"); });
  for (const char* name : {"open_room", "two_room", "four_room", "small_room"}) {
    EXPECT_NE(msg.find(name), std::string::npos) << name << " not in: " << msg;
  }
}

TEST(Maps, AsciiParsingAndErrors) {
  const GridMap m = parse_ascii_map("..#\r\n#..\n\n", "t");
  EXPECT_EQ(m.height, 2);
  EXPECT_EQ(m.width, 3);
  EXPECT_EQ(m.obstacles, (std::vector<uint8_t>{0, 0, 1, 1, 0, 0}));
  EXPECT_NE(error_of([] { parse_ascii_map("...\n..\n", "ragged"); }).find("line 2"), std::string::npos);
  EXPECT_NE(error_of([] { parse_ascii_map("..x\n", "badchar"); }).find("'x'"), std::string::npos);
  EXPECT_NE(error_of([] { parse_ascii_map("", "empty"); }).find("empty"), std::string::npos);
  EXPECT_NE(error_of([] { load_map_file("/nonexistent/map.txt"); }).find("cannot be read"), std::string::npos);
  EXPECT_NE(error_of([] { load_map_file("/tmp/map.bmp"); }).find("unknown format"), std::string::npos);
}

TEST(Maps, PgmParsingAndErrors) {
  std::string p5 = "P5\n# comment\n3 2\n255\n";
  p5 += std::string("\x00\xff\x7f\x80\xff\x00", 6);
  const GridMap m = parse_pgm_map(p5, "p5");
  EXPECT_EQ(m.height, 2);
  EXPECT_EQ(m.width, 3);
  EXPECT_EQ(m.obstacles, (std::vector<uint8_t>{1, 0, 1, 0, 0, 1}));  // < 128 is an obstacle
  const GridMap a = parse_pgm_map("P2 2 2 15 0 15 8 7", "p2");
  EXPECT_EQ(a.obstacles, (std::vector<uint8_t>{1, 0, 0, 1}));  // 8/15 >= 128/255, 7/15 < it
  EXPECT_NE(error_of([] { parse_pgm_map("P6\n1 1\n255\n\x01", "p6"); }).find("not a PGM"), std::string::npos);
  EXPECT_NE(error_of([] { parse_pgm_map("P5\n3 2\n255\n\x01\x02", "short"); }).find("expected 6"), std::string::npos);
  EXPECT_NE(error_of([] { parse_pgm_map("P5\n3", "trunc"); }).find("truncated"), std::string::npos);
  EXPECT_NE(error_of([] { parse_pgm_map("P5\n0 2\n255\n", "zero"); }).find("width"), std::string::npos);
  const std::string path = temp_file("m.pgm", p5);
  EXPECT_EQ(load_map_file(path).obstacles, m.obstacles);
}

// The first 33 bytes of a PNG: signature, IHDR length, "IHDR", width, height, 8-bit grey,
// and a CRC that is not checked here (no image data follows).
std::string png_header(uint32_t w, uint32_t h) {
  std::string b("\x89PNG\r\n\x1a\n\x00\x00\x00\x0dIHDR", 16);
  for (uint32_t v : {w, h}) {
    for (int s = 24; s >= 0; s -= 8) b += static_cast<char>(v >> s & 0xff);
  }
  return b + std::string("\x08\x00\x00\x00\x00\x00\x00\x00\x00", 9);
}

TEST(Maps, PngHeaderIsCheckedBeforeDecoding) {
  // With or without OpenCV: a side beyond 4096 (a tiny file may declare a huge image) or 0 is
  // refused on the header, naming it; so are other files and a cut-off header.
  EXPECT_NE(error_of([] { parse_png_map(png_header(5000, 2), "wide"); }).find("PNG width 5000 not in [1, 4096]"),
            std::string::npos);
  EXPECT_NE(error_of([] { parse_png_map(png_header(3, 0), "flat"); }).find("PNG height 0 not in [1, 4096]"),
            std::string::npos);
  EXPECT_NE(error_of([] { parse_png_map(png_header(0xffffffffu, 0xffffffffu), "max"); }).find("4294967295"),
            std::string::npos);
  EXPECT_NE(error_of([] { parse_png_map("GIF89a\x01\x00\x01\x00", "gif"); }).find("no PNG signature"),
            std::string::npos);
  EXPECT_NE(error_of([] { parse_png_map(png_header(3, 2).substr(0, 20), "cut"); }).find("truncated"),
            std::string::npos);
  const std::string fine = error_of([] { parse_png_map(png_header(3, 2), "header-only"); });
#ifdef GALOPP_HAVE_OPENCV
  EXPECT_NE(fine.find("'header-only': not a readable PNG image"), std::string::npos) << fine;
#else
  EXPECT_NE(fine.find("PNG maps need a build with OpenCV"), std::string::npos) << fine;
#endif
}

#ifdef GALOPP_HAVE_OPENCV
std::string png_of(const cv::Mat& img) {
  std::vector<uchar> buf;
  EXPECT_TRUE(cv::imencode(".png", img, buf));
  return std::string(buf.begin(), buf.end());
}

TEST(Maps, PngParsingAndErrors) {
  // 8-bit grey: < 128 is an obstacle, as in PGM.
  const cv::Mat grey = (cv::Mat_<uint8_t>(2, 3) << 0, 255, 127, 128, 255, 0);
  const std::string png = png_of(grey);
  const GridMap m = parse_png_map(png, "grey");
  EXPECT_EQ(m.height, 2);
  EXPECT_EQ(m.width, 3);
  EXPECT_EQ(m.obstacles, (std::vector<uint8_t>{1, 0, 1, 0, 0, 1}));
  // 16-bit grey is read at 8 bits (the high byte): 32767 -> 127, 32896 -> 128.
  const cv::Mat deep = (cv::Mat_<uint16_t>(2, 3) << 0, 65535, 32767, 32896, 65535, 0);
  EXPECT_EQ(parse_png_map(png_of(deep), "deep").obstacles, m.obstacles);
  // Colour is read as grey; alpha is ignored (a transparent white pixel is free).
  cv::Mat bgra(1, 3, CV_8UC4);
  bgra.at<cv::Vec4b>(0, 0) = {0, 0, 0, 255};
  bgra.at<cv::Vec4b>(0, 1) = {255, 255, 255, 0};
  bgra.at<cv::Vec4b>(0, 2) = {40, 40, 40, 0};
  EXPECT_EQ(parse_png_map(png_of(bgra), "bgra").obstacles, (std::vector<uint8_t>{1, 0, 1}));
  // A well-formed PNG wider than 4096 cells is refused on its header, as a PGM is.
  EXPECT_NE(error_of([] {
              parse_png_map(png_of(cv::Mat(1, 5000, CV_8U, cv::Scalar(255))), "long");
            }).find("'long': PNG width 5000 not in [1, 4096]"),
            std::string::npos);
  // A file cut in its image data is refused as unreadable.
  std::string cut = png.substr(0, png.size() - 20);
  EXPECT_NE(error_of([&] { parse_png_map(cut, "cut"); }).find("not a readable PNG image"), std::string::npos);
  // The shipped open_room as a PNG (free 255, obstacle 0) loads to the same map.
  const GridMap room = resolve_map("open_room");
  cv::Mat img(room.height, room.width, CV_8U);
  for (int i = 0; i < room.height * room.width; ++i) img.data[i] = room.obstacles[i] ? 0 : 255;
  const std::string path = temp_file("open_room.png", png_of(img));
  const GridMap back = load_map_file(path);
  EXPECT_EQ(back.obstacles, room.obstacles);
  EXPECT_EQ(back.name, path);
  EXPECT_NE(error_of([] { load_map_file("/nonexistent/map.png"); }).find("cannot be read"), std::string::npos);
}
#endif

TEST(Maps, RejectsDisconnectedCrowdedAndTooSmallMaps) {
  EnvConfig cfg;
  const GridMap split = parse_ascii_map("..#..\n..#..\n", "split");
  std::string msg = error_of([&] { check_map(split, cfg); });
  EXPECT_NE(msg.find("split"), std::string::npos) << msg;
  EXPECT_NE(msg.find("4-connected"), std::string::npos) << msg;
  // Diagonal contact does not connect.
  EXPECT_FALSE(parse_ascii_map(".#\n#.\n", "diag").free_space_connected());
  cfg.sensing_range = 1;
  cfg.num_agents = 5;
  cfg.num_anchors = 1;
  const GridMap tiny = parse_ascii_map("..#\n.##\n.##\n", "tiny");  // 4 free cells
  msg = error_of([&] { check_map(tiny, cfg); });
  EXPECT_NE(msg.find("tiny"), std::string::npos) << msg;
  EXPECT_NE(msg.find("5"), std::string::npos) << msg;
  cfg = EnvConfig{};
  cfg.sensing_range = 15;  // g = 31 > 30
  msg = error_of([&] { check_map(resolve_map("open_room"), cfg); });
  EXPECT_NE(msg.find("g = 31"), std::string::npos) << msg;
}

TEST(Maps, RandomMapsReachDensityAreConnectedAndReproducible) {
  for (double density : {0.05, 0.2, 0.4}) {
    for (int i = 0; i < 5; ++i) {
      const GridMap m = random_map(30, 30, density, 42, i);
      const double frac = 1.0 - m.free_cells() / 900.0;
      EXPECT_GE(frac, density) << density;
      EXPECT_LT(frac, density + 81.0 / 900.0 + 1e-9) << density;  // overshoot by < one rectangle
      EXPECT_TRUE(m.free_space_connected());
    }
  }
  EXPECT_EQ(random_map(30, 30, 0.2, 42, 3).obstacles, random_map(30, 30, 0.2, 42, 3).obstacles);
  EXPECT_NE(random_map(30, 30, 0.2, 42, 3).obstacles, random_map(30, 30, 0.2, 43, 3).obstacles);
  EXPECT_NE(random_map(30, 30, 0.2, 42, 3).obstacles, random_map(30, 30, 0.2, 42, 4).obstacles);
}

// SPEC 9: rectangle sides are drawn uniformly in [2, 9] and the rectangle is placed
// uniformly. A target density below one cell (random_map itself, below the config's 5%
// floor) stops after the first rectangle, so each map is one rectangle read back from its
// obstacle cells; 12 x 12 fits every side, and one rectangle never splits the free space.
TEST(Maps, RandomRectangleSidesAreUniformIn2To9AndPlacedUniformly) {
  const int H = 12, W = 12, n = 8000;
  std::vector<std::vector<int>> sides(10, std::vector<int>(10, 0));  // [h][w]
  std::vector<std::vector<int>> top(10, std::vector<int>(H, 0));     // [h][first row]
  std::vector<std::vector<int>> left(10, std::vector<int>(W, 0));    // [w][first column]
  for (int i = 0; i < n; ++i) {
    const GridMap m = random_map(H, W, 1e-6, 77, i);
    int r0 = H, r1 = -1, c0 = W, c1 = -1, cells = 0;
    for (int r = 0; r < H; ++r) {
      for (int c = 0; c < W; ++c) {
        if (!m.obstacles[r * W + c]) continue;
        r0 = std::min(r0, r), r1 = std::max(r1, r), c0 = std::min(c0, c), c1 = std::max(c1, c);
        ++cells;
      }
    }
    const int h = r1 - r0 + 1, w = c1 - c0 + 1;
    ASSERT_EQ(cells, h * w) << "map " << i << " is not one solid rectangle";
    ASSERT_TRUE(h >= 2 && h <= 9 && w >= 2 && w <= 9) << "map " << i << ": " << h << " x " << w;
    ++sides[h][w], ++top[h][r0], ++left[w][c0];
  }
  // Pearson's chi-square over the 64 equally likely (h, w), 63 degrees of freedom; critical
  // value at p = 0.001: scipy.stats.chi2.ppf(0.999, 63) = 103.44.
  double chi_sides = 0;
  for (int h = 2; h <= 9; ++h) {
    for (int w = 2; w <= 9; ++w) {
      const double e = n / 64.0;
      chi_sides += (sides[h][w] - e) * (sides[h][w] - e) / e;
    }
  }
  EXPECT_LT(chi_sides, 103.44);
  // Given its side s, the first row (column) is uniform over 0..H-s: one chi-square with
  // H - s degrees of freedom per side, rows and columns: 2 * (10 + 9 + ... + 3) = 104 in
  // all; chi2.ppf(0.999, 104) = 154.31.
  double chi_place = 0;
  for (auto* counts : {&top, &left}) {
    for (int side = 2; side <= 9; ++side) {
      const auto& row = (*counts)[side];
      double total = 0;
      for (int x = 0; x < H; ++x) total += row[x];
      if (total == 0) continue;  // a side never drawn: chi_sides has failed already
      const double e = total / (H - side + 1);
      for (int x = 0; x <= H - side; ++x) chi_place += (row[x] - e) * (row[x] - e) / e;
    }
  }
  EXPECT_LT(chi_place, 154.31);
}

TEST(Maps, PoolFromConfigAndSeed) {
  EnvConfig cfg;
  MapPool fixed = build_map_pool(cfg, 1);
  EXPECT_EQ(fixed.size, 1);
  EXPECT_EQ(fixed.free_count[0], 761);
  cfg.map = "random";
  cfg.pool_size = 16;
  MapPool a = build_map_pool(cfg, 5), b = build_map_pool(cfg, 5), c = build_map_pool(cfg, 6);
  EXPECT_EQ(a.size, 16);
  EXPECT_EQ(a.obstacles, b.obstacles);
  EXPECT_NE(a.obstacles, c.obstacles);
  EXPECT_EQ(static_cast<int>(a.fov.size()), 16 * 900 * 8);
  cfg.pool_size = 0;
  EXPECT_EQ(cfg.effective_pool_size(), 1024);
  // Free-cell lists are sorted row-major indices of the free cells.
  for (int p = 0; p < a.size; ++p) {
    for (int k = 0; k < a.free_count[p]; ++k) {
      const int cell = a.free_cells[p * 900 + k];
      ASSERT_EQ(a.obstacles[p * 900 + cell], 0);
      if (k > 0) ASSERT_GT(cell, a.free_cells[p * 900 + k - 1]);
    }
  }
}

// ---- floor plans (map: rooms) --------------------------------------------------------------

EnvConfig rooms_config(int height, int width) {
  EnvConfig cfg;
  cfg.map = "rooms";
  cfg.random_height = height;
  cfg.random_width = width;
  return cfg;
}

// The floor cells of one side of a room just beyond it (the wall it faces) as runs of
// consecutive floor cells; a side on the grid's edge has none.
std::vector<int> door_runs(const GridMap& m, const CellRect& g, int side) {
  std::vector<int> runs;
  const bool across = side < 2;  // top or bottom: the cells of a row
  const int line = side == 0 ? g.row - 1 : side == 1 ? g.row + g.height : side == 2 ? g.col - 1 : g.col + g.width;
  if (line < 0 || line >= (across ? m.height : m.width)) return runs;
  int run = 0;
  const int n = across ? g.width : g.height;
  for (int k = 0; k <= n; ++k) {
    const bool floor =
        k < n && !(across ? m.obstacles[line * m.width + g.col + k] : m.obstacles[(g.row + k) * m.width + line]);
    if (floor) {
      ++run;
    } else if (run > 0) {
      runs.push_back(run);
      run = 0;
    }
  }
  return runs;
}

// What a plan must be: 4-connected; every room a rectangle of floor with sides in
// [room_side_min, room_side_max], closed by walls but for doors of door_width (at most one per
// side), at least one door; corridors of corridor_width; rooms, corridors and door cells make
// up the floor; walls one cell thick (no 2 x 2 block of wall). The free fraction and room
// count in the ranges docs/results/floor_plans/README.md states for these pools (seed 1, the
// defaults, 1024 plans each; a change of the generator changes the pools: redraw them and
// restate the ranges).
TEST(FloorPlans, EveryPlanIsAConnectedBuildingInTheStatedRanges) {
  struct Size {
    int height, width;
    double free_lo, free_hi;
    int rooms_lo, rooms_hi;
  };
  for (const Size& z :
       {Size{30, 30, 0.813, 0.865, 9, 18}, Size{60, 60, 0.801, 0.835, 37, 59}, Size{20, 40, 0.830, 0.860, 8, 12}}) {
    const EnvConfig cfg = rooms_config(z.height, z.width);
    const int H = z.height, W = z.width;
    for (int i = 0; i < 1024; ++i) {
      const FloorPlan plan = floor_plan(cfg, 1, i);
      const GridMap& m = plan.map;
      const std::string what = std::to_string(H) + " x " + std::to_string(W) + " plan " + std::to_string(i);
      ASSERT_EQ(m.name, "rooms#" + std::to_string(i));
      ASSERT_EQ(m.height, H);
      ASSERT_EQ(m.width, W);
      ASSERT_TRUE(m.free_space_connected()) << what;
      const double free = m.free_cells() / static_cast<double>(H * W);
      EXPECT_GE(free, z.free_lo) << what;
      EXPECT_LE(free, z.free_hi) << what;
      const int rooms = static_cast<int>(plan.rooms.size());
      EXPECT_GE(rooms, z.rooms_lo) << what;
      EXPECT_LE(rooms, z.rooms_hi) << what;
      ASSERT_GE(plan.corridors.size(), 1u) << what;
      std::vector<int> owner(H * W, 0);  // rooms and corridors covering each cell
      for (const CellRect& g : plan.rooms) {
        ASSERT_TRUE(g.height >= cfg.room_side_min && g.height <= cfg.room_side_max && g.width >= cfg.room_side_min &&
                    g.width <= cfg.room_side_max)
            << what << ": a " << g.height << " x " << g.width << " room";
        int doors = 0;
        for (int side = 0; side < 4; ++side) {
          const std::vector<int> runs = door_runs(m, g, side);
          ASSERT_LE(runs.size(), 1u) << what << ": room at (" << g.row << ", " << g.col << ") side " << side;
          for (int run : runs) ASSERT_EQ(run, cfg.door_width) << what << ": room at (" << g.row << ", " << g.col << ")";
          doors += static_cast<int>(runs.size());
        }
        ASSERT_GE(doors, 1) << what << ": room at (" << g.row << ", " << g.col << ") has no door";
      }
      for (const CellRect& g : plan.corridors) {
        ASSERT_EQ(std::min(g.height, g.width), cfg.corridor_width) << what;
      }
      for (const auto* rects : {&plan.rooms, &plan.corridors}) {
        for (const CellRect& g : *rects) {
          for (int r = g.row; r < g.row + g.height; ++r) {
            for (int c = g.col; c < g.col + g.width; ++c) {
              ASSERT_EQ(m.obstacles[r * W + c], 0)
                  << what << ": wall inside a room or corridor at (" << r << ", " << c << ")";
              ++owner[r * W + c];
            }
          }
        }
      }
      // Floor outside every room and corridor: the doors and the joints between corridors.
      int openings = 0;
      for (int k = 0; k < H * W; ++k) {
        ASSERT_LE(owner[k], 1) << what << ": rooms or corridors overlap at cell " << k;
        openings += !m.obstacles[k] && owner[k] == 0;
      }
      EXPECT_GE(openings, plan.doors * cfg.door_width) << what;
      EXPECT_LE(openings,
                plan.doors * cfg.door_width + static_cast<int>(plan.corridors.size()) * 2 * cfg.corridor_width)
          << what;
      for (int r = 0; r + 1 < H; ++r) {
        for (int c = 0; c + 1 < W; ++c) {
          ASSERT_FALSE(m.obstacles[r * W + c] && m.obstacles[r * W + c + 1] && m.obstacles[(r + 1) * W + c] &&
                       m.obstacles[(r + 1) * W + c + 1])
              << what << ": a wall thicker than one cell at (" << r << ", " << c << ")";
        }
      }
    }
  }
}

// Larger maps get corridors off the main one; their ends open onto it (connectivity above).
TEST(FloorPlans, LargeMapsGetCorridorsOffTheMainOne) {
  int most = 0;
  for (int i = 0; i < 20; ++i)
    most = std::max(most, static_cast<int>(floor_plan(rooms_config(60, 60), 1, i).corridors.size()));
  EXPECT_GE(most, 3);
  for (int i = 0; i < 20; ++i) EXPECT_EQ(floor_plan(rooms_config(30, 30), 1, i).corridors.size(), 1u);
}

TEST(FloorPlans, SameSeedAndIndexGiveThePlanOtherSeedsOrIndicesOthers) {
  const EnvConfig cfg = rooms_config(30, 30);
  EXPECT_EQ(floor_plan(cfg, 42, 3).map.obstacles, floor_plan(cfg, 42, 3).map.obstacles);
  int same_seed = 0, same_index = 0;
  for (int i = 0; i < 50; ++i) {
    same_seed += floor_plan(cfg, 42, i).map.obstacles == floor_plan(cfg, 43, i).map.obstacles;
    same_index += floor_plan(cfg, 42, i).map.obstacles == floor_plan(cfg, 42, i + 50).map.obstacles;
  }
  EXPECT_EQ(same_seed, 0);
  EXPECT_EQ(same_index, 0);
  // The plan depends on (seed, index) and the rooms keys only, not on the other keys.
  EnvConfig other = cfg;
  other.num_agents = 7;
  other.obstacle_density = 0.35;
  other.sensing_range = 3;
  EXPECT_EQ(floor_plan(other, 42, 3).map.obstacles, floor_plan(cfg, 42, 3).map.obstacles);
  other.door_width = 1;
  EXPECT_NE(floor_plan(other, 42, 3).map.obstacles, floor_plan(cfg, 42, 3).map.obstacles);
}

TEST(FloorPlans, PoolIsThePlansOfTheSeed) {
  EnvConfig cfg = rooms_config(30, 30);
  EXPECT_TRUE(cfg.generated_maps());
  EXPECT_EQ(cfg.effective_pool_size(), 1024);
  cfg.pool_size = 8;
  const MapPool a = build_map_pool(cfg, 5), b = build_map_pool(cfg, 5), c = build_map_pool(cfg, 6);
  ASSERT_EQ(a.size, 8);
  EXPECT_EQ(a.obstacles, b.obstacles);
  EXPECT_NE(a.obstacles, c.obstacles);
  for (int i = 0; i < a.size; ++i) {
    const FloorPlan plan = floor_plan(cfg, 5, i);
    EXPECT_EQ(a.names[i], plan.map.name);
    EXPECT_EQ(std::vector<uint8_t>(a.obstacles.begin() + i * 900, a.obstacles.begin() + (i + 1) * 900),
              plan.map.obstacles);
    EXPECT_EQ(a.free_count[i], plan.map.free_cells());
  }
}

TEST(FloorPlans, KeysOutOfRangeNameTheKeyTheValueAndTheRange) {
  struct Case {
    std::string yaml, key, value, expected;
  };
  for (const auto& k : std::vector<Case>{
           {"room_side_min: 1", "room_side_min", "1", "[2, 64]"},
           {"room_side_min: 65", "room_side_min", "65", "[2, 64]"},
           {"room_side_max: 8", "room_side_max", "8", "2 room_side_min + 1 = 9"},
           {"room_side_min: 5\nroom_side_max: 10", "room_side_max", "10", "= 11"},
           {"room_side_max: 257", "room_side_max", "257", "256"},
           {"door_width: 0", "door_width", "0", "[1, room_side_min = 4]"},
           {"door_width: 5", "door_width", "5", "[1, room_side_min = 4]"},
           {"corridor_width: 0", "corridor_width", "0", "[1, 16]"},
           {"corridor_width: 17", "corridor_width", "17", "[1, 16]"},
           {"map: rooms\nrandom_height: 11", "random_height", "11",
            "at least 2 room_side_min + corridor_width + 2 = 12"},
           {"map: rooms\nrandom_width: 13\ncorridor_width: 4", "random_width", "13", "= 14 for map: rooms"},
           {"door_width: two", "door_width", "two", "integer"}}) {
    const std::string msg = error_of([&] { EnvConfig::from_yaml_string(k.yaml, "plan.yaml"); });
    for (const std::string& part : {k.key, k.value, k.expected, std::string("plan.yaml")})
      EXPECT_NE(msg.find(part), std::string::npos) << k.yaml << " -> '" << msg << "'";
  }
  // The size rule is the floor plans': random maps of that size are fine.
  EXPECT_EQ(error_of([] { EnvConfig::from_yaml_string("map: random\nrandom_height: 11\n", "ok.yaml"); }), "");
  // floor_plan checks the keys itself (a caller that skipped validate gets the error, not a plan).
  EnvConfig cfg = rooms_config(30, 30);
  cfg.room_side_max = 5;
  EXPECT_NE(error_of([&] { floor_plan(cfg, 1, 0); }).find("room_side_max"), std::string::npos);
}

}  // namespace
}  // namespace galopp
