// File: tests/bench/quality_bench.cc
//
// Issue 19's quality table (a plain program, not a timed test): on each DAVIS
// sample clip (480p, J&F under the semi-supervised protocol: first and last
// frames dropped, keyframes scored with their annotations), on RUGD creek
// (24 annotated frames, mIoU over RUGD's classes, void ignored, and per-class
// IoU) and on three synthetic off-road seeds (120 frames, 320 x 192, mIoU
// over RELLIS-3D ids):
//
//   methods     copy-the-nearest-keyframe, flow warping alone (kFlowGuided
//               with flow_weight 1), DINO's method (kDino), the flow-guided
//               method (kFlowGuided, defaults), from evenly spaced keyframes
//               (1 keyframe: frame 0, forward; K > 1: bidirectional);
//   strategies  eq. 2 (FPS on builtin pooled patches 4 x 8, standardised per
//               channel, first pick frame 0), the propagation DP
//               (propagation_keyframes.h, defaults, on the same descriptors),
//               uniform (i * n / K) and random (frame 0 plus K - 1 frames,
//               seeds 1..5, mean and sd), K = 3, 5, 10, each propagated
//               bidirectionally by the flow-guided method.
//
// Builtin extractor, DINO's parameters (short side 480, top-5, 7 frames,
// r = 12), 2 threads. Features are computed once per frame and reused by
// every run (they do not depend on the keyframes).
//
//   build/tests/bench/quality_bench [--clips=davis,rugd,synthetic]
//     [--method_k=1,3,5] [--strategy_k=3,5,10] (empty lists skip a table)
//     [--flow=weight=0.5,stride=4,radius=0,eps=1e-3,sigma=0,confidence=0,
//     track=0,warm=0,context=0] (the flow-guided options,
//     FlowGuidedOptions, over their defaults)
//     [--lightness=0.5] (BuiltinFeatureOptions::lightness_weight)
//     [--flow_only] (skip the copy, flow-alone and DINO columns: -1)
//
// Cost (--cost=N): a synthetic 854 x 480 sequence of N frames (difficulty
// 0.5) propagated by the flow-guided method, bidirectionally from frames 0
// and N-1 (one batch: every backward map is held until the forward pass
// emits its frame, the worst case for memory), features computed as the
// service does (not reused); prints seconds per frame (both passes, all
// work of PropagateSequence) and the peak RSS.
//   build/tests/bench/quality_bench --cost=1000 [--method=dino|flow]
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <map>
#include <random>
#include <string>
#include <string_view>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "core/data/datasets.h"
#include "core/data/ontology.h"
#include "core/data/synthetic.h"
#include "core/eval/confusion_matrix.h"
#include "core/eval/davis.h"
#include "core/features/builtin_feature_extractor.h"
#include "core/propagation/sequence_propagation.h"
#include "core/selection/descriptors.h"
#include "core/selection/fps.h"
#include "core/selection/propagation_keyframes.h"
#include "core/util/status_macros.h"
#include "opencv2/imgcodecs.hpp"
#include "tests/bench/bench_sample_data.h"

namespace transeg {
namespace {

struct Clip {
  std::string name;
  std::vector<cv::Mat> images;  // BGR, original size.
  std::vector<cv::Mat> labels;  // CV_8UC1 ids in `ontology`.
  const data::Ontology* ontology = nullptr;
  bool davis = false;  // J&F; otherwise mIoU.
  // Short side of the DAVIS resize for features: for the methods, and for
  // the strategy sweep (8 runs per K: DAVIS at half resolution there, as
  // the selection benchmark, to fit the 2-core machine).
  int short_side = 480;
  int strategy_short_side = 480;
};

absl::StatusOr<Clip> DavisClip(const std::string& name) {
  const auto root = bench::SampleDataDir() / "davis2016";
  Clip clip{"DAVIS " + name, {}, {}, &data::Ontology::Davis(), true, 480, 240};
  for (int i = 0;; ++i) {
    const std::string stem = absl::StrFormat("%05d", i);
    const auto jpg = root / "JPEGImages/480p" / name / (stem + ".jpg");
    if (!std::filesystem::exists(jpg)) break;
    cv::Mat image = cv::imread(jpg.string(), cv::IMREAD_COLOR);
    absl::StatusOr<cv::Mat> mask = data::ReadLabelMap(
        root / "Annotations/480p" / name / (stem + ".png"), *clip.ontology);
    if (image.empty() || !mask.ok()) {
      return absl::NotFoundError("unreadable DAVIS frame " + jpg.string());
    }
    clip.images.push_back(image);
    clip.labels.push_back(*mask);
  }
  if (clip.images.empty()) return absl::NotFoundError("no DAVIS " + name);
  return clip;
}

// RUGD's layout, listed by core (data::ListRugd, as `transeg demo` does).
absl::StatusOr<Clip> RugdCreek() {
  Clip clip{"RUGD creek", {}, {}, &data::Ontology::Rugd(), false};
  absl::StatusOr<std::vector<data::Sample>> samples =
      data::ListRugd(bench::SampleDataDir() / "rugd-creek", {"creek"});
  if (!samples.ok()) return samples.status();
  for (const data::Sample& sample : *samples) {
    cv::Mat image = cv::imread(sample.image.string(), cv::IMREAD_COLOR);
    absl::StatusOr<cv::Mat> labels =
        data::ReadLabelMap(sample.label, *clip.ontology);
    if (image.empty() || !labels.ok()) {
      return absl::NotFoundError("unreadable RUGD creek frame " +
                                 sample.image.string());
    }
    clip.images.push_back(image);
    clip.labels.push_back(*labels);
  }
  return clip;
}

absl::StatusOr<Clip> SyntheticClip(uint64_t seed) {
  data::SyntheticOptions o;
  o.num_frames = 120;
  o.width = 320;
  o.height = 192;
  o.difficulty = 0.5;
  o.seed = seed;
  absl::StatusOr<data::SyntheticSequence> seq =
      data::SyntheticSequence::Create(o);
  if (!seq.ok()) return seq.status();
  Clip clip{absl::StrCat("synthetic seed ", seed),
            {},
            {},
            &data::Ontology::Rellis3d(),
            false};
  for (int i = 0; i < o.num_frames; ++i) {
    absl::StatusOr<data::SyntheticFrame> f = seq->Frame(i);
    if (!f.ok()) return f.status();
    clip.images.push_back(f->image);
    clip.labels.push_back(f->labels);
  }
  return clip;
}

class ClipFrames : public propagation::FrameSource {
 public:
  explicit ClipFrames(const Clip& clip) : clip_(clip) {}
  int size() const override { return static_cast<int>(clip_.images.size()); }
  absl::StatusOr<cv::Mat> Read(int t) const override { return clip_.images[t]; }
  std::string Name(int t) const override {
    return absl::StrCat(clip_.name, "/", t);
  }

 private:
  const Clip& clip_;
};

// The builtin extractor, remembering each resized frame's features by its
// pixels: every run over a clip reads the same frames.
class RememberingExtractor : public features::FeatureExtractor {
 public:
  explicit RememberingExtractor(const features::FeatureExtractor& inner)
      : inner_(inner) {}
  std::string name() const override { return inner_.name(); }
  int patch_size() const override { return inner_.patch_size(); }
  int dim() const override { return inner_.dim(); }
  absl::StatusOr<features::FeatureMap> Extract(
      const cv::Mat& bgr) const override {
    const cv::Mat dense = bgr.isContinuous() ? bgr : bgr.clone();
    const std::string key(reinterpret_cast<const char*>(dense.data),
                          dense.total() * dense.elemSize());
    auto it = memo_.find(key);
    if (it != memo_.end()) return it->second;
    absl::StatusOr<features::FeatureMap> map = inner_.Extract(bgr);
    if (map.ok()) memo_.emplace(key, *map);
    return map;
  }

 private:
  const features::FeatureExtractor& inner_;
  mutable std::map<std::string, features::FeatureMap> memo_;
};

class Collect : public propagation::SequenceSink {
 public:
  explicit Collect(int n) : labels(n) {}
  absl::Status BeforeFrame() override { return absl::OkStatus(); }
  absl::Status Write(propagation::SequenceFrame frame) override {
    labels[frame.position] = std::move(frame.labels);
    return absl::OkStatus();
  }
  std::vector<cv::Mat> labels;
};

struct Score {
  double value = 0.0;  // J&F mean or mIoU.
  eval::SegmentationScores classes;
};

Score ScoreClip(const Clip& clip, const std::vector<cv::Mat>& pred) {
  const int n = static_cast<int>(clip.images.size());
  Score out;
  if (clip.davis) {
    double sum = 0.0;
    for (int t = 1; t + 1 < n; ++t) {
      const cv::Mat gt = clip.labels[t] == 1;
      const cv::Mat p = pred[t] == 1;
      sum += eval::RegionSimilarity(gt, p) + eval::BoundaryMeasure(gt, p);
    }
    out.value = sum / (2.0 * (n - 2));
    return out;
  }
  std::vector<int> ignore;
  for (int id = 0; id < 256; ++id) {
    if (clip.ontology->IsIgnored(id)) ignore.push_back(id);
  }
  eval::ConfusionMatrix cm(256, ignore);
  for (int t = 0; t < n; ++t) {
    if (absl::Status s = cm.Add(clip.labels[t], pred[t]); !s.ok()) {
      std::fprintf(stderr, "%s\n", std::string(s.message()).c_str());
      std::exit(1);
    }
  }
  out.classes = eval::ComputeScores(cm);
  out.value = out.classes.mean_iou;
  return out;
}

std::vector<cv::Mat> CopyNearest(const Clip& clip,
                                 const std::vector<int>& keys) {
  std::vector<cv::Mat> out;
  for (int t = 0; t < static_cast<int>(clip.images.size()); ++t) {
    int best = keys[0];
    for (int k : keys) {
      if (std::abs(k - t) < std::abs(best - t)) best = k;
    }
    out.push_back(clip.labels[best]);
  }
  return out;
}

struct Runner {
  const Clip& clip;
  const features::FeatureExtractor& extractor;
  double seconds = 0.0;
  int frames = 0;

  Score Propagate(std::vector<int> keys, propagation::PropagationMethod method,
                  const propagation::FlowGuidedOptions& flow, int short_side) {
    std::vector<propagation::KeyframeLabels> annotations;
    for (int k : keys) annotations.push_back({k, clip.labels[k], ""});
    propagation::PropagateSequenceOptions options;
    options.propagation.num_threads = 2;
    options.short_side = short_side;
    options.mode = keys.size() > 1
                       ? propagation::PropagationMode::kBidirectional
                       : propagation::PropagationMode::kForward;
    options.method = method;
    options.flow = flow;
    ClipFrames source(clip);
    Collect sink(source.size());
    const auto start = std::chrono::steady_clock::now();
    auto summary = propagation::PropagateSequence(
        source, std::move(annotations), *clip.ontology, extractor, options,
        sink);
    seconds +=
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count();
    frames += source.size();
    if (!summary.ok()) {
      std::fprintf(stderr, "%s: %s\n", clip.name.c_str(),
                   std::string(summary.status().message()).c_str());
      std::exit(1);
    }
    return ScoreClip(clip, sink.labels);
  }
};

std::string Keys(const std::vector<int>& keys) {
  std::vector<int> sorted = keys;
  std::sort(sorted.begin(), sorted.end());
  return absl::StrJoin(sorted, ",");
}

// "| clip | label | mIoU | class iou; class iou; ... |".
std::string ClassRow(const Clip& clip, const std::string& label,
                     const Score& score) {
  std::string row =
      absl::StrFormat("| %s | %s | %.3f |", clip.name, label, score.value);
  for (const eval::ClassScore& c : score.classes.classes) {
    if (!c.present) continue;
    const data::ClassInfo* info = clip.ontology->Find(c.id);
    absl::StrAppendFormat(&row, " %s %.3f;", info ? info->name : "?", c.iou);
  }
  return row + " |";
}

class SyntheticFrames : public propagation::FrameSource {
 public:
  explicit SyntheticFrames(const data::SyntheticSequence& sequence)
      : sequence_(sequence) {}
  int size() const override { return sequence_.num_frames(); }
  absl::StatusOr<cv::Mat> Read(int t) const override {
    absl::StatusOr<data::SyntheticFrame> frame = sequence_.Frame(t);
    if (!frame.ok()) return frame.status();
    return frame->image;
  }
  std::string Name(int t) const override { return absl::StrCat(t); }

 private:
  const data::SyntheticSequence& sequence_;
};

double PeakRssMiB() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) / 1024.0;  // KiB on Linux.
}

int RunCost(int n, propagation::PropagationMethod method) {
  data::SyntheticOptions o;
  o.num_frames = n;
  o.width = 854;
  o.height = 480;
  o.difficulty = 0.5;
  absl::StatusOr<data::SyntheticSequence> sequence =
      data::SyntheticSequence::Create(o);
  absl::StatusOr<std::unique_ptr<features::BuiltinFeatureExtractor>> builtin =
      features::BuiltinFeatureExtractor::Create({});
  if (!sequence.ok() || !builtin.ok()) return 1;
  std::vector<propagation::KeyframeLabels> keys;
  for (int k : {0, n - 1}) {
    keys.push_back({k, sequence->Frame(k)->labels, absl::StrCat(k)});
  }
  propagation::PropagateSequenceOptions options;
  options.propagation.num_threads = 2;
  options.mode = propagation::PropagationMode::kBidirectional;
  options.method = method;
  SyntheticFrames frames(*sequence);
  double frame_seconds = 0.0;
  struct Timing : propagation::SequenceSink {
    double* seconds;
    absl::Status BeforeFrame() override { return absl::OkStatus(); }
    absl::Status Write(propagation::SequenceFrame frame) override {
      *seconds += frame.seconds;
      return absl::OkStatus();
    }
  } timing;
  timing.seconds = &frame_seconds;
  const auto start = std::chrono::steady_clock::now();
  auto summary = propagation::PropagateSequence(frames, std::move(keys),
                                                data::Ontology::Rellis3d(),
                                                **builtin, options, timing);
  const double wall =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  if (!summary.ok()) {
    std::fprintf(stderr, "%s\n",
                 std::string(summary.status().message()).c_str());
    return 1;
  }
  std::printf(
      "%s, %d frames 854x480, %zu classes: %.3f s/frame wall (%.3f s/frame "
      "in PropagateSequence's own per-frame accounting; both include rendering "
      "the synthetic frame), peak RSS "
      "%.0f MiB\n",
      propagation::PropagationMethodName(method), n, summary->class_ids.size(),
      wall / n, frame_seconds / n, PeakRssMiB());
  return 0;
}

// Flow-guided options from "name=value,..." over the defaults (names:
// stride, weight, radius, eps, sigma, confidence, track, warm, context), for
// measuring variants.
absl::StatusOr<propagation::FlowGuidedOptions> ParseFlowOptions(
    absl::string_view text) {
  propagation::FlowGuidedOptions o;
  for (absl::string_view part : absl::StrSplit(text, ',', absl::SkipEmpty())) {
    const std::vector<std::string> kv = absl::StrSplit(part, '=');
    double v = 0.0;
    if (kv.size() != 2 || !absl::SimpleAtod(kv[1], &v)) {
      return absl::InvalidArgumentError(
          absl::StrCat("--flow: '", part, "' is not name=number"));
    }
    if (kv[0] == "stride") {
      o.stride = static_cast<int>(v);
    } else if (kv[0] == "weight") {
      o.flow_weight = static_cast<float>(v);
    } else if (kv[0] == "radius") {
      o.guide_radius = static_cast<int>(v);
    } else if (kv[0] == "eps") {
      o.guide_eps = static_cast<float>(v);
    } else if (kv[0] == "sigma") {
      o.consistency_sigma = static_cast<float>(v);
    } else if (kv[0] == "confidence") {
      o.confidence_fusion = v != 0.0;
    } else if (kv[0] == "context") {
      o.fused_context_share = static_cast<float>(v);
    } else if (kv[0] == "track") {
      o.track_keyframe = v != 0.0;
    } else if (kv[0] == "warm") {
      o.warm_start_flow = v != 0.0;
    } else {
      return absl::InvalidArgumentError(
          absl::StrCat("--flow: unknown option '", kv[0], "'"));
    }
  }
  TRANSEG_RETURN_IF_ERROR(propagation::ValidateFlowGuidedOptions(o));
  return o;
}

int Run(const std::vector<std::string>& kinds,
        const std::vector<int>& method_ks, const std::vector<int>& strategy_ks,
        const propagation::FlowGuidedOptions& flow, bool flow_only,
        const features::BuiltinFeatureOptions& builtin_options) {
  absl::StatusOr<std::unique_ptr<features::BuiltinFeatureExtractor>> builtin =
      features::BuiltinFeatureExtractor::Create(builtin_options);
  if (!builtin.ok()) return 1;
  std::vector<std::function<absl::StatusOr<Clip>()>> loaders;
  for (const std::string& kind : kinds) {
    if (kind == "davis") {
      for (const char* s : {"blackswan", "car-shadow", "cows"}) {
        loaders.push_back([s] { return DavisClip(s); });
      }
    } else if (kind == "rugd") {
      loaders.push_back(RugdCreek);
    } else if (kind == "synthetic") {
      for (uint64_t seed : {1, 2, 3}) {
        loaders.push_back([seed] { return SyntheticClip(seed); });
      }
    }
  }
  std::printf(
      "## methods (evenly spaced keyframes)\n\n| clip | K | copy nearest | "
      "flow alone | DINO | flow-guided |\n|---|---|---|---|---|---|\n");
  std::vector<std::string> strategy_rows, class_rows, dp_rows;
  for (const auto& load : loaders) {
    absl::StatusOr<Clip> clip = load();
    if (!clip.ok()) {
      std::fprintf(stderr, "skipped: %s\n",
                   std::string(clip.status().message()).c_str());
      continue;
    }
    RememberingExtractor extractor(**builtin);
    Runner runner{*clip, extractor};
    const int n = static_cast<int>(clip->images.size());
    propagation::FlowGuidedOptions flow_alone;
    flow_alone.flow_weight = 1.0f;
    for (int k : method_ks) {
      const std::vector<int> keys = selection::UniformKeyframes(n, k);
      // --flow_only leaves the baselines at -1 (printed as such).
      Score copy, alone, dino;
      if (flow_only) {
        copy.value = alone.value = dino.value = -1.0;
      } else {
        copy = ScoreClip(*clip, CopyNearest(*clip, keys));
        alone =
            runner.Propagate(keys, propagation::PropagationMethod::kFlowGuided,
                             flow_alone, clip->short_side);
        dino = runner.Propagate(keys, propagation::PropagationMethod::kDino,
                                flow, clip->short_side);
      }
      const Score guided =
          runner.Propagate(keys, propagation::PropagationMethod::kFlowGuided,
                           flow, clip->short_side);
      std::printf("| %s | %d | %.3f | %.3f | %.3f | %.3f |\n",
                  clip->name.c_str(), k, copy.value, alone.value, dino.value,
                  guided.value);
      std::fflush(stdout);
      if (!clip->davis && k == 5) {
        class_rows.push_back(ClassRow(*clip, "K = 5 uniform, DINO", dino));
        class_rows.push_back(
            ClassRow(*clip, "K = 5 uniform, flow-guided", guided));
        std::fprintf(stderr, "%s\n%s\n",
                     class_rows[class_rows.size() - 2].c_str(),
                     class_rows.back().c_str());
      }
    }
    // Descriptors for eq. 2 and the DP.
    auto describer = selection::CreateFrameDescriber(
        {selection::DescriptorKind::kPooledPatches, 4, 8}, nullptr,
        builtin->get());
    if (!describer.ok()) return 1;
    auto phi = selection::DescribeFrames(**describer, clip->images, 2);
    if (!phi.ok() || !selection::StandardisePerChannel(
                          (*describer)->cells_per_channel(), &*phi)
                          .ok()) {
      return 1;
    }
    auto propagate = [&](const std::vector<int>& keys) {
      return runner.Propagate(keys, propagation::PropagationMethod::kFlowGuided,
                              flow, clip->strategy_short_side);
    };
    for (int k : strategy_ks) {
      auto fps = selection::FarthestPointSampling(*phi, {}, k, {});
      auto dp = selection::SelectPropagationKeyframes(*phi, k, {});
      if (!fps.ok() || !dp.ok()) return 1;
      std::vector<int> fps_keys;
      for (const selection::Pick& p : *fps) fps_keys.push_back(p.index);
      const Score s_fps = propagate(fps_keys);
      const Score s_dp = propagate(dp->keyframes);
      const Score s_uni = propagate(selection::UniformKeyframes(n, k));
      std::vector<double> rnd;
      for (unsigned seed = 1; seed <= 5; ++seed) {
        std::mt19937 rng(seed);
        std::vector<int> rest;
        for (int i = 1; i < n; ++i) rest.push_back(i);
        std::shuffle(rest.begin(), rest.end(), rng);
        std::vector<int> keys = {0};
        keys.insert(keys.end(), rest.begin(), rest.begin() + (k - 1));
        rnd.push_back(propagate(keys).value);
      }
      double mean = 0.0, var = 0.0;
      for (double r : rnd) mean += r / rnd.size();
      for (double r : rnd) var += (r - mean) * (r - mean) / (rnd.size() - 1);
      strategy_rows.push_back(absl::StrFormat(
          "| %s | %d | %.3f | %.3f (%s) | %.3f | %.3f ± %.3f | %+.3f | %+.3f "
          "|",
          clip->name, k, s_fps.value, s_dp.value, Keys(dp->keyframes),
          s_uni.value, mean, std::sqrt(var), s_dp.value - s_uni.value,
          s_dp.value - mean));
      std::fprintf(stderr, "%s\n", strategy_rows.back().c_str());
    }
    {
      // The default strategy's K = 5 picks at the methods' resolution.
      auto dp = selection::SelectPropagationKeyframes(*phi, 5, {});
      if (!dp.ok()) return 1;
      const Score full = runner.Propagate(
          dp->keyframes, propagation::PropagationMethod::kFlowGuided, flow,
          clip->short_side);
      dp_rows.push_back(absl::StrFormat("| %s | 5 | DP %s | %.3f |", clip->name,
                                        Keys(dp->keyframes), full.value));
      std::fprintf(stderr, "%s\n", dp_rows.back().c_str());
      if (!clip->davis) {
        class_rows.push_back(ClassRow(*clip, "K = 5 DP, flow-guided", full));
        std::fprintf(stderr, "%s\n", class_rows.back().c_str());
      }
    }
    std::fprintf(stderr, "%s: %.3f s per propagated frame (features reused)\n",
                 clip->name.c_str(), runner.seconds / runner.frames);
  }
  std::printf(
      "\n## default strategy, methods' resolution (flow-guided, "
      "bidirectional)\n\n| clip | K | keyframes | score "
      "|\n|---|---|---|---|\n");
  for (const std::string& row : dp_rows) std::printf("%s\n", row.c_str());
  std::printf(
      "\n## strategies (flow-guided, bidirectional; DAVIS at short side "
      "240)\n\n| clip | K | eq. 2 | "
      "DP (picks) | uniform | random mean ± sd | DP − uniform | DP − random "
      "|\n|---|---|---|---|---|---|---|---|\n");
  for (const std::string& row : strategy_rows) std::printf("%s\n", row.c_str());
  std::printf(
      "\n## per-class IoU (mIoU clips)\n\n| clip | configuration | mIoU | "
      "IoU per class present |\n|---|---|---|---|\n");
  for (const std::string& row : class_rows) std::printf("%s\n", row.c_str());
  return 0;
}

}  // namespace
}  // namespace transeg

int main(int argc, char** argv) {
  std::vector<std::string> kinds = {"davis", "rugd", "synthetic"};
  int cost_frames = 0;
  std::vector<int> method_ks = {1, 3, 5}, strategy_ks = {3, 5, 10};
  auto ints = [](absl::string_view text) {
    std::vector<int> out;
    for (absl::string_view part :
         absl::StrSplit(text, ',', absl::SkipEmpty())) {
      out.push_back(std::atoi(std::string(part).c_str()));
    }
    return out;
  };
  transeg::propagation::PropagationMethod method =
      transeg::propagation::PropagationMethod::kFlowGuided;
  transeg::propagation::FlowGuidedOptions flow;
  bool flow_only = false;
  transeg::features::BuiltinFeatureOptions builtin_options;
  for (int i = 1; i < argc; ++i) {
    const absl::string_view arg = argv[i];
    if (arg.rfind("--method_k=", 0) == 0) method_ks = ints(arg.substr(11));
    if (arg.rfind("--strategy_k=", 0) == 0) strategy_ks = ints(arg.substr(13));
    if (arg.rfind("--cost=", 0) == 0) {
      cost_frames = std::atoi(argv[i] + 7);
    }
    if (arg.rfind("--method=", 0) == 0) {
      auto parsed = transeg::propagation::ParsePropagationMethod(
          std::string(arg.substr(9)));
      if (!parsed.ok()) return 2;
      method = *parsed;
    }
    if (arg.rfind("--flow=", 0) == 0) {
      auto parsed = transeg::ParseFlowOptions(arg.substr(7));
      if (!parsed.ok()) {
        std::fprintf(stderr, "%s\n",
                     std::string(parsed.status().message()).c_str());
        return 2;
      }
      flow = *parsed;
    }
    if (arg == "--flow_only") flow_only = true;
    if (arg.rfind("--lightness=", 0) == 0) {
      builtin_options.lightness_weight =
          static_cast<float>(std::atof(argv[i] + 12));
    }
    if (arg.rfind("--clips=", 0) == 0) {
      kinds.clear();
      for (absl::string_view part : absl::StrSplit(
               absl::string_view(arg.substr(8)), ',', absl::SkipEmpty())) {
        kinds.emplace_back(part);
      }
    }
  }
  if (cost_frames > 0) return transeg::RunCost(cost_frames, method);
  return transeg::Run(kinds, method_ks, strategy_ks, flow, flow_only,
                      builtin_options);
}
