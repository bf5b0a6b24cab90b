#include "vecenv/vec_env.h"

#include <c10/core/DeviceGuard.h>

#include <cstdio>
#include <fstream>
#include <sstream>
#include <thread>

#include "common/errors.h"
#include "kernels/rules.h"
#include "vecenv/env_memory.h"

namespace galopp {

#ifndef GALOPP_WITH_CUDA
std::vector<std::string> cuda_step_variants() { return {}; }  // no CUDA backend in this build
#endif

#ifdef GALOPP_WITH_CUDA
void* current_cuda_stream(int device_index);   // vecenv/cuda_stream.cpp
int64_t cuda_free_bytes(int device_index);     // vecenv/cuda_stream.cpp
#endif

namespace {

std::string shape_string(const torch::Tensor& t) {
  std::string shape;
  for (auto n : t.sizes()) shape += (shape.empty() ? "" : ", ") + std::to_string(n);
  return "[" + shape + "]";
}

struct BufferSpec {
  Buffer id;
  const char* name;
  torch::ScalarType dtype;
};

constexpr BufferSpec kSpecs[] = {
    {Buffer::kObs, "obs", torch::kFloat32},
    {Buffer::kState, "state", torch::kFloat32},
    {Buffer::kAdjacency, "adjacency", torch::kUInt8},
    {Buffer::kLocalized, "localized", torch::kUInt8},
    {Buffer::kIsAnchor, "is_anchor", torch::kUInt8},
    {Buffer::kPosition, "position", torch::kInt32},
    {Buffer::kReward, "reward", torch::kFloat32},
    {Buffer::kDone, "done", torch::kUInt8},
    {Buffer::kT, "t", torch::kInt32},
    {Buffer::kFinalObs, "final_obs", torch::kFloat32},
    {Buffer::kFinalState, "final_state", torch::kFloat32},
    {Buffer::kFinalAdjacency, "final_adjacency", torch::kUInt8},
    {Buffer::kFinalLocalized, "final_localized", torch::kUInt8},
    {Buffer::kEpisodeStats, "episode_stats", torch::kFloat64},
    {Buffer::kEpisodesDone, "episodes_done", torch::kInt32},
    {Buffer::kActions, "actions", torch::kInt32},
    {Buffer::kPenalty, "penalty", torch::kFloat32},
    {Buffer::kAgentMaps, "agent_maps", torch::kFloat32},
    {Buffer::kMapId, "map_id", torch::kInt32},
    {Buffer::kEpisode, "episode", torch::kInt32},
    {Buffer::kRunningStats, "running_stats", torch::kFloat64},
};
static_assert(sizeof(kSpecs) / sizeof(kSpecs[0]) == static_cast<size_t>(Buffer::kCount), "every buffer has a spec");

std::vector<int64_t> buffer_shape(Buffer b, const EnvDims& d) {
  const int64_t E = d.num_envs, N = d.num_agents, g = d.window;
  switch (b) {
    case Buffer::kObs:
    case Buffer::kFinalObs:
      return {E, N, 2, g, g};
    case Buffer::kState:
    case Buffer::kFinalState:
      return {E, N, kStateDim};
    case Buffer::kAdjacency:
    case Buffer::kFinalAdjacency:
      return {E, N, N};
    case Buffer::kLocalized:
    case Buffer::kFinalLocalized:
    case Buffer::kIsAnchor:
    case Buffer::kActions:
      return {E, N};
    case Buffer::kPosition:
      return {E, N, 2};
    case Buffer::kEpisodeStats:
    case Buffer::kRunningStats:
      return {E, kNumStats};
    case Buffer::kPenalty:
      return {E, d.height, d.width};
    case Buffer::kAgentMaps:
      return {E, N, d.height, d.width};
    default:
      return {E};
  }
}

template <class T>
torch::Tensor upload(const std::vector<T>& host, torch::ScalarType dtype, torch::Device device) {
  auto cpu = torch::empty({static_cast<int64_t>(host.size())}, torch::dtype(dtype));
  std::memcpy(cpu.data_ptr(), host.data(), host.size() * sizeof(T));
  return cpu.to(device);
}

std::string gigabytes(int64_t bytes) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.2f GB", static_cast<double>(bytes) / 1e9);
  return text;
}

// The map's sides before the pool is built: the generator's size, or the map file's.
std::pair<int, int> map_sides(const EnvConfig& cfg) {
  if (cfg.generated_maps()) return {cfg.random_height, cfg.random_width};
  const GridMap m = resolve_map(cfg.map);
  return {m.height, m.width};
}

// Refuses (ValueError with the estimate) an env that cannot fit where it would live: its
// buffers and uploaded pool on the device, and the pool built on the host first.
void check_env_fits(const EnvConfig& cfg, int num_envs, const torch::Device& device) {
  const auto [height, width] = map_sides(cfg);
  const EnvMemory need = estimate_env_memory(cfg, num_envs, height, width);
  const int64_t host_free = free_memory_bytes(false, 0);
  // On the CPU the pool is held twice (the host arrays and the env's tensors).
  const int64_t host_need = device.is_cuda() ? need.pool : need.total() + need.pool;
  const std::string what = "a " + std::to_string(height) + " x " + std::to_string(width) + " map, " +
                           std::to_string(cfg.effective_pool_size()) + " map(s) in the pool, " +
                           std::to_string(num_envs) + " envs of " + std::to_string(cfg.num_agents) + " agents";
  auto refuse = [&](int64_t bytes, const std::string& where, int64_t free) {
    throw ValueError("VecEnv: " + what + " needs about " + gigabytes(bytes) + " (env buffers " +
                     gigabytes(need.buffers) + ", map pool " + gigabytes(need.pool) + ") but " + where + " has " +
                     gigabytes(free) + " free; use fewer envs (num_envs), a smaller map or a smaller pool_size");
  };
  if (host_free >= 0 && host_need > host_free) refuse(host_need, "the host", host_free);
  if (device.is_cuda()) {
    const int64_t device_free = free_memory_bytes(true, device.index());
    if (device_free >= 0 && need.total() > device_free) refuse(need.total(), device.str(), device_free);
  }
}

}  // namespace

EnvMemory estimate_env_memory(const EnvConfig& cfg, int num_envs, int height, int width) {
  EnvDims d;
  d.num_envs = num_envs;
  d.num_agents = cfg.num_agents;
  d.height = height;
  d.width = width;
  d.window = cfg.window();
  EnvMemory m;
  for (const auto& spec : kSpecs) {
    int64_t n = 1;
    for (int64_t s : buffer_shape(spec.id, d)) n *= s;
    m.buffers += n * static_cast<int64_t>(c10::elementSize(spec.dtype));
  }
  m.buffers += int64_t{num_envs} * cfg.num_agents * kNumActions * 4;  // the policy noise
  // Per map: obstacles (1 byte a cell), decay, free-cell list (4 each), FOV masks; its free count.
  const int64_t cells = int64_t{height} * width;
  m.pool = int64_t{cfg.effective_pool_size()} * (cells * (1 + 4 + 4 + 4 * int64_t{fov_words(cfg.window())}) + 4);
  return m;
}

int64_t free_memory_bytes(bool cuda, int device_index) {
  if (cuda) {
#ifdef GALOPP_WITH_CUDA
    return cuda_free_bytes(device_index);
#else
    return -1;
#endif
  }
  std::ifstream meminfo("/proc/meminfo");
  std::string line;
  while (std::getline(meminfo, line)) {
    if (line.rfind("MemAvailable:", 0) == 0) {
      std::istringstream in(line.substr(13));
      int64_t kb = -1;
      in >> kb;
      return kb < 0 ? -1 : kb * 1024;
    }
  }
  return -1;
}

const char* buffer_name(Buffer b) { return kSpecs[static_cast<int>(b)].name; }

VecEnv::VecEnv(const EnvConfig& config, int num_envs, uint64_t seed, torch::Device device, int num_threads,
               int env_offset, int stream_envs)
    : config_(config), device_(device) {
  if (env_offset < 0) throw ValueError("env_offset = " + std::to_string(env_offset) + ": expected >= 0");
  if (stream_envs < 0 || stream_envs > num_envs) {
    throw ValueError("stream_envs = " + std::to_string(stream_envs) + ": expected 0..num_envs (" +
                     std::to_string(num_envs) + ")");
  }
  // The device first: nothing is allocated on a device that cannot be used.
  if (device_.is_cuda()) {
#ifdef GALOPP_WITH_CUDA
    if (!torch::cuda::is_available()) {
      throw ValueError("device = cuda: no CUDA device is available to torch on this machine");
    }
#else
    throw ValueError("device = cuda: this build of galopp has no CUDA backend (GALOPP_CUDA=OFF)");
#endif
    const int count = static_cast<int>(torch::cuda::device_count());
    if (device_.has_index() && device_.index() >= count) {
      throw ValueError("device = " + device_.str() + ": this machine has " + std::to_string(count) + " CUDA device(s)");
    }
    // "cuda" means the current device: pin the index so that device checks compare equal.
    if (!device_.has_index()) device_ = torch::empty({1}, torch::dtype(torch::kUInt8).device(device_)).device();
  } else if (!device_.is_cpu()) {
    throw ValueError("device = " + device_.str() + ": expected cpu or cuda");
  }
  // Every entry point runs on the env's device (the backend sets kernel attributes and
  // allocates on the current device): device = cuda:1 works whatever device is current.
  const c10::DeviceGuard guard(device_);
  config_.validate("VecEnv");
  if (num_envs < 1 || num_envs > (1 << 24)) {
    throw ValueError("num_envs = " + std::to_string(num_envs) + ": expected 1..16777216");
  }
  check_env_fits(config_, num_envs, device_);
  pool_ = build_map_pool(config_, seed);
  dims_.num_envs = num_envs;
  dims_.num_agents = config_.num_agents;
  dims_.num_anchors = config_.num_anchors;
  dims_.height = pool_.height;
  dims_.width = pool_.width;
  dims_.sensing_range = config_.sensing_range;
  dims_.window = config_.window();
  dims_.rho2 = config_.comm_range_sq();
  dims_.episode_length = config_.episode_length;
  dims_.pool_size = pool_.size;
  dims_.map_sharing = config_.map_sharing == "centralized" ? kCentralized : kDecentralized;
  dims_.spawn = config_.spawn == "uniform" ? kSpawnUniform : kSpawnConnected;
  dims_.line_of_sight = config_.line_of_sight;
  dims_.rmax = static_cast<float>(config_.rmax);
  dims_.seed = seed;
  dims_.env_offset = env_offset;
  dims_.stream_envs = stream_envs;
  std::vector<AreaTap> tr, tc;
  dims_.max_taps_r = area_tap_table(dims_.height, dims_.window, &tr);
  dims_.max_taps_c = area_tap_table(dims_.width, dims_.window, &tc);
  static_assert(sizeof(AreaTap) == 8, "AreaTap is two 32-bit words");
  std::vector<int64_t> tr64(tr.size()), tc64(tc.size());
  std::memcpy(tr64.data(), tr.data(), tr.size() * sizeof(AreaTap));
  std::memcpy(tc64.data(), tc.data(), tc.size() * sizeof(AreaTap));
  taps_r_ = upload(tr64, torch::kInt64, device_);
  taps_c_ = upload(tc64, torch::kInt64, device_);
  pool_obstacles_ = upload(pool_.obstacles, torch::kUInt8, device_);
  pool_decay_ = upload(pool_.decay, torch::kFloat32, device_);
  pool_free_cells_ = upload(pool_.free_cells, torch::kInt32, device_);
  pool_free_count_ = upload(pool_.free_count, torch::kInt32, device_);
  pool_fov_ = upload(pool_.fov, torch::kInt32, device_);

  for (const auto& spec : kSpecs) {
    buffers_[static_cast<int>(spec.id)] =
        torch::zeros(buffer_shape(spec.id, dims_), torch::dtype(spec.dtype).device(device_));
  }
  noise_ = torch::zeros({num_envs, dims_.num_agents, kNumActions}, torch::dtype(torch::kFloat32).device(device_));
  if (device_.is_cuda()) {
#ifdef GALOPP_WITH_CUDA
    error_word_ = torch::zeros({4}, torch::dtype(torch::kInt32).device(device_));
    backend_ = make_cuda_backend(error_word_.data_ptr<int32_t>());
#endif
  } else {
    const int threads =
        num_threads > 0 ? num_threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
    backend_ = make_cpu_backend(threads);
  }
  reset();
}

VecEnv::~VecEnv() = default;

void* VecEnv::stream() const {
#ifdef GALOPP_WITH_CUDA
  if (device_.is_cuda()) return current_cuda_stream(device_.index());
#endif
  return nullptr;
}

EnvPtrs VecEnv::pointers(const int32_t* actions) const {
  EnvPtrs p;
  p.pool_obstacles = pool_obstacles_.data_ptr<uint8_t>();
  p.pool_decay = pool_decay_.data_ptr<float>();
  p.pool_free_cells = pool_free_cells_.data_ptr<int32_t>();
  p.pool_free_count = pool_free_count_.data_ptr<int32_t>();
  p.pool_fov = reinterpret_cast<const uint32_t*>(pool_fov_.data_ptr<int32_t>());
  p.taps_r = reinterpret_cast<const AreaTap*>(taps_r_.data_ptr<int64_t>());
  p.taps_c = reinterpret_cast<const AreaTap*>(taps_c_.data_ptr<int64_t>());
  p.actions = actions;
  auto f32 = [&](Buffer b) { return buffer(b).data_ptr<float>(); };
  auto u8 = [&](Buffer b) { return buffer(b).data_ptr<uint8_t>(); };
  auto i32 = [&](Buffer b) { return buffer(b).data_ptr<int32_t>(); };
  auto f64 = [&](Buffer b) { return buffer(b).data_ptr<double>(); };
  p.penalty = f32(Buffer::kPenalty);
  p.agent_maps = f32(Buffer::kAgentMaps);
  p.map_id = i32(Buffer::kMapId);
  p.episode = i32(Buffer::kEpisode);
  p.running = f64(Buffer::kRunningStats);
  p.obs = f32(Buffer::kObs);
  p.state = f32(Buffer::kState);
  p.adjacency = u8(Buffer::kAdjacency);
  p.localized = u8(Buffer::kLocalized);
  p.is_anchor = u8(Buffer::kIsAnchor);
  p.position = i32(Buffer::kPosition);
  p.reward = f32(Buffer::kReward);
  p.done = u8(Buffer::kDone);
  p.t = i32(Buffer::kT);
  p.final_obs = f32(Buffer::kFinalObs);
  p.final_state = f32(Buffer::kFinalState);
  p.final_adjacency = u8(Buffer::kFinalAdjacency);
  p.final_localized = u8(Buffer::kFinalLocalized);
  p.episode_stats = f64(Buffer::kEpisodeStats);
  p.episodes_done = i32(Buffer::kEpisodesDone);
  return p;
}

void VecEnv::reset() {
  if (started_) buffer(Buffer::kEpisode).add_(1);
  restart_episodes();
}

void VecEnv::reset(const torch::Tensor& mask) {
  if (!mask.defined()) throw TypeError("reset: mask is an undefined tensor");
  if (mask.scalar_type() != torch::kBool && mask.scalar_type() != torch::kUInt8) {
    throw TypeError(std::string("reset: mask dtype is ") + c10::toString(mask.scalar_type()) +
                    ", expected bool or uint8");
  }
  if (mask.device() != device_) {
    throw ValueError("reset: mask is on " + mask.device().str() + ", the env is on " + device_.str());
  }
  if (mask.dim() != 1 || mask.size(0) != dims_.num_envs) {
    throw ValueError("reset: mask has shape " + shape_string(mask) + ", expected [" + std::to_string(dims_.num_envs) +
                     "]");
  }
  const c10::DeviceGuard guard(device_);  // the constructor's reset has started every env
  // Nonzero entries select (a uint8 mask may hold any value).
  const torch::Tensor selected = mask.ne(0).to(torch::kUInt8);
  buffer(Buffer::kEpisode).add_(selected);
  backend_->reset(dims_, pointers(actions().data_ptr<int32_t>()), selected.data_ptr<uint8_t>(), stream());
}

void VecEnv::restart_episodes() {
  const c10::DeviceGuard guard(device_);  // kernels and allocations on this env's device
  started_ = true;
  backend_->reset(dims_, pointers(actions().data_ptr<int32_t>()), nullptr, stream());
}

void VecEnv::check_actions(const torch::Tensor& actions) const {
  if (!actions.defined()) throw TypeError("step: actions is an undefined tensor");
  if (actions.scalar_type() != torch::kInt32) {
    throw TypeError(std::string("step: actions dtype is ") + c10::toString(actions.scalar_type()) + ", expected int32");
  }
  if (actions.device() != device_) {
    throw ValueError("step: actions are on " + actions.device().str() + ", the env is on " + device_.str());
  }
  if (actions.dim() != 2 || actions.size(0) != dims_.num_envs || actions.size(1) != dims_.num_agents) {
    throw ValueError("step: actions shape is " + shape_string(actions) + ", expected [" +
                     std::to_string(dims_.num_envs) + ", " + std::to_string(dims_.num_agents) + "]");
  }
  if (!actions.is_contiguous()) throw ValueError("step: actions must be contiguous");
  if (device_.is_cpu()) {
    const int32_t* a = actions.data_ptr<int32_t>();
    for (int64_t k = 0; k < actions.numel(); ++k) {
      if (!is_valid_action(a[k])) {
        throw ValueError("step: action " + std::to_string(a[k]) + " of env " + std::to_string(k / dims_.num_agents) +
                         ", agent " + std::to_string(k % dims_.num_agents) +
                         " is out of range; expected 0..4 (stay, up, down, left, right)");
      }
    }
  }
}

void VecEnv::step(const torch::Tensor& actions) {
  const c10::DeviceGuard guard(device_);  // kernels and allocations on this env's device
  check_actions(actions);
  backend_->step(dims_, pointers(actions.data_ptr<int32_t>()), stream());
}

void VecEnv::step() { step(actions()); }

void VecEnv::baseline_actions(Baseline kind, torch::Tensor out) {
  const c10::DeviceGuard guard(device_);  // kernels and allocations on this env's device
  if (!out.defined()) out = actions();
  if (out.scalar_type() != torch::kInt32 || out.device() != device_ || !out.is_contiguous() ||
      out.numel() != static_cast<int64_t>(dims_.num_envs) * dims_.num_agents) {
    throw ValueError("baseline_actions: out must be a contiguous int32 [E, N] tensor on " + device_.str());
  }
  backend_->baseline(kind, dims_, pointers(actions().data_ptr<int32_t>()), out.data_ptr<int32_t>(), stream());
}

const torch::Tensor& VecEnv::policy_noise() {
  const c10::DeviceGuard guard(device_);  // kernels and allocations on this env's device
  backend_->policy_noise(dims_, pointers(actions().data_ptr<int32_t>()), noise_.data_ptr<float>(), stream());
  return noise_;
}

void VecEnv::check_errors() {
  if (!device_.is_cuda()) return;
  const c10::DeviceGuard guard(device_);
  const auto word = error_word_.cpu();
  const int32_t* w = word.data_ptr<int32_t>();
  if (w[0] != 0) {
    error_word_.zero_();
    throw ValueError("step: action " + std::to_string(w[3]) + " of env " + std::to_string(w[1]) + ", agent " +
                     std::to_string(w[2]) +
                     " is out of range; expected 0..4 (found on the device; envs with invalid "
                     "actions were not stepped)");
  }
}

int64_t VecEnv::memory_bytes() const {
  int64_t bytes = 0;
  for (const auto& b : buffers_) bytes += b.numel() * b.element_size();
  for (const auto* t :
       {&pool_obstacles_, &pool_decay_, &pool_free_cells_, &pool_free_count_, &pool_fov_, &taps_r_, &taps_c_}) {
    bytes += t->numel() * t->element_size();
  }
  return bytes;
}

}  // namespace galopp
