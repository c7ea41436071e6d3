// File: core/propagation/sequence_propagation.h
//
// Keyframe propagation over one whole sequence, the code path shared by
// `transeg propagate --frames` (client/commands/local_propagation.h, frames
// in a folder) and
// the Propagate RPC (frames in the store): wherever the frames come from,
// the same keyframes give the same label maps, bit for bit.
//
// Frames are resized for features as DINO's DAVIS evaluation (short side S,
// long side floor(S * long / short / 64) * 64, bilinear on 8-bit pixels),
// each side rounded down to a multiple of the extractor's patch
// (vit::DavisResizeTarget: a no-op for p = 8 and 16; 476 x 826 for DINOv2's
// p = 14), so the patch grid covers the whole resized frame.
// Keyframes split the sequence into batches; each batch propagates from its
// own keyframe with a fresh FIFO (the paper's ADS variant), and a keyframe's
// output is its annotation. Frames before the first keyframe are propagated
// backward from it. With one keyframe at position 0 and kForward this is
// DINO's eval_video_segmentation.py.
//
// kBidirectional: each frame t between keyframes k1 < t < k2 also gets a
// backward map from k2; the two soft maps are fused (FusionRule) before
// decoding.
//
// Results are handed to the sink in position order 0, 1, ..., N-1 whatever
// the direction of the work, so a caller can stream or store them as they
// come. For that, the soft maps (grid x classes floats per frame) of the
// frames before the first keyframe and, in kBidirectional, of the backward
// pass of one batch are kept until their frames are emitted; features are
// never kept beyond the keyframes', so memory does not grow with the
// sequence beyond those small maps.
#ifndef TRANSEG_CORE_PROPAGATION_SEQUENCE_PROPAGATION_H_
#define TRANSEG_CORE_PROPAGATION_SEQUENCE_PROPAGATION_H_

#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/data/ontology.h"
#include "core/features/feature_extractor.h"
#include "core/nn/matrix.h"
#include "core/propagation/flow_guided_pass.h"
#include "core/propagation/propagation_kernel.h"
#include "opencv2/core.hpp"

namespace transeg::propagation {

enum class PropagationMode {
  // Each frame from the nearest keyframe at or before it.
  kForward,
  // Frames between two keyframes from both, fused.
  kBidirectional,
};

// How each frame's soft labels are computed from its context.
enum class PropagationMethod {
  // DINO's eval_video_segmentation.py exactly (propagation_kernel.h): the
  // affinity vote on the patch grid, decoded as DINO decodes.
  kDino,
  // The vote fused with the previous frame's labels warped by optical flow
  // and refined to the image's edges on a finer grid (flow_guided_pass.h).
  kFlowGuided,
};

// How kBidirectional fuses the forward map F (from k1) and backward map B
// (from k2) of frame t.
enum class FusionRule {
  // (k2 - t) / (k2 - k1) * F + (t - k1) / (k2 - k1) * B.
  kTemporalDistance,
  // Per grid position, each map weighted by its own largest soft label:
  // (max F * F + max B * B) / (max F + max B).
  kConfidence,
};

// How PropagateSequence holds the maps of one pass until their frames are
// emitted: the backward maps of a kBidirectional batch until the forward
// pass fuses them, and the maps of the frames before the first keyframe
// until they are all computed. Keyframes a < b hold the b - a - 1 maps
// between them at once; in float one is 4 * C * h * w bytes on the
// propagation grid (the flow-guided 120 x 208 grid, 11 classes: 1.1 MB, so
// 1.1 GB for keyframes 0 and 999).
enum class HeldMapPrecision {
  // IEEE half precision (Eigen::half, 11-bit significand: each held value
  // rounded once to nearest, relative error <= 2^-11, absolute <= 2^-25
  // below 2^-14): half the memory. The labels this changes are counted on
  // a DAVIS clip in sequence_propagation_test.
  kHalf,
  // As computed: the fused maps equal the two float passes' to the bit.
  kFloat,
};

// The frames of one sequence by position 0..size()-1 (positions, not the
// caller's frame indices: the fusion weights count positions).
// Implementations must be safe to call from one thread at a time.
class FrameSource {
 public:
  virtual ~FrameSource() = default;
  // Number of frames.
  virtual int size() const = 0;
  // Frame at position t (0 <= t < size()) as 8-bit 3-channel BGR.
  // Errors: the source's; messages name the frame.
  virtual absl::StatusOr<cv::Mat> Read(int t) const = 0;
  // How error messages name frame t (a file path, "<sequence>/<index>").
  virtual std::string Name(int t) const = 0;
};

// The annotation of one keyframe.
struct KeyframeLabels {
  // Position of the keyframe in the FrameSource.
  int position = 0;
  // CV_8UC1 ids at the frame's original size, in the run's ontology.
  cv::Mat labels;
  // How error messages name the mask (a file path, "<sequence>/<index>").
  std::string name;
};

struct PropagateSequenceOptions {
  // Short side S of the DAVIS resize for features.
  int short_side = 480;
  // DINO's parameters and the thread count.
  PropagationOptions propagation;
  // Forward batches or bidirectional fusion.
  PropagationMode mode = PropagationMode::kForward;
  // Fusion of the two directions in kBidirectional; temporal distance
  // measured marginally better on DAVIS (docs/benchmarks.md).
  FusionRule fusion = FusionRule::kTemporalDistance;
  // DINO's method (the default here, checked against DINO's code) or the
  // flow-guided one; DefaultPropagationMethod says which an extractor
  // should get.
  PropagationMethod method = PropagationMethod::kDino;
  // kFlowGuided's parameters.
  FlowGuidedOptions flow;
  // The held maps (see HeldMapPrecision).
  HeldMapPrecision held_maps = HeldMapPrecision::kHalf;
};

// The result of one frame.
struct SequenceFrame {
  // Position in the FrameSource.
  int position = 0;
  // CV_8UC1 class ids at the frame's original size (a keyframe's are its
  // annotation).
  cv::Mat labels;
  // Mean over feature-grid positions of the largest (fused) soft label, in
  // [0, 1] (MeanMaxProbability); 1 for keyframes.
  float confidence = 0.0f;
  // Whether the frame is a keyframe.
  bool keyframe = false;
  // kBidirectional frames strictly between two keyframes: how much the two
  // passes disagree, PassDisagreement(forward map, backward map), measured
  // before fusion; what later rounds of keyframe selection insert into
  // (core/selection/propagation_keyframes.h, DisagreementWeights). Unset for
  // keyframes and for frames labelled by one pass.
  std::optional<float> disagreement;
  // Wall time spent on this frame: reading it, its features and propagation
  // in each direction, fusion and decoding.
  double seconds = 0.0;
};

// Where PropagateSequence hands its progress and results.
class SequenceSink {
 public:
  virtual ~SequenceSink() = default;
  // Called before each frame is read for features (keyframes included); a
  // non-OK status (e.g. CANCELLED) stops the run before that frame and is
  // returned as it is.
  virtual absl::Status BeforeFrame() = 0;
  // Each frame's result, in position order. A non-OK status stops the run
  // and is returned as it is.
  virtual absl::Status Write(SequenceFrame frame) = 0;
};

struct PropagateSequenceSummary {
  // The keyframe positions, ascending.
  std::vector<int> keyframes;
  // The label channels: ids present (and not void) in some keyframe at the
  // feature resolution, ascending.
  std::vector<int> class_ids;
};

// Runs the propagation of the file comment over `frames` from `keyframes`
// (any order), handing every frame to `sink` in position order. `ontology`
// says which ids are void (they carry no label).
// Errors (messages name the frame or mask):
//   INVALID_ARGUMENT: no frames, no keyframes, a keyframe position outside
//     the sequence or given twice, keyframe labels that are not CV_8UC1 or
//     whose size differs from the frame's, a keyframe with no non-void class
//     at the feature resolution, a frame too small for one patch after the
//     resize, bad options;
//   those of frames.Read and extractor.Extract (prefixed with the frame);
//   those of the sink, as it returned them.
absl::StatusOr<PropagateSequenceSummary> PropagateSequence(
    const FrameSource& frames, std::vector<KeyframeLabels> keyframes,
    const data::Ontology& ontology, const features::FeatureExtractor& extractor,
    const PropagateSequenceOptions& options, SequenceSink& sink);

// Features of `bgr` (8-bit 3-channel BGR) at the DAVIS resize of the file
// comment with short side `short_side`: the one resize of every propagation
// path (PropagateSequence here, SegmentLive's live and reference frames in
// the server), so a frame gets the same features wherever it comes from.
// Errors: INVALID_ARGUMENT when the resize leaves less than one patch or
// fails; those of extractor.Extract.
absl::StatusOr<features::FeatureMap> DavisFeatures(
    const features::FeatureExtractor& extractor, const cv::Mat& bgr,
    int short_side);

// The fused soft labels of frame t from the forward map `f` (from k1) and
// the backward map `b` (from k2), both [N, C], as `rule` says;
// `forward_weight` = (k2 - t) / (k2 - k1) is used by kTemporalDistance.
// Positions where both maps are all zero stay zero under kConfidence.
nn::RowMatrix FuseSoftLabels(const nn::RowMatrix& f, const nn::RowMatrix& b,
                             FusionRule rule, float forward_weight);

// How much two soft maps of one frame ([N, C] each, the same shape) disagree,
// in [0, 1]: 1 - the mean over channels of the IoU of the positions where
// each map's argmax (the first maximum) is that channel, over the channels
// that are the argmax somewhere in either map; 0 when the argmaxes agree
// everywhere (and for N = 0). Class-balanced like the mIoU and J the
// propagation is scored by, so that a small class the passes lose counts as
// much as a large one.
float PassDisagreement(const nn::RowMatrix& a, const nn::RowMatrix& b);

// "forward" / "bidirectional". Errors: INVALID_ARGUMENT naming the value.
absl::StatusOr<PropagationMode> ParsePropagationMode(const std::string& text);
// "forward" / "bidirectional" (the inverse of ParsePropagationMode).
const char* PropagationModeName(PropagationMode mode);
// "dino" / "flow". Errors: INVALID_ARGUMENT naming the value.
absl::StatusOr<PropagationMethod> ParsePropagationMethod(
    const std::string& text);

// "dino" / "flow" (the inverse of ParsePropagationMethod).
const char* PropagationMethodName(PropagationMethod method);

// The method measured best for `extractor` (docs/benchmarks.md, "Flow-guided
// propagation"): kFlowGuided for the builtin extractor, kDino for ViT
// features.
PropagationMethod DefaultPropagationMethod(
    const features::FeatureExtractor& extractor);

// "distance" / "confidence". Errors: INVALID_ARGUMENT naming the value.
absl::StatusOr<FusionRule> ParseFusionRule(const std::string& text);
// "0,12,40" -> {0, 12, 40}. Errors: INVALID_ARGUMENT for a non-integer or
// negative entry, or an empty list.
absl::StatusOr<std::vector<int>> ParseKeyframes(const std::string& text);

}  // namespace transeg::propagation

#endif  // TRANSEG_CORE_PROPAGATION_SEQUENCE_PROPAGATION_H_
