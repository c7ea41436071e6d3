// File: tests/bench/propagation_bench.cc
//
// Label propagation speed and memory, and (with --jf_table) the real-video
// J&F table of docs/benchmarks.md.
//
// Benchmarks (Google Benchmark flags apply):
//   BM_WindowedStep / BM_DenseStep: one propagation step at DINO's 480p
//     ViT-S/8 size (60 x 104 grid, D = 384, 8 context frames, 20 classes),
//     the windowed implementation vs the dense N x N reference of
//     tests/core/propagation/dense_reference.h, on the same random inputs.
//   BM_StreamSequence/<frames>: the streaming LabelPropagator over a whole
//     sequence (Push = propagate + decode to 854 x 480), builtin-sized
//     features (D = 21); counters: frames/s, peak RSS and RSS growth.
//
// J&F table (no benchmarks run):
//   propagation_bench --jf_table=../shared/data/davis2016 [--threads=2]
//     [--short_side=480] [--builtin=colour,context,spread,orientation,bias]
//     [--only=<substring of a configuration label>] [--keep=DIR]
//     [--method=dino|flow] [--flow=weight,guide_radius,guide_eps,stride]
//     [--motion=W] (FlowGuidedOptions::motion_weight; 0 = off)
//     [--flow_scale=S] [--finest=F] [--preset=P] [--refinement=R]
//     (flow_scale, flow_finest_scale, flow_preset: 0 ultrafast, 1 fast,
//     2 medium; flow_refinement_iterations)
// propagates blackswan, car-shadow and cows with the builtin extractor,
// forward and bidirectional (both fusion rules) from 1, 3 and 5 evenly
// spaced keyframes, scores with core/eval and prints a markdown table.
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <random>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "client/commands/local_propagation.h"
#include "core/eval/score.h"
#include "core/features/builtin_feature_extractor.h"
#include "core/propagation/flow_guided_pass.h"
#include "core/propagation/label_propagator.h"
#include "core/propagation/propagation_kernel.h"
#include "core/util/temp_dir.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/video/tracking.hpp"
#include "tests/bench/bench_sample_data.h"
#include "tests/core/propagation/dense_reference.h"

namespace transeg {
namespace {

using propagation::ContextFrame;

constexpr int kGridH = 60;
constexpr int kGridW = 104;
constexpr int kClasses = 20;

nn::RowMatrix RandomUnitRows(std::mt19937& rng, int n, int dim) {
  std::normal_distribution<float> normal;
  nn::RowMatrix f(n, dim);
  for (Eigen::Index i = 0; i < f.size(); ++i) f.data()[i] = normal(rng);
  return propagation::L2NormalizeRows(f);
}

struct StepInputs {
  std::vector<ContextFrame> frames;
  std::vector<const ContextFrame*> context;
  nn::RowMatrix target;
};

const StepInputs& Step480p() {
  static const StepInputs* inputs = [] {
    auto* in = new StepInputs;
    std::mt19937 rng(42);
    const int n = kGridH * kGridW;
    in->frames.resize(8);
    for (ContextFrame& f : in->frames) {
      f.features = RandomUnitRows(rng, n, 384);
      f.soft = nn::RowMatrix::Zero(n, kClasses);
      std::uniform_int_distribution<int> cls(0, kClasses - 1);
      for (int i = 0; i < n; ++i) f.soft(i, cls(rng)) = 1.0f;
    }
    for (const ContextFrame& f : in->frames) in->context.push_back(&f);
    in->target = RandomUnitRows(rng, n, 384);
    return in;
  }();
  return *inputs;
}

void BM_WindowedStep(benchmark::State& state) {
  const StepInputs& in = Step480p();
  propagation::PropagationOptions options;
  options.num_threads = static_cast<int>(state.range(0));
  for (auto _ : state) {
    auto soft = propagation::PropagateSoftLabels(in.target, kGridH, kGridW,
                                                 in.context, options);
    benchmark::DoNotOptimize(soft->data());
  }
}
BENCHMARK(BM_WindowedStep)
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

void BM_DenseStep(benchmark::State& state) {
  const StepInputs& in = Step480p();
  for (auto _ : state) {
    nn::RowMatrix soft = propagation::testing::DenseLabelPropagation(
        in.target, kGridH, kGridW, in.context, 5, 12, 0.1f);
    benchmark::DoNotOptimize(soft.data());
  }
}
BENCHMARK(BM_DenseStep)
    ->Iterations(2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// The flow method's decode (DecodeFineLabels: the normalised fine map
// upsampled bilinearly to the frame, then the argmax) of an 854 x 480 frame
// from its 214 x 120 fine grid (4 px cells), range(0) classes in soft
// regions, against the
// decode it replaced in the same run (range(1) = 0: the argmax on the fine
// grid, then PIL-nearest to the frame).
void BM_DecodeFineLabels(benchmark::State& state) {
  const int classes = static_cast<int>(state.range(0));
  const bool bilinear = state.range(1) == 1;
  const cv::Size fine(214, 120), frame(854, 480);
  // Regions as a frame has them: each cell's scores fall with its distance
  // to each class's centre (a soft Voronoi map, boundaries between).
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::vector<cv::Point2f> centres(classes);
  for (cv::Point2f& c : centres) {
    c = {u(rng) * fine.width, u(rng) * fine.height};
  }
  nn::RowMatrix soft(fine.area(), classes);
  for (int i = 0; i < fine.area(); ++i) {
    const cv::Point2f p(i % fine.width, i / fine.width);
    for (int c = 0; c < classes; ++c) {
      soft(i, c) = std::exp(-cv::norm(p - centres[c]) / 20.0f);
    }
    soft.row(i) /= soft.row(i).sum();
  }
  std::vector<int> ids(classes);
  for (int c = 0; c < classes; ++c) ids[c] = c;
  for (auto _ : state) {
    cv::Mat labels;
    if (bilinear) {
      labels = propagation::DecodeFineLabels(soft, fine, ids, frame);
    } else {
      cv::Mat grid(fine, CV_8UC1);
      for (int i = 0; i < fine.area(); ++i) {
        Eigen::Index best = 0;
        soft.row(i).maxCoeff(&best);
        grid.data[i] = static_cast<uint8_t>(best);
      }
      labels = propagation::ResizeLabelsNearest(grid, frame);
    }
    benchmark::DoNotOptimize(labels.data);
  }
}
BENCHMARK(BM_DecodeFineLabels)
    ->ArgNames({"classes", "bilinear"})
    ->Args({2, 0})
    ->Args({2, 1})
    ->Args({13, 0})
    ->Args({13, 1})
    ->Unit(benchmark::kMillisecond);

// The flow-guided pass's flow between DAVIS blackswan frames 10 and 11
// (854 x 480, fine grid of 4 px cells: 214 x 120): DIS with the preset
// range(2) (FlowGuidedOptions::flow_preset: 0 ultrafast, 2 medium) on the
// frames' guides at range(1) times the fine grid (flow_scale: 1 = the fine
// grid, 2 = 428 x 240, 3 = 642 x 360, 4 = the frame's own 856 x 480),
// refined down to the scale range(0) (flow_finest_scale: 0 = DIS's input
// itself) with range(3) variational refinement iterations a level
// (flow_refinement_iterations; the presets' own: 0, 5, 5), then
// area-averaged to the fine grid.
void BM_FineGridFlow(benchmark::State& state) {
  const cv::Size fine = propagation::FineGridSize(60, 107, 8, 4);
  const int scale = static_cast<int>(state.range(1));
  auto guide_u8 = [&](int t) {
    const std::string bytes =
        bench::ReadBytesOrExit(bench::BlackswanFramePath(t));
    const cv::Mat bgr =
        cv::imdecode(cv::Mat(1, static_cast<int>(bytes.size()), CV_8UC1,
                             const_cast<char*>(bytes.data())),
                     cv::IMREAD_COLOR);
    cv::Mat u8;
    propagation::FrameGuide(bgr, fine, scale).convertTo(u8, CV_8U, 255.0);
    return u8;
  };
  const cv::Mat current = guide_u8(11), previous = guide_u8(10);
  auto dis = cv::DISOpticalFlow::create(static_cast<int>(state.range(2)));
  dis->setFinestScale(static_cast<int>(state.range(0)));
  dis->setVariationalRefinementIterations(static_cast<int>(state.range(3)));
  cv::Mat flow, on_fine;
  for (auto _ : state) {
    flow.release();
    dis->calc(current, previous, flow);
    if (scale > 1) cv::resize(flow, on_fine, fine, 0, 0, cv::INTER_AREA);
    benchmark::DoNotOptimize(flow.data);
    benchmark::DoNotOptimize(on_fine.data);
  }
}
BENCHMARK(BM_FineGridFlow)
    ->ArgNames({"finest_scale", "flow_scale", "preset", "refinement"})
    ->Args({0, 1, 2, 5})  // MEDIUM on the fine grid (two defaults ago)
    ->Args({0, 2, 2, 5})  // MEDIUM on half the frame (the last default)
    ->Args({0, 2, 2, 0})
    ->Args({0, 3, 2, 5})
    ->Args({0, 3, 2, 0})  // three quarters of the frame, unrefined (default)
    ->Args({0, 4, 2, 5})
    ->Args({0, 4, 2, 0})
    ->Args({0, 4, 1, 5})
    ->Args({0, 4, 0, 0})
    ->Unit(benchmark::kMillisecond);

double CurrentRssMiB() {
  std::ifstream statm("/proc/self/statm");
  long pages = 0, resident = 0;
  statm >> pages >> resident;
  return resident * (sysconf(_SC_PAGESIZE) / 1048576.0);
}

double PeakRssMiB() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;
}

void BM_StreamSequence(benchmark::State& state) {
  const int frames = static_cast<int>(state.range(0));
  std::mt19937 rng(5);
  // A pool of distinct frames cycled through (the features' values do not
  // change the work done).
  std::vector<features::FeatureMap> pool(8);
  for (features::FeatureMap& f : pool) {
    f.grid_h = kGridH;
    f.grid_w = kGridW;
    f.patch_size = 8;
    f.patches = RandomUnitRows(rng, kGridH * kGridW,
                               features::BuiltinFeatureExtractor::kDim);
  }
  cv::Mat key_labels(480, 854, CV_8UC1);
  cv::randu(key_labels, 0, 4);
  const double rss_before = CurrentRssMiB();
  double rss_after = 0;
  for (auto _ : state) {
    auto prop = propagation::LabelPropagator::Create(
        {.num_threads = 2}, std::vector<int>{0, 1, 2, 3});
    (void)(*prop)->SetKeyframe(pool[0], key_labels);
    for (int t = 1; t < frames; ++t) {
      auto out = (*prop)->Push(pool[t % pool.size()], cv::Size(854, 480));
      benchmark::DoNotOptimize(out->labels.data);
    }
    rss_after = CurrentRssMiB();
  }
  state.counters["frames_per_s"] =
      benchmark::Counter(static_cast<double>(frames - 1) * state.iterations(),
                         benchmark::Counter::kIsRate);
  state.counters["peak_rss_MiB"] = PeakRssMiB();
  state.counters["rss_growth_MiB"] = rss_after - rss_before;
}
BENCHMARK(BM_StreamSequence)
    ->Arg(50)
    ->Arg(1000)
    ->Iterations(1)
    ->Unit(benchmark::kSecond)
    ->UseRealTime();

// ---- J&F table -----------------------------------------------------------

struct Config {
  std::string label;
  propagation::PropagationMode mode;
  propagation::FusionRule fusion;
  int keyframes;
};

std::vector<int> EvenKeyframes(int frames, int count) {
  std::vector<int> keys;
  for (int i = 0; i < count; ++i) keys.push_back(i * frames / count);
  return keys;
}

int RunJfTable(const std::string& root, int threads, int short_side,
               const features::BuiltinFeatureOptions& builtin,
               propagation::PropagationMethod method,
               const propagation::FlowGuidedOptions& flow,
               const std::string& only, const std::string& keep) {
  const std::vector<std::string> sequences = {"blackswan", "car-shadow",
                                              "cows"};
  auto extractor = features::BuiltinFeatureExtractor::Create(builtin);
  if (!extractor.ok()) {
    std::cerr << extractor.status() << "\n";
    return 1;
  }
  auto tmp = TempDir::Create("propagation_jf_");
  if (!tmp.ok()) {
    std::cerr << tmp.status() << "\n";
    return 1;
  }
  const std::filesystem::path out_root =
      keep.empty() ? (*tmp)->path() : std::filesystem::path(keep);
  std::vector<Config> configs;
  for (int k : {1, 3, 5}) {
    configs.push_back(
        {absl::StrFormat("forward, %d keyframe%s", k, k > 1 ? "s" : ""),
         propagation::PropagationMode::kForward,
         propagation::FusionRule::kConfidence, k});
    if (k == 1) continue;  // With one keyframe both modes are forward.
    configs.push_back(
        {absl::StrFormat("bidirectional (distance), %d keyframes", k),
         propagation::PropagationMode::kBidirectional,
         propagation::FusionRule::kTemporalDistance, k});
    configs.push_back(
        {absl::StrFormat("bidirectional (confidence), %d keyframes", k),
         propagation::PropagationMode::kBidirectional,
         propagation::FusionRule::kConfidence, k});
  }
  std::printf("| configuration |");
  for (const std::string& s : sequences) std::printf(" %s |", s.c_str());
  std::printf(" mean J&F | J mean | F mean | s/frame |\n|---|");
  for (size_t i = 0; i < sequences.size() + 4; ++i) std::printf("---|");
  std::printf("\n");
  for (const Config& config : configs) {
    if (!only.empty() && config.label.find(only) == std::string::npos) continue;
    double sum = 0, sum_j = 0, sum_f = 0, seconds = 0;
    int frames = 0;
    std::string cells;
    for (const std::string& seq : sequences) {
      const std::filesystem::path frames_dir =
          std::filesystem::path(root) / "JPEGImages/480p" / seq;
      const std::filesystem::path gt_dir =
          std::filesystem::path(root) / "Annotations/480p" / seq;
      const std::filesystem::path out_dir = out_root / seq;
      std::filesystem::remove_all(out_dir);
      int count = 0;
      for (const auto& e : std::filesystem::directory_iterator(frames_dir)) {
        count += e.path().extension() == ".jpg";
      }
      client::PropagateFolderOptions options;
      options.keyframes = EvenKeyframes(count, config.keyframes);
      options.mode = config.mode;
      options.fusion = config.fusion;
      options.method = method;
      options.flow = flow;
      options.short_side = short_side;
      options.propagation.num_threads = threads;
      const auto start = std::chrono::steady_clock::now();
      auto result = client::PropagateFolder(frames_dir, gt_dir, out_dir,
                                            **extractor, options);
      seconds += std::chrono::duration<double>(
                     std::chrono::steady_clock::now() - start)
                     .count();
      frames += count;
      if (!result.ok()) {
        std::cerr << seq << ": " << result.status() << "\n";
        return 1;
      }
      auto report = eval::ScoreVideoObjects(out_dir, gt_dir, {});
      if (!report.ok()) {
        std::cerr << seq << ": " << report.status() << "\n";
        return 1;
      }
      sum += report->summary.j_and_f;
      sum_j += report->summary.j.mean;
      sum_f += report->summary.f.mean;
      cells += absl::StrFormat(" %.3f |", report->summary.j_and_f);
    }
    const double n = static_cast<double>(sequences.size());
    std::printf("| %s |%s %.3f | %.3f | %.3f | %.3f |\n", config.label.c_str(),
                cells.c_str(), sum / n, sum_j / n, sum_f / n, seconds / frames);
    std::fflush(stdout);
  }
  return 0;
}

}  // namespace
}  // namespace transeg

int main(int argc, char** argv) {
  std::string jf_root;
  std::string only;
  std::string keep;
  int threads = 2;
  int short_side = 480;
  transeg::features::BuiltinFeatureOptions builtin;
  transeg::propagation::PropagationMethod method =
      transeg::propagation::PropagationMethod::kDino;
  transeg::propagation::FlowGuidedOptions flow;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&](const std::string& flag) -> const char* {
      return arg.rfind(flag, 0) == 0 ? argv[i] + flag.size() : nullptr;
    };
    if (const char* v = value("--jf_table=")) jf_root = v;
    if (const char* v = value("--threads=")) threads = std::atoi(v);
    if (const char* v = value("--only=")) only = v;
    if (const char* v = value("--keep=")) keep = v;
    if (const char* v = value("--short_side=")) short_side = std::atoi(v);
    if (const char* v = value("--method=")) {
      auto parsed = transeg::propagation::ParsePropagationMethod(v);
      if (!parsed.ok()) return 2;
      method = *parsed;
    }
    if (const char* v = value("--flow=")) {
      // weight,radius,eps,stride
      std::vector<float> w;
      for (absl::string_view part : absl::StrSplit(v, ',')) {
        float f = 0;
        if (!absl::SimpleAtof(part, &f)) return 2;
        w.push_back(f);
      }
      if (w.size() != 4) return 2;
      flow.flow_weight = w[0];
      flow.guide_radius = static_cast<int>(w[1]);
      flow.guide_eps = w[2];
      flow.stride = static_cast<int>(w[3]);
    }
    if (const char* v = value("--motion=")) {
      if (!absl::SimpleAtof(v, &flow.motion_weight)) return 2;
    }
    if (const char* v = value("--flow_scale=")) {
      if (!absl::SimpleAtoi(v, &flow.flow_scale)) return 2;
    }
    if (const char* v = value("--finest=")) {
      if (!absl::SimpleAtoi(v, &flow.flow_finest_scale)) return 2;
    }
    if (const char* v = value("--refinement=")) {
      if (!absl::SimpleAtoi(v, &flow.flow_refinement_iterations)) return 2;
    }
    if (const char* v = value("--preset=")) {
      int preset = 0;
      if (!absl::SimpleAtoi(v, &preset)) return 2;
      flow.flow_preset = static_cast<transeg::propagation::FlowPreset>(preset);
    }
    if (const char* v = value("--builtin=")) {
      std::vector<float> w;
      for (absl::string_view part : absl::StrSplit(v, ',')) {
        float f = 0;
        if (!absl::SimpleAtof(part, &f)) return 2;
        w.push_back(f);
      }
      if (w.size() != 5) return 2;
      builtin.colour_weight = w[0];
      builtin.context_weight = w[1];
      builtin.spread_weight = w[2];
      builtin.orientation_weight = w[3];
      builtin.bias = w[4];
    }
  }
  if (!jf_root.empty()) {
    return transeg::RunJfTable(jf_root, threads, short_side, builtin, method,
                               flow, only, keep);
  }
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
