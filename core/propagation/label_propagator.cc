// File: core/propagation/label_propagator.cc
#include "core/propagation/label_propagator.h"

#include <array>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "core/util/status_macros.h"

namespace transeg::propagation {

std::vector<int> PresentClassIds(const cv::Mat& grid_labels,
                                 const std::vector<bool>& is_void) {
  std::array<bool, 256> seen{};
  for (int y = 0; y < grid_labels.rows; ++y) {
    const uint8_t* row = grid_labels.ptr<uint8_t>(y);
    for (int x = 0; x < grid_labels.cols; ++x) seen[row[x]] = true;
  }
  std::vector<int> ids;
  for (int id = 0; id < 256; ++id) {
    const bool void_id = id < static_cast<int>(is_void.size()) && is_void[id];
    if (seen[id] && !void_id) ids.push_back(id);
  }
  return ids;
}

absl::StatusOr<std::unique_ptr<LabelPropagator>> LabelPropagator::Create(
    const PropagationOptions& options, std::vector<int> class_ids) {
  TRANSEG_RETURN_IF_ERROR(ValidatePropagationOptions(options));
  if (class_ids.empty() || class_ids.size() > 256) {
    return absl::InvalidArgumentError(absl::StrCat(
        "propagation: ", class_ids.size(), " class ids; expected 1..256"));
  }
  std::array<bool, 256> seen{};
  for (int id : class_ids) {
    if (id < 0 || id > 255 || seen[id]) {
      return absl::InvalidArgumentError(absl::StrCat(
          "propagation: class id ", id, " is outside 0..255 or repeated"));
    }
    seen[id] = true;
  }
  return std::unique_ptr<LabelPropagator>(
      new LabelPropagator(options, std::move(class_ids)));
}

absl::Status LabelPropagator::SetKeyframe(const features::FeatureMap& features,
                                          const cv::Mat& labels) {
  if (labels.empty() || labels.type() != CV_8UC1) {
    return absl::InvalidArgumentError(
        "propagation: keyframe labels must be a non-empty 8-bit map");
  }
  if (features.grid_h < 1 || features.grid_w < 1 ||
      features.patches.rows() !=
          static_cast<Eigen::Index>(features.grid_h) * features.grid_w ||
      features.patches.cols() < 1) {
    return absl::InvalidArgumentError(
        "propagation: keyframe features are empty or inconsistent");
  }
  grid_h_ = features.grid_h;
  grid_w_ = features.grid_w;
  patch_size_ = features.patch_size;
  const cv::Mat grid_labels =
      ResizeLabelsNearest(labels, cv::Size(grid_w_, grid_h_));
  keyframe_.features = L2NormalizeRows(features.patches);
  keyframe_.soft = OneHot(grid_labels, class_ids_);
  fifo_.clear();
  has_keyframe_ = true;
  return absl::OkStatus();
}

absl::StatusOr<nn::RowMatrix> LabelPropagator::PushSoft(
    const features::FeatureMap& features) {
  if (!has_keyframe_) {
    return absl::FailedPreconditionError(
        "propagation: Push before SetKeyframe");
  }
  if (features.grid_h != grid_h_ || features.grid_w != grid_w_ ||
      features.patches.cols() != keyframe_.features.cols() ||
      features.patches.rows() != keyframe_.features.rows()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "propagation: frame features ", features.grid_h, "x", features.grid_w,
        "x", features.patches.cols(), " differ from the keyframe's ", grid_h_,
        "x", grid_w_, "x", keyframe_.features.cols()));
  }
  // Context order as DINO: keyframe first, then the FIFO oldest to newest.
  std::vector<const ContextFrame*> context;
  context.reserve(fifo_.size() + 1);
  context.push_back(&keyframe_);
  for (const ContextFrame& f : fifo_) context.push_back(&f);
  ContextFrame current;
  current.features = L2NormalizeRows(features.patches);
  TRANSEG_ASSIGN_OR_RETURN(
      current.soft, PropagateSoftLabels(current.features, grid_h_, grid_w_,
                                        context, options_));
  nn::RowMatrix soft = current.soft;
  if (options_.n_last_frames > 0) {
    if (static_cast<int>(fifo_.size()) == options_.n_last_frames) {
      fifo_.pop_front();
    }
    fifo_.push_back(std::move(current));
  }
  return soft;
}

absl::StatusOr<PropagatedFrame> LabelPropagator::Push(
    const features::FeatureMap& features, cv::Size output_size) {
  PropagatedFrame frame;
  TRANSEG_ASSIGN_OR_RETURN(frame.soft, PushSoft(features));
  frame.labels = Decode(frame.soft, output_size);
  frame.confidence = MeanMaxProbability(frame.soft);
  return frame;
}

cv::Mat LabelPropagator::Decode(const nn::RowMatrix& soft,
                                cv::Size output_size) const {
  return DecodeSoftLabels(soft, grid_h_, grid_w_, patch_size_, output_size,
                          class_ids_, options_.num_threads);
}

}  // namespace transeg::propagation
