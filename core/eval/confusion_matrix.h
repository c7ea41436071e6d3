// File: core/eval/confusion_matrix.h
//
// Semantic-segmentation scoring as the RELLIS-3D benchmark does it: one
// confusion matrix accumulated over a whole set, then per-class
// IoU = tp / (tp + fp + fn), the mean over the classes present, pixel
// accuracy and frequency-weighted IoU. Pixels whose ground truth is an
// ignore id (void) are excluded everywhere.
//
// Example:
//   ConfusionMatrix matrix(ontology.max_id() + 1, {0});
//   for (...) TRANSEG_RETURN_IF_ERROR(matrix.Add(gt, pred));
//   SegmentationScores scores = ComputeScores(matrix);
#ifndef TRANSEG_CORE_EVAL_CONFUSION_MATRIX_H_
#define TRANSEG_CORE_EVAL_CONFUSION_MATRIX_H_

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "opencv2/core.hpp"

namespace transeg::eval {

// Counts (ground truth, prediction) pixel pairs. Memory is num_classes^2
// counters whatever the number of images. Not thread-safe: accumulate one
// matrix per thread and Merge them.
class ConfusionMatrix {
 public:
  // Ids 0..num_classes-1; num_classes is clamped to 1..256 (8-bit labels).
  // `ignore_ids` are void in the ground truth.
  // Out-of-range ignore ids are dropped.
  ConfusionMatrix(int num_classes, const std::vector<int>& ignore_ids);

  // Adds one image pair, both CV_8UC1 ids. A prediction of another size is
  // first resized to the ground truth's with nearest neighbour. Ground-truth
  // pixels with an ignore id are skipped; a prediction of an ignore id on a
  // valid pixel counts as a miss (fn) of the true class.
  // Errors: INVALID_ARGUMENT on a wrong type, an empty image or an id
  // >= num_classes (in either map); nothing is added then.
  absl::Status Add(const cv::Mat& gt, const cv::Mat& pred);

  // Adds another matrix's counts. REQUIRES: same num_classes and ignore ids.
  void Merge(const ConfusionMatrix& other);

  int num_classes() const { return num_classes_; }
  bool IsIgnored(int id) const { return ignored_[id]; }
  // Pixels with ground truth `gt` predicted as `pred`.
  std::int64_t count(int gt, int pred) const {
    return counts_[static_cast<size_t>(gt) * num_classes_ + pred];
  }

 private:
  int num_classes_;
  std::vector<bool> ignored_;
  std::vector<std::int64_t> counts_;  // row-major [gt][pred]
};

// One class's figures.
struct ClassScore {
  int id = 0;
  std::int64_t tp = 0;
  std::int64_t fp = 0;
  std::int64_t fn = 0;
  // tp / (tp + fp + fn); 0 when the class is absent.
  double iou = 0;
  // True when the class occurs in the ground truth or the prediction
  // (tp + fp + fn > 0); only these enter the mean.
  bool present = false;
};

struct SegmentationScores {
  // Every non-ignored id 0..num_classes-1, ascending.
  std::vector<ClassScore> classes;
  // Mean IoU over the present classes; 0 when none is present.
  double mean_iou = 0;
  // Ids that entered mean_iou.
  std::vector<int> present_ids;
  // Correct pixels / valid (non-void ground truth) pixels.
  double pixel_accuracy = 0;
  // Sum over classes of (ground-truth pixel share) * IoU.
  double frequency_weighted_iou = 0;
  // Ground-truth pixels that are not void.
  std::int64_t valid_pixels = 0;
};

// Derives the scores from accumulated counts (see SegmentationScores).
SegmentationScores ComputeScores(const ConfusionMatrix& matrix);

}  // namespace transeg::eval

#endif  // TRANSEG_CORE_EVAL_CONFUSION_MATRIX_H_
