#include "vecenv/planner.h"

#include <c10/core/DeviceGuard.h>
#include <fmt/format.h>

#include <algorithm>
#include <mutex>
#include <stdexcept>
#include <vector>

#include "common/errors.h"

namespace galopp {

namespace {

constexpr int kMaxPlannerValue = 1 << 20;
constexpr int64_t kMaxPlanningEnvs = int64_t{1} << 24;  // VecEnv's own limit

void check_range(const char* key, int value, const std::string& source) {
  if (value < 1 || value > kMaxPlannerValue) {
    throw ValueError(fmt::format("{} = {} ({}): expected 1..{}", key, value, source, kMaxPlannerValue));
  }
}

// Everything a planning env copies from: the env's config, seed, size, shard and device.
std::string env_key(const VecEnv& env) {
  return fmt::format("{}|{}|{}|{}|{}", env.config().to_yaml(), env.num_envs(), env.dims().seed, env.dims().env_offset,
                     env.device().str());
}

}  // namespace

PlannerSearch planner_search(const PlannerOptions& options, int num_agents, const std::string& source) {
  check_range("plan_candidates", options.candidates, source);
  check_range("plan_depth", options.depth, source);
  PlannerSearch s;
  s.num_agents = num_agents;
  s.depth = options.depth;
  s.prefix_steps = 1;
  // 5^N joint actions, or more than C (the count stops growing once it passes C).
  int64_t joint = 1;
  for (int i = 0; i < num_agents && joint <= options.candidates; ++i) joint *= kNumActions;
  if (joint <= options.candidates) {
    s.exhaustive = true;
    int64_t sequences = joint;
    while (s.prefix_steps < options.depth && sequences * joint <= options.candidates) {
      sequences *= joint;
      ++s.prefix_steps;
    }
    s.candidates = static_cast<int>(sequences);
  } else {
    s.candidates = options.candidates;
    s.deviations = std::min(options.candidates - 1, (kNumActions - 1) * num_agents);
    s.random = options.candidates - 1 - s.deviations;
  }
  return s;
}

std::string PlannerSearch::describe() const {
  const std::string then = prefix_steps < depth ? ", then GS" : "";
  std::string what;
  if (exhaustive) {
    what = prefix_steps == 1 ? fmt::format("every joint action of {} agents{}", num_agents, then)
                             : fmt::format("every joint action sequence of {} agents over {} steps{}", num_agents,
                                           prefix_steps, then);
  } else {
    what = fmt::format("GS's joint action, {} single-agent deviations from it, {} random{}", deviations, random, then);
  }
  return fmt::format("{} candidates ({}) x depth {} = {} env-steps per env-step", candidates, what, depth,
                     env_steps_per_step());
}

nlohmann::json to_json(const PlannerSearch& s) {
  return {{"candidates", s.candidates},
          {"depth", s.depth},
          {"prefix_steps", s.prefix_steps},
          {"exhaustive", s.exhaustive},
          {"deviations", s.deviations},
          {"random", s.random},
          {"env_steps_per_env_step", s.env_steps_per_step()}};
}

Planner::Planner(const PlannerOptions& options, const std::string& source) : options_(options), source_(source) {
  planner_search(options_, 1, source_);  // validates
}

Planner::~Planner() = default;

VecEnv& Planner::planning_env() {
  if (!plan_) throw std::logic_error("Planner::planning_env: no env has been copied yet");
  return *plan_;
}

void Planner::prepare(const VecEnv& env) {
  const std::string key = env_key(env);
  if (plan_ && key == plan_key_) return;
  search_ = planner_search(options_, env.num_agents(), source_);
  const int C = search_.candidates, E = env.num_envs(), N = env.num_agents(), k = search_.prefix_steps;
  if (static_cast<int64_t>(C) * E > kMaxPlanningEnvs) {
    throw ValueError(fmt::format(
        "plan: {} candidates x {} envs = {} planning envs: expected at most {}; use fewer plan_candidates or envs", C,
        E, static_cast<int64_t>(C) * E, kMaxPlanningEnvs));
  }
  plan_.reset();
  try {
    plan_ = std::make_unique<VecEnv>(env.config(), C * E, env.dims().seed, env.device(), env.num_threads(),
                                     env.dims().env_offset, /*stream_envs=*/E);
  } catch (const ValueError& e) {
    throw ValueError(fmt::format("plan: the planning env ({} candidates x {} envs): {}", C, E, e.what()));
  }
  // The same config and seed make the same map pool (SPEC 9); map_id indexes it.
  const MapPool &mine = plan_->pool(), &theirs = env.pool();
  if (mine.obstacles != theirs.obstacles || mine.decay != theirs.decay || mine.free_count != theirs.free_count) {
    throw std::logic_error("plan: the planning env's map pool differs from the env's");
  }
  const auto i32 = torch::dtype(torch::kInt32).device(env.device());
  if (search_.exhaustive) {
    // Candidate c is the base-5 number of N * k digits: step 0 first, agent 0 first.
    auto seq = torch::empty({C, k, 1, N}, torch::kInt32);
    int32_t* a = seq.data_ptr<int32_t>();
    for (int c = 0; c < C; ++c) {
      int rest = c;
      for (int d = N * k - 1; d >= 0; --d) {
        a[static_cast<int64_t>(c) * N * k + d] = rest % kNumActions;
        rest /= kNumActions;
      }
    }
    sequences_ = seq.to(env.device());
    offsets_ = gs_ = first_ = torch::Tensor();
  } else {
    auto off = torch::zeros({C, 1, N}, torch::kInt32);
    for (int j = 1; j <= search_.deviations; ++j) off[j][0][(j - 1) % N] = 1 + (j - 1) / N;
    offsets_ = off.to(env.device());
    gs_ = torch::empty({E, N}, i32);
    first_ = torch::empty({C, E, N}, i32);
    sequences_ = torch::Tensor();
    at::Generator base = at::globalContext().defaultGenerator(env.device());
    {
      std::lock_guard<std::mutex> lock(base.mutex());
      generator_ = base.clone();
    }
    generator_->set_current_seed(env.dims().seed * 0x9E3779B97F4A7C15ull + 0x706c616eull);
  }
  const auto f64 = torch::dtype(torch::kFloat64).device(env.device());
  returns_ = torch::zeros({static_cast<int64_t>(C) * E}, f64);
  alive_ = torch::ones({static_cast<int64_t>(C) * E}, f64);
  plan_key_ = key;
}

void Planner::copy_from(const VecEnv& env) {
  prepare(env);
  const int64_t C = search_.candidates;
  for (int b = 0; b < static_cast<int>(Buffer::kCount); ++b) {
    const torch::Tensor& src = env.buffer(static_cast<Buffer>(b));
    std::vector<int64_t> shape = {C};
    shape.insert(shape.end(), src.sizes().begin(), src.sizes().end());
    plan_->buffer(static_cast<Buffer>(b)).view(shape).copy_(src.unsqueeze(0));  // [C, E, ...] <- [1, E, ...]
  }
}

void Planner::make_candidates(VecEnv& env) {
  if (search_.exhaustive) return;  // the fixed sequences_
  env.baseline_actions(kBaselineGS, gs_);
  torch::add_out(first_, gs_.unsqueeze(0), offsets_).remainder_(kNumActions);
  if (search_.random > 0) first_.narrow(0, 1 + search_.deviations, search_.random).random_(0, kNumActions, generator_);
}

void Planner::act(VecEnv& env) {
  const c10::DeviceGuard guard(env.device());
  copy_from(env);
  make_candidates(env);
  const int C = search_.candidates, E = env.num_envs(), N = env.num_agents();
  // Simulate no further than the longest running episode: every copy stops at its episode's end.
  const torch::Tensor elapsed = env.buffer(Buffer::kT) * env.buffer(Buffer::kDone).eq(0);
  const int remaining = env.config().episode_length - elapsed.min().item<int>();
  const int horizon = std::min(search_.depth, remaining);

  returns_.zero_();
  alive_.fill_(1.0);
  const torch::Tensor plan_actions = plan_->actions().view({C, E, N});
  for (int s = 0; s < horizon; ++s) {
    if (s < search_.prefix_steps) {
      plan_actions.copy_(search_.exhaustive ? sequences_.select(1, s) : first_);
    } else {
      plan_->baseline_actions(kBaselineGS);
    }
    plan_->step();
    returns_.add_(plan_->reward() * alive_);
    alive_.mul_(plan_->done().eq(0));
  }
  const torch::Tensor best = returns_.view({C, E}).argmax(0);  // [E]; ties: the first (lowest) index
  const torch::Tensor first = search_.exhaustive ? sequences_.select(1, 0).expand({C, E, N}) : first_;
  env.actions().copy_(first.gather(0, best.view({1, E, 1}).expand({1, E, N})).squeeze(0));
}

PolicyFn planner_policy(const PlannerOptions& options, const std::string& source) {
  auto planner = std::make_shared<Planner>(options, source);
  return [planner](VecEnv& env) { planner->act(env); };
}

}  // namespace galopp
