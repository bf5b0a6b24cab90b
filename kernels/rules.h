// The rules of SPEC.md as __host__ __device__ inline functions.
//
// Every rule exists once, here. The CPU backend (vecenv/cpu_backend.cpp) calls these in a
// loop; the CUDA kernels (kernels/cuda/) call them per thread. Nothing in this header knows
// about torch, threads or streams: plain pointers, sizes and integers.
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

#if defined(__CUDACC__)
#define GALOPP_HD __host__ __device__ __forceinline__
#else
#define GALOPP_HD inline
#endif

namespace galopp {

constexpr int kMaxAgents = 32;  // SPEC 2: N in 2..32; agent sets are uint32 bitmasks.
constexpr int kNumActions = 5;  // SPEC 2: 0 stay, 1 up, 2 down, 3 left, 4 right.
constexpr int kStateDim = 6;    // SPEC 8: mu_r, mu_c, S00, S01, S10, S11.

// ---------------------------------------------------------------------------------------
// Random streams (SPEC 11): Philox4x32-10 keyed by the run seed, addressed by
// (env, episode, step, agent, purpose). No state: the same address gives the same bits.
// ---------------------------------------------------------------------------------------
enum Purpose : uint32_t {
  kPurposeSpawn = 1,      // step = draw number
  kPurposeMapPick = 2,    // agent 0, step 0
  kPurposeKalman = 3,     // x, y: process noise; z, w: measurement noise
  kPurposeRS = 4,         // baseline RS
  kPurposeRSEC = 5,       // baseline RSEC (step = t, one draw per agent and try)
  kPurposeGS = 6,         // baseline GS tie break
  kPurposeMapGen = 7,     // host map generator: env = pool index, episode = attempt
  kPurposePolicy = 8,     // learned policy sampling
  kPurposeFloorPlan = 9,  // host floor plans (map: rooms): env = pool index, step = draw number
};

struct U4 {
  uint32_t x, y, z, w;
};

GALOPP_HD uint32_t mulhilo32(uint32_t a, uint32_t b, uint32_t* hi) {
  const uint64_t p = static_cast<uint64_t>(a) * static_cast<uint64_t>(b);
  *hi = static_cast<uint32_t>(p >> 32);
  return static_cast<uint32_t>(p);
}

// Philox4x32 with 10 rounds (Salmon et al., SC'11), the generator of cuRAND and numpy.
GALOPP_HD U4 philox4x32_10(U4 ctr, uint32_t k0, uint32_t k1) {
  for (int round = 0; round < 10; ++round) {
    uint32_t hi0, hi1;
    const uint32_t lo0 = mulhilo32(0xD2511F53u, ctr.x, &hi0);
    const uint32_t lo1 = mulhilo32(0xCD9E8D57u, ctr.z, &hi1);
    ctr = U4{hi1 ^ ctr.y ^ k0, lo1, hi0 ^ ctr.w ^ k1, lo0};
    k0 += 0x9E3779B9u;
    k1 += 0xBB67AE85u;
  }
  return ctr;
}

GALOPP_HD U4 random_bits(uint64_t seed, uint32_t env, uint32_t episode, uint32_t step, uint32_t agent,
                         uint32_t purpose) {
  return philox4x32_10(U4{env, episode, step, (agent << 8) | (purpose & 0xFFu)}, static_cast<uint32_t>(seed),
                       static_cast<uint32_t>(seed >> 32));
}

// Uniform integer in [0, n) by multiply-shift (exact integer arithmetic on every backend).
GALOPP_HD uint32_t uniform_index(uint32_t bits, uint32_t n) {
  return static_cast<uint32_t>((static_cast<uint64_t>(bits) * n) >> 32);
}

// Uniform float in (0, 1): 24 bits, centred so that log() never sees 0.
GALOPP_HD float uniform_open01(uint32_t bits) { return (static_cast<float>(bits >> 8) + 0.5f) * (1.0f / 16777216.0f); }

// Two standard normals by Box-Muller.
GALOPP_HD void box_muller(uint32_t a, uint32_t b, float* n0, float* n1) {
  const float radius = sqrtf(-2.0f * logf(uniform_open01(a)));
  const float theta = 6.283185307179586f * uniform_open01(b);
  *n0 = radius * cosf(theta);
  *n1 = radius * sinf(theta);
}

// Index of the lowest set bit of x != 0.
GALOPP_HD int lowest_bit(uint32_t x) {
#if defined(__CUDA_ARCH__)
  return __ffs(x) - 1;
#else
  return __builtin_ctz(x);
#endif
}

GALOPP_HD int popcount32(uint32_t x) {
#if defined(__CUDA_ARCH__)
  return __popc(x);
#else
  return __builtin_popcount(x);
#endif
}

// ---------------------------------------------------------------------------------------
// Movement (SPEC 2)
// ---------------------------------------------------------------------------------------
GALOPP_HD void action_delta(int action, int* dr, int* dc) {
  *dr = (action == 1) ? -1 : (action == 2) ? 1 : 0;
  *dc = (action == 3) ? -1 : (action == 4) ? 1 : 0;
}

GALOPP_HD bool is_valid_action(int32_t action) { return action >= 0 && action < kNumActions; }

GALOPP_HD bool is_free(const uint8_t* obstacles, int H, int W, int r, int c) {
  return r >= 0 && r < H && c >= 0 && c < W && obstacles[r * W + c] == 0;
}

// The cell an agent at (r, c) reaches with `action`: blocked moves stay.
GALOPP_HD void moved_cell(const uint8_t* obstacles, int H, int W, int action, int r, int c, int* nr, int* nc) {
  int dr, dc;
  action_delta(action, &dr, &dc);
  if (is_free(obstacles, H, W, r + dr, c + dc)) {
    *nr = r + dr;
    *nc = c + dc;
  } else {
    *nr = r;
    *nc = c;
  }
}

// ---------------------------------------------------------------------------------------
// Communication graph and localization (SPEC 3). pos is [N, 2] int32 (row, col).
// ---------------------------------------------------------------------------------------
GALOPP_HD bool in_comm_range(int ri, int ci, int rj, int cj, int rho2) {
  const int dr = ri - rj, dc = ci - cj;
  return dr * dr + dc * dc <= rho2;
}

// Bitmask of the agents adjacent to agent i (no self loop).
GALOPP_HD uint32_t adjacency_row(const int32_t* pos, int N, int i, int rho2) {
  uint32_t row = 0;
  for (int j = 0; j < N; ++j) {
    if (j != i && in_comm_range(pos[2 * i], pos[2 * i + 1], pos[2 * j], pos[2 * j + 1], rho2)) {
      row |= 1u << j;
    }
  }
  return row;
}

// Connected component (bitmask) containing agent i, by frontier expansion over bitmasks.
GALOPP_HD uint32_t component_of(const uint32_t* adj_rows, int N, int i) {
  uint32_t comp = 1u << i, frontier = comp;
  while (frontier) {
    uint32_t next = 0;
    for (int j = 0; j < N; ++j) {
      if (frontier & (1u << j)) next |= adj_rows[j];
    }
    frontier = next & ~comp;
    comp |= next;
  }
  return comp;
}

// Bitmask of localized agents: anchors, and every agent whose component holds an anchor.
GALOPP_HD uint32_t localized_mask(const int32_t* pos, int N, uint32_t anchor_mask, int rho2) {
  uint32_t adj[kMaxAgents];
  for (int i = 0; i < N; ++i) adj[i] = adjacency_row(pos, N, i, rho2);
  uint32_t loc = 0;
  for (int i = 0; i < N; ++i) {
    if (anchor_mask & (1u << i)) loc |= component_of(adj, N, i);
  }
  return loc;
}

// ---------------------------------------------------------------------------------------
// Kalman filter of an auxiliary (SPEC 4). mu [2], S [4] row-major 2x2, u = displacement.
// eps ~ N(0, 0.5 I) process noise, delta ~ N(0, 1e-4 I) measurement noise (already scaled).
// ---------------------------------------------------------------------------------------
constexpr float kProcessVar = 0.5f;
constexpr float kMeasureVar = 1e-4f;

GALOPP_HD void kalman_step(float* mu, float* S, int ur, int uc, bool localized, int true_r, int true_c, float eps_r,
                           float eps_c, float delta_r, float delta_c) {
  const float mb0 = mu[0] + static_cast<float>(ur) + eps_r;
  const float mb1 = mu[1] + static_cast<float>(uc) + eps_c;
  const float b00 = S[0] + kProcessVar, b01 = S[1], b10 = S[2], b11 = S[3] + kProcessVar;
  if (!localized) {
    mu[0] = mb0;
    mu[1] = mb1;
    S[0] = b00;
    S[1] = b01;
    S[2] = b10;
    S[3] = b11;
    return;
  }
  // A = Sigma_bar + Q, Ainv = A^-1.
  const float a00 = b00 + kMeasureVar, a01 = b01, a10 = b10, a11 = b11 + kMeasureVar;
  const float inv_det = 1.0f / (a00 * a11 - a01 * a10);
  const float i00 = a11 * inv_det, i01 = -a01 * inv_det, i10 = -a10 * inv_det, i11 = a00 * inv_det;
  // K = Sigma_bar Ainv.
  const float k00 = b00 * i00 + b01 * i10, k01 = b00 * i01 + b01 * i11;
  const float k10 = b10 * i00 + b11 * i10, k11 = b10 * i01 + b11 * i11;
  const float z0 = static_cast<float>(true_r) + delta_r - mb0;
  const float z1 = static_cast<float>(true_c) + delta_c - mb1;
  mu[0] = mb0 + k00 * z0 + k01 * z1;
  mu[1] = mb1 + k10 * z0 + k11 * z1;
  // Sigma = Q Ainv Sigma_bar (SPEC 4: the cancellation-free form of (I - K) Sigma_bar).
  const float q00 = kMeasureVar * i00, q01 = kMeasureVar * i01;
  const float q10 = kMeasureVar * i10, q11 = kMeasureVar * i11;
  S[0] = q00 * b00 + q01 * b10;
  S[1] = q00 * b01 + q01 * b11;
  S[2] = q10 * b00 + q11 * b10;
  S[3] = q10 * b01 + q11 * b11;
}

// ---------------------------------------------------------------------------------------
// Sensing (SPEC 5): integer Bresenham walk from p to q; q itself never blocks.
// ---------------------------------------------------------------------------------------
GALOPP_HD bool visible(const uint8_t* obstacles, int W, int pr, int pc, int qr, int qc) {
  const int dr = qr > pr ? qr - pr : pr - qr;
  const int dc = qc > pc ? qc - pc : pc - qc;
  const int sr = (qr > pr) - (qr < pr), sc = (qc > pc) - (qc < pc);
  int err = dc - dr, r = pr, c = pc;
  while (r != qr || c != qc) {
    const int e2 = 2 * err;
    if (e2 > -dr) {
      err -= dr;
      c += sc;
    }
    if (e2 < dc) {
      err += dc;
      r += sr;
    }
    if ((r != qr || c != qc) && obstacles[r * W + c]) return false;
  }
  return true;
}

GALOPP_HD bool in_fov(const uint8_t* obstacles, int H, int W, int l, bool line_of_sight, int pr, int pc, int qr,
                      int qc) {
  const int dr = qr - pr, dc = qc - pc;
  if (dr < -l || dr > l || dc < -l || dc > l) return false;
  if (!is_free(obstacles, H, W, qr, qc)) return false;
  return !line_of_sight || visible(obstacles, W, pr, pc, qr, qc);
}

// FOV table: for every cell p of a map, a bitmask over the g x g window centred on p, bit
// k = (dr + l) * g + (dc + l) set iff in_fov(p, p + (dr, dc)). Built once per map on the
// host from in_fov (so the rule stays in one place); steps and GS read bits from it.
GALOPP_HD int fov_words(int window) { return (window * window + 31) / 32; }

GALOPP_HD void fov_mask(const uint8_t* obstacles, int H, int W, int l, bool line_of_sight, int pr, int pc,
                        uint32_t* mask) {
  const int g = 2 * l + 1;
  for (int w = 0; w < fov_words(g); ++w) mask[w] = 0;
  for (int dr = -l; dr <= l; ++dr) {
    for (int dc = -l; dc <= l; ++dc) {
      if (in_fov(obstacles, H, W, l, line_of_sight, pr, pc, pr + dr, pc + dc)) {
        const int k = (dr + l) * g + (dc + l);
        mask[k >> 5] |= 1u << (k & 31);
      }
    }
  }
}

// Whether q = p + (dr, dc) is in FOV(p), from p's row of the FOV table.
GALOPP_HD bool fov_test(const uint32_t* mask, int l, int dr, int dc) {
  if (dr < -l || dr > l || dc < -l || dc > l) return false;
  const int k = (dr + l) * (2 * l + 1) + (dc + l);
  return (mask[k >> 5] >> (k & 31)) & 1u;
}

// ---------------------------------------------------------------------------------------
// Penalty maps (SPEC 6, 7.4, 7.5) and staleness (SPEC 8)
// ---------------------------------------------------------------------------------------
GALOPP_HD float decayed(float m, float decay, float rmax) {
  const float v = m - decay;
  return v > -rmax ? v : -rmax;
}

// Normalized staleness of a free cell: +0.0 for a fresh cell, never -0.0.
GALOPP_HD float staleness(float m, float rmax) { return (0.0f - m) / rmax; }

constexpr float kBlockedValue = -1.0f;  // obstacle or outside-grid observation value

// ---------------------------------------------------------------------------------------
// INTER_AREA resize (SPEC 8, channel 1): cv::resize(..., INTER_AREA) for downscaling,
// src size s -> dst size d (d <= s). Each destination index takes a few source indices with
// weights; the 2D value is sum_y wy * sum_x wx * src(y, x), as OpenCV's resizeArea does.
// The tap table is computed once on the host (area_taps) and read by every backend.
// ---------------------------------------------------------------------------------------
struct AreaTap {
  int32_t src;
  float weight;
};

// Upper bound of the taps a destination index can take when shrinking s -> d.
inline int area_tap_bound(int s, int d) {
  const double scale = static_cast<double>(s) / d;
  return static_cast<int>(std::ceil(scale)) + 1;
}

// Fills taps[d * max_taps] (unused taps: weight 0, src 0) and returns the most taps any
// destination index uses. Mirrors OpenCV's computeResizeAreaTab: partial cells at both ends
// weighted by their covered fraction, normalized by the cell width; the integer-scale path
// (resizeAreaFast) gives the same weights 1/scale.
inline int area_taps(int s, int d, int max_taps, AreaTap* taps) {
  int used = 0;
  const double scale = static_cast<double>(s) / d;
  for (int i = 0; i < d * max_taps; ++i) taps[i] = AreaTap{0, 0.0f};
  for (int dx = 0; dx < d; ++dx) {
    AreaTap* out = taps + dx * max_taps;
    int k = 0;
    const double fsx1 = dx * scale, fsx2 = fsx1 + scale;
    const double cell_width = std::fmin(scale, s - fsx1);
    const int sx1 = static_cast<int>(std::ceil(fsx1)), sx2 = static_cast<int>(std::floor(fsx2));
    const int sx2c = sx2 < s - 1 ? sx2 : s - 1;
    if (sx1 - fsx1 > 1e-3) {
      out[k++] = AreaTap{sx1 - 1, static_cast<float>((sx1 - fsx1) / cell_width)};
    }
    for (int sx = sx1; sx < sx2; ++sx) out[k++] = AreaTap{sx, static_cast<float>(1.0 / cell_width)};
    if (fsx2 - sx2 > 1e-3) {
      out[k++] = AreaTap{sx2c, static_cast<float>(std::fmin(std::fmin(fsx2 - sx2, 1.0), cell_width) / cell_width)};
    }
    used = k > used ? k : used;
  }
  return used;
}

// The tap table of s -> d with rows of exactly the most taps used (fewer loop trips).
inline int area_tap_table(int s, int d, std::vector<AreaTap>* table) {
  const int bound = area_tap_bound(s, d);
  std::vector<AreaTap> wide(static_cast<size_t>(d) * bound);
  const int used = area_taps(s, d, bound, wide.data());
  table->assign(static_cast<size_t>(d) * used, AreaTap{0, 0.0f});
  for (int i = 0; i < d; ++i) {
    for (int k = 0; k < used; ++k)
      (*table)[static_cast<size_t>(i) * used + k] = wide[static_cast<size_t>(i) * bound + k];
  }
  return used;
}

}  // namespace galopp
