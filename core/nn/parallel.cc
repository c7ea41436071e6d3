// File: core/nn/parallel.cc
#include "core/nn/parallel.h"

#include <algorithm>
#include <atomic>
#include <thread>
#include <vector>

namespace transeg::nn {

namespace {
// Blocks per thread: with a few more blocks than threads, a thread that the
// OS deschedules (the development machine is shared) delays the call by one
// block instead of by its whole share.
constexpr int64_t kBlocksPerThread = 4;
}  // namespace

void ParallelFor(int64_t n, int num_threads, int64_t min_chunk,
                 const std::function<void(int64_t begin, int64_t end)>& fn) {
  if (n <= 0) return;
  const int64_t max_blocks =
      std::max<int64_t>(1, n / std::max<int64_t>(1, min_chunk));
  const int64_t threads =
      std::min<int64_t>(std::max(1, num_threads), max_blocks);
  if (threads == 1) {
    fn(0, n);
    return;
  }
  const int64_t blocks = std::min(max_blocks, threads * kBlocksPerThread);
  // Block b covers [b*n/blocks, (b+1)*n/blocks); threads claim blocks in
  // order from a shared counter.
  std::atomic<int64_t> next{0};
  auto worker = [&] {
    for (int64_t b = next.fetch_add(1); b < blocks; b = next.fetch_add(1)) {
      fn(b * n / blocks, (b + 1) * n / blocks);
    }
  };
  std::vector<std::thread> workers;
  workers.reserve(threads - 1);
  for (int64_t t = 1; t < threads; ++t) workers.emplace_back(worker);
  worker();
  for (std::thread& t : workers) t.join();
}

}  // namespace transeg::nn
