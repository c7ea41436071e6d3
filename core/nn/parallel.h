// File: core/nn/parallel.h
//
// A static split of an index range over a few std::threads. The kernels in
// core/nn use it to run on 1..n cores without OpenMP or a global pool, so a
// caller decides the thread count per call (ForwardOptions::num_threads).
#ifndef TRANSEG_CORE_NN_PARALLEL_H_
#define TRANSEG_CORE_NN_PARALLEL_H_

#include <cstdint>
#include <functional>

namespace transeg::nn {

// Calls fn(begin, end) on disjoint chunks covering [0, n), on at most
// `num_threads` threads (the calling thread is one of them); the threads
// claim chunks dynamically, a few per thread. Chunks hold at least
// `min_chunk` indices, so small ranges stay on one thread. Returns when every
// chunk is done. `fn` must be safe to call concurrently on disjoint ranges.
// num_threads <= 1 runs fn(0, n) inline.
void ParallelFor(int64_t n, int num_threads, int64_t min_chunk,
                 const std::function<void(int64_t begin, int64_t end)>& fn);

}  // namespace transeg::nn

#endif  // TRANSEG_CORE_NN_PARALLEL_H_
