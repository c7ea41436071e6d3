// File: tests/bench/weights_read_bench.cc
//
// Read throughput of the core/io weight readers on a ViT-B/8-sized model
// (85.8 M float32 parameters, 150 tensors, 343 MB), from the page cache.
// Counter: MB/s of file bytes.
//
// Safetensors needs nothing: the file is written with WriteSafetensors first.
// The torch case reads $TRANSEG_BENCH_PTH (skipped when unset), e.g. a
// ViT-B/8 state_dict saved by torch.save:
//   build-io/tests/bench/weights_read_bench
//   TRANSEG_BENCH_PTH=/tmp/vitb.pth build-io/tests/bench/weights_read_bench
#include <cstdlib>
#include <filesystem>
#include <string>

#include "benchmark/benchmark.h"
#include "core/io/safetensors.h"
#include "core/io/torch_checkpoint.h"

namespace transeg::io {
namespace {

// DINO ViT-B/8 tensor shapes (timm names), values arbitrary.
TensorMap VitBase8() {
  constexpr int64_t d = 768;
  TensorMap tensors;
  const auto add = [&](const std::string& name, std::vector<int64_t> shape) {
    Tensor& t = tensors[name];
    t.shape = std::move(shape);
    t.values.assign(static_cast<size_t>(t.NumElements()), 0.5f);
  };
  add("cls_token", {1, 1, d});
  add("pos_embed", {1, 785, d});
  add("patch_embed.proj.weight", {d, 3, 8, 8});
  add("patch_embed.proj.bias", {d});
  for (int i = 0; i < 12; ++i) {
    const std::string p = "blocks." + std::to_string(i) + ".";
    for (const char* norm : {"norm1", "norm2"}) {
      add(p + norm + ".weight", {d});
      add(p + norm + ".bias", {d});
    }
    add(p + "attn.qkv.weight", {3 * d, d});
    add(p + "attn.qkv.bias", {3 * d});
    add(p + "attn.proj.weight", {d, d});
    add(p + "attn.proj.bias", {d});
    add(p + "mlp.fc1.weight", {4 * d, d});
    add(p + "mlp.fc1.bias", {4 * d});
    add(p + "mlp.fc2.weight", {d, 4 * d});
    add(p + "mlp.fc2.bias", {d});
  }
  add("norm.weight", {d});
  add("norm.bias", {d});
  return tensors;
}

void BM_ReadSafetensorsVitB8(benchmark::State& state) {
  const std::filesystem::path path = std::filesystem::temp_directory_path() /
                                     "transeg_bench_vitb8.safetensors";
  if (!WriteSafetensors(path, VitBase8()).ok()) {
    state.SkipWithError("cannot write the benchmark file");
    return;
  }
  const auto bytes = static_cast<double>(std::filesystem::file_size(path));
  for (auto _ : state) {
    absl::StatusOr<TensorMap> tensors = ReadSafetensors(path);
    if (!tensors.ok()) state.SkipWithError("read failed");
    benchmark::DoNotOptimize(tensors);
  }
  state.counters["MB/s"] = benchmark::Counter(bytes / 1e6 * state.iterations(),
                                              benchmark::Counter::kIsRate);
  std::filesystem::remove(path);
}
BENCHMARK(BM_ReadSafetensorsVitB8)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// Argument: 1 checks every storage's CRC-32, 0 skips it.
void BM_ReadTorchCheckpoint(benchmark::State& state) {
  const char* path = std::getenv("TRANSEG_BENCH_PTH");
  if (path == nullptr) {
    state.SkipWithError("set TRANSEG_BENCH_PTH to a torch.save file");
    return;
  }
  TorchReadOptions options;
  options.verify_crc = state.range(0) != 0;
  const auto bytes = static_cast<double>(std::filesystem::file_size(path));
  for (auto _ : state) {
    absl::StatusOr<TensorMap> tensors = ReadTorchCheckpoint(path, options);
    if (!tensors.ok()) state.SkipWithError("read failed");
    benchmark::DoNotOptimize(tensors);
  }
  state.counters["MB/s"] = benchmark::Counter(bytes / 1e6 * state.iterations(),
                                              benchmark::Counter::kIsRate);
}
BENCHMARK(BM_ReadTorchCheckpoint)
    ->Arg(1)
    ->Arg(0)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace transeg::io

BENCHMARK_MAIN();
