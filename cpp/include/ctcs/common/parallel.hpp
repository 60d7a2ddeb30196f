// Data-parallel loops on std::threads (no OpenMP: the batches run while Python has released
// the GIL, and the thread count is the caller's).
#pragma once

#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace ctcs::common {

/// Run f(worker, i) for i in [0, n) on up to `threads` std::threads; worker ∈ [0, threads)
/// names the thread (for per-thread scratch). Items are handed out in chunks of `chunk`
/// (dynamic schedule). The first exception thrown by any f is rethrown here after every
/// thread has stopped; the remaining items are then skipped.
template <class F>
void parallel_for(int n, int threads, F&& f, int chunk = 16) {
  threads = std::max(1, std::min(threads, n));
  chunk = std::max(1, chunk);
  if (threads == 1) {
    for (int i = 0; i < n; ++i) f(0, i);
    return;
  }
  std::atomic<int> next{0};
  std::exception_ptr error;
  std::mutex error_mutex;
  auto work = [&](int worker) {
    try {
      for (;;) {
        const int begin = next.fetch_add(chunk);
        if (begin >= n) break;
        const int end = std::min(n, begin + chunk);
        for (int i = begin; i < end; ++i) f(worker, i);
      }
    } catch (...) {
      std::lock_guard<std::mutex> lock(error_mutex);
      if (!error) error = std::current_exception();
      next.store(n);
    }
  };
  std::vector<std::thread> pool;
  pool.reserve(threads - 1);
  for (int w = 1; w < threads; ++w) pool.emplace_back(work, w);
  work(0);
  for (auto& t : pool) t.join();
  if (error) std::rethrow_exception(error);
}

/// parallel_for with per-thread scratch: body(i, state) for i in [0, n), one item at a time;
/// each thread makes its own state with make_state() (returning a pointer-like owner, e.g.
/// std::unique_ptr) on its first item, so scratch is never shared between threads.
template <class MakeState, class F>
void parallel_for_with_state(int n, int threads, MakeState&& make_state, F&& body) {
  threads = std::max(1, std::min(threads, n));
  std::vector<decltype(make_state())> states(threads);
  parallel_for(
      n, threads,
      [&](int worker, int i) {
        if (!states[worker]) states[worker] = make_state();
        body(i, *states[worker]);
      },
      /*chunk=*/1);
}

}  // namespace ctcs::common
