// The paper's non-learning policies (SPEC 12), written once for every backend.
// Each fills actions [N] of one environment from its current state.
#pragma once

#include "kernels/env_core.h"

namespace galopp {

enum Baseline : int32_t { kBaselineRS = 0, kBaselineRSEC = 1, kBaselineGS = 2 };

// RS: a uniform action per agent.
GALOPP_HD int32_t rs_action(const EnvView& v, int i) {
  const U4 bits = v.bits(v.elapsed(), i, kPurposeRS);
  return static_cast<int32_t>(uniform_index(bits.x, kNumActions));
}

// GS score of a move: staleness cleared from the agent's own map, sum of -M_i over the FOV
// of the cell the move reaches (blocked moves reach the current cell).
GALOPP_HD double gs_score(const EnvView& v, const float* m, int pr, int pc) {
  const EnvDims& d = v.d;
  const int l = d.sensing_range;
  const uint32_t* fov = v.fov(pr, pc);
  double score = 0.0;
  for (int dr = -l; dr <= l; ++dr) {
    for (int dc = -l; dc <= l; ++dc) {
      if (fov_test(fov, l, dr, dc)) score -= m[(pr + dr) * d.width + pc + dc];
    }
  }
  return score;
}

// GS: the best-scoring action; ties uniform among the tied action indices.
GALOPP_HD int32_t gs_action(const EnvView& v, int i) {
  const EnvDims& d = v.d;
  const uint8_t* obst = v.obstacles();
  const float* m = v.agent_map(i);
  const int32_t* pos = v.pos();
  double scores[kNumActions];
  double best = -1.0;
  for (int a = 0; a < kNumActions; ++a) {
    int nr, nc;
    moved_cell(obst, d.height, d.width, a, pos[2 * i], pos[2 * i + 1], &nr, &nc);
    scores[a] = gs_score(v, m, nr, nc);
    best = scores[a] > best ? scores[a] : best;
  }
  int tied = 0;
  for (int a = 0; a < kNumActions; ++a) tied += scores[a] == best;
  const U4 bits = v.bits(v.elapsed(), i, kPurposeGS);
  int pick = static_cast<int>(uniform_index(bits.x, tied));
  for (int a = 0; a < kNumActions; ++a) {
    if (scores[a] == best && pick-- == 0) return a;
  }
  return 0;
}

// RSEC: agents decide in index order; each tries its actions in a uniformly random order and
// keeps the first under which no auxiliary localized now becomes unlocalized (agents < i at
// their decided cells, agents > i where they are now); if none qualifies it stays.
GALOPP_HD void rsec_actions(const EnvView& v, int32_t* actions) {
  const EnvDims& d = v.d;
  const int N = d.num_agents;
  const uint8_t* obst = v.obstacles();
  int32_t cand[2 * kMaxAgents];
  for (int k = 0; k < 2 * N; ++k) cand[k] = v.pos()[k];
  uint32_t loc_now = 0;
  for (int i = 0; i < N; ++i) loc_now |= static_cast<uint32_t>(v.localized()[i] != 0) << i;
  const uint32_t must_stay = loc_now & ~d.anchor_mask();
  for (int i = 0; i < N; ++i) {
    const U4 bits = v.bits(v.elapsed(), i, kPurposeRSEC);
    const uint32_t draws[4] = {bits.x, bits.y, bits.z, bits.w};
    int order[kNumActions] = {0, 1, 2, 3, 4};
    for (int k = kNumActions - 1; k >= 1; --k) {  // Fisher-Yates
      const int j = static_cast<int>(uniform_index(draws[kNumActions - 1 - k], k + 1));
      const int tmp = order[k];
      order[k] = order[j];
      order[j] = tmp;
    }
    const int r0 = cand[2 * i], c0 = cand[2 * i + 1];
    int chosen = 0;
    int cr = r0, cc = c0;
    for (int k = 0; k < kNumActions; ++k) {
      int nr, nc;
      moved_cell(obst, d.height, d.width, order[k], r0, c0, &nr, &nc);
      cand[2 * i] = nr;
      cand[2 * i + 1] = nc;
      if ((must_stay & ~localized_mask(cand, N, d.anchor_mask(), d.rho2)) == 0) {
        chosen = order[k];
        cr = nr;
        cc = nc;
        break;
      }
    }
    cand[2 * i] = cr;
    cand[2 * i + 1] = cc;
    actions[i] = chosen;
  }
}

// One environment's actions under a baseline into actions [N].
GALOPP_HD void baseline_actions(Baseline kind, const EnvView& v, int32_t* actions) {
  if (kind == kBaselineRSEC) {
    rsec_actions(v, actions);
    return;
  }
  for (int i = 0; i < v.d.num_agents; ++i) {
    actions[i] = kind == kBaselineRS ? rs_action(v, i) : gs_action(v, i);
  }
}

}  // namespace galopp
