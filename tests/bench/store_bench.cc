// Store throughput. Two parts:
//
// 1. Durable ingest of the embedded store against the floor it is built on:
//    writing the same bytes to a file and fsyncing it (BM_FsyncedFileWrite,
//    BM_PutFrame, BM_PutFrameAlreadyPresent). PutFrame does that plus a
//    rename, a directory fsync, a decode of the image and a SQLite commit (a
//    WAL fsync), so the ratio says what the bookkeeping costs.
//
// 2. Issue 16: the same store operations on every back end in one run,
//    SQLite (the baseline) against PostgreSQL with its blobs in a directory
//    and PostgreSQL with its blobs in an S3 bucket: PutFrame of new frames
//    (64x48 noise JPEGs and a real 854x480 DAVIS frame), ReadFrame,
//    ListFrames and GetSequence of a 400-frame sequence, PutMask, and
//    BlobStore::Put alone, which says how much of a PutFrame is the blob.
//    The servers are real and started here: PostgreSQL 15 (initdb +
//    postgres in a temporary directory, fsync on;
//    tests/testing/postgres_server.h) and OpenStack Swift with s3api
//    (tests/testing/swift_server.h). A back end whose server is not
//    installed is left out, with the reason on stderr.
//
// Run from the repository root (the DAVIS frame at
// $TRANSEG_SAMPLE_DATA/davis2016/..., default ../shared/data), e.g.
//   build/tests/bench/store_bench --benchmark_repetitions=3
//       --benchmark_report_aggregates_only=true
#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "benchmark/benchmark.h"
#include "core/store/blob_store.h"
#include "core/store/file_blob_store.h"
#include "core/store/postgres_store.h"
#include "core/store/s3_blob_store.h"
#include "core/store/sqlite_store.h"
#include "core/util/temp_dir.h"
#include "opencv2/core.hpp"
#include "opencv2/imgcodecs.hpp"
#include "tests/bench/bench_sample_data.h"
#include "tests/bench/process_cpu.h"
#include "tests/testing/postgres_server.h"
#include "tests/testing/swift_server.h"
#include "tests/testing/test_images.h"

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

// ---------------------------------------------------------------------------
// Issue 16: every back end in one run.

constexpr char kBucket[] = "transeg-store-bench";
// Frames of the sequence that ListFrames, GetSequence and PutMask work on.
constexpr int kListedFrames = 400;
constexpr char kListedSequence[] = "listed";
constexpr char kReadSequence[] = "read";
constexpr int kSmallWidth = 64;
constexpr int kSmallHeight = 48;

// One store back end, opened once for the whole run; each benchmark writes
// its own new sequences, so runs never collide.
struct Backend {
  std::string name;  // "sqlite", "postgres_files", "postgres_s3"
  std::unique_ptr<Store> store;
  // The blob store under a PostgreSQL store, shared with it; null for SQLite
  // (whose blobs are its own directory).
  std::shared_ptr<BlobStore> blobs;
};

// A number no earlier call in this run has returned.
int64_t NextUnique() {
  static std::atomic<int64_t> next{0};
  return next.fetch_add(1);
}

// Bytes of the same image that no earlier call in this run has made: the
// bytes after a JPEG's EOI are ignored by decoders, and a new digest makes
// the blob new (a blob already present would cost a lookup, not a write).
std::string Distinct(const std::string& jpeg) {
  return absl::StrCat(jpeg, "#", NextUnique());
}

// Small frames: 64x48 noise JPEGs (the replicas test's frames), ~3.4 KB.
const std::vector<std::string>& SmallFrames() {
  static const std::vector<std::string> frames = [] {
    std::vector<std::string> f;
    for (int i = 0; i < 16; ++i) {
      f.push_back(testing::NoiseJpeg(kSmallWidth, kSmallHeight, i));
    }
    return f;
  }();
  return frames;
}

// DAVIS blackswan frame 0, 854x480, 72 KB (exits 1 when missing).
const std::string& DavisFrame() {
  static const std::string frame =
      bench::ReadBytesOrExit(bench::BlackswanFramePath(0));
  return frame;
}

// A 64x48 grey label PNG unique to `n`: a filled square, and the bits of n
// as 0/1 labels along the top row.
std::string SmallMask(int64_t n) {
  cv::Mat labels(kSmallHeight, kSmallWidth, CV_8U, cv::Scalar(0));
  labels(cv::Rect(16, 12, 24, 24)).setTo(1);
  for (int bit = 0; bit < kSmallWidth && bit < 63; ++bit) {
    labels.at<uchar>(0, bit) = static_cast<uchar>((n >> bit) & 1);
  }
  std::vector<uchar> png;
  cv::imencode(".png", labels, png);
  return std::string(png.begin(), png.end());
}

// A name no earlier benchmark in this run has used.
std::string NewSequenceId(const char* prefix) {
  return absl::StrCat(prefix, "-", NextUnique());
}

// PutFrame of new frames, each index once, acknowledged durable; one
// sequence per thread.
void PutNewFrames(benchmark::State& state, Backend* backend,
                  const std::function<const std::string&(int64_t)>& image) {
  FrameUpload frame;
  frame.sequence_id = NewSequenceId("put");
  int64_t i = 0;
  int64_t bytes = 0;
  for (auto _ : state) {
    state.PauseTiming();
    frame.encoded = Distinct(image(i));
    frame.index = i++;
    bytes += static_cast<int64_t>(frame.encoded.size());
    state.ResumeTiming();
    absl::StatusOr<PutOutcome> put = backend->store->PutFrame(frame);
    if (!put.ok() || *put != PutOutcome::kStored) {
      state.SkipWithError(put.ok()
                              ? "not stored"
                              : std::string(put.status().message()).c_str());
      return;
    }
  }
  state.SetItemsProcessed(state.iterations());
  state.SetBytesProcessed(bytes);
}

void BM_PutFrameSmall(benchmark::State& state, Backend* backend) {
  PutNewFrames(state, backend, [](int64_t i) -> const std::string& {
    return SmallFrames()[i % SmallFrames().size()];
  });
}

void BM_PutFrameDavis(benchmark::State& state, Backend* backend) {
  PutNewFrames(state, backend,
               [](int64_t) -> const std::string& { return DavisFrame(); });
}

// ReadFrame of a stored DAVIS frame (read and digest check).
void BM_ReadFrameDavis(benchmark::State& state, Backend* backend) {
  for (auto _ : state) {
    absl::StatusOr<std::string> bytes =
        backend->store->ReadFrame(kReadSequence, 0);
    if (!bytes.ok()) {
      state.SkipWithError(std::string(bytes.status().message()).c_str());
      return;
    }
    benchmark::DoNotOptimize(bytes->data());
  }
  state.SetItemsProcessed(state.iterations());
  state.SetBytesProcessed(state.iterations() *
                          static_cast<int64_t>(DavisFrame().size()));
}

// ListFrames of all 400 frames of a sequence; an item is one call.
void BM_ListFrames400(benchmark::State& state, Backend* backend) {
  for (auto _ : state) {
    absl::StatusOr<std::vector<FrameRecord>> frames =
        backend->store->ListFrames(kListedSequence, 0, kListedFrames);
    if (!frames.ok() || frames->size() != kListedFrames) {
      state.SkipWithError("ListFrames failed");
      return;
    }
  }
  state.SetItemsProcessed(state.iterations());
}

// GetSequence of the 400-frame sequence (its size, ranges, bytes, times).
void BM_GetSequence400(benchmark::State& state, Backend* backend) {
  for (auto _ : state) {
    absl::StatusOr<SequenceInfo> info =
        backend->store->GetSequence(kListedSequence);
    if (!info.ok() || info->frame_count != kListedFrames) {
      state.SkipWithError("GetSequence failed");
      return;
    }
  }
  state.SetItemsProcessed(state.iterations());
}

// PutMask of new annotation PNGs (64x48, unique bytes each) on the frames of
// the 400-frame sequence in turn: a new blob and a row each time.
void BM_PutMask(benchmark::State& state, Backend* backend) {
  MaskUpload mask;
  mask.sequence_id = kListedSequence;
  mask.kind = MaskKind::kAnnotation;
  mask.ontology = "davis";
  mask.author = "store_bench";
  for (auto _ : state) {
    state.PauseTiming();
    const int64_t n = NextUnique();
    mask.index = n % kListedFrames;
    mask.png = SmallMask(n);
    state.ResumeTiming();
    if (absl::StatusOr<MaskOutcome> put = backend->store->PutMask(mask);
        !put.ok()) {
      state.SkipWithError(std::string(put.status().message()).c_str());
      return;
    }
  }
  state.SetItemsProcessed(state.iterations());
}

// BlobStore::Put of new bytes alone: the blob part of a PutFrame.
void BlobPut(benchmark::State& state, BlobStore* blobs,
             const std::function<const std::string&(int64_t)>& image) {
  int64_t bytes = 0;
  int64_t i = 0;
  for (auto _ : state) {
    state.PauseTiming();
    const std::string blob = Distinct(image(i++));
    bytes += static_cast<int64_t>(blob.size());
    state.ResumeTiming();
    if (absl::StatusOr<std::string> put = blobs->Put(blob); !put.ok()) {
      state.SkipWithError(std::string(put.status().message()).c_str());
      return;
    }
  }
  state.SetItemsProcessed(state.iterations());
  state.SetBytesProcessed(bytes);
}

// Fills the sequences the read benchmarks use. Errors: the store's.
absl::Status FillReadSequences(Store& store) {
  FrameUpload frame;
  frame.sequence_id = kReadSequence;
  frame.index = 0;
  frame.encoded = DavisFrame();
  if (absl::StatusOr<PutOutcome> put = store.PutFrame(frame); !put.ok()) {
    return put.status();
  }
  frame.sequence_id = kListedSequence;
  for (int i = 0; i < kListedFrames; ++i) {
    frame.index = i;
    frame.encoded = Distinct(SmallFrames()[i % SmallFrames().size()]);
    if (absl::StatusOr<PutOutcome> put = store.PutFrame(frame); !put.ok()) {
      return put.status();
    }
  }
  return absl::OkStatus();
}

// The back ends of the run and what they live on. Members go in reverse:
// the stores close, then Swift stops, then the directories go. The shared
// PostgreSQL server stops at exit.
struct Backends {
  std::vector<std::unique_ptr<TempDir>> dirs;
  std::unique_ptr<testing::SwiftServer> swift;
  std::vector<std::unique_ptr<Backend>> open;
};

// Exits 1 with `what` and the status when `status` is not OK.
void CheckOrExit(const absl::Status& status, const std::string& what) {
  if (status.ok()) return;
  std::fprintf(stderr, "%s: %s\n", what.c_str(), status.ToString().c_str());
  std::exit(1);
}

// A new temporary directory (exits 1 when it cannot be made).
const std::filesystem::path& NewDir(Backends& backends) {
  absl::StatusOr<std::unique_ptr<TempDir>> dir =
      TempDir::Create("transeg_store_bench_");
  CheckOrExit(dir.status(), "temporary directory");
  backends.dirs.push_back(*std::move(dir));
  return backends.dirs.back()->path();
}

// Opens SQLite, and PostgreSQL over files and over Swift where they are
// installed (saying on stderr why one is left out). A server that is
// installed but fails to start exits 1: a benchmark that silently drops a
// back end would hide that.
void OpenBackends(Backends& backends) {
  absl::StatusOr<std::unique_ptr<Store>> sqlite =
      OpenSqliteStore({.data_dir = NewDir(backends)});
  CheckOrExit(sqlite.status(), "sqlite");
  backends.open.push_back(std::make_unique<Backend>(
      Backend{"sqlite", *std::move(sqlite), nullptr}));

  // The shared test server, started here on the main thread (the
  // postmaster dies with the thread that started it).
  absl::StatusOr<testing::PostgresServer*> postgres =
      testing::SharedPostgresServer();
  if (absl::IsNotFound(postgres.status())) {
    std::fprintf(stderr, "postgres_* left out: %s\n",
                 std::string(postgres.status().message()).c_str());
    return;
  }
  CheckOrExit(postgres.status(), "postgres");
  auto open_postgres = [&](const std::string& name,
                           std::shared_ptr<BlobStore> blobs) {
    absl::StatusOr<std::string> db = (*postgres)->CreateDatabase();
    CheckOrExit(db.status(), name);
    absl::StatusOr<std::unique_ptr<Store>> store =
        OpenPostgresStore({.conninfo = *db, .blobs = blobs});
    CheckOrExit(store.status(), name);
    backends.open.push_back(std::make_unique<Backend>(
        Backend{name, *std::move(store), std::move(blobs)}));
  };

  absl::StatusOr<std::unique_ptr<FileBlobStore>> files =
      FileBlobStore::Open(NewDir(backends) / "blobs");
  CheckOrExit(files.status(), "postgres_files");
  open_postgres("postgres_files", *std::move(files));

  // Swift, started from the main thread as its fixture requires.
  if (const std::string missing = testing::SwiftServer::MissingPrerequisite();
      !missing.empty()) {
    std::fprintf(stderr, "postgres_s3 left out: %s\n", missing.c_str());
    return;
  }
  absl::StatusOr<std::unique_ptr<testing::SwiftServer>> swift =
      testing::SwiftServer::Start(NewDir(backends));
  CheckOrExit(swift.status(), "swift");
  backends.swift = *std::move(swift);
  S3Options s3;
  s3.endpoint = backends.swift->endpoint();
  s3.bucket = kBucket;
  s3.region = testing::SwiftServer::kRegion;
  s3.access_key_id = testing::SwiftServer::kAccessKeyId;
  s3.secret_access_key = testing::SwiftServer::kSecretAccessKey;
  CheckOrExit(S3BlobStore::CreateBucket(s3), "postgres_s3");
  absl::StatusOr<std::unique_ptr<S3BlobStore>> bucket = S3BlobStore::Open(s3);
  CheckOrExit(bucket.status(), "postgres_s3");
  open_postgres("postgres_s3", *std::move(bucket));
}

// Runs `body` and adds the CPU the servers spent on it per item, in ms:
// pg_cpu_ms (PostgreSQL's processes) and s3_cpu_ms (Swift's and memcached);
// and machine_busy, the busy share of the whole machine's CPU meanwhile
// (every process, other users' included). The client's own CPU is the CPU
// column (per thread). With threads, thread 0 measures the whole run.
void WithServerCpu(benchmark::State& state,
                   const std::function<void(benchmark::State&)>& body) {
  const bench::ChildCpu before = bench::ReadChildCpu();
  const bench::MachineCpu machine_before = bench::ReadMachineCpu();
  body(state);
  if (state.thread_index() != 0 || state.iterations() == 0) return;
  const bench::ChildCpu used = bench::ReadChildCpu() - before;
  const bench::MachineCpu machine = bench::ReadMachineCpu();
  const double all = machine.all - machine_before.all;
  state.counters["machine_busy"] =
      all > 0 ? (machine.busy - machine_before.busy) / all : 0;
  const double items =
      static_cast<double>(state.iterations()) * state.threads();
  state.counters["pg_cpu_ms"] = used.postgres * 1e3 / items;
  state.counters["s3_cpu_ms"] = used.object_store * 1e3 / items;
}

void RegisterBackendBenchmarks(
    const std::vector<std::unique_ptr<Backend>>& backends) {
  using Fn = void (*)(benchmark::State&, Backend*);
  const std::pair<const char*, Fn> per_backend[] = {
      {"BM_PutFrameSmall", BM_PutFrameSmall},
      {"BM_PutFrameDavis", BM_PutFrameDavis},
      {"BM_ReadFrameDavis", BM_ReadFrameDavis},
      {"BM_ListFrames400", BM_ListFrames400},
      {"BM_GetSequence400", BM_GetSequence400},
      {"BM_PutMask", BM_PutMask}};
  for (const auto& [name, fn] : per_backend) {
    for (const auto& backend : backends) {
      benchmark::RegisterBenchmark(
          absl::StrCat(name, "/", backend->name).c_str(),
          [fn = fn, b = backend.get()](benchmark::State& state) {
            WithServerCpu(state, [&](benchmark::State& s) { fn(s, b); });
          })
          ->Unit(benchmark::kMillisecond)
          ->UseRealTime();
    }
    if (std::string(name) == "BM_PutFrameSmall") {
      // Four writers at once, each its own sequence: how the back ends
      // take concurrent uploads (PostgreSQL shares WAL flushes).
      for (const auto& backend : backends) {
        benchmark::RegisterBenchmark(
            absl::StrCat(name, "/", backend->name).c_str(),
            [b = backend.get()](benchmark::State& state) {
              WithServerCpu(
                  state, [&](benchmark::State& s) { BM_PutFrameSmall(s, b); });
            })
            ->Unit(benchmark::kMillisecond)
            ->UseRealTime()
            ->Threads(4);
      }
    }
  }
  for (const auto& backend : backends) {
    if (backend->blobs == nullptr) continue;
    BlobStore* blobs = backend->blobs.get();
    const std::string where = backend->name == "postgres_s3" ? "s3" : "file";
    benchmark::RegisterBenchmark(
        absl::StrCat("BM_BlobPutSmall/", where).c_str(),
        [blobs](benchmark::State& state) {
          WithServerCpu(state, [&](benchmark::State& s) {
            BlobPut(s, blobs, [](int64_t i) -> const std::string& {
              return SmallFrames()[i % SmallFrames().size()];
            });
          });
        })
        ->Unit(benchmark::kMillisecond)
        ->UseRealTime();
    benchmark::RegisterBenchmark(
        absl::StrCat("BM_BlobPutDavis/", where).c_str(),
        [blobs](benchmark::State& state) {
          WithServerCpu(state, [&](benchmark::State& s) {
            BlobPut(s, blobs,
                    [](int64_t) -> const std::string& { return DavisFrame(); });
          });
        })
        ->Unit(benchmark::kMillisecond)
        ->UseRealTime();
  }
}

}  // namespace
}  // namespace transeg::store

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  transeg::store::Backends backends;
  transeg::store::OpenBackends(backends);
  for (const auto& backend : backends.open) {
    transeg::store::CheckOrExit(
        transeg::store::FillReadSequences(*backend->store),
        backend->name + ": filling the read sequences");
  }
  transeg::store::RegisterBackendBenchmarks(backends.open);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
