// A trained network as an evaluation policy (vecenv/evaluate.h's PolicyFn).
#pragma once

#include "train/networks.h"
#include "vecenv/evaluate.h"

namespace galopp {

// The most probable action (argmax, the paper's) or one sampled with the env's policy
// noise (so the same seed gives the same sampled episodes).
PolicyFn learned_policy(GaloppNet net, bool sampled);

}  // namespace galopp
