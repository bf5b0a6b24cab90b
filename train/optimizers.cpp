#include "train/optimizers.h"

#include <cmath>
#include <optional>
#include <stdexcept>

namespace galopp {

torch::optim::AdamParamState& adam_state(torch::optim::Adam& opt, const torch::Tensor& p) {
  auto& slot = opt.state()[p.unsafeGetTensorImpl()];
  if (!slot) {  // as torch::optim::Adam initializes its state
    auto fresh = std::make_unique<torch::optim::AdamParamState>();
    fresh->step(0);
    fresh->exp_avg(torch::zeros_like(p, torch::MemoryFormat::Preserve));
    fresh->exp_avg_sq(torch::zeros_like(p, torch::MemoryFormat::Preserve));
    slot = std::move(fresh);
  }
  return static_cast<torch::optim::AdamParamState&>(*slot);
}

void foreach_adam_step(torch::optim::Adam& opt, const torch::Tensor& skip) {
  torch::NoGradGuard no_grad;
  for (auto& group : opt.param_groups()) {
    const auto& o = static_cast<const torch::optim::AdamOptions&>(group.options());
    if (o.weight_decay() != 0 || o.amsgrad()) {
      throw std::logic_error("foreach_adam_step: weight decay and amsgrad are not implemented");
    }
    std::vector<torch::Tensor> params, grads, avgs, sqs;
    int64_t step = 0;
    for (auto& p : group.params()) {
      if (!p.grad().defined()) continue;
      auto& st = adam_state(opt, p);
      st.step(st.step() + 1);
      if (step != 0 && st.step() != step) throw std::logic_error("foreach_adam_step: parameters at different steps");
      step = st.step();
      params.push_back(p);
      grads.push_back(p.grad());
      avgs.push_back(st.exp_avg());
      sqs.push_back(st.exp_avg_sq());
    }
    if (params.empty()) continue;
    const double beta1 = std::get<0>(o.betas()), beta2 = std::get<1>(o.betas());
    const double bias1 = 1 - std::pow(beta1, static_cast<double>(step));
    const double bias2 = 1 - std::pow(beta2, static_cast<double>(step));
    if (skip.defined()) {
      // A no-op where skip is 1, without reading it back: zero gradients (by selection, as
      // NaN x 0 is NaN), betas of 1 (the moments stay), infinite denominators (the weights
      // stay). Where skip is 0 each factor is exactly 1 or beta, so the arithmetic is Adam's.
      const auto bad = skip.to(torch::kBool);
      for (auto& g : grads) g.masked_fill_(bad, 0.0);
      const auto f32 = skip.options().dtype(torch::kFloat32);
      at::_foreach_mul_(avgs, torch::where(bad, torch::ones({}, f32), torch::full({}, beta1, f32)));
      at::_foreach_add_(avgs, grads, 1 - beta1);
      at::_foreach_mul_(sqs, torch::where(bad, torch::ones({}, f32), torch::full({}, beta2, f32)));
      at::_foreach_addcmul_(sqs, grads, grads, 1 - beta2);
    } else {
      at::_foreach_mul_(avgs, beta1);
      at::_foreach_add_(avgs, grads, 1 - beta1);
      at::_foreach_mul_(sqs, beta2);
      at::_foreach_addcmul_(sqs, grads, grads, 1 - beta2);
    }
    auto denoms = at::_foreach_sqrt(sqs);
    at::_foreach_div_(denoms, std::sqrt(bias2));
    at::_foreach_add_(denoms, o.eps());
    if (skip.defined()) at::_foreach_div_(denoms, (1.0 - skip).to(torch::kFloat32));
    at::_foreach_addcdiv_(params, avgs, denoms, -o.lr() / bias1);
  }
}

void take_back_adam_steps(torch::optim::Adam& opt, int64_t n) {
  for (auto& p : opt.param_groups().at(0).params()) {
    if (!opt.state().count(p.unsafeGetTensorImpl())) continue;
    auto& st = adam_state(opt, p);
    st.step(st.step() - n);
  }
}

void FusedAdam::step(torch::optim::Adam& opt, const torch::Tensor& lr, const torch::Tensor& found_inf) {
  torch::NoGradGuard no_grad;
  auto& group = opt.param_groups().at(0);
  const auto& o = static_cast<const torch::optim::AdamOptions&>(group.options());
  std::vector<torch::Tensor> params, grads, avgs, sqs;
  for (auto& p : group.params()) {
    auto& st = adam_state(opt, p);
    params.push_back(p);
    grads.push_back(p.grad().defined() ? p.grad() : torch::zeros_like(p));
    avgs.push_back(st.exp_avg());
    sqs.push_back(st.exp_avg_sq());
  }
  if (steps_.empty()) {  // from the host counts (a resumed run continues them)
    for (auto& p : group.params()) {
      steps_.push_back(
          torch::full({}, static_cast<float>(adam_state(opt, p).step()), p.options().dtype(torch::kFloat32)));
    }
  }
  at::_foreach_add_(steps_, 1.0);
  at::_fused_adam_(params, grads, avgs, sqs, {}, steps_, lr, std::get<0>(o.betas()), std::get<1>(o.betas()), 0.0,
                   o.eps(), false, false, std::nullopt, found_inf);
  at::_foreach_sub_(steps_, std::vector<torch::Tensor>(steps_.size(), found_inf));
}

void FusedAdam::advance_host_steps(torch::optim::Adam& opt) {
  for (auto& p : opt.param_groups().at(0).params()) {
    auto& st = adam_state(opt, p);
    st.step(st.step() + 1);
  }
}

GuardedAdam::GuardedAdam(torch::optim::Adam& adam, bool fused, double max_grad_norm, const torch::Device& device)
    : adam_(adam), fused_on_(fused), max_grad_norm_(max_grad_norm) {
  const auto f64 = torch::dtype(torch::kFloat64).device(device);
  lr_ = torch::full({}, static_cast<torch::optim::AdamOptions&>(adam.param_groups()[0].options()).lr(),
                    torch::dtype(torch::kFloat32).device(device));
  sums_ = torch::zeros({6}, f64);
  first_bad_ = torch::full({}, -1.0, f64);
  slot_ = torch::zeros({}, f64);
}

void GuardedAdam::begin_phase(double lr) {
  for (auto& group : adam_.param_groups()) static_cast<torch::optim::AdamOptions&>(group.options()).lr(lr);
  lr_.fill_(lr);
  sums_.zero_();
  first_bad_.fill_(-1.0);
  slot_.zero_();
}

void GuardedAdam::step(std::vector<torch::Tensor>& grads,
                       const std::function<torch::Tensor(const torch::Tensor& norm)>& row) {
  // One multi-tensor kernel for the per-parameter norms, one for the scaling.
  const auto norm = torch::stack(at::_foreach_norm(grads, 2)).norm(2);
  const auto finite = torch::isfinite(norm);
  const auto ok = finite & (first_bad_ < 0);
  const auto coef = torch::where(ok, (max_grad_norm_ / (norm + 1e-6)).clamp_max(1.0), torch::zeros_like(norm));
  at::_foreach_mul_(grads, coef);
  const auto skip = torch::logical_not(ok).to(torch::kFloat32);
  if (fused_on_) {
    fused_.step(adam_, lr_, skip);
  } else {
    foreach_adam_step(adam_, skip);
  }
  const auto r = row(norm);
  sums_.add_(torch::where(ok, r, torch::zeros_like(r)));
  first_bad_.copy_(torch::where(torch::logical_not(finite) & (first_bad_ < 0), slot_, first_bad_));
  slot_.add_(1.0);
}

void GuardedAdam::after_step() {
  if (fused_on_) FusedAdam::advance_host_steps(adam_);
}

std::vector<double> GuardedAdam::end_phase(int steps, int minibatches) {
  const auto host = torch::cat({sums_, first_bad_.unsqueeze(0)}).cpu();
  const auto* h = host.data_ptr<double>();
  if (h[6] >= 0) {
    // Minibatch `bad` and every later one stepped nothing on the device; their host step
    // counts are taken back, so Adam's state is the one minibatch `bad` found.
    const int bad = static_cast<int>(h[6]);
    take_back_adam_steps(adam_, steps - bad);
    throw std::runtime_error("non-finite gradient norm at epoch " + std::to_string(bad / minibatches) + ", minibatch " +
                             std::to_string(bad % minibatches) +
                             ": update stopped there (that minibatch and later ones changed nothing); the last good "
                             "checkpoint is kept");
  }
  return std::vector<double>(h, h + 6);
}

}  // namespace galopp
