// Throughput of the scoring and data paths: confusion-matrix accumulation at
// RELLIS-3D size, the DAVIS boundary measure at 480p, colour -> id
// conversion at RUGD size, and synthetic frame rendering. Inputs are
// synthetic frames (seeded), so runs are comparable.
#include <benchmark/benchmark.h>

#include "core/data/ontology.h"
#include "core/data/synthetic.h"
#include "core/eval/confusion_matrix.h"
#include "core/eval/davis.h"

namespace transeg {
namespace {

data::SyntheticFrame Frame(int width, int height, int index) {
  data::SyntheticOptions options;
  options.width = width;
  options.height = height;
  return *data::SyntheticSequence::Create(options)->Frame(index);
}

void BM_ConfusionMatrixAdd(benchmark::State& state) {
  const data::SyntheticFrame gt = Frame(1920, 1200, 10),
                             pred = Frame(1920, 1200, 12);
  eval::ConfusionMatrix matrix(35, {0});
  for (auto _ : state) {
    benchmark::DoNotOptimize(matrix.Add(gt.labels, pred.labels));
  }
  state.SetItemsProcessed(state.iterations() * 1920 * 1200);
}
BENCHMARK(BM_ConfusionMatrixAdd)->Unit(benchmark::kMillisecond);

void BM_BoundaryMeasure480p(benchmark::State& state) {
  const data::SyntheticFrame gt = Frame(854, 480, 10),
                             pred = Frame(854, 480, 12);
  // Grass as the "object": a large mask with a long, ragged boundary.
  const cv::Mat g = gt.labels == 3, p = pred.labels == 3;
  for (auto _ : state) {
    benchmark::DoNotOptimize(eval::BoundaryMeasure(g, p));
  }
  state.SetItemsProcessed(state.iterations() * 854 * 480);
}
BENCHMARK(BM_BoundaryMeasure480p)->Unit(benchmark::kMillisecond);

void BM_ColoursToIdsRugdSize(benchmark::State& state) {
  const data::SyntheticFrame f = Frame(688, 550, 5);
  const cv::Mat rgb = *data::Ontology::Rellis3d().IdsToColours(f.labels);
  for (auto _ : state) {
    benchmark::DoNotOptimize(data::Ontology::Rellis3d().ColoursToIds(rgb));
  }
  state.SetItemsProcessed(state.iterations() * 688 * 550);
}
BENCHMARK(BM_ColoursToIdsRugdSize)->Unit(benchmark::kMillisecond);

void BM_SyntheticFrame(benchmark::State& state) {
  data::SyntheticOptions options;
  options.width = static_cast<int>(state.range(0));
  options.height = static_cast<int>(state.range(1));
  options.num_frames = 1000;
  const data::SyntheticSequence seq = *data::SyntheticSequence::Create(options);
  int i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(seq.Frame(i++ % 1000));
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_SyntheticFrame)
    ->Args({480, 320})
    ->Args({854, 480})
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace transeg

BENCHMARK_MAIN();
