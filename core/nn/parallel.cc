// File: core/nn/parallel.cc
#include "core/nn/parallel.h"

#include <algorithm>
#include <thread>
#include <vector>

namespace transeg::nn {

void ParallelFor(int64_t n, int num_threads, int64_t min_chunk,
                 const std::function<void(int64_t begin, int64_t end)>& fn) {
  if (n <= 0) return;
  const int64_t max_chunks =
      std::max<int64_t>(1, n / std::max<int64_t>(1, min_chunk));
  const int64_t chunks =
      std::min<int64_t>(std::max(1, num_threads), max_chunks);
  if (chunks == 1) {
    fn(0, n);
    return;
  }
  std::vector<std::thread> workers;
  workers.reserve(chunks - 1);
  // Chunk c covers [c*n/chunks, (c+1)*n/chunks): sizes differ by at most one.
  for (int64_t c = 1; c < chunks; ++c) {
    workers.emplace_back(fn, c * n / chunks, (c + 1) * n / chunks);
  }
  fn(0, n / chunks);
  for (std::thread& t : workers) t.join();
}

}  // namespace transeg::nn
