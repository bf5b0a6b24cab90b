#include "vecenv/floor_plan.h"

#include <stdexcept>
#include <string>
#include <utility>

#include "kernels/rules.h"

namespace galopp {
namespace {

enum Side { kTop = 0, kBottom = 1, kLeft = 2, kRight = 3 };
enum class Bound : uint8_t { kEdge, kWall, kCorridor };  // what lies beyond a side of a region

// A rectangle of the partition: the floor it will hold once it is a room, and what lies beyond
// each of its sides (the grid's edge, or a wall with a room or a corridor on its far side).
struct Region {
  CellRect rect;
  Bound side[4] = {Bound::kEdge, Bound::kEdge, Bound::kEdge, Bound::kEdge};
  bool touches_corridor() const {
    for (Bound b : side) {
      if (b == Bound::kCorridor) return true;
    }
    return false;
  }
};

// A wall cut that needs a door: the cells [from, to) of row `line` (horizontal) or column `line`.
struct Cut {
  bool horizontal;
  int line, from, to;
};

class PlanBuilder {
 public:
  PlanBuilder(const EnvConfig& cfg, uint64_t seed, int index)
      : H_(cfg.random_height),
        W_(cfg.random_width),
        min_(cfg.room_side_min),
        max_(cfg.room_side_max),
        door_(cfg.door_width),
        corridor_(cfg.corridor_width),
        // Past this side a region holds more than two rooms on either side of a corridor
        // through it, so it gets one (when the corridor can join the network).
        corridor_side_(2 * (2 * cfg.room_side_max + 1) + cfg.corridor_width + 2),
        seed_(seed),
        index_(static_cast<uint32_t>(index)) {}

  FloorPlan build() {
    obstacles_.assign(static_cast<size_t>(H_) * W_, 1);
    std::vector<Region> todo = {Region{{0, 0, H_, W_}}};
    bool first = true;
    while (!todo.empty()) {
      const Region r = todo.back();
      todo.pop_back();
      const int h = r.rect.height, w = r.rect.width;
      // ---- a corridor --------------------------------------------------------------------
      int cut_rows = -1;  // 1: the cut crosses the rows (a horizontal corridor or wall), 0: the columns
      if (first) {
        cut_rows = h < w ? 1 : (w < h ? 0 : draw(0, 1));  // the main corridor runs along the longer side
      } else {
        // A horizontal corridor ends on the region's left and right sides; one must be a corridor.
        const bool rows =
            h > corridor_side_ && (r.side[kLeft] == Bound::kCorridor || r.side[kRight] == Bound::kCorridor);
        const bool cols =
            w > corridor_side_ && (r.side[kTop] == Bound::kCorridor || r.side[kBottom] == Bound::kCorridor);
        if (rows || cols) cut_rows = rows && cols ? (h != w ? h > w : draw(0, 1)) : rows;
      }
      if (cut_rows >= 0) {
        first = false;
        split_by_corridor(r, cut_rows == 1, &todo);
        continue;
      }
      // ---- a wall ------------------------------------------------------------------------
      if (h > max_ || w > max_) {
        const bool rows = h > max_ && (w <= max_ || h > w || (h == w && draw(0, 1) == 1));
        split_by_wall(r, rows, &todo);
        continue;
      }
      // ---- a room ------------------------------------------------------------------------
      add_room(r);
    }
    // Doors through the cuts, where both sides are floor before any door is opened (so that no
    // door opens onto the end of another wall), away from the junctions where the run allows
    // (a wall cell left between a door and a wall that meets the cut). There is always a run:
    // the rooms on either side of the cut's first cell both begin there and are at least
    // room_side_min >= door_width wide.
    const std::vector<uint8_t> floor_before = obstacles_;
    for (const Cut& c : cuts_) {
      const auto open = [&](int k) {
        if (k < c.from || k >= c.to) return false;
        const int a = c.horizontal ? (c.line - 1) * W_ + k : k * W_ + c.line - 1;
        const int b = c.horizontal ? (c.line + 1) * W_ + k : k * W_ + c.line + 1;
        return floor_before[a] == 0 && floor_before[b] == 0;
      };
      std::vector<int> starts, inside;
      for (int q = c.from; q + door_ <= c.to; ++q) {
        bool fits = true;
        for (int k = q; k < q + door_ && fits; ++k) fits = open(k);
        if (!fits) continue;
        starts.push_back(q);
        if (open(q - 1) && open(q + door_)) inside.push_back(q);
      }
      if (starts.empty()) throw std::logic_error("floor_plan: a wall cut without room for its door");
      const std::vector<int>& from = inside.empty() ? starts : inside;
      const int q = from[draw(0, static_cast<int>(from.size()) - 1)];
      doors_.push_back(c.horizontal ? CellRect{c.line, q, 1, door_} : CellRect{q, c.line, door_, 1});
    }
    for (const CellRect& d : doors_) carve(d);
    FloorPlan plan;
    plan.map.name = "rooms#" + std::to_string(index_);
    plan.map.height = H_;
    plan.map.width = W_;
    plan.map.obstacles = std::move(obstacles_);
    plan.rooms = std::move(rooms_);
    plan.corridors = std::move(corridors_);
    plan.doors = static_cast<int>(doors_.size());
    return plan;
  }

 private:
  // Uniform integer in [lo, hi].
  int draw(int lo, int hi) {
    const U4 b = random_bits(seed_, index_, 0, draws_++, 0, kPurposeFloorPlan);
    return lo + static_cast<int>(uniform_index(b.x, static_cast<uint32_t>(hi - lo + 1)));
  }

  void carve(const CellRect& c) {
    for (int r = c.row; r < c.row + c.height; ++r) {
      for (int k = c.col; k < c.col + c.width; ++k) obstacles_[static_cast<size_t>(r) * W_ + k] = 0;
    }
  }

  // Region r cut across its rows (rows = true) or its columns at an offset p: part A (p cells),
  // then `middle` cells of wall (and corridor), then part B (the rest).
  static std::pair<Region, Region> parts(const Region& r, bool rows, int p, int middle, Bound between) {
    Region a = r, b = r;
    if (rows) {
      a.rect.height = p;
      b.rect.row = r.rect.row + p + middle;
      b.rect.height = r.rect.height - p - middle;
      a.side[kBottom] = b.side[kTop] = between;
    } else {
      a.rect.width = p;
      b.rect.col = r.rect.col + p + middle;
      b.rect.width = r.rect.width - p - middle;
      a.side[kRight] = b.side[kLeft] = between;
    }
    return {a, b};
  }

  void split_by_corridor(const Region& r, bool rows, std::vector<Region>* todo) {
    const int s = rows ? r.rect.height : r.rect.width;
    // Both parts keep room_side_min; the corridor falls in the middle half of the positions
    // that allow, so that neither part is a thin strip when the region is wide.
    const int lo = min_, hi = s - corridor_ - 2 - min_;
    const int p = draw(lo + (hi - lo) / 4, hi - (hi - lo) / 4);
    const CellRect& g = r.rect;
    const CellRect floor =
        rows ? CellRect{g.row + p + 1, g.col, corridor_, g.width} : CellRect{g.row, g.col + p + 1, g.height, corridor_};
    carve(floor);
    corridors_.push_back(floor);
    // Join the corridor that an end meets: open the wall between them.
    if (rows) {
      if (r.side[kLeft] == Bound::kCorridor) carve({floor.row, g.col - 1, corridor_, 1});
      if (r.side[kRight] == Bound::kCorridor) carve({floor.row, g.col + g.width, corridor_, 1});
    } else {
      if (r.side[kTop] == Bound::kCorridor) carve({g.row - 1, floor.col, 1, corridor_});
      if (r.side[kBottom] == Bound::kCorridor) carve({g.row + g.height, floor.col, 1, corridor_});
    }
    const auto [a, b] = parts(r, rows, p, corridor_ + 2, Bound::kCorridor);
    todo->push_back(b);
    todo->push_back(a);
  }

  void split_by_wall(const Region& r, bool rows, std::vector<Region>* todo) {
    const int s = rows ? r.rect.height : r.rect.width;
    const int p = draw(min_, s - 1 - min_);
    const auto [a, b] = parts(r, rows, p, 1, Bound::kWall);
    // A part off the corridors reaches them through its neighbour: a door between the two.
    if (!(a.touches_corridor() && b.touches_corridor())) {
      const CellRect& g = r.rect;
      cuts_.push_back(rows ? Cut{true, g.row + p, g.col, g.col + g.width}
                           : Cut{false, g.col + p, g.row, g.row + g.height});
    }
    todo->push_back(b);
    todo->push_back(a);
  }

  void add_room(const Region& r) {
    const CellRect& g = r.rect;
    carve(g);
    rooms_.push_back(g);
    int on_corridor[4], n = 0;
    for (int s = 0; s < 4; ++s) {
      if (r.side[s] == Bound::kCorridor) on_corridor[n++] = s;
    }
    if (n == 0) return;
    // One door to a corridor, on one of the sides that face one.
    const int s = on_corridor[draw(0, n - 1)];
    const int along = s == kTop || s == kBottom ? g.width : g.height;
    const int q = along >= door_ + 2 ? draw(1, along - door_ - 1) : draw(0, along - door_);
    switch (s) {
      case kTop:
        doors_.push_back({g.row - 1, g.col + q, 1, door_});
        break;
      case kBottom:
        doors_.push_back({g.row + g.height, g.col + q, 1, door_});
        break;
      case kLeft:
        doors_.push_back({g.row + q, g.col - 1, door_, 1});
        break;
      default:
        doors_.push_back({g.row + q, g.col + g.width, door_, 1});
        break;
    }
  }

  const int H_, W_, min_, max_, door_, corridor_, corridor_side_;
  const uint64_t seed_;
  const uint32_t index_;
  uint32_t draws_ = 0;
  std::vector<uint8_t> obstacles_;  // [H, W], 1 = wall
  std::vector<CellRect> rooms_, corridors_, doors_;
  std::vector<Cut> cuts_;
};

}  // namespace

FloorPlan floor_plan(const EnvConfig& cfg, uint64_t seed, int index) {
  // The keys as EnvConfig::validate checks them for map: rooms (the partition needs its ranges).
  EnvConfig keys = cfg;
  keys.map = "rooms";
  keys.validate("floor_plan");
  return PlanBuilder(cfg, seed, index).build();
}

}  // namespace galopp
