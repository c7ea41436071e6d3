// Durable ingest throughput of the embedded store, against the floor it is
// built on: writing the same bytes to a file and fsyncing it. PutFrame does
// that plus a rename, a directory fsync, a decode of the image and a SQLite
// commit (a WAL fsync), so the ratio says what the bookkeeping costs.
#include <fcntl.h>
#include <unistd.h>

#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "benchmark/benchmark.h"
#include "core/store/sqlite_store.h"
#include "core/util/temp_dir.h"
#include "opencv2/core.hpp"
#include "opencv2/imgcodecs.hpp"

namespace transeg::store {
namespace {

// A camera-like 854x480 JPEG (smooth gradients plus noise), ~100 KB.
std::string FrameJpeg(int seed) {
  cv::Mat image(480, 854, CV_8UC3);
  cv::RNG rng(seed);
  for (int y = 0; y < image.rows; ++y) {
    for (int x = 0; x < image.cols; ++x) {
      image.at<cv::Vec3b>(y, x) =
          cv::Vec3b(static_cast<uchar>(x / 4 + rng.uniform(0, 24)),
                    static_cast<uchar>(y / 2 + rng.uniform(0, 24)),
                    static_cast<uchar>((x + y) / 6 + rng.uniform(0, 24)));
    }
  }
  std::vector<uchar> buffer;
  cv::imencode(".jpg", image, buffer, {cv::IMWRITE_JPEG_QUALITY, 90});
  return std::string(buffer.begin(), buffer.end());
}

const std::vector<std::string>& Frames() {
  static const std::vector<std::string> frames = [] {
    std::vector<std::string> f;
    for (int i = 0; i < 16; ++i) f.push_back(FrameJpeg(i));
    return f;
  }();
  return frames;
}

// Baseline: open, write, fsync, close one file per frame.
void BM_FsyncedFileWrite(benchmark::State& state) {
  auto dir = TempDir::Create("transeg_bench_");
  int64_t i = 0;
  for (auto _ : state) {
    const std::string& bytes = Frames()[i % Frames().size()];
    const std::string path = (dir.value()->path() / absl::StrCat(i++)).string();
    const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (::write(fd, bytes.data(), bytes.size()) !=
        static_cast<ssize_t>(bytes.size())) {
      state.SkipWithError("write failed");
    }
    ::fsync(fd);
    ::close(fd);
  }
  state.SetItemsProcessed(state.iterations());
  state.SetBytesProcessed(state.iterations() *
                          static_cast<int64_t>(Frames()[0].size()));
}
BENCHMARK(BM_FsyncedFileWrite)->Unit(benchmark::kMillisecond)->UseRealTime();

// SqliteStore::PutFrame of new frames (each index once), acknowledged durable.
void BM_PutFrame(benchmark::State& state) {
  auto dir = TempDir::Create("transeg_bench_");
  auto store = OpenSqliteStore({.data_dir = dir.value()->path()});
  if (!store.ok()) {
    state.SkipWithError(std::string(store.status().message()).c_str());
    return;
  }
  FrameUpload frame;
  frame.sequence_id = "bench";
  int64_t i = 0;
  for (auto _ : state) {
    state.PauseTiming();
    // Distinct bytes per index, or the content-addressed blob would be reused.
    frame.encoded = Frames()[i % Frames().size()];
    frame.encoded.append(
        absl::StrCat(i));  // trailing bytes after EOI are ignored by decoders
    frame.index = i++;
    state.ResumeTiming();
    if (!(*store)->PutFrame(frame).ok()) state.SkipWithError("PutFrame failed");
  }
  state.SetItemsProcessed(state.iterations());
  state.SetBytesProcessed(state.iterations() *
                          static_cast<int64_t>(Frames()[0].size()));
}
BENCHMARK(BM_PutFrame)->Unit(benchmark::kMillisecond)->UseRealTime();

// Re-sending a stored frame: hash + one indexed lookup, nothing written.
void BM_PutFrameAlreadyPresent(benchmark::State& state) {
  auto dir = TempDir::Create("transeg_bench_");
  auto store = OpenSqliteStore({.data_dir = dir.value()->path()});
  FrameUpload frame;
  frame.sequence_id = "bench";
  frame.index = 0;
  frame.encoded = Frames()[0];
  if (!store.ok() || !(*store)->PutFrame(frame).ok()) {
    state.SkipWithError("setup failed");
    return;
  }
  for (auto _ : state) {
    if (!(*store)->PutFrame(frame).ok()) state.SkipWithError("PutFrame failed");
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_PutFrameAlreadyPresent)
    ->Unit(benchmark::kMicrosecond)
    ->UseRealTime();

}  // namespace
}  // namespace transeg::store

BENCHMARK_MAIN();
