// Episode renders: one env's ground-truth staleness as an RGB image (no OpenCV needed).
// Free cells shade from white (fresh) to dark red (Rmax), obstacles are black, the FOV of
// each localized agent is tinted, anchors are drawn as blue squares, auxiliaries as green
// (localized) or orange (unlocalized) squares, communication links as gray lines.
#pragma once

#include <torch/torch.h>

#include "vecenv/vec_env.h"

namespace galopp {

// uint8 [H * scale, W * scale, 3] on the CPU.
torch::Tensor render_env(const VecEnv& env, int env_index, int scale = 16);

}  // namespace galopp
