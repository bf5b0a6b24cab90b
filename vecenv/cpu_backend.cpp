// CPU backend: a loop over environments, split across a thread pool; each environment runs
// the shared rules of kernels/env_core.h serially.
#include "vecenv/backend.h"
#include "common/thread_pool.h"

namespace galopp {
namespace {

class CpuBackend final : public Backend {
 public:
  explicit CpuBackend(int num_threads) : pool_(num_threads) {}

  void reset(const EnvDims& d, const EnvPtrs& p, const uint8_t* mask, void*) override {
    pool_.parallel_for(d.num_envs, [&](int begin, int end) {
      EnvScratch s;
      for (int e = begin; e < end; ++e) {
        if (mask == nullptr || mask[e] != 0) reset_env(SerialPar{}, EnvView{d, p, e}, s, true);
      }
    });
  }

  void step(const EnvDims& d, const EnvPtrs& p, void*) override {
    pool_.parallel_for(d.num_envs, [&](int begin, int end) {
      EnvScratch s;
      for (int e = begin; e < end; ++e) step_env(SerialPar{}, EnvView{d, p, e}, s);
    });
  }

  void baseline(Baseline kind, const EnvDims& d, const EnvPtrs& p, int32_t* out, void*) override {
    pool_.parallel_for(d.num_envs, [&](int begin, int end) {
      for (int e = begin; e < end; ++e) {
        baseline_actions(kind, EnvView{d, p, e}, out + static_cast<int64_t>(e) * d.num_agents);
      }
    });
  }

  void policy_noise(const EnvDims& d, const EnvPtrs& p, float* out, void*) override {
    const int per_env = d.num_agents * kNumActions;
    pool_.parallel_for(d.num_envs, [&](int begin, int end) {
      for (int e = begin; e < end; ++e) {
        const EnvView v{d, p, e};
        for (int k = 0; k < per_env; ++k) out[static_cast<int64_t>(e) * per_env + k] = galopp::policy_noise(v, k);
      }
    });
  }

  int num_threads() const override { return pool_.size(); }

 private:
  ThreadPool pool_;
};

}  // namespace

std::unique_ptr<Backend> make_cpu_backend(int num_threads) { return std::make_unique<CpuBackend>(num_threads); }

}  // namespace galopp
