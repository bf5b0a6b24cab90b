#include "train/learned_policy.h"

#include "common/errors.h"

namespace galopp {

PolicyFn learned_policy(GaloppNet net, bool sampled) {
  return [net, sampled](VecEnv& env) mutable {
    torch::NoGradGuard no_grad;
    if (net->shape().num_agents != env.num_agents() || net->shape().window != env.dims().window) {
      throw ValueError("policy was trained for N = " + std::to_string(net->shape().num_agents) + ", g = " +
                       std::to_string(net->shape().window) + "; the env has N = " + std::to_string(env.num_agents()) +
                       ", g = " + std::to_string(env.dims().window));
    }
    const auto logits = net->policy_logits(env.obs(), env.state(), env.adjacency(),
                                           net->shape().last_action ? last_actions(env) : torch::Tensor());
    if (!sampled) {
      env.actions().copy_(logits.argmax(-1));
      return;
    }
    env.actions().copy_((logits + env.policy_noise()).argmax(-1));
  };
}

torch::Tensor last_actions(const VecEnv& env) {
  const auto started = env.done().to(torch::kBool) | env.buffer(Buffer::kT).eq(0);  // [E]
  return env.actions().masked_fill(started.unsqueeze(-1), 0);
}

}  // namespace galopp
