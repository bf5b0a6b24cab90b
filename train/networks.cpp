#include "train/networks.h"

#include <cmath>
#include <string>
#include <variant>

#include "common/errors.h"

namespace galopp {

NetShape net_shape(const TrainConfig& cfg, const EnvDims& d, bool on_cuda) {
  return NetShape{d.num_agents,
                  d.window,
                  d.height,
                  d.width,
                  d.episode_length,
                  cfg.shared_actor,
                  cfg.conv != "direct",  // auto: dense, measured faster on both backends
                  cfg.gcn_mix == "broadcast" || (cfg.gcn_mix == "auto" && !on_cuda),
                  cfg.actor_input == "concat",
                  cfg.action_mask == "blocked",
                  cfg.actor_last_action,
                  cfg.gemm_padding,
                  cfg.split_k_grads,
                  cfg.hidden1,
                  cfg.hidden2};
}

namespace nn = torch::nn;

namespace {

// Zeros that take n (the size of dim) up to a multiple of 4 (cuBLAS's 16-byte alignment).
int64_t padding_of(int64_t n) { return (4 - n % 4) % 4; }

// t with its last dimension zero-padded to a multiple of 4 (unchanged when it is one).
torch::Tensor pad_last(const torch::Tensor& t) {
  const int64_t p = padding_of(t.size(-1));
  return p == 0 ? t : torch::constant_pad_nd(t, {0, p});
}

// t with its next-to-last dimension zero-padded to a multiple of 4.
torch::Tensor pad_rows(const torch::Tensor& t) {
  const int64_t p = padding_of(t.size(-2));
  return p == 0 ? t : torch::constant_pad_nd(t, {0, 0, 0, p});
}

// agent_gemm's autograd with the split-K weight gradient: dx = dy w^T, dw = the sum over S
// slices of the batch of x_s^T dy_s (one bmm of A S GEMMs), db = the sum of dy over the batch.
class SplitKGemm : public torch::autograd::Function<SplitKGemm> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& x, const torch::Tensor& w,
                               const torch::Tensor& b, int64_t slices) {
    ctx->save_for_backward({x, w});
    ctx->saved_data["slices"] = slices;
    return torch::baddbmm(b.unsqueeze(1), x, w);
  }
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grads) {
    const auto saved = ctx->get_saved_variables();
    const auto &x = saved[0], &w = saved[1], &dy = grads[0];
    const int64_t S = ctx->saved_data["slices"].toInt(), A = x.size(0), B = x.size(1), in = x.size(2),
                  out = w.size(2);
    torch::Tensor dx, dw, db;
    if (ctx->needs_input_grad(0)) dx = torch::bmm(dy, w.transpose(1, 2));
    if (ctx->needs_input_grad(1)) {
      dw = torch::bmm(x.reshape({A * S, B / S, in}).transpose(1, 2), dy.reshape({A * S, B / S, out}))
               .view({A, S, in, out})
               .sum(1);
    }
    if (ctx->needs_input_grad(2)) db = dy.sum(1);
    return {dx, dw, db, torch::Tensor()};
  }
};

// Per-agent layers x [A, B, in] x w [A, in, out] + b [A, out] (A = agents, or runs x agents),
// with pad: the input side and a 5-wide output padded to multiples of 4, the output cut back;
// split_k: agent_gemm's weight gradients.
torch::Tensor agent_layers(torch::Tensor x, const std::vector<std::pair<torch::Tensor, torch::Tensor>>& layers,
                           bool pad, bool split_k) {
  for (size_t i = 0; i < layers.size(); ++i) {
    torch::Tensor w = layers[i].first, b = layers[i].second;
    const int64_t out = w.size(-1);
    if (pad) {
      x = pad_last(x);
      w = pad_last(pad_rows(w));
      b = pad_last(b);
    }
    x = agent_gemm(x, w, b, split_k);
    if (pad && x.size(-1) != out) x = x.narrow(-1, 0, out);
    if (i + 1 < layers.size()) x = torch::relu(x);
  }
  return x;
}

}  // namespace

int64_t split_k_slices(int64_t A, int64_t B, int64_t in, int64_t out) {
  const int64_t tiles = A * ((in + 127) / 128) * ((out + 127) / 128);
  int64_t s = std::min(std::max<int64_t>(1, 256 / tiles), std::max<int64_t>(1, B / 256));
  while (s > 1 && B % s != 0) --s;
  return s;
}

torch::Tensor agent_gemm(const torch::Tensor& x, const torch::Tensor& w, const torch::Tensor& b, bool split_k) {
  const int64_t slices = split_k ? split_k_slices(x.size(0), x.size(1), x.size(2), w.size(2)) : 1;
  const bool grad = torch::GradMode::is_enabled() && (x.requires_grad() || w.requires_grad() || b.requires_grad());
  if (slices == 1 || !grad) return torch::baddbmm(b.unsqueeze(1), x, w);
  return SplitKGemm::apply(x, w, b, slices);
}

AgentLinearImpl::AgentLinearImpl(int num_agents, int in, int out, bool split_k) : split_k(split_k) {
  // Same initialization as nn::Linear: U(-1/sqrt(in), 1/sqrt(in)) for weight and bias.
  const double bound = 1.0 / std::sqrt(static_cast<double>(in));
  weight = register_parameter("weight", torch::empty({num_agents, in, out}).uniform_(-bound, bound));
  bias = register_parameter("bias", torch::empty({num_agents, out}).uniform_(-bound, bound));
}

torch::Tensor AgentLinearImpl::forward(const torch::Tensor& x) {
  // [B, N, in] -> [N, B, in] x [N, in, out] + bias -> [N, B, out] -> [B, N, out]; the bias
  // is added in the GEMM's epilogue (baddbmm), not by a separate pass over the output.
  return agent_gemm(x.transpose(0, 1), weight, bias, split_k).transpose(0, 1);
}

DenseConv::DenseConv(const nn::Conv2d& conv, int64_t in_h, int64_t in_w) : in_pixels(in_h * in_w) {
  // The paper's layers are square with explicit padding; read them from the module so the
  // layer table stays written once (the Conv2dOptions in GaloppNetImpl's constructor).
  const auto& o = conv->options;
  const int64_t kernel = o.kernel_size()->at(0), stride = o.stride()->at(0);
  const int64_t padding = std::get<torch::ExpandingArray<2>>(o.padding())->at(0);
  out_h = (in_h + 2 * padding - kernel) / stride + 1;
  out_w = (in_w + 2 * padding - kernel) / stride + 1;
  placement = torch::zeros({kernel * kernel, out_h * out_w * in_pixels});
  auto p = placement.accessor<float, 2>();
  for (int64_t oy = 0; oy < out_h; ++oy) {
    for (int64_t ox = 0; ox < out_w; ++ox) {
      for (int64_t r = 0; r < kernel; ++r) {
        for (int64_t c = 0; c < kernel; ++c) {
          const int64_t iy = oy * stride - padding + r, ix = ox * stride - padding + c;
          if (iy < 0 || iy >= in_h || ix < 0 || ix >= in_w) continue;  // a padding tap: stays 0
          p[r * kernel + c][(oy * out_w + ox) * in_pixels + iy * in_w + ix] = 1.0F;
        }
      }
    }
  }
}

torch::Tensor DenseConv::matrix(const torch::Tensor& weight) const {
  const int64_t co = weight.size(0), ci = weight.size(1), out_pixels = out_h * out_w;
  const auto m = weight.reshape({co * ci, -1}).matmul(placement);  // [co*ci, out_pixels*in_pixels]
  return m.view({co, ci, out_pixels, in_pixels}).permute({0, 2, 1, 3}).reshape({co * out_pixels, ci * in_pixels});
}

torch::Tensor DenseConv::matrices(const torch::Tensor& weights) const {
  const int64_t R = weights.size(0), co = weights.size(1), ci = weights.size(2), out_pixels = out_h * out_w;
  const auto m = weights.reshape({R, co * ci, -1}).matmul(placement);  // [R, co*ci, out_pixels*in_pixels]
  return m.view({R, co, ci, out_pixels, in_pixels})
      .permute({0, 1, 3, 2, 4})
      .reshape({R, co * out_pixels, ci * in_pixels});
}

torch::Tensor DenseConv::forward(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias) const {
  const auto b = out_h * out_w == 1 ? bias : bias.repeat_interleave(out_h * out_w);
  return torch::linear(x, matrix(weight), b);
}

GaloppNetImpl::GaloppNetImpl(const NetShape& shape) : shape_(shape) {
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
  if (shape.dense_conv) {
    dense1 = DenseConv(conv1, shape.window, shape.window);
    dense2 = DenseConv(conv2, dense1.out_h, dense1.out_w);
    dense3 = DenseConv(conv3, dense2.out_h, dense2.out_w);
  }
  const int d = embedding_size_;
  gcn = register_module("gcn", nn::Linear(d, d));
  const int actor_in = (shape.actor_concat ? 2 * d : d) + (shape.last_action ? 5 : 0);
  if (shape.hidden1 < 1 || shape.hidden2 < 1) {
    throw ValueError("GaloppNet: hidden widths must be >= 1, got " + std::to_string(shape.hidden1) + " and " +
                     std::to_string(shape.hidden2));
  }
  const int h1 = shape.hidden1, h2 = shape.hidden2;
  if (shape.shared_actor) {
    actor1 = register_module("actor1", nn::Linear(actor_in, h1));
    actor2 = register_module("actor2", nn::Linear(h1, h2));
    actor3 = register_module("actor3", nn::Linear(h2, 5));
  } else {
    agent1 = register_module("agent1", AgentLinear(shape.num_agents, actor_in, h1, shape.split_k));
    agent2 = register_module("agent2", AgentLinear(shape.num_agents, h1, h2, shape.split_k));
    agent3 = register_module("agent3", AgentLinear(shape.num_agents, h2, 5, shape.split_k));
  }
  critic1 = register_module("critic1", nn::Linear(d, h1));
  critic2 = register_module("critic2", nn::Linear(h1, h2));
  critic3 = register_module("critic3", nn::Linear(h2, 1));
}

torch::Tensor GaloppNetImpl::normalize_state(const torch::Tensor& state) const {
  const double cov_scale = 1.0 / std::log1p(0.5 * shape_.episode_length);
  auto mu_r = state.select(-1, 0).unsqueeze(-1) / std::max(1, shape_.height - 1);
  auto mu_c = state.select(-1, 1).unsqueeze(-1) / std::max(1, shape_.width - 1);
  auto cov = state.narrow(-1, 2, 4);
  cov = torch::sign(cov) * torch::log1p(cov.abs()) * cov_scale;
  return torch::cat({mu_r, mu_c, cov}, -1);
}

torch::Tensor GaloppNetImpl::embed(const torch::Tensor& obs, const torch::Tensor& state) {
  const auto B = obs.size(0), N = obs.size(1);
  torch::Tensor x;
  if (shape_.dense_conv) {
    for (DenseConv* dc : {&dense1, &dense2, &dense3}) {  // the placements follow the weights' device
      if (dc->placement.device() != conv1->weight.device()) dc->placement = dc->placement.to(conv1->weight.device());
    }
    x = obs.reshape({B * N, -1});  // NCHW flatten order, as the matrices expect
    if (shape_.pad_gemms) {  // the input 2 g^2 wide, the matrix's columns with it
      x = torch::relu(torch::linear(pad_last(x), pad_last(dense1.matrix(conv1->weight)),
                                    dense1.out_h * dense1.out_w == 1
                                        ? conv1->bias
                                        : conv1->bias.repeat_interleave(dense1.out_h * dense1.out_w)));
    } else {
      x = torch::relu(dense1.forward(x, conv1->weight, conv1->bias));
    }
    x = torch::relu(dense2.forward(x, conv2->weight, conv2->bias));
    x = torch::relu(dense3.forward(x, conv3->weight, conv3->bias));
  } else {
    x = obs.reshape({B * N, 2, obs.size(3), obs.size(4)});
    x = torch::relu(conv1(x));
    x = torch::relu(conv2(x));
    x = torch::relu(conv3(x));
  }
  return torch::cat({x.reshape({B, N, -1}), normalize_state(state)}, -1);
}

torch::Tensor GaloppNetImpl::normalized_adjacency(const torch::Tensor& adjacency) {
  const auto N = adjacency.size(-1);
  auto a = adjacency.to(torch::kFloat32) + torch::eye(N, adjacency.options().dtype(torch::kFloat32));
  auto inv_sqrt_deg = a.sum(-1).rsqrt();  // degree >= 1 thanks to the self loop
  return inv_sqrt_deg.unsqueeze(-1) * a * inv_sqrt_deg.unsqueeze(-2);
}

torch::Tensor GaloppNetImpl::actor_logits(const torch::Tensor& emb, const torch::Tensor& adjacency,
                                          const torch::Tensor& last_action) {
  const auto a = normalized_adjacency(adjacency);  // [B, N, N]; emb [B, N, F]
  auto h = gcn(shape_.broadcast_mix ? (a.unsqueeze(-1) * emb.unsqueeze(-3)).sum(-2) : torch::bmm(a, emb));
  if (shape_.actor_concat) h = torch::cat({emb, h}, -1);
  if (shape_.last_action) {
    if (!last_action.defined()) throw std::invalid_argument("actor_logits: this network reads the last actions");
    h = torch::cat({h, torch::one_hot(last_action.to(torch::kLong), 5).to(h.scalar_type())}, -1);
  }
  if (shape_.shared_actor) {
    h = torch::relu(actor1(h));
    h = torch::relu(actor2(h));
    return actor3(h);
  }
  if (shape_.pad_gemms) {  // [B, N, in] -> [N, B, in], the layers, back
    return agent_layers(h.transpose(0, 1),
                        {{agent1->weight, agent1->bias}, {agent2->weight, agent2->bias}, {agent3->weight, agent3->bias}},
                        true, shape_.split_k)
        .transpose(0, 1);
  }
  h = torch::relu(agent1(h));
  h = torch::relu(agent2(h));
  return agent3(h);
}

torch::Tensor GaloppNetImpl::critic_value(const torch::Tensor& emb) {
  auto h = shape_.pad_gemms ? torch::relu(torch::linear(pad_last(emb.mean(1)), pad_last(critic1->weight), critic1->bias))
                            : torch::relu(critic1(emb.mean(1)));
  h = torch::relu(critic2(h));
  return critic3(h).squeeze(-1);
}

void GaloppNetImpl::rescale_critic_output(const torch::Tensor& scale, const torch::Tensor& shift) {
  torch::NoGradGuard no_grad;
  const auto s = scale.to(critic3->weight.scalar_type()), b = shift.to(critic3->bias.scalar_type());
  critic3->weight.mul_(s);
  critic3->bias.mul_(s).add_(b);
}

PolicyOutput GaloppNetImpl::forward(const torch::Tensor& obs, const torch::Tensor& state,
                                    const torch::Tensor& adjacency, const torch::Tensor& last_action) {
  const auto emb = embed(obs, state);
  return {mask_logits(actor_logits(emb, adjacency, last_action), obs), critic_value(emb)};
}

torch::Tensor GaloppNetImpl::policy_logits(const torch::Tensor& obs, const torch::Tensor& state,
                                           const torch::Tensor& adjacency, const torch::Tensor& last_action) {
  return mask_logits(actor_logits(embed(obs, state), adjacency, last_action), obs);
}

torch::Tensor GaloppNetImpl::blocked_moves(const torch::Tensor& obs) {
  const int64_t c = obs.size(-1) / 2;   // the centre of the odd window g = 2l + 1
  const auto local = obs.select(2, 0);  // [B, N, g, g]
  auto cell = [&](int64_t r, int64_t col) { return local.select(-2, r).select(-1, col); };
  // Actions: 0 stay, 1 up (r-1), 2 down (r+1), 3 left (c-1), 4 right (c+1). Free cells read
  // [0, 1], obstacles and cells off the grid -1.
  const auto stay = torch::zeros_like(cell(c, c), torch::kBool);
  return torch::stack(
      {stay, cell(c - 1, c) < -0.5, cell(c + 1, c) < -0.5, cell(c, c - 1) < -0.5, cell(c, c + 1) < -0.5}, -1);
}

torch::Tensor GaloppNetImpl::mask_logits(const torch::Tensor& logits, const torch::Tensor& obs) const {
  if (!shape_.mask_blocked) return logits;
  return logits.masked_fill(blocked_moves(obs), kMaskedLogit);
}

std::string GaloppNetImpl::stack_mismatch(const GaloppNetImpl& net) const {
  const NetShape &a = shape_, &b = net.shape_;
  std::string out;
  const auto differ = [&](const char* key, auto x, auto y) { note_difference(out, key, x, y); };
  differ("num_agents", a.num_agents, b.num_agents);
  differ("window", a.window, b.window);
  differ("shared_actor", a.shared_actor, b.shared_actor);
  differ("dense_conv", a.dense_conv, b.dense_conv);
  differ("broadcast_mix", a.broadcast_mix, b.broadcast_mix);
  differ("actor_concat", a.actor_concat, b.actor_concat);
  differ("mask_blocked", a.mask_blocked, b.mask_blocked);
  differ("last_action", a.last_action, b.last_action);
  differ("pad_gemms", a.pad_gemms, b.pad_gemms);
  differ("split_k", a.split_k, b.split_k);
  differ("hidden1", a.hidden1, b.hidden1);
  differ("hidden2", a.hidden2, b.hidden2);
  return out;
}

namespace {

// R linear layers at once: x [R, M, in], weights [R, out, in] (nn::Linear's layout), biases
// [R, out] -> [R, M, out], the bias in the GEMM's epilogue.
torch::Tensor stacked_linear(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias) {
  return torch::baddbmm(bias.unsqueeze(1), x, weight.transpose(1, 2));
}

// One parameter of every run, stacked along a new first dimension.
template <typename Get>
torch::Tensor stacked(const std::vector<GaloppNetImpl*>& runs, Get get) {
  std::vector<torch::Tensor> v;
  v.reserve(runs.size());
  for (GaloppNetImpl* n : runs) v.push_back(get(*n));
  return torch::stack(v);
}

}  // namespace

PolicyOutput GaloppNetImpl::forward_stacked(const std::vector<GaloppNetImpl*>& runs, const torch::Tensor& obs,
                                            const torch::Tensor& state, const torch::Tensor& adjacency,
                                            const torch::Tensor& last_action) {
  if (runs.empty()) throw std::invalid_argument("forward_stacked: no runs");
  GaloppNetImpl& first = *runs.front();
  for (GaloppNetImpl* n : runs) {
    const std::string diff = first.stack_mismatch(*n);
    if (!diff.empty()) throw ValueError("runs of different network shapes cannot be stacked: " + diff);
  }
  const NetShape& s = first.shape_;
  const int64_t R = static_cast<int64_t>(runs.size()), B = obs.size(1), N = obs.size(2);
  if (obs.size(0) != R) throw std::invalid_argument("forward_stacked: obs holds " + std::to_string(obs.size(0)) +
                                                    " runs, the networks " + std::to_string(R));
  // 1. The ConvNet of every run: x [R, B*N, features].
  torch::Tensor x;
  const std::vector<nn::Conv2d GaloppNetImpl::*> convs = {&GaloppNetImpl::conv1, &GaloppNetImpl::conv2,
                                                           &GaloppNetImpl::conv3};
  if (s.dense_conv) {
    const std::vector<DenseConv GaloppNetImpl::*> dense = {&GaloppNetImpl::dense1, &GaloppNetImpl::dense2,
                                                            &GaloppNetImpl::dense3};
    x = obs.reshape({R, B * N, -1});  // NCHW flatten order, as the matrices expect
    for (size_t i = 0; i < convs.size(); ++i) {
      DenseConv& dc = first.*dense[i];  // one placement for all runs (the same shape)
      const auto w = stacked(runs, [&](GaloppNetImpl& n) { return (n.*convs[i])->weight; });
      if (dc.placement.device() != w.device()) dc.placement = dc.placement.to(w.device());
      auto b = stacked(runs, [&](GaloppNetImpl& n) { return (n.*convs[i])->bias; });
      if (dc.out_h * dc.out_w != 1) b = b.repeat_interleave(dc.out_h * dc.out_w, 1);
      auto m = dc.matrices(w);
      if (s.pad_gemms && i == 0) {
        x = pad_last(x);
        m = pad_last(m);
      }
      x = torch::relu(torch::baddbmm(b.unsqueeze(1), x, m.transpose(1, 2)));
    }
  } else {  // grouped convolutions, one group per run: [B*N, R*C, H, W]
    x = obs.reshape({R, B * N, 2, obs.size(4), obs.size(5)}).transpose(0, 1).reshape({B * N, R * 2, obs.size(4), obs.size(5)});
    for (const auto conv : convs) {
      const auto& o = (first.*conv)->options;
      const auto w = stacked(runs, [&](GaloppNetImpl& n) { return (n.*conv)->weight; }).flatten(0, 1);
      const auto b = stacked(runs, [&](GaloppNetImpl& n) { return (n.*conv)->bias; }).flatten();
      const int64_t pad = std::get<torch::ExpandingArray<2>>(o.padding())->at(0);
      const std::vector<int64_t> padding = {pad, pad}, dilation = {1, 1};
      x = torch::relu(torch::conv2d(x, w, b, o.stride(), padding, dilation, R));
    }
    x = x.reshape({B * N, R, -1}).transpose(0, 1);
  }
  std::vector<torch::Tensor> states;
  for (int64_t r = 0; r < R; ++r) states.push_back(runs[r]->normalize_state(state[r]));
  const auto emb = torch::cat({x.reshape({R, B, N, -1}), torch::stack(states)}, -1);  // [R, B, N, d]
  const int64_t d = emb.size(-1);
  // 2. The graph convolution and the actors.
  const auto a = normalized_adjacency(adjacency.flatten(0, 1));  // [R*B, N, N]
  const auto e = emb.flatten(0, 1);
  const auto mix = s.broadcast_mix ? (a.unsqueeze(-1) * e.unsqueeze(-3)).sum(-2) : torch::bmm(a, e);
  auto h = stacked_linear(mix.reshape({R, B * N, d}), stacked(runs, [](GaloppNetImpl& n) { return n.gcn->weight; }),
                          stacked(runs, [](GaloppNetImpl& n) { return n.gcn->bias; }))
               .view({R, B, N, d});
  if (s.actor_concat) h = torch::cat({emb, h}, -1);
  if (s.last_action) {
    if (!last_action.defined()) throw std::invalid_argument("forward_stacked: this network reads the last actions");
    h = torch::cat({h, torch::one_hot(last_action.to(torch::kLong), 5).to(h.scalar_type())}, -1);
  }
  torch::Tensor logits;
  if (s.shared_actor) {
    const std::vector<nn::Linear GaloppNetImpl::*> layers = {&GaloppNetImpl::actor1, &GaloppNetImpl::actor2,
                                                              &GaloppNetImpl::actor3};
    auto y = h.reshape({R, B * N, -1});
    for (size_t i = 0; i < layers.size(); ++i) {
      y = stacked_linear(y, stacked(runs, [&](GaloppNetImpl& n) { return (n.*layers[i])->weight; }),
                         stacked(runs, [&](GaloppNetImpl& n) { return (n.*layers[i])->bias; }));
      if (i + 1 < layers.size()) y = torch::relu(y);
    }
    logits = y.view({R, B, N, 5});
  } else {  // the R x N per-agent actors as one batch of R N GEMMs: [R*N, B, in]
    const std::vector<AgentLinear GaloppNetImpl::*> layers = {&GaloppNetImpl::agent1, &GaloppNetImpl::agent2,
                                                               &GaloppNetImpl::agent3};
    std::vector<std::pair<torch::Tensor, torch::Tensor>> wb;
    for (const auto layer : layers) {
      wb.emplace_back(stacked(runs, [&](GaloppNetImpl& n) { return (n.*layer)->weight; }).flatten(0, 1),  // [R*N, in, out]
                      stacked(runs, [&](GaloppNetImpl& n) { return (n.*layer)->bias; }).flatten(0, 1));   // [R*N, out]
    }
    const auto y = agent_layers(h.permute({0, 2, 1, 3}).reshape({R * N, B, -1}), wb, s.pad_gemms, s.split_k);
    logits = y.reshape({R, N, B, 5}).permute({0, 2, 1, 3});
  }
  if (s.mask_blocked) logits = logits.masked_fill(blocked_moves(obs.flatten(0, 1)).view({R, B, N, 5}), kMaskedLogit);
  // 3. The critics, on the mean over agents of the embeddings.
  const std::vector<nn::Linear GaloppNetImpl::*> critic = {&GaloppNetImpl::critic1, &GaloppNetImpl::critic2,
                                                            &GaloppNetImpl::critic3};
  auto v = emb.mean(2);  // [R, B, d]
  for (size_t i = 0; i < critic.size(); ++i) {
    auto w = stacked(runs, [&](GaloppNetImpl& n) { return (n.*critic[i])->weight; });
    if (s.pad_gemms && i == 0) {
      v = pad_last(v);
      w = pad_last(w);
    }
    v = stacked_linear(v, w, stacked(runs, [&](GaloppNetImpl& n) { return (n.*critic[i])->bias; }));
    if (i + 1 < critic.size()) v = torch::relu(v);
  }
  return {logits, v.squeeze(-1)};
}

void load_parameters(GaloppNet& to, const GaloppNet& from) {
  torch::NoGradGuard no_grad;
  auto src = from->named_parameters();
  for (auto& p : to->named_parameters()) p.value().copy_(src[p.key()]);
}

}  // namespace galopp
