// File: core/propagation/label_propagator.h
//
// Streaming DINO label propagation: set a keyframe (features + labels), then
// push frames one at a time and get each frame's label map, soft labels and
// confidence. The context of every pushed frame is the keyframe plus a FIFO
// of the last n pushed frames with their soft labels (dino.md §3): memory is
// the keyframe plus n frames whatever the sequence length. The live RPC and
// the sequence runner (sequence_propagation.h) both use this class. In live
// mode a stored reference set (SetReferences) takes the keyframe's place.
//
// Example:
//   TRANSEG_ASSIGN_OR_RETURN(auto prop, LabelPropagator::Create({}, {0, 1}));
//   TRANSEG_RETURN_IF_ERROR(prop->SetKeyframe(key_features, key_labels));
//   for (...) {
//     TRANSEG_ASSIGN_OR_RETURN(PropagatedFrame f,
//                              prop->Push(features, frame.size()));
//   }
#ifndef TRANSEG_CORE_PROPAGATION_LABEL_PROPAGATOR_H_
#define TRANSEG_CORE_PROPAGATION_LABEL_PROPAGATOR_H_

#include <deque>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "core/features/feature_extractor.h"
#include "core/propagation/propagation_kernel.h"
#include "opencv2/core.hpp"

namespace transeg::propagation {

// The result for one pushed frame.
struct PropagatedFrame {
  // CV_8UC1 class ids at the requested output size.
  cv::Mat labels;
  // [grid_h * grid_w, C] soft labels on the feature grid, channel c is
  // class_ids()[c]; rows sum to 1 where no void source was picked.
  nn::RowMatrix soft;
  // Mean over grid positions of the largest soft label, in [0, 1].
  float confidence = 0.0f;
};

// Class ids present (not void under `is_void`) in `grid_labels`, ascending:
// the channels DINO's to_one_hot keeps (a class absent from the keyframe's
// grid cannot appear).
std::vector<int> PresentClassIds(const cv::Mat& grid_labels,
                                 const std::vector<bool>& is_void);

class LabelPropagator {
 public:
  // `class_ids`: the label channels (1..256 distinct ids 0..255), in the
  // order ties are broken (the first maximum wins, as torch.argmax).
  // Errors: INVALID_ARGUMENT for bad options or class ids.
  static absl::StatusOr<std::unique_ptr<LabelPropagator>> Create(
      const PropagationOptions& options, std::vector<int> class_ids);

  // Makes `features` / `labels` the keyframe and empties the FIFO. `labels`
  // (CV_8UC1, any size: typically the original frame) is resized to the
  // feature grid with PIL's nearest rule; ids not in class_ids are void
  // (they give no label to the frames they are picked for).
  // Errors: INVALID_ARGUMENT for empty or non-8-bit labels or empty features.
  absl::Status SetKeyframe(const features::FeatureMap& features,
                           const cv::Mat& labels);

  // Live mode (design.md §1.3): a stored reference set instead of one
  // keyframe. Every reference stays in the context of every pushed frame,
  // in the given order, before the FIFO; with one reference this is
  // SetKeyframe. Errors: INVALID_ARGUMENT for an empty set, sizes that
  // differ, references on different grids or feature widths, or labels as
  // in SetKeyframe (the message names the reference index).
  absl::Status SetReferences(const std::vector<features::FeatureMap>& features,
                             const std::vector<cv::Mat>& labels);

  // Soft labels of the next frame, and pushes it into the FIFO (the oldest
  // entry leaves first when n_last_frames are held). `keyframe`, when given,
  // takes the keyframe's (reference 0's) place in this frame's context only
  // (the flow method's tracked keyframe, FlowGuidedPass::Track).
  // Errors: FAILED_PRECONDITION before SetKeyframe / SetReferences;
  // INVALID_ARGUMENT when the grid or feature width differs from the
  // keyframe's, or `keyframe`'s shapes from reference 0's.
  absl::StatusOr<nn::RowMatrix> PushSoft(
      const features::FeatureMap& features,
      const ContextFrame* keyframe = nullptr);

  // The soft labels of the FIFO's newest entry (the last pushed frame's, on
  // the grid), or nullptr when the FIFO is empty (n_last_frames 0, or no
  // frame pushed since the keyframe).
  const nn::RowMatrix* newest_context_labels() const;

  // Replaces them: the frames pushed next vote from `soft` [grid cells, C]
  // for that entry (the flow method's fused context, FusedContextLabels).
  // Errors: FAILED_PRECONDITION when the FIFO is empty; INVALID_ARGUMENT
  // when the shape differs from the entry's.
  absl::Status SetNewestContextLabels(nn::RowMatrix soft);

  // Reference 0's context entry (L2-normalised features, one-hot labels on
  // the grid). Precondition: a keyframe is set.
  const ContextFrame& keyframe_context() const { return references_[0]; }

  // PushSoft, then decodes the label map at `output_size`.
  absl::StatusOr<PropagatedFrame> Push(const features::FeatureMap& features,
                                       cv::Size output_size);

  // Label map of soft labels on the keyframe's grid (DecodeSoftLabels), e.g.
  // after fusing two directions. Precondition: a keyframe is set.
  cv::Mat Decode(const nn::RowMatrix& soft, cv::Size output_size) const;

  const std::vector<int>& class_ids() const { return class_ids_; }
  const PropagationOptions& options() const { return options_; }

 private:
  LabelPropagator(const PropagationOptions& options, std::vector<int> class_ids)
      : options_(options), class_ids_(std::move(class_ids)) {}

  PropagationOptions options_;
  std::vector<int> class_ids_;
  int grid_h_ = 0;
  int grid_w_ = 0;
  int patch_size_ = 0;
  // The keyframe or reference set, in context order.
  std::vector<ContextFrame> references_;
  std::deque<ContextFrame> fifo_;
};

}  // namespace transeg::propagation

#endif  // TRANSEG_CORE_PROPAGATION_LABEL_PROPAGATOR_H_
