#include "core/eval/confusion_matrix.h"

#include <algorithm>

#include "absl/strings/str_format.h"
#include "opencv2/imgproc.hpp"

namespace transeg::eval {

ConfusionMatrix::ConfusionMatrix(int num_classes,
                                 const std::vector<int>& ignore_ids)
    : num_classes_(std::clamp(num_classes, 1, 256)),
      ignored_(num_classes_, false),
      counts_(static_cast<size_t>(num_classes_) * num_classes_, 0) {
  for (int id : ignore_ids) {
    if (id >= 0 && id < num_classes_) ignored_[id] = true;
  }
}

absl::Status ConfusionMatrix::Add(const cv::Mat& gt, const cv::Mat& pred) {
  if (gt.empty() || pred.empty() || gt.type() != CV_8UC1 ||
      pred.type() != CV_8UC1) {
    return absl::InvalidArgumentError(
        "ground truth and prediction must be non-empty CV_8UC1 id maps");
  }
  cv::Mat resized;
  if (pred.size() != gt.size()) {
    // The RELLIS-3D evaluation resizes predictions to the label size with
    // nearest neighbour, so ids are never blended.
    cv::resize(pred, resized, gt.size(), 0, 0, cv::INTER_NEAREST);
  }
  const cv::Mat& p = pred.size() == gt.size() ? pred : resized;
  // Count into a 256x256 histogram first: ids are validated once at the end
  // and nothing is added to the matrix when the pair is rejected.
  std::vector<std::int64_t> local(256 * 256, 0);
  for (int y = 0; y < gt.rows; ++y) {
    const std::uint8_t* g = gt.ptr<std::uint8_t>(y);
    const std::uint8_t* q = p.ptr<std::uint8_t>(y);
    for (int x = 0; x < gt.cols; ++x) ++local[g[x] * 256 + q[x]];
  }
  for (int g = 0; g < 256; ++g) {
    for (int q = 0; q < 256; ++q) {
      if (local[g * 256 + q] == 0) continue;
      if (g >= num_classes_ || q >= num_classes_) {
        return absl::InvalidArgumentError(
            absl::StrFormat("%s id %d is outside 0..%d",
                            g >= num_classes_ ? "ground-truth" : "predicted",
                            g >= num_classes_ ? g : q, num_classes_ - 1));
      }
    }
  }
  for (int g = 0; g < num_classes_; ++g) {
    if (ignored_[g]) continue;
    for (int q = 0; q < num_classes_; ++q) {
      counts_[static_cast<size_t>(g) * num_classes_ + q] += local[g * 256 + q];
    }
  }
  return absl::OkStatus();
}

void ConfusionMatrix::Merge(const ConfusionMatrix& other) {
  for (size_t i = 0; i < counts_.size(); ++i) counts_[i] += other.counts_[i];
}

SegmentationScores ComputeScores(const ConfusionMatrix& matrix) {
  const int n = matrix.num_classes();
  SegmentationScores scores;
  // Ignored rows hold no counts (Add skips them), so row sums are the
  // valid ground-truth pixels of each class.
  std::vector<std::int64_t> gt_total(n, 0), pred_total(n, 0);
  std::int64_t correct = 0;
  for (int g = 0; g < n; ++g) {
    for (int q = 0; q < n; ++q) {
      const std::int64_t c = matrix.count(g, q);
      gt_total[g] += c;
      pred_total[q] += c;
      if (g == q) correct += c;
    }
    scores.valid_pixels += gt_total[g];
  }
  double iou_sum = 0;
  for (int id = 0; id < n; ++id) {
    if (matrix.IsIgnored(id)) continue;
    ClassScore c;
    c.id = id;
    c.tp = matrix.count(id, id);
    c.fp = pred_total[id] - c.tp;
    c.fn = gt_total[id] - c.tp;
    const std::int64_t denominator = c.tp + c.fp + c.fn;
    c.present = denominator > 0;
    c.iou = c.present ? static_cast<double>(c.tp) / denominator : 0.0;
    if (c.present) {
      scores.present_ids.push_back(id);
      iou_sum += c.iou;
    }
    if (scores.valid_pixels > 0) {
      scores.frequency_weighted_iou +=
          static_cast<double>(gt_total[id]) / scores.valid_pixels * c.iou;
    }
    scores.classes.push_back(c);
  }
  if (!scores.present_ids.empty()) {
    scores.mean_iou = iou_sum / scores.present_ids.size();
  }
  if (scores.valid_pixels > 0) {
    scores.pixel_accuracy = static_cast<double>(correct) / scores.valid_pixels;
  }
  return scores;
}

}  // namespace transeg::eval
