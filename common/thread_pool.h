// A fixed pool of worker threads for the CPU backend: parallel_for over contiguous chunks,
// no allocation per call (the callable is passed by pointer).
#pragma once

#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <thread>
#include <vector>

namespace galopp {

class ThreadPool {
 public:
  explicit ThreadPool(int num_threads);
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  int size() const { return num_threads_; }

  // Calls f(begin, end) on disjoint chunks covering [0, n); returns when all are done.
  template <class F>
  void parallel_for(int n, F&& f) {
    using Fn = std::remove_reference_t<F>;
    run(
        n, [](void* ctx, int b, int e) { (*static_cast<Fn*>(ctx))(b, e); }, &f);
  }

 private:
  using Task = void (*)(void*, int, int);
  void run(int n, Task task, void* ctx);
  void worker(int index);
  void chunk(int index, int* begin, int* end) const;

  int num_threads_;
  std::vector<std::thread> workers_;
  std::mutex mu_;
  std::condition_variable start_cv_, done_cv_;
  uint64_t generation_ = 0;
  int pending_ = 0;
  bool stop_ = false;
  Task task_ = nullptr;
  void* ctx_ = nullptr;
  int n_ = 0;
};

}  // namespace galopp
