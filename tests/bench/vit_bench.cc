// File: tests/bench/vit_bench.cc
//
// Throughput of the ViT engine against the machine's sgemm rate, for
// docs/benchmarks.md. Counters: GFLOP/s (multiply-adds count 2), peak_rss_MB
// (VmHWM of the whole process so far: run one benchmark per process,
// --benchmark_filter, to read one case's peak).
//
//   build-vit/tests/bench/vit_bench --benchmark_filter=Sgemm
//   build-vit/tests/bench/vit_bench --benchmark_filter='VitForward/384/8/224'
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "benchmark/benchmark.h"
#include "core/nn/attention.h"
#include "core/nn/linear.h"
#include "core/vit/vit_model.h"
#include "tests/core/vit/deterministic_weights.h"

namespace transeg::vit {
namespace {

// VmHWM of /proc/self/status (kB): the peak resident set of this address
// space. getrusage's ru_maxrss would carry a parent's peak across exec.
double PeakRssMb() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
  }
  return -1;
}

// FLOPs of one forward pass: patch GEMM, then per block qkv, proj, fc1, fc2
// and the two attention products (Q K^T, P V) per head.
double ForwardFlops(const VitConfig& c, int grid_h, int grid_w) {
  const double n = static_cast<double>(grid_h) * grid_w,
               t = n + 1 + c.num_register_tokens, d = c.embed_dim,
               h = c.mlp_hidden, p = c.patch_size;
  const double block = 2 * t * d * (3 * d + d + 2 * h) + 4 * t * t * d;
  return 2 * n * 3 * p * p * d + c.depth * block;
}

// ArgPair sgemm: y[M, N] = x[M, K] W^T, M = tokens of ViT-S/8 at 224 or 480.
void BM_Sgemm(benchmark::State& state) {
  const int m = static_cast<int>(state.range(0));
  const int k = 384, n = 1536;
  const int threads = static_cast<int>(state.range(1));
  const nn::RowMatrix x = nn::RowMatrix::Random(m, k);
  const nn::LinearWeights w{nn::RowMatrix::Random(n, k), nn::Vector::Zero(n)};
  nn::RowMatrix y;
  for (auto _ : state) {
    nn::Linear(x, w, threads, &y);
    benchmark::DoNotOptimize(y.data());
  }
  state.counters["GFLOP/s"] = benchmark::Counter(
      2.0 * m * k * n * state.iterations() / 1e9, benchmark::Counter::kIsRate);
}
BENCHMARK(BM_Sgemm)
    ->ArgsProduct({{785, 3601}, {1, 2}})
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

// Args: query_tile, key_tile. One block's nn::SelfAttention of ViT-S/8 at
// 480x480 (3601 tokens, 6 heads of 64) on 1 thread, no probabilities: the
// tile-size sweep of docs/benchmarks.md. FLOPs: Q K^T and P V per head.
void BM_SelfAttention(benchmark::State& state) {
  const int tokens = 3601, heads = 6, d = 64;
  const nn::RowMatrix qkv = nn::RowMatrix::Random(tokens, 3 * heads * d);
  nn::AttentionOptions options;
  options.num_heads = heads;
  options.head_dim = d;
  options.query_tile = static_cast<int>(state.range(0));
  options.key_tile = static_cast<int>(state.range(1));
  nn::RowMatrix out(tokens, heads * d);
  for (auto _ : state) {
    nn::SelfAttention(qkv, options, 0, tokens, out, nullptr);
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["GFLOP/s"] = benchmark::Counter(
      4.0 * tokens * tokens * d * heads * state.iterations() / 1e9,
      benchmark::Counter::kIsRate);
}
BENCHMARK(BM_SelfAttention)
    ->ArgsProduct({{96, 128, 192, 256}, {128, 256, 512}})
    ->ArgNames({"query_tile", "key_tile"})
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

std::unique_ptr<VitModel> Model(int dim, int patch) {
  auto model = VitModel::FromTensors(
      testing::DeterministicWeights(5, dim, 12, patch, 224 / patch));
  return model.ok() ? *std::move(model) : nullptr;
}

// One square frame of `side`, Forward() end to end (preprocessing included)
// on `threads` threads.
void RunForward(benchmark::State& state, const VitModel& model, int side,
                int threads) {
  const cv::Mat image = testing::DeterministicImageBgr(9, side, side);
  ForwardOptions options;
  options.num_threads = threads;
  for (auto _ : state) {
    auto out = model.Forward(image, options);
    if (!out.ok())
      state.SkipWithError(std::string(out.status().message()).c_str());
    benchmark::DoNotOptimize(out->patch_tokens.data());
  }
  const int grid = side / model.config().patch_size;
  state.counters["GFLOP/s"] = benchmark::Counter(
      ForwardFlops(model.config(), grid, grid) * state.iterations() / 1e9,
      benchmark::Counter::kIsRate);
  state.counters["peak_rss_MB"] = PeakRssMb();
}

// Args: dim, patch, side, threads: a DINO ViT at depth 12.
void BM_VitForward(benchmark::State& state) {
  const auto model =
      Model(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  RunForward(state, *model, static_cast<int>(state.range(2)),
             static_cast<int>(state.range(3)));
}
BENCHMARK(BM_VitForward)
    ->ArgsProduct({{384}, {8}, {224, 480}, {1, 2}})
    ->ArgNames({"dim", "patch", "side", "threads"})
    ->MeasureProcessCPUTime()
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

// Args: registers, side, threads: DINOv2 ViT-S/14 (depth 12, the 37x37
// grid of 518) with 0 or 4 registers; at 518 the position embedding is used
// as it is.
void BM_Dinov2Forward(benchmark::State& state) {
  auto model = VitModel::FromTensors(testing::DeterministicDinov2Weights(
      5, 384, 12, 14, 37, static_cast<int>(state.range(0))));
  if (!model.ok()) {
    state.SkipWithError(std::string(model.status().message()).c_str());
    return;
  }
  RunForward(state, **model, static_cast<int>(state.range(1)),
             static_cast<int>(state.range(2)));
}
BENCHMARK(BM_Dinov2Forward)
    ->ArgsProduct({{0, 4}, {224, 518}, {1, 2}})
    ->ArgNames({"registers", "side", "threads"})
    ->MeasureProcessCPUTime()
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

// Args: frames, threads. ViT-S/8 at 224 on a batch, frames spread over
// threads by ForwardBatch; time per batch.
void BM_VitBatch(benchmark::State& state) {
  const auto model = Model(384, 8);
  std::vector<cv::Mat> frames;
  for (int i = 0; i < state.range(0); ++i) {
    frames.push_back(testing::DeterministicImageBgr(20 + i, 224, 224));
  }
  ForwardOptions options;
  options.num_threads = static_cast<int>(state.range(1));
  for (auto _ : state) {
    auto out = model->ForwardBatch(frames, options);
    if (!out.ok())
      state.SkipWithError(std::string(out.status().message()).c_str());
    benchmark::DoNotOptimize(out->data());
  }
  state.counters["frames/s"] = benchmark::Counter(
      static_cast<double>(frames.size()) * state.iterations(),
      benchmark::Counter::kIsRate);
  state.counters["GFLOP/s"] =
      benchmark::Counter(ForwardFlops(model->config(), 28, 28) * frames.size() *
                             state.iterations() / 1e9,
                         benchmark::Counter::kIsRate);
}
BENCHMARK(BM_VitBatch)
    ->ArgsProduct({{4}, {1, 2}})
    ->ArgNames({"frames", "threads"})
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace transeg::vit

BENCHMARK_MAIN();
