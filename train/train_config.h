// TrainConfig: every MAPPO hyper-parameter with its documented default (docs/TRAINING.md). The
// defaults are the recipe measured in docs/results/learning/recipe (cadence, lr, entropy, actor input).
// Loaded from the `train:` section of a YAML file and from `key=value` overrides.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace galopp {

struct TrainConfig {
  // Budget and batch.
  int64_t total_env_steps = 30000000;  // paper: 30,000 episodes x 1000 steps
  int num_envs = 4096;                 // E environments stepped together
  int rollout_steps = 25;              // K steps per env per update; must divide T
  bool stagger_episodes = false;       // env e's first episode is shortened to T - e T / E steps, so that
                                       // the envs' episodes are spread over all phases instead of lock step
  // Returns and advantages.
  double gamma = 0.99;
  double gae_lambda = 0.95;       // 1.0 gives the paper's G - V
  double reward_scale = 0.0;      // reward multiplier; 0: 1 / (free cells), i.e. reward = -mean staleness
  double reward_tail_coef = 0.0;  // > 0: the learner's reward also holds this times (free cells) times the
                                  // env's most negative R (its stalest cell); the env's reward, the logs
                                  // and every evaluation stay the paper's
  bool value_norm = true;         // critic learns normalized returns (running mean/std)
  int value_norm_window = 0;      // 0: the moments of every return of the run; W > 0: an exponential
                                  // moving average over about W updates (weight 1/W for each new batch)
  bool popart = false;            // when the normalizer's moments change, rescale the critic's output
                                  // layer so that its denormalized predictions stay the same (PopArt)
  bool advantage_norm = true;     // per-minibatch advantage normalization
  // PPO.
  double lr = 2e-3;
  std::string lr_schedule = "linear";  // linear decay to 0, or constant
  double clip = 0.2;                   // surrogate clip epsilon
  double value_clip = 0.2;             // value clip (normalized units); 0 disables
  double entropy_coef = 0.01;
  std::string entropy_schedule = "linear";  // constant, or linear from entropy_coef to entropy_coef_final
  double entropy_coef_final = 0.0;
  double value_coef = 0.5;
  double max_grad_norm = 0.5;
  int epochs = 8;
  int minibatches = 4;
  // Network.
  bool shared_actor = false;            // one actor for all agents instead of per-agent actors
  std::string actor_input = "concat";   // concat ([embedding, GCN output], as the paper's text says) or gcn
                                        // (the paper's table: the GCN output alone, 38 at l = 7)
  bool actor_last_action = true;        // the actors also read their own last action, one-hot (stay at an
                                        // episode's first step): one step of memory against 2-cycles
  int hidden1 = 500;                    // widths of the two hidden layers of every actor and of the critic
  int hidden2 = 256;                    // (the paper's table: 500 and 256)
  std::string action_mask = "blocked";  // blocked: moves into an obstacle or off the grid (read from each
                                        // agent's local map) get zero probability; none: all five actions
  std::string precision = "tf32";       // CUDA matmuls: fp32, tf32 (tensor cores, fp32 storage) or
                                        // bf16 (autocast of the network; losses in fp32); CPU: fp32
  std::string cuda_graph = "rollout";   // CUDA graphs: off, rollout (each rollout step's inference and env
                                        // step) or all (also the learning minibatch; needs adam: fused)
  bool eval_cuda_graph = true;          // with cuda_graph not off: the marks' and validations' evaluations
                                        // as one CUDA graph each (false: eager, the rollout still graphed)
  std::string adam = "foreach";         // foreach (multi-tensor, equal to torch::optim::Adam to the bit) or
                                        // fused (one kernel, lr and steps on the device; graph-capturable)
  std::string conv = "auto";            // direct (torch's convolution: cuDNN on CUDA), dense (each layer as
                                        // one GEMM with a matrix built from its kernel; same function and
                                        // parameters, see DenseConv in train/networks.h) or auto: dense
                                        // (measured faster on the CPU and on an H100, docs/PERF.md)
  std::string gcn_mix = "auto";         // the graph convolution's A_hat x H: bmm (B tiny N x N GEMMs),
                                        // broadcast (a broadcast product summed over neighbours; the
                                        // same function) or auto: broadcast on the CPU (the op alone measured
                                        // 1.15-4x faster; end to end within noise), bmm on CUDA (broadcast
                                        // measured slower there: docs/results/trainer_on_the_card)
  bool gemm_padding = false;            // pad the GEMM sides that are not a multiple of 4 floats (the actors'
                                        // input and 5 outputs, the first convolution's input, the critic's
                                        // input) with zeros: the same function and parameters, aligned
                                        // operands for cuBLAS; not yet measured on a GPU (docs/PERF.md)
  bool split_k_grads = false;           // the per-agent actors' weight gradients as split-K batched GEMMs
                                        // (NetShape::split_k): the same gradients up to float rounding;
                                        // not yet measured on a GPU (docs/PERF.md)
  bool cudnn_benchmark = true;          // CUDA: let cuDNN time its algorithms for each shape (process-wide)
  // Run.
  uint64_t seed = 1;
  std::string device = "auto";  // auto (cuda when available), cpu, cuda
  int num_threads = 0;          // CPU env threads (0: all cores)
  std::string run_dir = "runs/default";
  int checkpoint_every_episodes = 10;  // checkpoints at episode boundaries (every T steps)
  int eval_episodes = 100;             // episodes of the final evaluation
  int64_t eval_every = 0;              // > 0: evaluate argmax and sampled every this many env-steps during
                                       // training (run_dir/evals.csv, GS on the same episodes as reference)
  int eval_mark_episodes = 0;          // episodes of each such evaluation (0: eval_episodes)
  bool keep_best = false;              // at each mark also evaluate argmax on validation episodes (env seed
                                       // validation_seed) and keep the policy of the best mark: policy.pt
                                       // and the final evaluation use it (the checkpoint keeps the last state)
  int64_t validation_seed = 1;         // env seed of those episodes; never the evaluation's seed 0
  int validation_episodes = 0;         // episodes of each validation (0: as many as a mark's evaluation)
  bool keep_best_guard = false;        // keep_best chooses among the marks with no validation episode
                                       // worse than 2 x GS's mean on the same episodes (a loop) once
                                       // one has; before that, among all marks (train/eval_marks.h);
                                       // no effect without keep_best
  // keep_best_guard_staleness: keep_best's marks also fail the guard when their worst validation
  // staleness (max over the episodes) is above GS's on the same episodes (issue 15's target 2;
  // with or without keep_best_guard); no effect without keep_best.
  bool keep_best_guard_staleness = false;
  std::string tensorboard = "auto";  // TensorBoard scalars in run_dir while the run goes (python3 -m
                                     // galopp.tensorboard, started and stopped by galopp train): on,
                                     // off, or auto (on when python3 can import the follower; no wait)
  bool profile = false;              // synchronize around phases to log env / inference / learn time
  int trace_update = 0;              // > 0: record that update with the torch (Kineto) profiler:
                                     // run_dir/trace_update_<k>.json (chrome trace) and
                                     // run_dir/kernels_update_<k>.txt (time by kernel / op)

  void set(const std::string& key, const std::string& value, const std::string& source);
  void apply_overrides(const std::vector<std::string>& overrides, const std::string& source);
  void validate(const std::string& source) const;
  // Reads the `train:` section of a YAML document (absent section: defaults); the rest of
  // the document is checked as EnvConfig reads it (unknown sections and keys are errors).
  static TrainConfig from_yaml_string(const std::string& text, const std::string& source);
  static TrainConfig from_yaml_file(const std::string& path);
  // "key: value" lines, each prefixed by indent.
  std::string to_yaml(const std::string& indent = "") const;
};

// The CLI's --set overrides of one command (train, eval, bench, soak), split into env keys
// and train keys. Every command reads the env keys; only `train` reads the train keys. An
// unknown key, or a train key given to a command that does not train, is a ValueError
// naming the key and the command.
struct SplitOverrides {
  std::vector<std::string> env, train;
};
SplitOverrides split_overrides(const std::vector<std::string>& overrides, const std::string& command);

// The checks that need the env and the process group: num_envs a multiple of the ranks
// (world), rollout_steps a divisor of the episode (updates align with episode boundaries).
void check_run_shape(const TrainConfig& cfg, int episode_length, int world);

// The learner's reward multiplier: reward_scale, or with 0 one over the free cells of the maps
// (one number for every env: refused for a pool whose maps differ in free cells, a random
// pool, where it would be map 0's for all). map: the env key, for the message.
double learner_reward_scale(const TrainConfig& cfg, const std::vector<int>& free_cells, const std::string& map);

}  // namespace galopp
