// The reference planner, policy "plan": it plans with the environment itself. It sees the
// whole state (positions, the ground truth R, every agent map) and simulates candidate joint
// actions with the env's own batched step, so its return bounds what a policy that sees
// everything can reach within its budget; GS and GALOPP see only their own maps.
//
// At every step, for each env e of the batch:
//   1. every buffer of env e is copied into C planning copies (one VecEnv of C x E envs,
//      candidate-major: copy c of env e is env c * E + e, drawing env e's random stream, so
//      a copy steps bit for bit as its env does, GS's tie-breaks and the belief included);
//   2. copy c runs candidate c for `depth` steps: its own first `prefix_steps` joint actions,
//      then GS; the team rewards are summed up to the end of the episode (never across it);
//   3. env e takes the first joint action of the candidate with the best sum (ties: the lowest
//      candidate index).
// The candidates: when (5^N)^k <= C for some k >= 1, every joint action sequence of the
// largest such k (k <= depth), in lexicographic order (step 0, agent 0 most significant);
// else GS's joint action first, then single-agent deviations from it (agent i takes
// (gs_i + o) % 5, o = 1..4, for o = 1 over all agents first), then uniform random joint
// actions from a generator seeded by the env seed. Either way the trajectory GS itself would
// take is among the candidates, so with depth >= T every episode's return is at least GS's
// (the rollout improvement property; test Planner.FullDepthNeverLosesAnEpisodeToGS).
//
// Cost: C x depth planning env-steps per env-step (fewer in the last depth - 1 steps of an
// episode), plus the copy of every buffer; device memory of a C x E env.
#pragma once

#include <nlohmann/json.hpp>

#include <memory>
#include <optional>
#include <string>

#include "vecenv/evaluate.h"

namespace galopp {

struct PlannerOptions {
  int candidates = 16;  // C (plan_candidates): candidates simulated per env and step, 1..2^20
  int depth = 8;        // d (plan_depth): steps each candidate is simulated, 1..2^20
};

// The search that PlannerOptions give a team of N agents.
struct PlannerSearch {
  int num_agents = 0;
  int candidates = 0;       // candidates simulated per env (<= PlannerOptions::candidates)
  int depth = 0;            // steps simulated per candidate
  int prefix_steps = 0;     // steps of each candidate's own joint actions before GS
  bool exhaustive = false;  // every joint action sequence of prefix_steps steps
  int deviations = 0;       // not exhaustive: single-agent deviations from GS
  int random = 0;           // not exhaustive: random joint actions
  int64_t env_steps_per_step() const { return static_cast<int64_t>(candidates) * depth; }
  // "25 candidates (every joint action of 2 agents, then GS) x depth 8 = 200 env-steps per env-step"
  std::string describe() const;
};

// Validates options (ValueError naming plan_candidates / plan_depth and `source`).
PlannerSearch planner_search(const PlannerOptions& options, int num_agents, const std::string& source);
nlohmann::json to_json(const PlannerSearch& s);

class Planner {
 public:
  // source: where the options came from, for errors.
  explicit Planner(const PlannerOptions& options, const std::string& source = "plan");
  ~Planner();

  // Fills env.actions() with the planned joint actions for env's current state.
  void act(VecEnv& env);
  // Copies every buffer of env into each of its copies in the planning env, which is built for
  // env's config, seed, size and device on first use (and again for an env of another shape).
  void copy_from(const VecEnv& env);
  // The C x E copies of the last copy_from / act, candidate-major (copy c of env e: c * E + e).
  VecEnv& planning_env();
  // The search for env's team (after the first copy_from or act).
  const PlannerSearch& search() const { return search_; }

 private:
  void prepare(const VecEnv& env);
  void make_candidates(VecEnv& env);

  PlannerOptions options_;
  std::string source_;
  PlannerSearch search_;
  std::unique_ptr<VecEnv> plan_;
  std::string plan_key_;           // config, seed, size and device of the env plan_ copies
  torch::Tensor sequences_;        // exhaustive: [C, k, 1, N] int32, every joint action sequence
  torch::Tensor offsets_;          // sampled: [C, 1, N] int32, deviation of each candidate from GS
  torch::Tensor gs_, first_;       // sampled: [E, N] GS's joint action, [C, E, N] the candidates
  torch::Tensor returns_, alive_;  // [C * E] float64 summed rewards, 1 until the episode ends
  std::optional<at::Generator> generator_;
};

// The planner as a policy for evaluate() (one Planner, kept across the calls).
PolicyFn planner_policy(const PlannerOptions& options, const std::string& source = "plan");

}  // namespace galopp
