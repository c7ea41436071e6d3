#include "core/eval/davis.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "opencv2/imgproc.hpp"

namespace transeg::eval {
namespace {

// skimage.morphology.disk(r): offsets with dx^2 + dy^2 <= r^2.
cv::Mat Disk(int radius) {
  cv::Mat disk(2 * radius + 1, 2 * radius + 1, CV_8UC1);
  for (int y = -radius; y <= radius; ++y) {
    for (int x = -radius; x <= radius; ++x) {
      disk.at<std::uint8_t>(y + radius, x + radius) =
          x * x + y * y <= radius * radius ? 1 : 0;
    }
  }
  return disk;
}

double Mean(const std::vector<double>& v, size_t begin, size_t end) {
  double sum = 0;
  for (size_t i = begin; i < end; ++i) sum += v[i];
  return sum / static_cast<double>(end - begin);
}

}  // namespace

double RegionSimilarity(const cv::Mat& gt, const cv::Mat& pred,
                        const cv::Mat& void_mask) {
  std::int64_t intersection = 0, union_ = 0;
  for (int y = 0; y < gt.rows; ++y) {
    const std::uint8_t* g = gt.ptr<std::uint8_t>(y);
    const std::uint8_t* p = pred.ptr<std::uint8_t>(y);
    const std::uint8_t* v =
        void_mask.empty() ? nullptr : void_mask.ptr<std::uint8_t>(y);
    for (int x = 0; x < gt.cols; ++x) {
      if (v != nullptr && v[x] != 0) continue;
      const bool in_g = g[x] != 0, in_p = p[x] != 0;
      intersection += in_g && in_p;
      union_ += in_g || in_p;
    }
  }
  // db_eval_iou: an empty union (both masks empty) is a perfect match.
  if (union_ == 0) return 1.0;
  return static_cast<double>(intersection) / static_cast<double>(union_);
}

cv::Mat BoundaryMap(const cv::Mat& mask) {
  const int h = mask.rows, w = mask.cols;
  const cv::Mat seg = mask != 0;  // 0 / 255
  cv::Mat b(h, w, CV_8UC1, cv::Scalar(0));
  for (int y = 0; y < h; ++y) {
    const std::uint8_t* row = seg.ptr<std::uint8_t>(y);
    // Shifted copies are zero beyond the image, as seg2bmap's e, s, se.
    const std::uint8_t* below =
        y + 1 < h ? seg.ptr<std::uint8_t>(y + 1) : nullptr;
    std::uint8_t* out = b.ptr<std::uint8_t>(y);
    for (int x = 0; x < w; ++x) {
      const int s = row[x] != 0;
      const int east = x + 1 < w ? row[x + 1] != 0 : 0;
      const int south = below != nullptr ? below[x] != 0 : 0;
      const int south_east =
          below != nullptr && x + 1 < w ? below[x + 1] != 0 : 0;
      int value;
      if (y == h - 1 && x == w - 1) {
        value = 0;  // b[-1, -1] = 0
      } else if (y == h - 1) {
        value = s ^ east;  // b[-1, :] = seg[-1, :] ^ e[-1, :]
      } else if (x == w - 1) {
        value = s ^ south;  // b[:, -1] = seg[:, -1] ^ s[:, -1]
      } else {
        value = (s ^ east) | (s ^ south) | (s ^ south_east);
      }
      out[x] = static_cast<std::uint8_t>(value);
    }
  }
  return b;
}

int BoundaryTolerance(cv::Size size) {
  return static_cast<int>(std::ceil(
      0.008 * std::sqrt(static_cast<double>(size.width) * size.width +
                        static_cast<double>(size.height) * size.height)));
}

double BoundaryMeasure(const cv::Mat& gt, const cv::Mat& pred,
                       const cv::Mat& void_mask) {
  cv::Mat g = gt != 0, p = pred != 0;
  if (!void_mask.empty()) {
    g.setTo(0, void_mask);
    p.setTo(0, void_mask);
  }
  const cv::Mat gt_boundary = BoundaryMap(g);
  const cv::Mat fg_boundary = BoundaryMap(p);
  const cv::Mat disk = Disk(BoundaryTolerance(gt.size()));
  cv::Mat gt_dilated, fg_dilated;
  cv::dilate(gt_boundary, gt_dilated, disk);
  cv::dilate(fg_boundary, fg_dilated, disk);
  const int n_fg = cv::countNonZero(fg_boundary);
  const int n_gt = cv::countNonZero(gt_boundary);
  double precision, recall;
  if (n_fg == 0 && n_gt > 0) {
    precision = 1;
    recall = 0;
  } else if (n_fg > 0 && n_gt == 0) {
    precision = 0;
    recall = 1;
  } else if (n_fg == 0 && n_gt == 0) {
    precision = 1;
    recall = 1;
  } else {
    precision =
        static_cast<double>(cv::countNonZero(fg_boundary & gt_dilated)) / n_fg;
    recall =
        static_cast<double>(cv::countNonZero(gt_boundary & fg_dilated)) / n_gt;
  }
  if (precision + recall == 0) return 0.0;
  return 2 * precision * recall / (precision + recall);
}

Statistics ComputeStatistics(const std::vector<double>& values) {
  const size_t n = values.size();
  Statistics stats;
  stats.mean = Mean(values, 0, n);
  size_t above = 0;
  for (double v : values) above += v > 0.5;
  stats.recall = static_cast<double>(above) / static_cast<double>(n);
  // ids = round(linspace(1, N, 5) + 1e-10) - 1 (db_statistics), in size_t
  // rather than the official uint8, which wraps for N > 256.
  size_t ids[5];
  for (int i = 0; i < 5; ++i) {
    const double x = 1.0 + i * (static_cast<double>(n) - 1.0) / 4.0;
    ids[i] = static_cast<size_t>(std::llround(x + 1e-10)) - 1;
  }
  // Bin i is values[ids[i] : ids[i+1] + 1]: neighbouring bins share a frame.
  stats.decay = Mean(values, ids[0], std::min(n, ids[1] + 1)) -
                Mean(values, ids[3], std::min(n, ids[4] + 1));
  return stats;
}

absl::StatusOr<SemiSupervisedSequence> SemiSupervisedSequence::Create(
    std::string sequence, const cv::Mat& first_gt) {
  if (first_gt.empty() || first_gt.type() != CV_8UC1) {
    return absl::InvalidArgumentError(absl::StrCat(
        sequence, ": first GT frame must be a non-empty CV_8UC1 id map"));
  }
  // davis.py: void (255) becomes 0, then the object count is the max id.
  cv::Mat ids = first_gt.clone();
  ids.setTo(0, first_gt == 255);
  double max_id = 0;
  cv::minMaxLoc(ids, nullptr, &max_id);
  if (max_id < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat(sequence, ": the first GT frame holds no object"));
  }
  return SemiSupervisedSequence(std::move(sequence), static_cast<int>(max_id));
}

SemiSupervisedSequence::SemiSupervisedSequence(std::string sequence,
                                               int num_objects)
    : sequence_(std::move(sequence)),
      num_objects_(num_objects),
      j_(num_objects),
      f_(num_objects) {}

absl::Status SemiSupervisedSequence::AddFrame(const cv::Mat& gt,
                                              const cv::Mat& pred) {
  const size_t frame = j_[0].size() + 1;
  if (gt.empty() || pred.empty() || gt.type() != CV_8UC1 ||
      pred.type() != CV_8UC1) {
    return absl::InvalidArgumentError(
        absl::StrCat(sequence_, " frame ", frame,
                     ": GT and prediction must be non-empty CV_8UC1 id maps"));
  }
  cv::Mat p = pred;
  if (pred.size() != gt.size()) {
    cv::resize(pred, p, gt.size(), 0, 0, cv::INTER_NEAREST);
  }
  double max_pred = 0;
  cv::minMaxLoc(p, nullptr, &max_pred);
  if (max_pred > num_objects_) {
    return absl::InvalidArgumentError(
        absl::StrCat(sequence_, " frame ", frame, ": prediction holds id ",
                     static_cast<int>(max_pred), " but the sequence has ",
                     num_objects_, " object(s)"));
  }
  for (int k = 1; k <= num_objects_; ++k) {
    // GT void (255) is never object k, so it falls out as in davis.py.
    const cv::Mat g_k = gt == k, p_k = p == k;
    j_[k - 1].push_back(RegionSimilarity(g_k, p_k));
    f_[k - 1].push_back(BoundaryMeasure(g_k, p_k));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<ObjectResult>> SemiSupervisedSequence::Finish()
    const {
  if (j_[0].empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat(sequence_,
                     ": no frame scored; the semi-supervised protocol needs a "
                     "sequence of at least 3 frames"));
  }
  std::vector<ObjectResult> results;
  for (int k = 0; k < num_objects_; ++k) {
    ObjectResult r;
    r.name = absl::StrCat(sequence_, "_", k + 1);
    r.j = j_[k];
    r.f = f_[k];
    r.j_stats = ComputeStatistics(r.j);
    r.f_stats = ComputeStatistics(r.f);
    results.push_back(std::move(r));
  }
  return results;
}

DavisSummary Summarise(const std::vector<ObjectResult>& objects) {
  DavisSummary summary;
  for (const ObjectResult& o : objects) {
    summary.j.mean += o.j_stats.mean;
    summary.j.recall += o.j_stats.recall;
    summary.j.decay += o.j_stats.decay;
    summary.f.mean += o.f_stats.mean;
    summary.f.recall += o.f_stats.recall;
    summary.f.decay += o.f_stats.decay;
  }
  const double n = static_cast<double>(objects.size());
  for (Statistics* s : {&summary.j, &summary.f}) {
    s->mean /= n;
    s->recall /= n;
    s->decay /= n;
  }
  summary.j_and_f = (summary.j.mean + summary.f.mean) / 2;
  return summary;
}

}  // namespace transeg::eval
