#include "train/denormals.h"

#include <ATen/Parallel.h>

#if defined(__x86_64__) || defined(__i386__)
#include <xmmintrin.h>
#define GALOPP_HAVE_MXCSR 1
#endif

namespace galopp {

#if GALOPP_HAVE_MXCSR
namespace {
constexpr unsigned kFtzDaz = 0x8040;  // MXCSR bits 15 (flush to zero) and 6 (denormals are zero)

// Runs f(thread index) once on every thread of ATen's pool: a range of one index per thread
// with grain 1 gives each thread exactly one chunk.
template <typename F>
void on_every_pool_thread(int n, F f) {
  at::parallel_for(0, n, 1, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) f(at::get_thread_num());
  });
}
}  // namespace
#endif

FlushDenormals::FlushDenormals(bool enable) {
#if GALOPP_HAVE_MXCSR
  if (!enable) return;
  enabled_ = true;
  main_csr_ = _mm_getcsr();
  const int n = at::get_num_threads();
  pool_csr_.assign(static_cast<size_t>(n), main_csr_);
  on_every_pool_thread(n, [&](int t) {
    if (t < 0 || t >= n) return;
    pool_csr_[static_cast<size_t>(t)] = _mm_getcsr();
    _mm_setcsr(pool_csr_[static_cast<size_t>(t)] | kFtzDaz);
  });
  _mm_setcsr(main_csr_ | kFtzDaz);
#else
  (void)enable;
#endif
}

FlushDenormals::~FlushDenormals() {
#if GALOPP_HAVE_MXCSR
  if (!enabled_) return;
  const int n = static_cast<int>(pool_csr_.size());
  on_every_pool_thread(n, [&](int t) {
    if (t >= 0 && t < n) _mm_setcsr(pool_csr_[static_cast<size_t>(t)]);
  });
  _mm_setcsr(main_csr_);
#endif
}

}  // namespace galopp
