// File: tests/bench/selection_bench.cc
//
// Farthest point sampling at pool scale (design.md §1.2: O(N*k*d) time,
// O(N*d) memory). Two kinds of pool:
//   gaussian  i.i.d. N(0, 1) descriptors: no structure, so the
//             triangle-inequality skip almost never applies (worst case).
//   video     descriptors of frames of many videos: each sequence is a random
//             walk (consecutive frames are similar) around its own centre, as
//             real frame descriptors are.
// Arguments: N, d, budget, threads. Counters: ns per (frame x pick),
// distance rows evaluated per pick (fraction of N), peak resident memory.
//
//   build-sel/tests/bench/selection_bench --benchmark_filter=...
#include <sys/resource.h>

#include <random>

#include "benchmark/benchmark.h"
#include "core/selection/fps.h"

namespace transeg::selection {
namespace {

nn::RowMatrix GaussianPool(int64_t n, int d) {
  std::mt19937 rng(7);
  std::normal_distribution<float> g(0.0f, 1.0f);
  nn::RowMatrix x(n, d);
  for (int64_t i = 0; i < n * d; ++i) x.data()[i] = g(rng);
  return x;
}

// Sequences of 500 frames: centre ~ N(0, 4 I), then a random walk of step
// N(0, 0.05^2 I) per frame.
nn::RowMatrix VideoPool(int64_t n, int d) {
  std::mt19937 rng(8);
  std::normal_distribution<float> g(0.0f, 1.0f);
  nn::RowMatrix x(n, d);
  Eigen::VectorXf cur(d);
  for (int64_t i = 0; i < n; ++i) {
    if (i % 500 == 0) {
      for (int j = 0; j < d; ++j) cur(j) = 2.0f * g(rng);
    } else {
      for (int j = 0; j < d; ++j) cur(j) += 0.05f * g(rng);
    }
    x.row(i) = cur.transpose();
  }
  return x;
}

double PeakRssMiB() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) / 1024.0;  // KiB on Linux.
}

template <bool kVideo>
void BM_Fps(benchmark::State& state) {
  const int64_t n = state.range(0);
  const int d = static_cast<int>(state.range(1));
  const int budget = static_cast<int>(state.range(2));
  FpsOptions options;
  options.num_threads = static_cast<int>(state.range(3));
  const nn::RowMatrix x = kVideo ? VideoPool(n, d) : GaussianPool(n, d);
  for (auto _ : state) {
    auto picks = FarthestPointSampling(x, {}, budget, options);
    if (!picks.ok()) {
      state.SkipWithError(std::string(picks.status().message()).c_str());
      return;
    }
    benchmark::DoNotOptimize(picks->back().score);
  }
  state.counters["ns_per_frame_pick"] =
      benchmark::Counter(static_cast<double>(n) * budget,
                         benchmark::Counter::kIsIterationInvariantRate |
                             benchmark::Counter::kInvert);
  state.counters["pool_MiB"] =
      static_cast<double>(n) * d * sizeof(float) / (1024.0 * 1024.0);
  state.counters["peak_rss_MiB"] = PeakRssMiB();
}

void Args(benchmark::internal::Benchmark* b) {
  // The two targets, 1 and 2 threads.
  for (int t : {1, 2}) b->Args({100000, 384, 744, t});
  b->Args({1000000, 384, 100, 2});
  // Scaling: N, d and budget each varied around 10k x 384 x 100.
  for (int n : {10000, 30000, 100000, 300000}) b->Args({n, 384, 100, 2});
  for (int d : {64, 192, 768}) b->Args({100000, d, 100, 2});
  for (int k : {25, 200, 400}) b->Args({100000, 384, k, 2});
  b->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);
}

BENCHMARK(BM_Fps<false>)->Name("BM_FpsGaussian")->Apply(Args);
BENCHMARK(BM_Fps<true>)->Name("BM_FpsVideo")->Apply(Args);

}  // namespace
}  // namespace transeg::selection

BENCHMARK_MAIN();
