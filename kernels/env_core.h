// One environment's step, reset and observation, written once over an execution policy.
//
// `Par` is how the items of one phase run: on the CPU a serial loop (SerialPar), on the GPU
// the threads of the block that owns the environment (BlockPar in kernels/cuda/). Items of
// one phase are independent; par.sync() separates phases. All state lives in the caller's
// buffers (EnvPtrs): batch-major, struct-of-arrays, allocated once.
#pragma once

#include "kernels/rules.h"

namespace galopp {

enum MapSharing : int32_t { kDecentralized = 0, kCentralized = 1 };
enum SpawnMode : int32_t { kSpawnConnected = 0, kSpawnUniform = 1 };

// Per-episode statistics (SPEC 13), [E, kNumStats] float64.
enum Stat : int32_t {
  kStatReturn = 0,          // sum of rewards
  kStatDisconnected = 1,    // running: unlocalized auxiliary-steps; final: percentage
  kStatMeanStaleness = 2,   // running: sum over steps of mean -R over free cells; final: mean
  kStatFreshFraction = 3,   // running: sum over steps of fraction R == 0; final: mean
  kStatWorstStaleness = 4,  // max over steps and cells of -R
  kStatLength = 5,          // steps in the episode
  kNumStats = 6,
};

// Sizes and constants of a batch; passed by value to every kernel.
struct EnvDims {
  int32_t num_envs = 0;     // E
  int32_t num_agents = 0;   // N
  int32_t num_anchors = 0;  // K: agents 0..K-1
  int32_t height = 0, width = 0;
  int32_t sensing_range = 0;   // l
  int32_t window = 0;          // g = 2l + 1
  int32_t rho2 = 0;            // rho^2, compared with squared cell distances
  int32_t episode_length = 0;  // T
  int32_t pool_size = 0;       // P
  int32_t max_taps_r = 0, max_taps_c = 0;
  int32_t map_sharing = kDecentralized;
  int32_t spawn = kSpawnConnected;
  int32_t line_of_sight = 1;
  int32_t env_offset = 0;  // global index of env 0 (data-parallel shards): random streams
                           // are addressed by the global index
  // > 0: env e draws the random stream of env e % stream_envs (the planner's copies of each
  // env, vecenv/planner.h); 0: its own.
  int32_t stream_envs = 0;
  float rmax = 400.0f;
  uint64_t seed = 0;

  GALOPP_HD int cells() const { return height * width; }
  GALOPP_HD int obs_size() const { return 2 * window * window; }
  GALOPP_HD uint32_t agent_mask() const { return num_agents >= 32 ? 0xFFFFFFFFu : ((1u << num_agents) - 1u); }
  GALOPP_HD uint32_t anchor_mask() const { return num_anchors >= 32 ? 0xFFFFFFFFu : ((1u << num_anchors) - 1u); }
};

// Raw pointers to every buffer. Shapes are written next to each; E = num_envs, N = agents,
// P = pool size, C = H * W cells, g = window.
struct EnvPtrs {
  // Map pool, read only.
  const uint8_t* pool_obstacles = nullptr;   // [P, H, W] 1 = obstacle
  const float* pool_decay = nullptr;         // [P, H, W] Delta > 0 on free cells
  const int32_t* pool_free_cells = nullptr;  // [P, C] row-major indices of free cells, padded
  const int32_t* pool_free_count = nullptr;  // [P]
  const uint32_t* pool_fov = nullptr;        // [P, C, fov_words(g)] FOV table (rules.h)
  const AreaTap* taps_r = nullptr;           // [g, max_taps_r] mini-map rows
  const AreaTap* taps_c = nullptr;           // [g, max_taps_c] mini-map columns
  // Input.
  const int32_t* actions = nullptr;  // [E, N]
  // Internal state.
  float* penalty = nullptr;     // [E, H, W] ground truth R
  float* agent_maps = nullptr;  // [E, N, H, W] M_i
  int32_t* map_id = nullptr;    // [E] pool index of the current episode's map
  int32_t* episode = nullptr;   // [E] episode counter (random stream address)
  double* running = nullptr;    // [E, kNumStats] statistics of the running episode
  // Exported every step.
  float* obs = nullptr;          // [E, N, 2, g, g]
  float* state = nullptr;        // [E, N, 6] Kalman mean and covariance (the filter's storage)
  uint8_t* adjacency = nullptr;  // [E, N, N]
  uint8_t* localized = nullptr;  // [E, N]
  uint8_t* is_anchor = nullptr;  // [E, N]
  int32_t* position = nullptr;   // [E, N, 2]
  float* reward = nullptr;       // [E]
  uint8_t* done = nullptr;       // [E]
  int32_t* t = nullptr;          // [E]
  // Kept when an episode finishes (valid where done == 1).
  float* final_obs = nullptr;          // [E, N, 2, g, g]
  float* final_state = nullptr;        // [E, N, 6]
  uint8_t* final_adjacency = nullptr;  // [E, N, N]
  uint8_t* final_localized = nullptr;  // [E, N]
  double* episode_stats = nullptr;     // [E, kNumStats] of the last finished episode
  int32_t* episodes_done = nullptr;    // [E] finished episodes
};

// Scratch of one environment for one step: shared memory on the GPU, the stack on the CPU.
struct EnvScratch {
  int32_t old_pos[2 * kMaxAgents];
  uint32_t adj[kMaxAgents];         // adjacency rows (bitmasks)
  int32_t taken[kMaxAgents];        // spawning: free-list indices taken so far, sorted
  uint32_t comp[kMaxAgents];        // bitmask of each agent's connected component
  uint32_t localized;               // bitmask
  uint32_t leaders;                 // agents that are the lowest index of their component
  const uint32_t* fov[kMaxAgents];  // each agent's row of the FOV table
  int32_t bad_action;               // -1, or the first agent with an invalid action
  int32_t done;
  double reward;
  double fresh_cells;
  float min_penalty;
};

// Serial execution of a phase (the CPU backend, and single-thread sections on the GPU).
struct SerialPar {
  template <class F>
  GALOPP_HD void loop(int n, F&& f) const {
    for (int i = 0; i < n; ++i) f(i);
  }
  // Items (o, i) for o < n_outer, i < n_inner: nested loops, no index division.
  template <class F>
  GALOPP_HD void loop2(int n_outer, int n_inner, F&& f) const {
    for (int o = 0; o < n_outer; ++o) {
      for (int i = 0; i < n_inner; ++i) f(o, i);
    }
  }
  GALOPP_HD void sync() const {}
  GALOPP_HD bool leader() const { return true; }
  // Reduction of per-item partial sums: serial, so the partials are already the totals.
  GALOPP_HD void reduce(EnvScratch&, double, double, float) const {}
  // No staging buffer for observation images: observations read the maps.
  GALOPP_HD float* image() const { return nullptr; }
  static constexpr bool kSerialReduce = true;
};

// ---------------------------------------------------------------------------------------
// Views of one environment inside the batch.
// ---------------------------------------------------------------------------------------
struct EnvView {
  const EnvDims& d;
  const EnvPtrs& p;
  int e;

  GALOPP_HD const uint8_t* obstacles() const {
    return p.pool_obstacles + static_cast<int64_t>(p.map_id[e]) * d.cells();
  }
  // Row of the FOV table for an agent standing on (r, c).
  GALOPP_HD const uint32_t* fov(int r, int c) const {
    const int words = fov_words(d.window);
    return p.pool_fov + (static_cast<int64_t>(p.map_id[e]) * d.cells() + r * d.width + c) * words;
  }
  GALOPP_HD const float* decay() const { return p.pool_decay + static_cast<int64_t>(p.map_id[e]) * d.cells(); }
  GALOPP_HD float* penalty() const { return p.penalty + static_cast<int64_t>(e) * d.cells(); }
  GALOPP_HD float* agent_map(int i) const {
    return p.agent_maps + (static_cast<int64_t>(e) * d.num_agents + i) * d.cells();
  }
  GALOPP_HD int32_t* pos() const { return p.position + static_cast<int64_t>(e) * d.num_agents * 2; }
  GALOPP_HD float* state() const { return p.state + static_cast<int64_t>(e) * d.num_agents * kStateDim; }
  GALOPP_HD const int32_t* actions() const { return p.actions + static_cast<int64_t>(e) * d.num_agents; }
  GALOPP_HD uint8_t* adjacency() const { return p.adjacency + static_cast<int64_t>(e) * d.num_agents * d.num_agents; }
  GALOPP_HD uint8_t* localized() const { return p.localized + static_cast<int64_t>(e) * d.num_agents; }
  GALOPP_HD double* running() const { return p.running + static_cast<int64_t>(e) * kNumStats; }
  // Steps taken in the running episode. After an auto-reset t and done still describe the
  // finished step (SPEC 7.8), while the new episode has taken none.
  GALOPP_HD int elapsed() const { return p.done[e] ? 0 : p.t[e]; }
  // This env's random stream at (its episode, step, agent, purpose) (SPEC 11).
  GALOPP_HD U4 bits(uint32_t step, uint32_t agent, uint32_t purpose) const {
    const int stream_env = d.stream_envs > 0 ? e % d.stream_envs : e;
    return random_bits(d.seed, static_cast<uint32_t>(stream_env + d.env_offset), static_cast<uint32_t>(p.episode[e]),
                       step, agent, purpose);
  }
};

// ---------------------------------------------------------------------------------------
// Observations (SPEC 8) into obs [N, 2, g, g] and nothing else.
// ---------------------------------------------------------------------------------------
GALOPP_HD float map_image_value(const EnvView& v, const uint8_t* obst, const float* m, int r, int c) {
  return obst[r * v.d.width + c] ? kBlockedValue : staleness(m[r * v.d.width + c], v.d.rmax);
}

// One pixel of one agent's observation: row = (agent * 2 + channel) * g + y, column x. The
// image values come from `img` [N, C] when the step staged them (GPU shared memory), else
// from the agent maps and obstacles; both give the same floats.
GALOPP_HD void observation_item(const EnvView& v, const uint8_t* obst, const float* img, float* obs, int row, int x) {
  const EnvDims& d = v.d;
  const int g = d.window;
  const int agent = row / (2 * g), channel = (row / g) % 2, y = row % g;
  const int item = row * g + x;
  const float* m = v.agent_map(agent);
  const float* im = img ? img + agent * d.cells() : nullptr;
  auto image = [&](int r, int c) { return im ? im[r * d.width + c] : map_image_value(v, obst, m, r, c); };
  float value;
  if (channel == 0) {
    const int r = v.pos()[2 * agent] - d.sensing_range + y;
    const int c = v.pos()[2 * agent + 1] - d.sensing_range + x;
    const bool inside = r >= 0 && r < d.height && c >= 0 && c < d.width;
    value = inside ? image(r, c) : kBlockedValue;
  } else {
    const AreaTap* ty = v.p.taps_r + y * d.max_taps_r;
    const AreaTap* tx = v.p.taps_c + x * d.max_taps_c;
    value = 0.0f;
    for (int a = 0; a < d.max_taps_r; ++a) {
      if (ty[a].weight == 0.0f) continue;
      float row = 0.0f;
      for (int b = 0; b < d.max_taps_c; ++b) {
        if (tx[b].weight == 0.0f) continue;
        row += tx[b].weight * image(ty[a].src, tx[b].src);
      }
      value += ty[a].weight * row;
    }
  }
  obs[item] = value;
}

template <class Par>
GALOPP_HD void write_observations(const Par& par, const EnvView& v, float* obs_env, const float* img = nullptr) {
  const uint8_t* obst = v.obstacles();
  par.loop2(v.d.num_agents * 2 * v.d.window, v.d.window,
            [&](int row, int x) { observation_item(v, obst, img, obs_env, row, x); });
}

// Gumbel noise for sampling a learned policy, from the env's own random stream: value
// item = agent * 5 + action of [N, 5]. Counter-based, so a sampled rollout is the same
// whatever the number of processes or threads that step the envs.
GALOPP_HD float policy_noise(const EnvView& v, int item) {
  const int agent = item / kNumActions, action = item % kNumActions;
  const U4 b = v.bits(v.elapsed(), 2 * agent + (action >> 2), kPurposePolicy);
  const uint32_t words[4] = {b.x, b.y, b.z, b.w};
  return -logf(-logf(uniform_open01(words[action & 3])));
}

// ---------------------------------------------------------------------------------------
// Reset and spawning (SPEC 10). The leader places agents; all clear maps and filters.
// ---------------------------------------------------------------------------------------

// The j-th free cell not yet taken. taken[] holds free-list indices, sorted ascending.
GALOPP_HD int pick_untaken(int j, const int32_t* taken, int num_taken) {
  for (int k = 0; k < num_taken; ++k) {
    if (taken[k] <= j) ++j;
  }
  return j;
}

GALOPP_HD void spawn_agents(const EnvView& v, EnvScratch& s) {
  const EnvDims& d = v.d;
  const int e = v.e;
  int map = 0;
  if (d.pool_size > 1) {
    map = static_cast<int>(uniform_index(v.bits(0, 0, kPurposeMapPick).x, d.pool_size));
  }
  v.p.map_id[e] = map;
  const int32_t* free_cells = v.p.pool_free_cells + static_cast<int64_t>(map) * d.cells();
  const int num_free = v.p.pool_free_count[map];
  int32_t* taken = s.taken;
  int num_taken = 0;
  int32_t* pos = v.pos();
  for (int i = 0; i < d.num_agents; ++i) {
    const bool constrained = i >= d.num_anchors && d.spawn == kSpawnConnected;
    const int attempts = constrained ? 64 : 1;
    int chosen = -1;
    for (int a = 0; a < attempts && chosen < 0; ++a) {
      const uint32_t bits = v.bits(a, i, kPurposeSpawn).x;
      const int j = pick_untaken(static_cast<int>(uniform_index(bits, num_free - num_taken)), taken, num_taken);
      const int cell = free_cells[j];
      bool ok = !constrained;
      for (int k = 0; k < i && !ok; ++k) {
        ok = in_comm_range(cell / d.width, cell % d.width, pos[2 * k], pos[2 * k + 1], d.rho2);
      }
      if (ok) {
        chosen = cell;
        int k = num_taken++;  // insert j keeping taken[] sorted
        while (k > 0 && taken[k - 1] > j) {
          taken[k] = taken[k - 1];
          --k;
        }
        taken[k] = j;
      }
    }
    if (chosen < 0) {  // no draw landed within rho: start on the first anchor's cell
      pos[2 * i] = pos[0];
      pos[2 * i + 1] = pos[1];
    } else {
      pos[2 * i] = chosen / d.width;
      pos[2 * i + 1] = chosen % d.width;
    }
  }
}

// Graph, localization and exported flags from the current positions (SPEC 3).
GALOPP_HD void compute_graph(const EnvView& v, EnvScratch& s) {
  const EnvDims& d = v.d;
  const int N = d.num_agents;
  uint32_t* adj = s.adj;
  for (int i = 0; i < N; ++i) adj[i] = adjacency_row(v.pos(), N, i, d.rho2);
  s.localized = 0;
  s.leaders = 0;
  for (int i = 0; i < N; ++i) {
    s.fov[i] = v.fov(v.pos()[2 * i], v.pos()[2 * i + 1]);
    s.comp[i] = component_of(adj, N, i);
    if ((s.comp[i] & ((1u << i) - 1u)) == 0) s.leaders |= 1u << i;
    if (s.comp[i] & d.anchor_mask()) s.localized |= 1u << i;
  }
  uint8_t* a = v.adjacency();
  for (int i = 0; i < N; ++i) {
    for (int j = 0; j < N; ++j) a[i * N + j] = (adj[i] >> j) & 1u;
    v.localized()[i] = (s.localized >> i) & 1u;
  }
}

// Starts episode p.episode[e]. An explicit reset also clears t, reward and done; an
// auto-reset leaves them describing the step that finished.
template <class Par>
GALOPP_HD void reset_env(const Par& par, const EnvView& v, EnvScratch& s, bool explicit_reset) {
  const EnvDims& d = v.d;
  if (par.leader()) {
    spawn_agents(v, s);
    compute_graph(v, s);
    if (explicit_reset) {
      v.p.t[v.e] = 0;
      v.p.reward[v.e] = 0.0f;
      v.p.done[v.e] = 0;
    }
    for (int k = 0; k < kNumStats; ++k) v.running()[k] = 0.0;
  }
  par.sync();
  const int C = d.cells();
  par.loop((d.num_agents + 1) * C, [&](int item) {
    if (item < C) {
      v.penalty()[item] = 0.0f;
    } else {
      v.agent_map(0)[item - C] = 0.0f;  // maps of all agents are contiguous after agent 0
    }
  });
  par.loop(d.num_agents, [&](int i) {
    float* st = v.state() + i * kStateDim;
    st[0] = static_cast<float>(v.pos()[2 * i]);
    st[1] = static_cast<float>(v.pos()[2 * i + 1]);
    st[2] = st[3] = st[4] = st[5] = 0.0f;
    v.p.is_anchor[v.e * d.num_agents + i] = i < d.num_anchors;
  });
  par.sync();
  write_observations(par, v, v.p.obs + static_cast<int64_t>(v.e) * d.num_agents * d.obs_size());
  par.sync();
}

// ---------------------------------------------------------------------------------------
// One step (SPEC 7). Returns false (and changes nothing) when an action is invalid.
// ---------------------------------------------------------------------------------------

// Phases 4-6 for one cell: decay, FOV reset, merge within components, reward partials.
// With img [N, C], also stages each agent's observation image value of the cell.
GALOPP_HD void update_cell(const EnvView& v, const EnvScratch& s, const uint8_t* obst, const float* decay, float* img,
                           int r, int c, double* reward, double* fresh, float* min_penalty) {
  const EnvDims& d = v.d;
  const int cell = r * d.width + c;
  const int N = d.num_agents;
  const int64_t C = d.cells();
  if (obst[cell]) {  // obstacles carry no penalty, stay 0 in every map
    if (img) {
      for (int i = 0; i < N; ++i) img[i * C + cell] = kBlockedValue;
    }
    return;
  }
  const int32_t* pos = v.pos();
  uint32_t seen = 0;
  for (int i = 0; i < N; ++i) {
    if (((s.localized >> i) & 1u) && fov_test(s.fov[i], d.sensing_range, r - pos[2 * i], c - pos[2 * i + 1])) {
      seen |= 1u << i;
    }
  }
  const float delta = decay[cell];
  float* R = v.penalty();
  const float rn = seen ? 0.0f : decayed(R[cell], delta, d.rmax);
  R[cell] = rn;
  float* m0 = v.agent_map(0) + cell;
  if (d.map_sharing == kCentralized) {
    for (int i = 0; i < N; ++i) m0[i * C] = rn;
    if (img) {
      const float value = staleness(rn, d.rmax);
      for (int i = 0; i < N; ++i) img[i * C + cell] = value;
    }
  } else {
    // Each component (listed by its lowest agent, the leader) takes the max of its members'
    // decayed values; components are disjoint, so every M_i is read once, then written. No
    // per-agent array: it would live in local memory on the GPU.
    for (uint32_t leaders = s.leaders; leaders; leaders &= leaders - 1) {
      const uint32_t comp = s.comp[lowest_bit(leaders)];
      float mx = -d.rmax;
      for (uint32_t b = comp; b; b &= b - 1) {
        const int j = lowest_bit(b);
        const float mj = ((seen >> j) & 1u) ? 0.0f : decayed(m0[j * C], delta, d.rmax);
        mx = mj > mx ? mj : mx;
      }
      for (uint32_t b = comp; b; b &= b - 1) m0[lowest_bit(b) * C] = mx;
      if (img) {
        const float value = staleness(mx, d.rmax);
        for (uint32_t b = comp; b; b &= b - 1) img[lowest_bit(b) * C + cell] = value;
      }
    }
  }
  *reward += rn;
  *fresh += rn == 0.0f ? 1.0 : 0.0;
  *min_penalty = rn < *min_penalty ? rn : *min_penalty;
}

template <class Par>
GALOPP_HD bool step_env(const Par& par, const EnvView& v, EnvScratch& s) {
  const EnvDims& d = v.d;
  const int N = d.num_agents;
  const uint8_t* obst = v.obstacles();
  const int32_t* act = v.actions();
  int32_t* pos = v.pos();
  float* img = par.image();  // staged observation images, or nullptr

  // --- validate, then 1. move ---
  if (par.leader()) {
    s.bad_action = -1;
    for (int i = N - 1; i >= 0; --i) {
      if (!is_valid_action(act[i])) s.bad_action = i;
    }
  }
  par.sync();
  if (s.bad_action >= 0) return false;
  par.loop(N, [&](int i) {
    s.old_pos[2 * i] = pos[2 * i];
    s.old_pos[2 * i + 1] = pos[2 * i + 1];
    moved_cell(obst, d.height, d.width, act[i], pos[2 * i], pos[2 * i + 1], &pos[2 * i], &pos[2 * i + 1]);
  });
  par.sync();

  // --- 2. graph and localization ---
  const int t = v.elapsed();
  par.sync();
  if (par.leader()) {
    compute_graph(v, s);
    s.reward = 0.0;
    s.fresh_cells = 0.0;
    s.min_penalty = 0.0f;
  }
  par.sync();

  // --- 3. Kalman filter ---
  par.loop(N, [&](int i) {
    float* st = v.state() + i * kStateDim;
    if (i < d.num_anchors) {
      st[0] = static_cast<float>(pos[2 * i]);
      st[1] = static_cast<float>(pos[2 * i + 1]);
      st[2] = st[3] = st[4] = st[5] = 0.0f;
      return;
    }
    const U4 bits = v.bits(t, i, kPurposeKalman);
    float e0, e1, z0, z1;
    box_muller(bits.x, bits.y, &e0, &e1);
    box_muller(bits.z, bits.w, &z0, &z1);
    const float sp = sqrtf(kProcessVar), sm = sqrtf(kMeasureVar);
    kalman_step(st, st + 2, pos[2 * i] - s.old_pos[2 * i], pos[2 * i + 1] - s.old_pos[2 * i + 1],
                (s.localized >> i) & 1u, pos[2 * i], pos[2 * i + 1], sp * e0, sp * e1, sm * z0, sm * z1);
  });

  // --- 4-6. ground truth, agent maps, merge, reward ---
  {
    const float* decay = v.decay();
    double reward = 0.0, fresh = 0.0;
    float min_penalty = 0.0f;
    par.loop2(d.height, d.width,
              [&](int r, int c) { update_cell(v, s, obst, decay, img, r, c, &reward, &fresh, &min_penalty); });
    if constexpr (Par::kSerialReduce) {
      s.reward = reward;
      s.fresh_cells = fresh;
      s.min_penalty = min_penalty;
    } else {
      par.reduce(s, reward, fresh, min_penalty);
    }
  }
  par.sync();

  // --- 7. time, statistics ---
  if (par.leader()) {
    const int e = v.e;
    const int tn = t + 1;
    v.p.t[e] = tn;
    v.p.reward[e] = static_cast<float>(s.reward);
    s.done = tn >= d.episode_length;
    v.p.done[e] = static_cast<uint8_t>(s.done);
    const int free_count = v.p.pool_free_count[v.p.map_id[e]];
    double* run = v.running();
    run[kStatReturn] += s.reward;
    run[kStatDisconnected] += popcount32(~s.localized & ~d.anchor_mask() & d.agent_mask());
    run[kStatMeanStaleness] += -s.reward / free_count;
    run[kStatFreshFraction] += s.fresh_cells / free_count;
    run[kStatWorstStaleness] = run[kStatWorstStaleness] > -s.min_penalty ? run[kStatWorstStaleness] : -s.min_penalty;
    run[kStatLength] = tn;
    if (s.done) {
      double* fin = v.p.episode_stats + static_cast<int64_t>(e) * kNumStats;
      const int aux = N - d.num_anchors;
      fin[kStatReturn] = run[kStatReturn];
      fin[kStatDisconnected] = aux > 0 ? 100.0 * run[kStatDisconnected] / (double(tn) * aux) : 0.0;
      fin[kStatMeanStaleness] = run[kStatMeanStaleness] / tn;
      fin[kStatFreshFraction] = run[kStatFreshFraction] / tn;
      fin[kStatWorstStaleness] = run[kStatWorstStaleness];
      fin[kStatLength] = tn;
      v.p.episodes_done[e] += 1;
    }
  }
  par.sync();

  // --- 8. observations; on done keep the final ones and reset ---
  const int64_t obs_off = static_cast<int64_t>(v.e) * N * d.obs_size();
  if (!s.done) {
    write_observations(par, v, v.p.obs + obs_off, img);
    par.sync();
    return true;
  }
  write_observations(par, v, v.p.final_obs + obs_off, img);
  par.loop(N * kStateDim,
           [&](int k) { v.p.final_state[static_cast<int64_t>(v.e) * N * kStateDim + k] = v.state()[k]; });
  par.loop(N * N, [&](int k) { v.p.final_adjacency[static_cast<int64_t>(v.e) * N * N + k] = v.adjacency()[k]; });
  par.loop(N, [&](int k) { v.p.final_localized[static_cast<int64_t>(v.e) * N + k] = v.localized()[k]; });
  par.sync();
  if (par.leader()) v.p.episode[v.e] += 1;
  par.sync();
  reset_env(par, v, s, /*explicit_reset=*/false);
  return true;
}

}  // namespace galopp
