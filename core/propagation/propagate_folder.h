// File: core/propagation/propagate_folder.h
//
// `transeg propagate` (../shared/docs/cli-contract.md) as one call: a folder
// of frames, label PNGs for the keyframes, a folder of label PNGs out, one
// per frame, named like the frames (stem + ".png"), at the frames' original
// resolution, palette PNGs whose indices are the ids (the DAVIS palette for
// the "davis" ontology).
//
// Frames are resized for features as DINO's DAVIS evaluation (short side S,
// long side floor(S * long / short / 64) * 64, bilinear on 8-bit pixels).
// Keyframes split the sequence into batches; each batch propagates from its
// own keyframe with a fresh FIFO (the paper's ADS variant), and a keyframe's
// output is its annotation. Frames before the first keyframe are propagated
// backward from it. With one keyframe at frame 0 and kForward this is DINO's
// eval_video_segmentation.py.
//
// kBidirectional: each frame t between keyframes k1 < t < k2 also gets a
// backward map from k2; the two soft maps are fused (FusionRule) before
// decoding. The forward soft maps of one batch are kept (grid x classes
// floats per frame); features are recomputed for the backward pass, so
// memory does not grow with the sequence beyond those small maps.
#ifndef TRANSEG_CORE_PROPAGATION_PROPAGATE_FOLDER_H_
#define TRANSEG_CORE_PROPAGATION_PROPAGATE_FOLDER_H_

#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/data/ontology.h"
#include "core/features/feature_extractor.h"
#include "core/propagation/label_propagation.h"

namespace transeg::propagation {

enum class PropagationMode {
  // Each frame from the nearest keyframe at or before it.
  kForward,
  // Frames between two keyframes from both, fused.
  kBidirectional,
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

struct PropagateFolderOptions {
  // Keyframe indices into the frames sorted by name; empty means {0}.
  // Duplicates are ignored.
  std::vector<int> keyframes;
  // Short side S of the DAVIS resize for features.
  int short_side = 480;
  // DINO's parameters and the thread count.
  PropagationOptions propagation;
  // Forward batches or bidirectional fusion.
  PropagationMode mode = PropagationMode::kForward;
  // Fusion of the two directions in kBidirectional; temporal distance
  // measured marginally better on DAVIS (docs/benchmarks.md).
  FusionRule fusion = FusionRule::kTemporalDistance;
  // Ontology the masks are read in ("davis", "rellis", "rugd", ... or a JSON
  // file, as Ontology::FromNameOrFile): ids outside it are an error, its
  // void ids carry no label, its palette colours the output PNGs.
  std::string ontology = "davis";
  // How masks are read (DAVIS-2016 {0,255} masks as object 1 by default).
  data::LabelReadOptions label_options;
};

struct PropagateFolderResult {
  // The written label PNGs, one per frame, in frame order.
  std::vector<std::filesystem::path> outputs;
  // Per frame: mean max-probability of its soft labels; 1 for keyframes.
  std::vector<float> confidence;
  // The keyframes used, ascending.
  std::vector<int> keyframes;
  // The label channels: ids present (and not void) in some keyframe.
  std::vector<int> class_ids;
};

// Runs the propagation described in the file comment, creating `out_dir`.
// Errors (each message names the frame or file):
//   NOT_FOUND: frames_dir, masks_dir or a keyframe's mask file missing;
//   INVALID_ARGUMENT: no frames, a keyframe index outside the sequence, a
//     mask whose size differs from its frame, ids outside the ontology, an
//     undecodable frame or mask, a keyframe mask with no non-void class,
//     bad options;
//   INTERNAL: an output file cannot be written.
absl::StatusOr<PropagateFolderResult> PropagateFolder(
    const std::filesystem::path& frames_dir,
    const std::filesystem::path& masks_dir,
    const std::filesystem::path& out_dir,
    const features::FeatureExtractor& extractor,
    const PropagateFolderOptions& options);

// The fused soft labels of frame t from the forward map `f` (from k1) and
// the backward map `b` (from k2), both [N, C], as `rule` says;
// `forward_weight` = (k2 - t) / (k2 - k1) is used by kTemporalDistance.
// Positions where both maps are all zero stay zero under kConfidence.
nn::RowMatrix FuseSoftLabels(const nn::RowMatrix& f, const nn::RowMatrix& b,
                             FusionRule rule, float forward_weight);

// "forward" / "bidirectional". Errors: INVALID_ARGUMENT naming the value.
absl::StatusOr<PropagationMode> ParsePropagationMode(const std::string& text);
// "distance" / "confidence". Errors: INVALID_ARGUMENT naming the value.
absl::StatusOr<FusionRule> ParseFusionRule(const std::string& text);
// "0,12,40" -> {0, 12, 40}. Errors: INVALID_ARGUMENT for a non-integer or
// negative entry, or an empty list.
absl::StatusOr<std::vector<int>> ParseKeyframes(const std::string& text);

}  // namespace transeg::propagation

#endif  // TRANSEG_CORE_PROPAGATION_PROPAGATE_FOLDER_H_
