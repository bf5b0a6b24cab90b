// A trained network as an evaluation policy (vecenv/evaluate.h's PolicyFn).
#pragma once

#include "train/networks.h"
#include "vecenv/evaluate.h"

namespace galopp {

// The most probable action (argmax, the paper's) or one sampled with the env's policy
// noise (so the same seed gives the same sampled episodes).
PolicyFn learned_policy(GaloppNet net, bool sampled);

// Each agent's last action as the actors read it (NetShape::last_action): the env's action
// buffer, which holds the actions of the last step, with stay (0) where an episode has just
// started (t == 0 after a reset, or done: the auto-reset's first observation). int32 [E, N].
torch::Tensor last_actions(const VecEnv& env);

}  // namespace galopp
