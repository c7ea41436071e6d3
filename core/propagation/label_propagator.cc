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
  return SetReferences({features}, {labels});
}

absl::Status LabelPropagator::SetReferences(
    const std::vector<features::FeatureMap>& features,
    const std::vector<cv::Mat>& labels) {
  if (features.empty() || features.size() != labels.size()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "propagation: ", features.size(), " reference feature maps and ",
        labels.size(), " label maps; expected the same number, at least 1"));
  }
  std::vector<ContextFrame> references;
  for (size_t i = 0; i < features.size(); ++i) {
    const features::FeatureMap& f = features[i];
    if (labels[i].empty() || labels[i].type() != CV_8UC1) {
      return absl::InvalidArgumentError(
          absl::StrCat("propagation: labels of reference ", i,
                       " must be a non-empty 8-bit map"));
    }
    if (f.grid_h < 1 || f.grid_w < 1 || f.patch_size < 1 ||
        f.patches.rows() != static_cast<Eigen::Index>(f.grid_h) * f.grid_w ||
        f.patches.cols() < 1) {
      return absl::InvalidArgumentError(
          absl::StrCat("propagation: features of reference ", i,
                       " are empty or inconsistent"));
    }
    if (f.grid_h != features[0].grid_h || f.grid_w != features[0].grid_w ||
        f.patches.cols() != features[0].patches.cols()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "propagation: reference ", i, " has features ", f.grid_h, "x",
          f.grid_w, "x", f.patches.cols(), ", reference 0 ", features[0].grid_h,
          "x", features[0].grid_w, "x", features[0].patches.cols()));
    }
    ContextFrame frame;
    frame.features = L2NormalizeRows(f.patches);
    frame.soft =
        OneHot(ResizeLabelsNearest(labels[i], cv::Size(f.grid_w, f.grid_h)),
               class_ids_);
    references.push_back(std::move(frame));
  }
  grid_h_ = features[0].grid_h;
  grid_w_ = features[0].grid_w;
  patch_size_ = features[0].patch_size;
  references_ = std::move(references);
  fifo_.clear();
  return absl::OkStatus();
}

absl::StatusOr<nn::RowMatrix> LabelPropagator::PushSoft(
    const features::FeatureMap& features, const ContextFrame* keyframe) {
  if (references_.empty()) {
    return absl::FailedPreconditionError(
        "propagation: Push before SetKeyframe");
  }
  if (features.grid_h != grid_h_ || features.grid_w != grid_w_ ||
      features.patches.cols() != references_[0].features.cols() ||
      features.patches.rows() != references_[0].features.rows()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "propagation: frame features ", features.grid_h, "x", features.grid_w,
        "x", features.patches.cols(), " differ from the keyframe's ", grid_h_,
        "x", grid_w_, "x", references_[0].features.cols()));
  }
  if (keyframe != nullptr &&
      (keyframe->features.rows() != references_[0].features.rows() ||
       keyframe->features.cols() != references_[0].features.cols() ||
       keyframe->soft.rows() != references_[0].soft.rows() ||
       keyframe->soft.cols() != references_[0].soft.cols())) {
    return absl::InvalidArgumentError(absl::StrCat(
        "propagation: replacement keyframe ", keyframe->features.rows(), "x",
        keyframe->features.cols(), " / ", keyframe->soft.cols(),
        " classes differs from the keyframe's ", references_[0].features.rows(),
        "x", references_[0].features.cols(), " / ",
        references_[0].soft.cols()));
  }
  // Context order as DINO: keyframe (references) first, then the FIFO
  // oldest to newest.
  std::vector<const ContextFrame*> context;
  context.reserve(references_.size() + fifo_.size());
  for (const ContextFrame& f : references_) context.push_back(&f);
  if (keyframe != nullptr) context[0] = keyframe;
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

const nn::RowMatrix* LabelPropagator::newest_context_labels() const {
  return fifo_.empty() ? nullptr : &fifo_.back().soft;
}

absl::Status LabelPropagator::SetNewestContextLabels(nn::RowMatrix soft) {
  if (fifo_.empty()) {
    return absl::FailedPreconditionError(
        "propagation: no FIFO entry to relabel (nothing pushed, or "
        "n_last_frames 0)");
  }
  nn::RowMatrix& entry = fifo_.back().soft;
  if (soft.rows() != entry.rows() || soft.cols() != entry.cols()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "propagation: context labels [", soft.rows(), ", ", soft.cols(),
        "] differ from the entry's [", entry.rows(), ", ", entry.cols(), "]"));
  }
  entry = std::move(soft);
  return absl::OkStatus();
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
