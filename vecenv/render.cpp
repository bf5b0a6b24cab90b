#include "vecenv/render.h"

#include <cmath>

#include "common/errors.h"

namespace galopp {

torch::Tensor render_env(const VecEnv& env, int e, int scale) {
  if (e < 0 || e >= env.num_envs()) {
    throw ValueError("render: env_index " + std::to_string(e) + " not in [0, " + std::to_string(env.num_envs()) + ")");
  }
  if (scale < 1 || scale > 64) throw ValueError("render: scale " + std::to_string(scale) + " not in [1, 64]");
  const EnvDims& d = env.dims();
  const int H = d.height, W = d.width, N = d.num_agents, l = d.sensing_range;
  const auto penalty = env.buffer(Buffer::kPenalty)[e].cpu().contiguous();
  const auto pos = env.buffer(Buffer::kPosition)[e].cpu().contiguous();
  const auto loc = env.buffer(Buffer::kLocalized)[e].cpu().contiguous();
  const auto adj = env.buffer(Buffer::kAdjacency)[e].cpu().contiguous();
  const int map = env.buffer(Buffer::kMapId)[e].item<int>();
  const uint8_t* obst = env.pool().obstacles.data() + static_cast<size_t>(map) * H * W;
  const uint32_t* fov = env.pool().fov.data();
  const int words = fov_words(d.window);
  const float* R = penalty.data_ptr<float>();
  const int32_t* p = pos.data_ptr<int32_t>();
  auto img = torch::zeros({H * scale, W * scale, 3}, torch::kUInt8);
  auto px = img.accessor<uint8_t, 3>();
  auto fill = [&](int y0, int x0, int y1, int x1, int r, int g, int b) {
    for (int y = std::max(0, y0); y < std::min(H * scale, y1); ++y) {
      for (int x = std::max(0, x0); x < std::min(W * scale, x1); ++x) {
        px[y][x][0] = r;
        px[y][x][1] = g;
        px[y][x][2] = b;
      }
    }
  };
  for (int r = 0; r < H; ++r) {
    for (int c = 0; c < W; ++c) {
      int cr = 0, cg = 0, cb = 0;
      if (!obst[r * W + c]) {
        const float s = staleness(R[r * W + c], d.rmax);  // 0 fresh .. 1 stale
        bool seen = false;
        for (int i = 0; i < N && !seen; ++i) {
          const uint32_t* mask = fov + (static_cast<size_t>(map) * H * W + p[2 * i] * W + p[2 * i + 1]) * words;
          seen = loc[i].item<uint8_t>() && fov_test(mask, l, r - p[2 * i], c - p[2 * i + 1]);
        }
        cr = static_cast<int>(255 - 115 * s);
        cg = cb = static_cast<int>(255 * (1 - s));
        if (seen) cb = std::min(255, cb + 40), cr = std::max(0, cr - 30);
      }
      fill(r * scale, c * scale, (r + 1) * scale, (c + 1) * scale, cr, cg, cb);
    }
  }
  // Links between adjacent agents, then agents on top.
  for (int i = 0; i < N; ++i) {
    for (int j = i + 1; j < N; ++j) {
      if (!adj[i][j].item<uint8_t>()) continue;
      const double y0 = (p[2 * i] + 0.5) * scale, x0 = (p[2 * i + 1] + 0.5) * scale;
      const double y1 = (p[2 * j] + 0.5) * scale, x1 = (p[2 * j + 1] + 0.5) * scale;
      const int steps = static_cast<int>(std::hypot(y1 - y0, x1 - x0)) + 1;
      for (int k = 0; k <= steps; ++k) {
        const int y = static_cast<int>(y0 + (y1 - y0) * k / steps), x = static_cast<int>(x0 + (x1 - x0) * k / steps);
        fill(y, x, y + 1, x + 1, 120, 120, 120);
      }
    }
  }
  const int m = std::max(1, scale / 5);
  for (int i = 0; i < N; ++i) {
    const int y = p[2 * i] * scale, x = p[2 * i + 1] * scale;
    if (i < d.num_anchors) {
      fill(y + m, x + m, y + scale - m, x + scale - m, 30, 60, 220);
    } else if (loc[i].item<uint8_t>()) {
      fill(y + m, x + m, y + scale - m, x + scale - m, 20, 170, 60);
    } else {
      fill(y + m, x + m, y + scale - m, x + scale - m, 250, 140, 0);
    }
  }
  return img;
}

}  // namespace galopp
