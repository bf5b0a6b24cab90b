// The binary's NCCL process group (compiled when CMake found nccl.h: GALOPP_WITH_NCCL).
#include <c10/cuda/CUDAFunctions.h>
#include <fmt/format.h>

#include <torch/csrc/distributed/c10d/PrefixStore.hpp>
#include <torch/csrc/distributed/c10d/ProcessGroup.hpp>
#include <torch/csrc/distributed/c10d/ProcessGroupNCCL.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

#include <cstdlib>
#include <string>

#include "train/distributed.h"
#include "common/errors.h"

namespace galopp {

c10::intrusive_ptr<c10d::ProcessGroup> make_nccl_group(const RankEnvironment& env, int timeout_s) {
  const int devices = static_cast<int>(c10::cuda::device_count());
  if (env.local_rank >= devices) {
    throw ValueError(
        fmt::format("distributed: LOCAL_RANK = {} but this host has {} CUDA device(s)", env.local_rank, devices));
  }
  c10::cuda::set_device(static_cast<c10::DeviceIndex>(env.local_rank));
  c10d::TCPStoreOptions opts;
  opts.port = static_cast<uint16_t>(env.master_port);
  // Under `--nproc-per-node` the launcher hosts the store (GALOPP_LAUNCHER_STORE=1) on a port
  // the kernel picked; under torchrun its agent does (TORCHELASTIC_USE_AGENT_STORE=True).
  const char* launcher = std::getenv("GALOPP_LAUNCHER_STORE");
  const char* agent = std::getenv("TORCHELASTIC_USE_AGENT_STORE");
  const bool hosted = (launcher && std::string(launcher) == "1") || (agent && std::string(agent) == "True");
  opts.isServer = env.rank == 0 && !hosted;
  opts.numWorkers = env.world_size;
  opts.waitWorkers = false;
  opts.timeout = std::chrono::seconds(timeout_s);
  auto tcp = c10::make_intrusive<c10d::TCPStore>(env.master_addr, opts);
  auto store = c10::make_intrusive<c10d::PrefixStore>("galopp_nccl", tcp);
  auto nccl_opts = c10d::ProcessGroupNCCL::Options::create();
  nccl_opts->timeout = std::chrono::seconds(timeout_s);
  const at::Device device(at::kCUDA, static_cast<c10::DeviceIndex>(env.local_rank));
  auto backend = c10::make_intrusive<c10d::ProcessGroupNCCL>(store, env.rank, env.world_size, nccl_opts);
  backend->setBoundDeviceId(device);
  backend->eagerConnectSingleDevice(device);
  auto group = c10::make_intrusive<c10d::ProcessGroup>(store, env.rank, env.world_size);
  group->setDefaultBackend(c10d::ProcessGroup::BackendType::NCCL);
  group->setBackend(c10::DeviceType::CUDA, c10d::ProcessGroup::BackendType::NCCL, backend);
  return group;
}

}  // namespace galopp
