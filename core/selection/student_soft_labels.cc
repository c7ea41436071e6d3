// File: core/selection/student_soft_labels.cc
#include "core/selection/student_soft_labels.h"

#include <memory>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/propagation/label_propagator.h"
#include "core/selection/sequence_selection.h"
#include "core/util/status_macros.h"

namespace transeg::selection {
namespace {

absl::Status NameFrame(absl::Status status, int frame) {
  return absl::Status(status.code(),
                      absl::StrCat("frame ", frame, ": ", status.message()));
}

}  // namespace

absl::StatusOr<std::vector<nn::RowMatrix>> PropagateFromKeyframes(
    int num_frames, absl::Span<const int> keyframes,
    const FrameFeaturesFn& features, const KeyframeLabelsFn& labels,
    const std::vector<int>& class_ids,
    const propagation::PropagationOptions& options) {
  if (num_frames < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "keyframe propagation: a sequence of ", num_frames, " frames"));
  }
  TRANSEG_ASSIGN_OR_RETURN(
      std::vector<Batch> batches,
      SplitIntoBatches(num_frames,
                       std::vector<int>(keyframes.begin(), keyframes.end())));
  TRANSEG_ASSIGN_OR_RETURN(
      std::unique_ptr<propagation::LabelPropagator> propagator,
      propagation::LabelPropagator::Create(options, class_ids));
  std::vector<nn::RowMatrix> soft(num_frames);
  for (const Batch& batch : batches) {
    absl::StatusOr<features::FeatureMap> key_features =
        features(batch.keyframe);
    if (!key_features.ok())
      return NameFrame(key_features.status(), batch.keyframe);
    absl::StatusOr<cv::Mat> key_labels = labels(batch.keyframe);
    if (!key_labels.ok()) return NameFrame(key_labels.status(), batch.keyframe);
    soft[batch.keyframe] = nn::RowMatrix::Ones(1, 1);
    // Forward to the next keyframe, then (first batch only) backward to
    // frame 0, each direction from the keyframe with an empty FIFO.
    for (int step : {+1, -1}) {
      if (step < 0 && batch.begin == batch.keyframe) break;
      absl::Status set = propagator->SetKeyframe(*key_features, *key_labels);
      if (!set.ok()) return NameFrame(set, batch.keyframe);
      for (int t = batch.keyframe + step; t >= batch.begin && t < batch.end;
           t += step) {
        absl::StatusOr<features::FeatureMap> f = features(t);
        if (!f.ok()) return NameFrame(f.status(), t);
        absl::StatusOr<nn::RowMatrix> s = propagator->PushSoft(*f);
        if (!s.ok()) return NameFrame(s.status(), t);
        soft[t] = std::move(*s);
      }
    }
  }
  return soft;
}

}  // namespace transeg::selection
