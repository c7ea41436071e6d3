// File: core/propagation/sequence_propagation.cc
#include "core/propagation/sequence_propagation.h"

#include <algorithm>
#include <chrono>
#include <functional>
#include <memory>
#include <utility>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "core/propagation/label_propagator.h"
#include "core/util/elapsed.h"
#include "core/util/status_macros.h"
#include "core/vit/preprocess.h"
#include "opencv2/imgproc.hpp"

namespace transeg::propagation {
namespace {

using Clock = std::chrono::steady_clock;

absl::Status AtFrame(const FrameSource& frames, int t,
                     const absl::Status& status) {
  return absl::Status(status.code(),
                      absl::StrCat("frame ", frames.Name(t), ": ",
                                   std::string(status.message())));
}

// The DAVIS resize of the file comment, for an extractor of `patch` pixels.
absl::StatusOr<cv::Mat> DavisResize(const cv::Mat& bgr, int short_side,
                                    int patch) {
  // Each side rounded down to the patch (DINOv2's 14 included), so the
  // patch grid covers the whole resized frame.
  const cv::Size target =
      vit::DavisResizeTarget(bgr.rows, bgr.cols, short_side, patch);
  if (target.width < patch || target.height < patch) {
    return absl::InvalidArgumentError(absl::StrCat(
        "resize to short side ", short_side, " leaves less than one patch"));
  }
  cv::Mat resized;
  try {
    cv::resize(bgr, resized, target, 0, 0, cv::INTER_LINEAR);
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("resize failed: ", e.what()));
  }
  return resized;
}

// One frame as propagation reads it.
struct LoadedFrame {
  // Size of the original frame.
  cv::Size size;
  features::FeatureMap features;
  // kFlowGuided only: FrameGuide of the resized frame.
  cv::Mat guide;
};

absl::StatusOr<LoadedFrame> LoadFrame(
    const FrameSource& frames, const features::FeatureExtractor& extractor,
    const PropagateSequenceOptions& options, int t) {
  TRANSEG_ASSIGN_OR_RETURN(cv::Mat bgr, frames.Read(t));
  LoadedFrame out;
  out.size = bgr.size();
  absl::StatusOr<cv::Mat> resized =
      DavisResize(bgr, options.short_side, extractor.patch_size());
  if (!resized.ok()) return AtFrame(frames, t, resized.status());
  absl::StatusOr<features::FeatureMap> map = extractor.Extract(*resized);
  if (!map.ok()) return AtFrame(frames, t, map.status());
  out.features = std::move(*map);
  if (options.method == PropagationMethod::kFlowGuided) {
    out.guide =
        FrameGuide(*resized,
                   FineGridSize(out.features.grid_h, out.features.grid_w,
                                out.features.patch_size, options.flow.stride),
                   options.flow.flow_scale);
  }
  return out;
}

struct Keyframe {
  KeyframeLabels annotation;
  features::FeatureMap features;
  // kFlowGuided only: the frame's fine guide.
  cv::Mat guide;
  // Time spent reading the frame and computing its features.
  double seconds = 0.0;
};

// Step 0b of flow_guided_pass.h for `frame` of a pass from `key`: the
// motion channels appended to its features from its flow to the previous
// frame of the pass (which its Track and Step then reuse). The keyframe has
// no previous frame in its pass: on the pass's first frame it is set again
// with that frame's motion (and its track restarted from it).
absl::Status AddMotionChannels(const Keyframe& key, bool first_frame,
                               const FlowGuidedOptions& options,
                               FlowGuidedPass& pass,
                               LabelPropagator& propagator,
                               LoadedFrame& frame) {
  TRANSEG_ASSIGN_OR_RETURN(const cv::Mat flow,
                           pass.FlowToPrevious(frame.guide));
  auto with_motion = [&](const features::FeatureMap& f)
      -> absl::StatusOr<features::FeatureMap> {
    features::FeatureMap out;
    out.grid_h = f.grid_h;
    out.grid_w = f.grid_w;
    out.patch_size = f.patch_size;
    out.global = f.global;
    TRANSEG_ASSIGN_OR_RETURN(
        out.patches,
        WithMotionChannels(f.patches, f.grid_h, f.grid_w, f.patch_size,
                           options.stride, flow, options.motion_weight));
    return out;
  };
  if (first_frame) {
    TRANSEG_ASSIGN_OR_RETURN(const features::FeatureMap key_features,
                             with_motion(key.features));
    TRANSEG_RETURN_IF_ERROR(
        propagator.SetKeyframe(key_features, key.annotation.labels));
    TRANSEG_RETURN_IF_ERROR(
        pass.StartTracking(propagator.keyframe_context(), key.features.grid_h,
                           key.features.grid_w, key.features.patch_size));
  }
  TRANSEG_ASSIGN_OR_RETURN(frame.features, with_motion(frame.features));
  return absl::OkStatus();
}

// A frame's soft map as computed, before it is emitted.
struct PendingFrame {
  nn::RowMatrix soft;
  cv::Size size;
  double seconds = 0.0;
};

// A PendingFrame held until its turn, its map in the precision asked for.
class HeldFrame {
 public:
  HeldFrame() = default;
  HeldFrame(PendingFrame frame, HeldMapPrecision precision)
      : size_(frame.size), seconds_(frame.seconds) {
    if (precision == HeldMapPrecision::kHalf) {
      half_ = frame.soft.cast<Eigen::half>();
    } else {
      float_ = std::move(frame.soft);
    }
  }

  // The frame with its map back in float, leaving this one empty.
  PendingFrame Release() {
    PendingFrame out;
    out.soft = half_.size() > 0 ? nn::RowMatrix(half_.cast<float>())
                                : std::move(float_);
    out.size = size_;
    out.seconds = seconds_;
    *this = HeldFrame();
    return out;
  }

 private:
  Eigen::Matrix<Eigen::half, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>
      half_;
  nn::RowMatrix float_;
  cv::Size size_;
  double seconds_ = 0.0;
};

}  // namespace

absl::StatusOr<features::FeatureMap> DavisFeatures(
    const features::FeatureExtractor& extractor, const cv::Mat& bgr,
    int short_side) {
  TRANSEG_ASSIGN_OR_RETURN(
      cv::Mat resized, DavisResize(bgr, short_side, extractor.patch_size()));
  return extractor.Extract(resized);
}

nn::RowMatrix FuseSoftLabels(const nn::RowMatrix& f, const nn::RowMatrix& b,
                             FusionRule rule, float forward_weight) {
  if (rule == FusionRule::kTemporalDistance) {
    return forward_weight * f + (1.0f - forward_weight) * b;
  }
  nn::RowMatrix out(f.rows(), f.cols());
  for (Eigen::Index i = 0; i < f.rows(); ++i) {
    const float cf = f.row(i).maxCoeff();
    const float cb = b.row(i).maxCoeff();
    const float total = cf + cb;
    if (total > 0.0f) {
      out.row(i) = (cf * f.row(i) + cb * b.row(i)) / total;
    } else {
      out.row(i).setZero();
    }
  }
  return out;
}

float PassDisagreement(const nn::RowMatrix& a, const nn::RowMatrix& b) {
  const Eigen::Index c = a.cols();
  std::vector<int64_t> both(c, 0), either(c, 0);
  for (Eigen::Index i = 0; i < a.rows(); ++i) {
    Eigen::Index ia = 0, ib = 0;
    a.row(i).maxCoeff(&ia);
    b.row(i).maxCoeff(&ib);
    ++either[ia];
    if (ia == ib) {
      ++both[ia];
    } else {
      ++either[ib];
    }
  }
  double iou = 0.0;
  int classes = 0;
  for (Eigen::Index k = 0; k < c; ++k) {
    if (either[k] == 0) continue;
    iou += static_cast<double>(both[k]) / either[k];
    ++classes;
  }
  return classes == 0 ? 0.0f : static_cast<float>(1.0 - iou / classes);
}

absl::StatusOr<PropagationMode> ParsePropagationMode(const std::string& text) {
  if (text == "forward") return PropagationMode::kForward;
  if (text == "bidirectional") return PropagationMode::kBidirectional;
  return absl::InvalidArgumentError(
      absl::StrCat("--mode '", text, "': expected forward or bidirectional"));
}

const char* PropagationModeName(PropagationMode mode) {
  return mode == PropagationMode::kForward ? "forward" : "bidirectional";
}

absl::StatusOr<PropagationMethod> ParsePropagationMethod(
    const std::string& text) {
  if (text == "dino") return PropagationMethod::kDino;
  if (text == "flow") return PropagationMethod::kFlowGuided;
  return absl::InvalidArgumentError(
      absl::StrCat("--method '", text, "': expected dino or flow"));
}

const char* PropagationMethodName(PropagationMethod method) {
  return method == PropagationMethod::kDino ? "dino" : "flow";
}

PropagationMethod DefaultPropagationMethod(
    const features::FeatureExtractor& extractor) {
  return extractor.name() == "builtin" ? PropagationMethod::kFlowGuided
                                       : PropagationMethod::kDino;
}

absl::StatusOr<FusionRule> ParseFusionRule(const std::string& text) {
  if (text == "distance") return FusionRule::kTemporalDistance;
  if (text == "confidence") return FusionRule::kConfidence;
  return absl::InvalidArgumentError(
      absl::StrCat("fusion '", text, "': expected distance or confidence"));
}

absl::StatusOr<std::vector<int>> ParseKeyframes(const std::string& text) {
  std::vector<int> out;
  for (absl::string_view part : absl::StrSplit(text, ',')) {
    int value = 0;
    if (!absl::SimpleAtoi(part, &value) || value < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("--keyframes '", text, "': '", std::string(part),
                       "' is not a frame index >= 0"));
    }
    out.push_back(value);
  }
  if (out.empty()) {
    return absl::InvalidArgumentError("--keyframes: empty list");
  }
  return out;
}

absl::StatusOr<PropagateSequenceSummary> PropagateSequence(
    const FrameSource& frames, std::vector<KeyframeLabels> annotations,
    const data::Ontology& ontology, const features::FeatureExtractor& extractor,
    const PropagateSequenceOptions& options, SequenceSink& sink) {
  TRANSEG_RETURN_IF_ERROR(ValidatePropagationOptions(options.propagation));
  TRANSEG_RETURN_IF_ERROR(ValidateFlowGuidedOptions(options.flow));
  if (options.short_side < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("short side ", options.short_side, " must be >= 1"));
  }
  const int num_frames = frames.size();
  if (num_frames == 0) return absl::InvalidArgumentError("no frames");
  if (annotations.empty()) return absl::InvalidArgumentError("no keyframes");
  std::sort(annotations.begin(), annotations.end(),
            [](const KeyframeLabels& a, const KeyframeLabels& b) {
              return a.position < b.position;
            });
  for (size_t i = 0; i < annotations.size(); ++i) {
    const int k = annotations[i].position;
    if (k < 0 || k >= num_frames) {
      return absl::InvalidArgumentError(
          absl::StrCat("keyframe ", k, " is outside the sequence of ",
                       num_frames, " frames (0..", num_frames - 1, ")"));
    }
    if (i > 0 && annotations[i - 1].position == k) {
      return absl::InvalidArgumentError(
          absl::StrCat("keyframe ", k, " is given twice"));
    }
    if (annotations[i].labels.type() != CV_8UC1) {
      return absl::InvalidArgumentError(absl::StrCat(
          "mask ", annotations[i].name, " is not an 8-bit id map"));
    }
  }

  // Keyframes: features, masks checked against their frames, label channels.
  PropagateSequenceSummary summary;
  std::vector<Keyframe> keyframes;
  std::vector<bool> is_void(256, false);
  for (int id = 0; id < 256; ++id) is_void[id] = ontology.IsIgnored(id);
  std::vector<bool> present(256, false);
  for (KeyframeLabels& annotation : annotations) {
    TRANSEG_RETURN_IF_ERROR(sink.BeforeFrame());
    const auto start = Clock::now();
    Keyframe key;
    const int k = annotation.position;
    TRANSEG_ASSIGN_OR_RETURN(LoadedFrame loaded,
                             LoadFrame(frames, extractor, options, k));
    const cv::Size frame_size = loaded.size;
    key.features = std::move(loaded.features);
    key.guide = std::move(loaded.guide);
    if (annotation.labels.size() != frame_size) {
      return absl::InvalidArgumentError(absl::StrCat(
          "mask ", annotation.name, " is ", annotation.labels.cols, "x",
          annotation.labels.rows, " but its frame ", frames.Name(k), " is ",
          frame_size.width, "x", frame_size.height));
    }
    const cv::Mat grid = ResizeLabelsNearest(
        annotation.labels, cv::Size(key.features.grid_w, key.features.grid_h));
    const std::vector<int> ids = PresentClassIds(grid, is_void);
    if (ids.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("mask ", annotation.name,
                       " holds no non-void class at the feature resolution"));
    }
    for (int id : ids) present[id] = true;
    summary.keyframes.push_back(k);
    key.annotation = std::move(annotation);
    key.seconds = SecondsSince(start);
    keyframes.push_back(std::move(key));
  }
  for (int id = 0; id < 256; ++id) {
    if (present[id]) summary.class_ids.push_back(id);
  }
  TRANSEG_ASSIGN_OR_RETURN(
      std::unique_ptr<LabelPropagator> propagator,
      LabelPropagator::Create(options.propagation, summary.class_ids));
  const bool flow_guided = options.method == PropagationMethod::kFlowGuided;
  std::unique_ptr<FlowGuidedPass> flow_pass;
  if (flow_guided) {
    TRANSEG_ASSIGN_OR_RETURN(
        flow_pass,
        FlowGuidedPass::Create(options.flow,
                               static_cast<int>(summary.class_ids.size())));
  }

  // Propagates from `key` over positions from, from+step, ... (excluding
  // stop), handing each frame's soft map, size and compute time to `take`.
  using Take = std::function<absl::Status(int, PendingFrame)>;
  auto run = [&](const Keyframe& key, int from, int stop, int step,
                 const Take& take) -> absl::Status {
    TRANSEG_RETURN_IF_ERROR(
        propagator->SetKeyframe(key.features, key.annotation.labels));
    if (flow_guided) {
      TRANSEG_RETURN_IF_ERROR(flow_pass->Start(
          key.guide,
          OneHot(
              ResizeLabelsNearest(
                  key.annotation.labels,
                  FineGridSize(key.features.grid_h, key.features.grid_w,
                               key.features.patch_size, options.flow.stride)),
              summary.class_ids)));
      TRANSEG_RETURN_IF_ERROR(flow_pass->StartTracking(
          propagator->keyframe_context(), key.features.grid_h,
          key.features.grid_w, key.features.patch_size));
    }
    for (int t = from; t != stop; t += step) {
      TRANSEG_RETURN_IF_ERROR(sink.BeforeFrame());
      const auto start = Clock::now();
      PendingFrame frame;
      TRANSEG_ASSIGN_OR_RETURN(LoadedFrame loaded,
                               LoadFrame(frames, extractor, options, t));
      frame.size = loaded.size;
      if (flow_guided && options.flow.motion_weight > 0.0f) {
        absl::Status s = AddMotionChannels(key, t == from, options.flow,
                                           *flow_pass, *propagator, loaded);
        if (!s.ok()) return AtFrame(frames, t, s);
      }
      absl::StatusOr<const ContextFrame*> tracked = nullptr;
      if (flow_guided) tracked = flow_pass->Track(loaded.guide);
      if (!tracked.ok()) return AtFrame(frames, t, tracked.status());
      absl::StatusOr<nn::RowMatrix> soft =
          propagator->PushSoft(loaded.features, *tracked);
      if (flow_guided && soft.ok()) {
        soft = flow_pass->Step(loaded.guide, *soft, loaded.features.grid_h,
                               loaded.features.grid_w);
        const nn::RowMatrix* context = propagator->newest_context_labels();
        if (soft.ok() && options.flow.fused_context_share > 0.0f &&
            context != nullptr) {
          absl::StatusOr<nn::RowMatrix> fused = FusedContextLabels(
              *soft, flow_pass->fine_size(), *context, loaded.features.grid_h,
              loaded.features.grid_w, loaded.features.patch_size,
              options.flow.stride, options.flow.fused_context_share);
          if (!fused.ok()) return AtFrame(frames, t, fused.status());
          TRANSEG_RETURN_IF_ERROR(
              propagator->SetNewestContextLabels(std::move(*fused)));
        }
      }
      if (!soft.ok()) return AtFrame(frames, t, soft.status());
      frame.soft = std::move(*soft);
      frame.seconds = SecondsSince(start);
      TRANSEG_RETURN_IF_ERROR(take(t, std::move(frame)));
    }
    return absl::OkStatus();
  };
  // Decodes a propagated frame and hands it to the sink.
  auto emit = [&](int t, PendingFrame frame,
                  std::optional<float> disagreement =
                      std::nullopt) -> absl::Status {
    const auto start = Clock::now();
    SequenceFrame out;
    out.position = t;
    out.disagreement = disagreement;
    out.labels = flow_guided
                     ? DecodeFineLabels(frame.soft, flow_pass->fine_size(),
                                        summary.class_ids, frame.size)
                     : propagator->Decode(frame.soft, frame.size);
    out.confidence = MeanMaxProbability(frame.soft);
    out.seconds = frame.seconds + SecondsSince(start);
    return sink.Write(std::move(out));
  };
  auto emit_keyframe = [&](const Keyframe& key) -> absl::Status {
    SequenceFrame out;
    out.position = key.annotation.position;
    out.labels = key.annotation.labels;
    out.confidence = 1.0f;
    out.keyframe = true;
    out.seconds = key.seconds;
    return sink.Write(std::move(out));
  };
  // Backward maps waiting for their frames' turn, by position - offset.
  std::vector<HeldFrame> pending;
  auto keep = [&pending, &options](int offset) {
    return [&pending, &options, offset](int t, PendingFrame frame) {
      pending[t - offset] = HeldFrame(std::move(frame), options.held_maps);
      return absl::OkStatus();
    };
  };

  // Frames before the first keyframe: backward from it, emitted in order.
  const Keyframe& first = keyframes.front();
  pending.assign(first.annotation.position, HeldFrame());
  TRANSEG_RETURN_IF_ERROR(
      run(first, first.annotation.position - 1, -1, -1, keep(0)));
  for (int t = 0; t < first.annotation.position; ++t) {
    TRANSEG_RETURN_IF_ERROR(emit(t, pending[t].Release()));
  }
  for (size_t i = 0; i < keyframes.size(); ++i) {
    const Keyframe& k1 = keyframes[i];
    const int a = k1.annotation.position;
    TRANSEG_RETURN_IF_ERROR(emit_keyframe(k1));
    const bool last = i + 1 == keyframes.size();
    const int end = last ? num_frames : keyframes[i + 1].annotation.position;
    if (last || options.mode == PropagationMode::kForward) {
      TRANSEG_RETURN_IF_ERROR(run(k1, a + 1, end, 1, emit));
      continue;
    }
    // The backward pass first, so that the forward pass can emit each fused
    // frame in order as soon as it is computed. Each pass starts from its
    // own keyframe with an empty FIFO, so the order of the two passes does
    // not change the maps.
    const Keyframe& k2 = keyframes[i + 1];
    pending.assign(end - a, HeldFrame());
    TRANSEG_RETURN_IF_ERROR(run(k2, end - 1, a, -1, keep(a)));
    const float span = static_cast<float>(end - a);
    TRANSEG_RETURN_IF_ERROR(
        run(k1, a + 1, end, 1, [&](int t, PendingFrame forward) {
          const auto start = Clock::now();
          const PendingFrame backward = pending[t - a].Release();
          const float forward_weight = (end - t) / span;
          const float disagreement =
              PassDisagreement(forward.soft, backward.soft);
          forward.soft = FuseSoftLabels(forward.soft, backward.soft,
                                        options.fusion, forward_weight);
          forward.seconds += backward.seconds + SecondsSince(start);
          return emit(t, std::move(forward), disagreement);
        }));
  }
  return summary;
}

}  // namespace transeg::propagation
