// File: core/selection/student_soft_labels.h
//
// The soft labels LabelEntropyStudent (students.h) scores when annotators
// have labelled some frames of a sequence: the sorted keyframes split the
// sequence into batches (SplitIntoBatches), and each batch is propagated
// from its own keyframe with a fresh context (DINO's streaming loop,
// core/propagation/label_propagator.h): forward to the next keyframe, and,
// for the first batch, backward to frame 0, as PropagateSequence's kForward
// mode does (core/propagation/sequence_propagation.h). Only the soft labels
// are kept (no decoding to pixels), so E(i) = LabelUncertainty of frame i's
// map.
//
// Frames and labels come through callbacks so that a caller streams them
// from storage: features are asked for once per frame, in batch order, and
// only one batch's keyframe and context are held at a time.
#ifndef TRANSEG_CORE_SELECTION_STUDENT_SOFT_LABELS_H_
#define TRANSEG_CORE_SELECTION_STUDENT_SOFT_LABELS_H_

#include <functional>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/features/feature_extractor.h"
#include "core/nn/matrix.h"
#include "core/propagation/propagation_kernel.h"
#include "opencv2/core.hpp"

namespace transeg::selection {

// Features of frame `frame` (0-based row of the sequence). Returning an
// error (e.g. CANCELLED) stops the propagation with it.
using FrameFeaturesFn =
    std::function<absl::StatusOr<features::FeatureMap>(int frame)>;
// The annotated labels of keyframe `frame`: CV_8UC1 class ids, any size
// (resized to the feature grid with PIL's nearest rule).
using KeyframeLabelsFn = std::function<absl::StatusOr<cv::Mat>(int frame)>;

// Soft labels of every frame 0..num_frames-1: frame t's map is
// [grid positions, class_ids.size()] (LabelPropagator::PushSoft, channel c
// is class_ids[c]); a keyframe's map is one certain row ([1, 1] = 1), its
// labels being the annotation itself.
// Errors: INVALID_ARGUMENT for num_frames < 1, no keyframes, a keyframe
// outside the sequence or repeated, bad class ids or options; those of the
// callbacks and of LabelPropagator (the frame named).
absl::StatusOr<std::vector<nn::RowMatrix>> PropagateFromKeyframes(
    int num_frames, absl::Span<const int> keyframes,
    const FrameFeaturesFn& features, const KeyframeLabelsFn& labels,
    const std::vector<int>& class_ids,
    const propagation::PropagationOptions& options);

}  // namespace transeg::selection

#endif  // TRANSEG_CORE_SELECTION_STUDENT_SOFT_LABELS_H_
