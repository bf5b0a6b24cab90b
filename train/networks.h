// The GALOPP network of the paper's Table "Parameters for the neural networks":
//   ConvNet  2->16 (k8, s4, p1), 16->32 (k4, s2, p1), 32->32 (k3, s1, p1), ReLU each, flatten
//   embedding = [ConvNet features, normalized 6-value state]          (32 + 6 = 38 at l = 7)
//   GraphNet one GCN layer 38->38 with A_hat = D^-1/2 (A + I) D^-1/2 (no activation, as in the table)
//   Actor    38-500-256-5, ReLU, softmax; per agent ("individual actor networks") or shared;
//            with actor_concat it reads [embedding, GCN output]: 76-500-256-5
//   Critic   38-500-256-1 on the mean over agents of the ConvNet embeddings (centralized)
//   (500 and 256 are NetShape::hidden1 and hidden2: the paper's widths by default)
// The flatten size is derived from the window g, so l = 5, 6, 7 all work.
#pragma once

#include <torch/torch.h>

#include <sstream>
#include <string>
#include <vector>

#include "kernels/env_core.h"
#include "train/train_config.h"

namespace galopp {

// Appends "key: x vs y" to out (after "; " when out is not empty) where x != y: the messages
// that name every key in which two runs differ.
template <typename T>
void note_difference(std::string& out, const char* key, const T& x, const T& y) {
  if (x == y) return;
  std::ostringstream s;
  s << std::boolalpha << (out.empty() ? "" : "; ") << key << ": " << x << " vs " << y;
  out += s.str();
}

struct NetShape {
  int num_agents = 4;
  int window = 15;
  int height = 30, width = 30;
  int episode_length = 1000;
  bool shared_actor = false;
  // Run each convolution as one GEMM with a dense matrix built from its kernel (the same
  // function and parameters; see DenseConv). Off: torch's convolution (cuDNN on CUDA).
  bool dense_conv = false;
  // The graph convolution's mix A_hat x H as a broadcast product summed over the neighbours
  // ([B, N, N, 1] x [B, 1, N, F], sum over j) instead of bmm's B tiny N x N GEMMs. The same
  // function; see the train key gcn_mix.
  bool broadcast_mix = false;
  // The actors read [embedding, GCN output] (the paper's text: "the ConvNet embedding and
  // the GraphNet vector", 2 x 38 inputs at l = 7) instead of the GCN output alone (its
  // table's 38 inputs). See the train key actor_input.
  bool actor_concat = false;
  // Blocked moves (into an obstacle or off the grid) get zero probability: the actor reads
  // them from its own local map, where the four cells beside the centre read -1 (SPEC 8).
  // Stay is never blocked. See the train key action_mask.
  bool mask_blocked = false;
  // The actors also read each agent's own last action, one-hot (5 more inputs; stay at an
  // episode's first step): a memory of one step, so that a policy can tell a move that
  // undoes the last from one that goes on. See the train key actor_last_action.
  bool last_action = false;
  // Zero-pad the GEMM sides that are not a multiple of 4 floats (16 bytes: cuBLAS's aligned
  // kernels): the per-agent actors' input (81 at l = 7) and their 5 outputs, the dense first
  // convolution's input (2 g^2) and the critic's input. The same function and parameters (the
  // padded rows and columns are zeros built in each pass; the gradients reach only the
  // parameters). See the train key gemm_padding.
  bool pad_gemms = false;
  // The per-agent actors' weight gradients (x^T dy over the batch: a long reduction into a
  // small in x out matrix per agent) as a batched GEMM over slices of the batch, summed after:
  // split-K by hand, so that the few output tiles of a small matrix are computed by many
  // thread blocks. The same gradients up to float summation order. See the train key
  // split_k_grads.
  bool split_k = false;
  // The widths of the two hidden layers of every actor and of the critic (the paper's table:
  // 500 and 256). See the train keys hidden1 and hidden2.
  int hidden1 = 500, hidden2 = 256;
};

// The network the train keys ask for over an env of dims d (on_cuda: the keys' auto choices).
NetShape net_shape(const TrainConfig& cfg, const EnvDims& d, bool on_cuda);

// A convolution as a dense matrix. For a layer with kernel k, stride s, padding p on a
// C_in x H x W input (C_out x Ho x Wo output), placement [k*k, Ho*Wo*H*W] holds 1 where kernel
// tap (r, c) meets input pixel (iy, ix) for output pixel (oy, ox): iy = oy*s - p + r,
// ix = ox*s - p + c. matrix(weight) = weight [C_out*C_in, k*k] x placement, rearranged to
// [C_out*Ho*Wo, C_in*H*W] (rows and columns in NCHW flatten order), so that
// x.flatten(1) x matrix^T + bias equals conv(x).flatten(1) up to float rounding. The matrix
// is built in every forward pass (a [C_out*C_in, k*k] x [k*k, ...] product, tiny next to the
// layer), so gradients reach the kernel through that product: no scatter, no atomics.
struct DenseConv {
  DenseConv() = default;
  // For conv (its kernel, stride and padding) on an in_h x in_w input.
  DenseConv(const torch::nn::Conv2d& conv, int64_t in_h, int64_t in_w);
  torch::Tensor matrix(const torch::Tensor& weight) const;
  // The matrices of R kernels at once: weights [R, C_out, C_in, k, k] -> [R, C_out*Ho*Wo, C_in*H*W].
  torch::Tensor matrices(const torch::Tensor& weights) const;
  // x [M, C_in*H*W] -> [M, C_out*Ho*Wo]
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias) const;
  int64_t out_h = 0, out_w = 0, in_pixels = 0;
  torch::Tensor placement;  // float32 on the weights' device (moved on first use)
};

// N independent linear layers applied in one batched matmul: x [B, N, in] -> [B, N, out].
class AgentLinearImpl : public torch::nn::Module {
 public:
  AgentLinearImpl(int num_agents, int in, int out, bool split_k = false);
  torch::Tensor forward(const torch::Tensor& x);
  torch::Tensor weight, bias;  // [N, in, out], [N, out]
  bool split_k;                // the weight gradient as split-K (NetShape::split_k)
};
TORCH_MODULE(AgentLinear);

// x [A, B, in] x w [A, in, out] + b [A, out] -> [A, B, out] (baddbmm); with split_k and a
// gradient to compute, the backward pass computes w's gradient over split_k_slices(...) slices
// of the batch, summed (NetShape::split_k).
torch::Tensor agent_gemm(const torch::Tensor& x, const torch::Tensor& w, const torch::Tensor& b, bool split_k);

// The slices of the batch for the weight gradient of A per-agent in x out matrices over a
// batch of B: enough that the A x in x out output, in tiles of 128 x 128, makes ~256 blocks,
// each slice at least 256 rows, and the slices dividing B (1: no split).
int64_t split_k_slices(int64_t A, int64_t B, int64_t in, int64_t out);

struct PolicyOutput {
  torch::Tensor logits;  // [B, N, 5]
  torch::Tensor value;   // [B] (normalized units when the trainer normalizes values)
};

class GaloppNetImpl : public torch::nn::Module {
 public:
  explicit GaloppNetImpl(const NetShape& shape);

  // [B, N, 2, g, g] float, [B, N, 6] raw state -> [B, N, feat + 6]
  torch::Tensor embed(const torch::Tensor& obs, const torch::Tensor& state);
  // Actor logits from embeddings and the uint8 adjacency [B, N, N]; last_action [B, N]
  // (integer, 0..4) is read when shape().last_action, else ignored.
  torch::Tensor actor_logits(const torch::Tensor& emb, const torch::Tensor& adjacency,
                             const torch::Tensor& last_action = {});
  // Centralized critic on embeddings: [B].
  torch::Tensor critic_value(const torch::Tensor& emb);
  // In place, without autograd: the critic's output becomes scale * output + shift (scalar
  // tensors on the weights' device), by rescaling its last layer (PopArt's preservation).
  void rescale_critic_output(const torch::Tensor& scale, const torch::Tensor& shift);
  PolicyOutput forward(const torch::Tensor& obs, const torch::Tensor& state, const torch::Tensor& adjacency,
                       const torch::Tensor& last_action = {});
  // The actors' logits (masked as shape().mask_blocked says), without the critic.
  torch::Tensor policy_logits(const torch::Tensor& obs, const torch::Tensor& state, const torch::Tensor& adjacency,
                              const torch::Tensor& last_action = {});

  // bool [B, N, 5]: the moves the local maps of obs [B, N, 2, g, g] show blocked (stay never).
  static torch::Tensor blocked_moves(const torch::Tensor& obs);
  // Logits of the blocked moves set to kMaskedLogit when shape().mask_blocked, else logits.
  torch::Tensor mask_logits(const torch::Tensor& logits, const torch::Tensor& obs) const;
  // Finite, so that p log p stays 0 for a blocked move (exp underflows to 0 exactly).
  static constexpr float kMaskedLogit = -1e9f;

  // D^-1/2 (A + I) D^-1/2 from uint8 [B, N, N] (float [B, N, N]).
  static torch::Tensor normalized_adjacency(const torch::Tensor& adjacency);
  // The learner's state normalization (docs/TRAINING.md): mu / (size - 1), and
  // sign(s) log1p(|s|) / log1p(T / 2) for covariance entries (0.5 per step at most).
  torch::Tensor normalize_state(const torch::Tensor& state) const;

  const NetShape& shape() const { return shape_; }
  int embedding_size() const { return embedding_size_; }

  // R networks of one shape (train/multi_run.h) in one batched pass: their parameters stacked
  // along a run dimension (torch::stack, so each run's gradients reach its own parameters), the
  // convolutions, linear layers and per-agent actors as batched GEMMs over the runs. Inputs are
  // the single pass's with a leading R: obs [R, B, N, 2, g, g], state [R, B, N, 6], adjacency
  // [R, B, N, N], last_action [R, B, N]; out: logits [R, B, N, 5] (masked as forward masks them)
  // and value [R, B]. The same function as each run's forward, up to float rounding. The shapes
  // must agree but for the map's size and the episode length (each run normalizes its own state).
  static PolicyOutput forward_stacked(const std::vector<GaloppNetImpl*>& runs, const torch::Tensor& obs,
                                      const torch::Tensor& state, const torch::Tensor& adjacency,
                                      const torch::Tensor& last_action = {});
  // "" when net can be stacked with this one (forward_stacked), else what differs.
  std::string stack_mismatch(const GaloppNetImpl& net) const;

 private:
  NetShape shape_;
  int embedding_size_ = 0;
  torch::nn::Conv2d conv1{nullptr}, conv2{nullptr}, conv3{nullptr};
  DenseConv dense1, dense2, dense3;  // used when shape.dense_conv
  torch::nn::Linear gcn{nullptr};
  torch::nn::Linear actor1{nullptr}, actor2{nullptr}, actor3{nullptr};  // shared actor
  AgentLinear agent1{nullptr}, agent2{nullptr}, agent3{nullptr};        // per-agent actors
  torch::nn::Linear critic1{nullptr}, critic2{nullptr}, critic3{nullptr};
};
TORCH_MODULE(GaloppNet);

// The parameters of from (a network of the same shape, e.g. a loaded policy) into to.
void load_parameters(GaloppNet& to, const GaloppNet& from);

}  // namespace galopp
