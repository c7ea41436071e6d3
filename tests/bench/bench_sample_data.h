// File: tests/bench/bench_sample_data.h
//
// What the loopback benchmarks (live_bench, load_bench) share: where the
// DAVIS blackswan sample lives, reading it, and the latency quantile they
// report. Header-only; benchmarks run from the repository root with the
// sample data at ../shared/data or $TRANSEG_SAMPLE_DATA.
#ifndef TRANSEG_TESTS_BENCH_BENCH_SAMPLE_DATA_H_
#define TRANSEG_TESTS_BENCH_BENCH_SAMPLE_DATA_H_

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/str_format.h"
#include "core/io/file.h"

namespace transeg::bench {

// $TRANSEG_SAMPLE_DATA, else ../shared/data.
inline std::filesystem::path SampleDataDir() {
  const char* env = std::getenv("TRANSEG_SAMPLE_DATA");
  return env != nullptr ? std::filesystem::path(env)
                        : std::filesystem::path("../shared/data");
}

// DAVIS 2016 blackswan: 50 frames (0..49) of 854x480 JPEG, and the
// annotation PNG of frame t.
inline constexpr int kBlackswanFrames = 50;

inline std::string BlackswanFramePath(int t) {
  return (SampleDataDir() / "davis2016/JPEGImages/480p/blackswan" /
          absl::StrFormat("%05d.jpg", t))
      .string();
}

inline std::string BlackswanMaskPath(int t) {
  return (SampleDataDir() / "davis2016/Annotations/480p/blackswan" /
          absl::StrFormat("%05d.png", t))
      .string();
}

// The file's bytes; a benchmark without its input cannot run, so a missing
// file prints the error and exits 1.
inline std::string ReadBytesOrExit(const std::string& path) {
  absl::StatusOr<std::string> bytes = io::ReadFileBytes(path);
  if (!bytes.ok()) {
    std::fprintf(stderr, "%s\n", std::string(bytes.status().message()).c_str());
    std::exit(1);
  }
  return *bytes;
}

// The nearest-rank q-quantile of `v` (q in [0, 1]); 0 for an empty `v`.
inline double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const size_t rank = static_cast<size_t>(std::ceil(q * v.size()));
  return v[std::clamp<size_t>(rank, 1, v.size()) - 1];
}

}  // namespace transeg::bench

#endif  // TRANSEG_TESTS_BENCH_BENCH_SAMPLE_DATA_H_
