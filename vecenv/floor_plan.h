// Floor plans (map: rooms): building-like maps made from the seed, beside the random
// rectangles of SPEC 9. Rooms, corridors and doors; walls one cell thick; the free space
// 4-connected by construction. The pool is built on the host (build_map_pool) and uploaded,
// so it is the same on every backend.
//
// The algorithm, on the random_height x random_width grid (its border is the building's
// outer wall; every other wall is one cell thick):
//  1. Binary space partition. A region is cut, in this order of preference,
//     - by a corridor across the whole region (corridor_width wide, a wall on either side, in
//       the middle half of the positions that leave room_side_min either side): the first cut
//       (the main corridor, along the grid's longer side), then any region side longer than
//       2 (2 room_side_max + 1) + corridor_width + 2 cells (more than two of the largest rooms
//       either side of a corridor) where an end of the new corridor meets an existing one (the
//       wall there is opened, so the corridors form one network);
//     - by a wall across its longer side while a side exceeds room_side_max, at a position
//       that leaves both parts at least room_side_min;
//     - else it is a room: every room side lies in [room_side_min, room_side_max].
//  2. Doors (door_width cells through a wall): each room on a corridor gets one door to it;
//     a wall cut gets one door between its two parts unless both touch a corridor (then each
//     part reaches the corridors through its own rooms). The door goes where both sides of
//     the wall are floor, a cell of wall left to either side where there is room.
//  By induction over the partition every room reaches the corridors, which are connected: no
//  plan is drawn twice, no connectivity check is needed (check_map still makes one).
//
// Random draws: random_bits(seed, index, 0, draw number, 0, kPurposeFloorPlan), so a plan
// depends only on (seed, index) and the keys.
#pragma once

#include <cstdint>
#include <vector>

#include "vecenv/config.h"
#include "vecenv/maps.h"

namespace galopp {

// Rows [row, row + height) and columns [col, col + width) of a map.
struct CellRect {
  int row = 0, col = 0, height = 0, width = 0;
};

struct FloorPlan {
  GridMap map;                      // named "rooms#<index>"
  std::vector<CellRect> rooms;      // each room's floor, its walls excluded
  std::vector<CellRect> corridors;  // each corridor's floor (between its two walls)
  int doors = 0;                    // door openings, room to room and room to corridor
};

// Floor plan number `index` of the pool for `seed`, from cfg's random_height, random_width,
// room_side_min, room_side_max, door_width and corridor_width (a ValueError for the values
// EnvConfig::validate refuses under map: rooms).
FloorPlan floor_plan(const EnvConfig& cfg, uint64_t seed, int index);

}  // namespace galopp
