#include "train/networks.h"

#include <cmath>
#include <string>

#include "vecenv/errors.h"

namespace galopp {

namespace nn = torch::nn;

AgentLinearImpl::AgentLinearImpl(int num_agents, int in, int out) {
  // Same initialization as nn::Linear: U(-1/sqrt(in), 1/sqrt(in)) for weight and bias.
  const double bound = 1.0 / std::sqrt(static_cast<double>(in));
  weight = register_parameter("weight", torch::empty({num_agents, in, out}).uniform_(-bound, bound));
  bias = register_parameter("bias", torch::empty({num_agents, out}).uniform_(-bound, bound));
}

torch::Tensor AgentLinearImpl::forward(const torch::Tensor& x) {
  // [B, N, in] -> [N, B, in] x [N, in, out] -> [N, B, out] -> [B, N, out]
  return torch::bmm(x.transpose(0, 1), weight).transpose(0, 1) + bias;
}

GalopNetImpl::GalopNetImpl(const NetShape& shape) : shape_(shape) {
  // conv1 (k8, s4, p1) must leave at least 2 x 2 for conv2's 4 x 4 kernel over padding 1.
  if (shape.window < 10) {
    throw ValueError("the paper's ConvNet needs a window g >= 10 (sensing_range >= 5); got g = " +
                     std::to_string(shape.window));
  }
  conv1 = register_module("conv1", nn::Conv2d(nn::Conv2dOptions(2, 16, 8).stride(4).padding(1)));
  conv2 = register_module("conv2", nn::Conv2d(nn::Conv2dOptions(16, 32, 4).stride(2).padding(1)));
  conv3 = register_module("conv3", nn::Conv2d(nn::Conv2dOptions(32, 32, 3).stride(1).padding(1)));
  {
    torch::NoGradGuard no_grad;
    const auto probe = torch::zeros({1, 2, shape.window, shape.window});
    embedding_size_ = static_cast<int>(conv3(conv2(conv1(probe))).numel()) + 6;
  }
  const int d = embedding_size_;
  gcn = register_module("gcn", nn::Linear(d, d));
  if (shape.shared_actor) {
    actor1 = register_module("actor1", nn::Linear(d, 500));
    actor2 = register_module("actor2", nn::Linear(500, 256));
    actor3 = register_module("actor3", nn::Linear(256, 5));
  } else {
    agent1 = register_module("agent1", AgentLinear(shape.num_agents, d, 500));
    agent2 = register_module("agent2", AgentLinear(shape.num_agents, 500, 256));
    agent3 = register_module("agent3", AgentLinear(shape.num_agents, 256, 5));
  }
  critic1 = register_module("critic1", nn::Linear(d, 500));
  critic2 = register_module("critic2", nn::Linear(500, 256));
  critic3 = register_module("critic3", nn::Linear(256, 1));
}

torch::Tensor GalopNetImpl::normalize_state(const torch::Tensor& state) const {
  const double cov_scale = 1.0 / std::log1p(0.5 * shape_.episode_length);
  auto mu_r = state.select(-1, 0).unsqueeze(-1) / std::max(1, shape_.height - 1);
  auto mu_c = state.select(-1, 1).unsqueeze(-1) / std::max(1, shape_.width - 1);
  auto cov = state.narrow(-1, 2, 4);
  cov = torch::sign(cov) * torch::log1p(cov.abs()) * cov_scale;
  return torch::cat({mu_r, mu_c, cov}, -1);
}

torch::Tensor GalopNetImpl::embed(const torch::Tensor& obs, const torch::Tensor& state) {
  const auto B = obs.size(0), N = obs.size(1);
  auto x = obs.reshape({B * N, 2, obs.size(3), obs.size(4)});
  x = torch::relu(conv1(x));
  x = torch::relu(conv2(x));
  x = torch::relu(conv3(x));
  x = x.reshape({B, N, -1});
  return torch::cat({x, normalize_state(state)}, -1);
}

torch::Tensor GalopNetImpl::normalized_adjacency(const torch::Tensor& adjacency) {
  const auto N = adjacency.size(-1);
  auto a = adjacency.to(torch::kFloat32) + torch::eye(N, adjacency.options().dtype(torch::kFloat32));
  auto inv_sqrt_deg = a.sum(-1).rsqrt();  // degree >= 1 thanks to the self loop
  return inv_sqrt_deg.unsqueeze(-1) * a * inv_sqrt_deg.unsqueeze(-2);
}

torch::Tensor GalopNetImpl::actor_logits(const torch::Tensor& emb, const torch::Tensor& adjacency) {
  auto h = gcn(torch::bmm(normalized_adjacency(adjacency), emb));
  if (shape_.shared_actor) {
    h = torch::relu(actor1(h));
    h = torch::relu(actor2(h));
    return actor3(h);
  }
  h = torch::relu(agent1(h));
  h = torch::relu(agent2(h));
  return agent3(h);
}

torch::Tensor GalopNetImpl::critic_value(const torch::Tensor& emb) {
  auto h = torch::relu(critic1(emb.mean(1)));
  h = torch::relu(critic2(h));
  return critic3(h).squeeze(-1);
}

PolicyOutput GalopNetImpl::forward(const torch::Tensor& obs, const torch::Tensor& state,
                                   const torch::Tensor& adjacency) {
  const auto emb = embed(obs, state);
  return {actor_logits(emb, adjacency), critic_value(emb)};
}

}  // namespace galopp
