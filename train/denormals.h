#pragma once
// Subnormal floats flushed to zero while the learner runs on the CPU.
//
// Adam's second moments of parameters whose gradients stay zero (a ReLU unit that never
// fires, a masked action's logit) decay by beta2 every step into the subnormal range; on x86
// every op that reads a subnormal takes a microcode assist (~50x slower for sqrt). After a
// quick-preset run ~40% of the exp_avg_sq entries were subnormal. The guard sets FTZ and DAZ
// in the MXCSR of the calling thread and of every thread of ATen's intra-op pool, and
// restores them when it goes out of scope, so the environment's own threads and the rest of
// the program keep IEEE subnormals. Numbers below 1.18e-38 become 0: nothing the learner
// computes depends on them. A no-op on CUDA and off x86.
#include <vector>

namespace galopp {

class FlushDenormals {
 public:
  explicit FlushDenormals(bool enable);
  ~FlushDenormals();
  FlushDenormals(const FlushDenormals&) = delete;
  FlushDenormals& operator=(const FlushDenormals&) = delete;

 private:
  bool enabled_ = false;
  unsigned main_csr_ = 0;
  std::vector<unsigned> pool_csr_;  // per intra-op thread, by at::get_thread_num()
};

}  // namespace galopp
