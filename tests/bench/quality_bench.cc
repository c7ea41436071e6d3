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
//     track=0,warm=0,context=0,finest=0,motion=0.1,scale=3,
//     preset=2,refine=0] (the flow-guided options,
//     FlowGuidedOptions, over their defaults)
//     [--lightness=0.5] (BuiltinFeatureOptions::lightness_weight)
//     [--flow_only] (skip the copy, flow-alone and DINO columns: -1)
//     [--strategies=fps,dp,uniform,random] (the strategy columns to run;
//     the others print as "–"; "rounds" adds the two-round table: K - K/2
//     keyframes by the DP, propagated, then K/2 more by the DP around them,
//     plain and on DisagreementWeights)
//     [--dp_variants=NAME:weight=0.5,forward=0,first=-1,steps=0,shift=0;...]
//     (DP options over the defaults, and the steps it runs on: 0 the
//     descriptors', 1 the flow residual, 2 the flow missing fraction
//     (MeasureFlowSteps); each run at every strategy K: its own table; with
//     --profile the steps print)
//     [--keyframes=0;-1;0,60,-1] (keyframe sets propagated on every clip,
//     negative from the end; one keyframe forward, more bidirectionally)
//     [--profile] (each strategy propagation's per-frame error on stderr:
//     1 - (J + F) / 2, or the fraction of valid pixels labelled wrong)
// Each keyframe set is propagated once per clip. The default strategy's
// K = 5 row at the methods' resolution runs when --method_k is not empty.
//
// Cost (--cost=N): a synthetic 854 x 480 sequence of N frames (difficulty
// 0.5) propagated by the flow-guided method, bidirectionally from frames 0
// and N-1 (one batch: every backward map is held until the forward pass
// emits its frame, the worst case for memory), features computed as the
// service does (not reused); prints seconds per frame (both passes, all
// work of PropagateSequence) and the peak RSS.
//   build/tests/bench/quality_bench --cost=1000 [--method=dino|flow]
//       [--flow=...]
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <limits>
#include <map>
#include <optional>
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
#include "opencv2/imgproc.hpp"
#include "opencv2/video/tracking.hpp"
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
    disagreement[frame.position] = frame.disagreement;
    return absl::OkStatus();
  }
  std::vector<cv::Mat> labels;
  std::vector<std::optional<double>> disagreement =
      std::vector<std::optional<double>>(labels.size());
};

struct Score {
  double value = 0.0;  // J&F mean or mIoU.
  eval::SegmentationScores classes;
  // Per frame: 1 - (J + F) / 2 (DAVIS; 0 for the dropped first and last
  // frames) or the fraction of valid pixels labelled wrong (mIoU clips).
  std::vector<double> frame_error;
  // Per frame: SequenceFrame::disagreement of the propagation scored.
  std::vector<std::optional<double>> disagreement;
};

Score ScoreClip(const Clip& clip, const std::vector<cv::Mat>& pred) {
  const int n = static_cast<int>(clip.images.size());
  Score out;
  out.frame_error.assign(n, 0.0);
  if (clip.davis) {
    double sum = 0.0;
    for (int t = 1; t + 1 < n; ++t) {
      const cv::Mat gt = clip.labels[t] == 1;
      const cv::Mat p = pred[t] == 1;
      const double jf =
          eval::RegionSimilarity(gt, p) + eval::BoundaryMeasure(gt, p);
      out.frame_error[t] = 1.0 - jf / 2.0;
      sum += jf;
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
    cv::Mat p = pred[t];
    if (p.size() != clip.labels[t].size()) {
      cv::resize(pred[t], p, clip.labels[t].size(), 0, 0, cv::INTER_NEAREST);
    }
    int valid = 0, wrong = 0;
    for (int y = 0; y < p.rows; ++y) {
      const uint8_t* g = clip.labels[t].ptr<uint8_t>(y);
      const uint8_t* q = p.ptr<uint8_t>(y);
      for (int x = 0; x < p.cols; ++x) {
        if (clip.ontology->IsIgnored(g[x])) continue;
        ++valid;
        wrong += q[x] != g[x];
      }
    }
    out.frame_error[t] = valid > 0 ? static_cast<double>(wrong) / valid : 0.0;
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
    Score score = ScoreClip(clip, sink.labels);
    score.disagreement = std::move(sink.disagreement);
    return score;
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

int RunCost(int n, propagation::PropagationMethod method,
            const propagation::FlowGuidedOptions& flow) {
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
  options.flow = flow;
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

// One "name=number" of a variant flag's "name=number,..." list.
struct NamedNumber {
  std::string text;  // "name=number" as given
  std::string name;
  double value = 0.0;
};

// The entries of `text`; errors name `flag` and the entry that is not
// name=number.
absl::StatusOr<std::vector<NamedNumber>> ParseNamedNumbers(
    absl::string_view text, absl::string_view flag) {
  std::vector<NamedNumber> out;
  for (absl::string_view part : absl::StrSplit(text, ',', absl::SkipEmpty())) {
    const std::vector<std::string> kv = absl::StrSplit(part, '=');
    NamedNumber entry{std::string(part), kv[0]};
    if (kv.size() != 2 || !absl::SimpleAtod(kv[1], &entry.value)) {
      return absl::InvalidArgumentError(
          absl::StrCat(flag, ": '", part, "' is not name=number"));
    }
    out.push_back(std::move(entry));
  }
  return out;
}

// Flow-guided options from "name=value,..." over the defaults (names:
// stride, weight, radius, eps, sigma, confidence, track, warm, context,
// finest, motion, scale, preset, refine), for measuring variants.
absl::StatusOr<propagation::FlowGuidedOptions> ParseFlowOptions(
    absl::string_view text) {
  propagation::FlowGuidedOptions o;
  TRANSEG_ASSIGN_OR_RETURN(const std::vector<NamedNumber> entries,
                           ParseNamedNumbers(text, "--flow"));
  for (const NamedNumber& entry : entries) {
    const std::string& name = entry.name;
    const double v = entry.value;
    if (name == "stride") {
      o.stride = static_cast<int>(v);
    } else if (name == "weight") {
      o.flow_weight = static_cast<float>(v);
    } else if (name == "radius") {
      o.guide_radius = static_cast<int>(v);
    } else if (name == "eps") {
      o.guide_eps = static_cast<float>(v);
    } else if (name == "sigma") {
      o.consistency_sigma = static_cast<float>(v);
    } else if (name == "confidence") {
      o.confidence_fusion = v != 0.0;
    } else if (name == "context") {
      o.fused_context_share = static_cast<float>(v);
    } else if (name == "track") {
      o.track_keyframe = v != 0.0;
    } else if (name == "warm") {
      o.warm_start_flow = v != 0.0;
    } else if (name == "finest") {
      o.flow_finest_scale = static_cast<int>(v);
    } else if (name == "motion") {
      o.motion_weight = static_cast<float>(v);
    } else if (name == "scale") {
      o.flow_scale = static_cast<int>(v);
    } else if (name == "preset") {
      o.flow_preset = static_cast<propagation::FlowPreset>(static_cast<int>(v));
    } else if (name == "refine") {
      o.flow_refinement_iterations = static_cast<int>(v);
    } else {
      return absl::InvalidArgumentError(
          absl::StrCat("--flow: unknown option '", name, "'"));
    }
  }
  TRANSEG_RETURN_IF_ERROR(propagation::ValidateFlowGuidedOptions(o));
  return o;
}

// Steps d(t) of the DP measured by optical flow between consecutive frames
// (grey, short side 240; DIS PRESET_MEDIUM as the flow-guided pass), for
// DP variants whose step is what makes propagation fail:
//   residual  mean |I_t - I_{t-1} warped to t| / 255 along the flow from t
//             to t-1 (what the warp does not explain), both ways;
//   missing   the mean of the fraction of frame t's pixels with no source
//             in t-1 and of frame t-1's pixels with none in t: the flow
//             leaves the image, or the flow and the flow back disagree
//             (Sundaram et al. 2010: |f + b|^2 > 0.01 (|f|^2 + |b|^2) + 0.5;
//             occluded, disoccluded or mis-tracked).
// (The two directions apart, forward frames from the first fraction and
// backward frames from the second, were measured at 8080180: no gain.)
struct FlowSteps {
  std::vector<double> residual;
  std::vector<double> missing;
};

// The fraction of `from`'s pixels whose flow to the other frame leaves it or
// does not come back (`to_flow` from `from`, `back_flow` from the other).
double MissingFraction(const cv::Mat& to_flow, const cv::Mat& back_flow) {
  cv::Mat map(to_flow.size(), CV_32FC2), back_at;
  for (int y = 0; y < map.rows; ++y) {
    for (int x = 0; x < map.cols; ++x) {
      const cv::Point2f f = to_flow.at<cv::Point2f>(y, x);
      map.at<cv::Point2f>(y, x) = cv::Point2f(x + f.x, y + f.y);
    }
  }
  cv::remap(back_flow, back_at, map, cv::noArray(), cv::INTER_LINEAR,
            cv::BORDER_REPLICATE);
  int missing = 0;
  for (int y = 0; y < map.rows; ++y) {
    for (int x = 0; x < map.cols; ++x) {
      const cv::Point2f m = map.at<cv::Point2f>(y, x);
      const cv::Point2f f = to_flow.at<cv::Point2f>(y, x);
      const cv::Point2f b = back_at.at<cv::Point2f>(y, x);
      const cv::Point2f e = f + b;
      missing += m.x < 0 || m.y < 0 || m.x > map.cols - 1 ||
                 m.y > map.rows - 1 ||
                 e.dot(e) > 0.01f * (f.dot(f) + b.dot(b)) + 0.5f;
    }
  }
  return static_cast<double>(missing) / map.total();
}

FlowSteps MeasureFlowSteps(const std::vector<cv::Mat>& images) {
  const size_t n = images.size();
  FlowSteps out{std::vector<double>(n, 0.0), std::vector<double>(n, 0.0)};
  auto dis = cv::DISOpticalFlow::create(cv::DISOpticalFlow::PRESET_MEDIUM);
  auto grey = [](const cv::Mat& bgr) {
    const double scale = 240.0 / std::min(bgr.cols, bgr.rows);
    cv::Mat g, small;
    cv::cvtColor(bgr, g, cv::COLOR_BGR2GRAY);
    cv::resize(g, small, cv::Size(), scale, scale, cv::INTER_AREA);
    return small;
  };
  cv::Mat previous = grey(images[0]);
  for (size_t t = 1; t < n; ++t) {
    const cv::Mat current = grey(images[t]);
    // current(x) ~ previous(x + back(x)); previous(x) ~ current(x + fwd(x)).
    cv::Mat back, forward;
    dis->calc(current, previous, back);
    dis->calc(previous, current, forward);
    cv::Mat map(back.size(), CV_32FC2), warped, diff;
    for (int y = 0; y < map.rows; ++y) {
      for (int x = 0; x < map.cols; ++x) {
        const cv::Point2f b = back.at<cv::Point2f>(y, x);
        map.at<cv::Point2f>(y, x) = cv::Point2f(x + b.x, y + b.y);
      }
    }
    cv::remap(previous, warped, map, cv::noArray(), cv::INTER_LINEAR,
              cv::BORDER_REPLICATE);
    cv::absdiff(current, warped, diff);
    out.residual[t] = cv::mean(diff)[0] / 255.0;
    out.missing[t] =
        (MissingFraction(back, forward) + MissingFraction(forward, back)) / 2.0;
    previous = current;
  }
  return out;
}

// Which steps a DP variant runs on.
enum class StepMeasure {
  kDescriptor,
  kFlowResidual,
  kFlowMissing,
};

struct DpVariant {
  std::string name;
  selection::PropagationKeyframeOptions options;
  StepMeasure steps = StepMeasure::kDescriptor;
  // Every pick moved by this many frames (clipped to the sequence): how
  // much the score moves with the picks alone, the resolution of a
  // comparison of two strategies on one clip.
  int shift = 0;
  // Facility-location cost instead of the path: frame t labelled from
  // keyframe k costs (1 - w) |t - k| + w ||Phi_t - Phi_k|| / mean step
  // (the direct distance, which saturates as the error does, where the
  // path length keeps growing); fused frames d1 d2 / (d1 + d2).
  bool direct = false;
};

// The K keyframes of least facility-location cost (DpVariant::direct), by
// DP over the pairwise costs: O(N^3).
std::vector<int> DirectDistanceKeyframes(const nn::RowMatrix& phi, int k,
                                         double w) {
  const int n = static_cast<int>(phi.rows());
  k = std::min(k, n);
  const std::vector<double> steps = selection::DescriptorSteps(phi);
  double mean = 0.0;
  for (int t = 1; t < n; ++t) mean += steps[t] / std::max(1, n - 1);
  if (mean <= 0.0) mean = 1.0;
  std::vector<std::vector<double>> d(n, std::vector<double>(n, 0.0));
  for (int a = 0; a < n; ++a) {
    for (int b = 0; b < n; ++b) {
      d[a][b] = (1.0 - w) * std::abs(a - b) +
                w * (phi.row(a) - phi.row(b)).norm() / mean;
    }
  }
  constexpr double kInf = std::numeric_limits<double>::infinity();
  std::vector<std::vector<double>> between(n, std::vector<double>(n, 0.0));
  for (int a = 0; a < n; ++a) {
    for (int b = a + 1; b < n; ++b) {
      double c = 0.0;
      for (int t = a + 1; t < b; ++t) {
        const double s = d[t][a] + d[t][b];
        c += s > 0.0 ? d[t][a] * d[t][b] / s : 0.0;
      }
      between[a][b] = c;
    }
  }
  std::vector<std::vector<double>> best(k + 1, std::vector<double>(n, kInf));
  std::vector<std::vector<int>> from(k + 1, std::vector<int>(n, -1));
  for (int key = 0; key < n; ++key) {
    double c = 0.0;
    for (int t = 0; t < key; ++t) c += d[t][key];
    best[1][key] = c;
  }
  for (int j = 2; j <= k; ++j) {
    for (int key = 0; key < n; ++key) {
      for (int p = 0; p < key; ++p) {
        const double c = best[j - 1][p] + between[p][key];
        if (c < best[j][key]) {
          best[j][key] = c;
          from[j][key] = p;
        }
      }
    }
  }
  double total = kInf;
  int last = 0;
  for (int key = 0; key < n; ++key) {
    double c = best[k][key];
    for (int t = key + 1; t < n; ++t) c += d[t][key];
    if (c < total) {
      total = c;
      last = key;
    }
  }
  std::vector<int> keys;
  for (int j = k, key = last; key >= 0 && j >= 1; --j) {
    keys.push_back(key);
    key = from[j][key];
  }
  std::reverse(keys.begin(), keys.end());
  return keys;
}

// A DP variant from "name=value,..." over the defaults (names: weight =
// feature_weight, forward = 1 for BatchAssignment::kForward, first =
// first_new, steps = 0 descriptor / 1 flow residual / 2 flow missing
// fraction, shift = DpVariant::shift), for measuring variants of the
// default strategy.
absl::StatusOr<DpVariant> ParseDpVariant(absl::string_view text) {
  DpVariant variant;
  selection::PropagationKeyframeOptions& o = variant.options;
  TRANSEG_ASSIGN_OR_RETURN(const std::vector<NamedNumber> entries,
                           ParseNamedNumbers(text, "--dp_variants"));
  for (const NamedNumber& entry : entries) {
    const std::string& name = entry.name;
    const double v = entry.value;
    if (name == "weight") {
      o.feature_weight = v;
    } else if (name == "forward") {
      o.assignment = v != 0.0 ? selection::BatchAssignment::kForward
                              : selection::BatchAssignment::kBidirectional;
    } else if (name == "first") {
      o.first_new = static_cast<int>(v);
    } else if (name == "shift") {
      variant.shift = static_cast<int>(v);
    } else if (name == "direct") {
      variant.direct = v != 0.0;
    } else if (name == "steps" && (v == 0.0 || v == 1.0 || v == 2.0)) {
      variant.steps = static_cast<StepMeasure>(static_cast<int>(v));
    } else {
      return absl::InvalidArgumentError(
          absl::StrCat("--dp_variants: unknown option '", entry.text, "'"));
    }
  }
  return variant;
}

// What the strategy sweep runs.
struct StrategyConfig {
  // Of "fps", "dp", "uniform", "random"; the others print as "–".
  std::vector<std::string> strategies = {"fps", "dp", "uniform", "random"};
  // DP variants, each run at every K beside the strategies: a name and
  // its options.
  std::vector<DpVariant> dp_variants;
  // Keyframe sets propagated once per clip (negative: from the end, -1 the
  // last frame); one keyframe runs forward, more bidirectionally.
  std::vector<std::vector<int>> keyframes;
  // Prints each propagation's per-frame error (Score::frame_error).
  bool profile = false;
};

// A markdown table on stdout: "## title", the header of `columns`, then
// `rows` (each a whole "| ... |" line).
void PrintTable(const std::string& title,
                const std::vector<std::string>& columns,
                const std::vector<std::string>& rows) {
  std::printf("\n## %s\n\n| %s |\n|", title.c_str(),
              absl::StrJoin(columns, " | ").c_str());
  for (size_t c = 0; c < columns.size(); ++c) std::printf("---|");
  std::printf("\n");
  for (const std::string& row : rows) std::printf("%s\n", row.c_str());
}

int Run(const std::vector<std::string>& kinds,
        const std::vector<int>& method_ks, const std::vector<int>& strategy_ks,
        const propagation::FlowGuidedOptions& flow, bool flow_only,
        const StrategyConfig& config,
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
  std::vector<std::string> strategy_rows, class_rows, dp_rows, variant_rows,
      given_rows, round_rows;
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
    const std::vector<double> descriptor_steps =
        selection::DescriptorSteps(*phi);
    const bool flow_wanted = std::any_of(
        config.dp_variants.begin(), config.dp_variants.end(),
        [](const DpVariant& v) { return v.steps != StepMeasure::kDescriptor; });
    const FlowSteps flow_steps =
        flow_wanted ? MeasureFlowSteps(clip->images) : FlowSteps{};
    if (flow_wanted && config.profile) {
      std::fprintf(stderr, "steps | %s | descriptor / residual / missing |",
                   clip->name.c_str());
      for (int t = 1; t < n; ++t) {
        std::fprintf(stderr, " %.3f/%.3f/%.3f", descriptor_steps[t],
                     flow_steps.residual[t], flow_steps.missing[t]);
      }
      std::fprintf(stderr, "\n");
    }
    // Each keyframe set is propagated once per clip (strategies and
    // variants often pick the same frames).
    std::map<std::vector<int>, Score> propagated;
    auto propagate = [&](std::vector<int> keys) -> const Score& {
      std::sort(keys.begin(), keys.end());
      auto it = propagated.find(keys);
      if (it == propagated.end()) {
        Score score =
            runner.Propagate(keys, propagation::PropagationMethod::kFlowGuided,
                             flow, clip->strategy_short_side);
        if (config.profile) {
          std::string errors;
          for (double e : score.frame_error) {
            absl::StrAppendFormat(&errors, " %.3f", e);
          }
          std::fprintf(stderr, "profile | %s | %s |%s\n", clip->name.c_str(),
                       Keys(keys).c_str(), errors.c_str());
        }
        it = propagated.emplace(keys, std::move(score)).first;
      }
      return it->second;
    };
    auto wanted = [&](const std::string& strategy) {
      return std::count(config.strategies.begin(), config.strategies.end(),
                        strategy) > 0;
    };
    // A column not run prints as "–".
    auto cell = [](bool run, double value) {
      return run ? absl::StrFormat("%.3f", value) : std::string("–");
    };
    auto signed_cell = [](bool run, double value) {
      return run ? absl::StrFormat("%+.3f", value) : std::string("–");
    };
    for (const std::vector<int>& given : config.keyframes) {
      std::vector<int> keys;
      for (int k : given) keys.push_back(k < 0 ? n + k : k);
      if (std::any_of(keys.begin(), keys.end(),
                      [n](int k) { return k < 0 || k >= n; })) {
        std::fprintf(stderr, "--keyframes: %s is outside %s's %d frames\n",
                     Keys(given).c_str(), clip->name.c_str(), n);
        return 2;
      }
      given_rows.push_back(absl::StrFormat("| %s | %s | %.3f |", clip->name,
                                           Keys(keys), propagate(keys).value));
      std::fprintf(stderr, "%s\n", given_rows.back().c_str());
    }
    for (int k : strategy_ks) {
      Score s_fps, s_dp, s_uni;
      std::string dp_keys = "–";
      if (wanted("fps")) {
        auto fps = selection::FarthestPointSampling(*phi, {}, k, {});
        if (!fps.ok()) return 1;
        std::vector<int> fps_keys;
        for (const selection::Pick& p : *fps) fps_keys.push_back(p.index);
        s_fps = propagate(fps_keys);
      }
      if (wanted("dp")) {
        auto dp = selection::SelectPropagationKeyframes(*phi, k, {});
        if (!dp.ok()) return 1;
        s_dp = propagate(dp->keyframes);
        dp_keys = Keys(dp->keyframes);
      }
      if (wanted("uniform"))
        s_uni = propagate(selection::UniformKeyframes(n, k));
      std::vector<double> rnd;
      if (wanted("random")) {
        for (unsigned seed = 1; seed <= 5; ++seed) {
          std::mt19937 rng(seed);
          std::vector<int> rest;
          for (int i = 1; i < n; ++i) rest.push_back(i);
          std::shuffle(rest.begin(), rest.end(), rng);
          std::vector<int> keys = {0};
          keys.insert(keys.end(), rest.begin(), rest.begin() + (k - 1));
          rnd.push_back(propagate(keys).value);
        }
      }
      double mean = 0.0, var = 0.0;
      for (double r : rnd) mean += r / rnd.size();
      for (double r : rnd) var += (r - mean) * (r - mean) / (rnd.size() - 1);
      const bool dp = wanted("dp"), uni = wanted("uniform"),
                 random = !rnd.empty();
      strategy_rows.push_back(absl::StrFormat(
          "| %s | %d | %s | %s (%s) | %s | %s | %s | %s |", clip->name, k,
          cell(wanted("fps"), s_fps.value), cell(dp, s_dp.value), dp_keys,
          cell(uni, s_uni.value),
          random ? absl::StrFormat("%.3f ± %.3f", mean, std::sqrt(var))
                 : std::string("–"),
          signed_cell(dp && uni, s_dp.value - s_uni.value),
          signed_cell(dp && random, s_dp.value - mean)));
      std::fprintf(stderr, "%s\n", strategy_rows.back().c_str());
      if (wanted("rounds") && k >= 2) {
        // Two rounds of K - K/2 and K/2 keyframes: the DP, then the DP
        // around the first round's keyframes, with the model as it is
        // ("plain") and calibrated by the first propagation's disagreement.
        auto first = selection::SelectPropagationKeyframes(*phi, k - k / 2, {});
        if (!first.ok()) return 1;
        const Score& measured = propagate(first->keyframes);
        selection::PropagationKeyframeOptions around;
        around.fixed_keyframes = first->keyframes;
        auto plain = selection::SelectPropagationKeyframes(*phi, k / 2, around);
        auto weights = selection::DisagreementWeights(
            descriptor_steps, first->keyframes, measured.disagreement, {});
        if (!plain.ok() || !weights.ok()) return 1;
        around.frame_weights = *weights;
        auto inserted =
            selection::SelectPropagationKeyframes(*phi, k / 2, around);
        if (!inserted.ok()) return 1;
        const double inserted_score = propagate(inserted->keyframes).value;
        round_rows.push_back(absl::StrFormat(
            "| %s | %d | %s (%.3f) | %s (%.3f) | %s (%.3f) | %s | %s | %s |",
            clip->name, k, Keys(first->keyframes), measured.value,
            Keys(plain->keyframes), propagate(plain->keyframes).value,
            Keys(inserted->keyframes), inserted_score, cell(dp, s_dp.value),
            cell(uni, s_uni.value),
            signed_cell(uni, inserted_score - s_uni.value)));
        std::fprintf(stderr, "%s\n", round_rows.back().c_str());
      }
      for (const DpVariant& variant : config.dp_variants) {
        const std::vector<double>& steps =
            variant.steps == StepMeasure::kFlowResidual  ? flow_steps.residual
            : variant.steps == StepMeasure::kFlowMissing ? flow_steps.missing
                                                         : descriptor_steps;
        auto picks =
            selection::SelectPropagationKeyframes(steps, k, variant.options);
        if (picks.ok() && variant.direct) {
          picks->keyframes =
              DirectDistanceKeyframes(*phi, k, variant.options.feature_weight);
        }
        if (!picks.ok()) {
          std::fprintf(stderr, "%s: %s\n", variant.name.c_str(),
                       std::string(picks.status().message()).c_str());
          return 2;
        }
        for (int& key : picks->keyframes) {
          key = std::clamp(key + variant.shift, 0, n - 1);
        }
        picks->keyframes.erase(
            std::unique(picks->keyframes.begin(), picks->keyframes.end()),
            picks->keyframes.end());
        variant_rows.push_back(absl::StrFormat(
            "| %s | %d | %s | %s | %.3f |", clip->name, k, variant.name,
            Keys(picks->keyframes), propagate(picks->keyframes).value));
        std::fprintf(stderr, "%s\n", variant_rows.back().c_str());
      }
    }
    if (!method_ks.empty()) {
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
  PrintTable(
      "default strategy, methods' resolution (flow-guided, bidirectional)",
      {"clip", "K", "keyframes", "score"}, dp_rows);
  PrintTable("strategies (flow-guided, bidirectional; DAVIS at short side 240)",
             {"clip", "K", "eq. 2", "DP (picks)", "uniform", "random mean ± sd",
              "DP − uniform", "DP − random"},
             strategy_rows);
  if (!variant_rows.empty()) {
    PrintTable("DP variants (flow-guided, bidirectional)",
               {"clip", "K", "variant", "picks", "score"}, variant_rows);
  }
  if (!round_rows.empty()) {
    PrintTable("two rounds (K - K/2 by the DP, then K/2 around them)",
               {"clip", "K", "round 1 (score)", "+ DP (score)",
                "+ DP on disagreement (score)", "DP, one round", "uniform",
                "disagreement − uniform"},
               round_rows);
  }
  if (!given_rows.empty()) {
    PrintTable("given keyframes (flow-guided)", {"clip", "keyframes", "score"},
               given_rows);
  }
  PrintTable("per-class IoU (mIoU clips)",
             {"clip", "configuration", "mIoU", "IoU per class present"},
             class_rows);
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
  transeg::StrategyConfig config;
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
    if (arg == "--profile") config.profile = true;
    if (arg.rfind("--strategies=", 0) == 0) {
      config.strategies =
          absl::StrSplit(arg.substr(13), ',', absl::SkipEmpty());
    }
    if (arg.rfind("--keyframes=", 0) == 0) {
      for (absl::string_view set :
           absl::StrSplit(arg.substr(12), ';', absl::SkipEmpty())) {
        config.keyframes.push_back(ints(set));
      }
    }
    if (arg.rfind("--dp_variants=", 0) == 0) {
      // "name:options;name:options".
      for (absl::string_view variant :
           absl::StrSplit(arg.substr(14), ';', absl::SkipEmpty())) {
        const std::pair<std::string, std::string> named =
            absl::StrSplit(variant, absl::MaxSplits(':', 1));
        auto parsed = transeg::ParseDpVariant(named.second);
        if (!parsed.ok()) {
          std::fprintf(stderr, "%s\n",
                       std::string(parsed.status().message()).c_str());
          return 2;
        }
        parsed->name = named.first;
        config.dp_variants.push_back(*std::move(parsed));
      }
    }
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
  if (cost_frames > 0) return transeg::RunCost(cost_frames, method, flow);
  return transeg::Run(kinds, method_ks, strategy_ks, flow, flow_only, config,
                      builtin_options);
}
