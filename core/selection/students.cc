// File: core/selection/students.cc
#include "core/selection/students.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "core/nn/parallel.h"
#include "core/util/status_macros.h"
#include "opencv2/imgproc.hpp"

namespace transeg::selection {
namespace {

absl::Status CheckRows(absl::Span<const int> rows, size_t pool) {
  if (rows.empty()) {
    return absl::InvalidArgumentError("student: no labelled frame to train on");
  }
  for (int r : rows) {
    if (r < 0 || static_cast<size_t>(r) >= pool) {
      return absl::InvalidArgumentError(absl::StrCat(
          "student: labelled frame ", r, " is outside the pool of ", pool));
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<nn::Vector> PseudoDepthTarget(const cv::Mat& disparity,
                                             int grid_h, int grid_w) {
  if (disparity.empty() || disparity.type() != CV_32FC1 || grid_h < 1 ||
      grid_w < 1) {
    return absl::InvalidArgumentError(
        "pseudo-depth: expected a non-empty CV_32FC1 disparity and a grid");
  }
  cv::Mat small;
  cv::resize(disparity, small, cv::Size(grid_w, grid_h), 0, 0, cv::INTER_AREA);
  double lo = 0, hi = 0;
  cv::minMaxLoc(small, &lo, &hi);
  const double range = hi > lo ? hi - lo : 1.0;
  nn::Vector out(static_cast<int64_t>(grid_h) * grid_w);
  for (int y = 0; y < grid_h; ++y) {
    for (int x = 0; x < grid_w; ++x) {
      out(y * grid_w + x) =
          static_cast<float>((small.at<float>(y, x) - lo) / range);
    }
  }
  return out;
}

absl::StatusOr<std::unique_ptr<DepthStudent>> DepthStudent::Create(
    std::vector<features::FeatureMap> features, std::vector<nn::Vector> targets,
    const DepthStudentOptions& options) {
  if (features.empty() || features.size() != targets.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("depth student: ", features.size(), " feature maps for ",
                     targets.size(), " targets"));
  }
  if (!(options.ridge >= 0) || !std::isfinite(options.ridge)) {
    return absl::InvalidArgumentError("depth student: ridge must be >= 0");
  }
  const int64_t dim = features[0].patches.cols();
  for (size_t i = 0; i < features.size(); ++i) {
    if (features[i].patches.cols() != dim ||
        features[i].patches.rows() != targets[i].size() ||
        features[i].patches.rows() == 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          "depth student: frame ", i, " has ", features[i].patches.rows(),
          " x ", features[i].patches.cols(), " patch features for ",
          targets[i].size(), " targets (frame 0: dim ", dim, ")"));
    }
    if (!features[i].patches.allFinite() || !targets[i].allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrCat("depth student: frame ", i, " has non-finite values"));
    }
  }
  return std::unique_ptr<DepthStudent>(
      new DepthStudent(std::move(features), std::move(targets), options));
}

absl::StatusOr<std::vector<float>> DepthStudent::TrainAndScore(
    absl::Span<const int> labelled) {
  TRANSEG_RETURN_IF_ERROR(CheckRows(labelled, features_.size()));
  const int64_t dim = features_[0].patches.cols();
  // Normal equations of [F 1] [w; b] = y, accumulated frame by frame so no
  // stacked design matrix is built: G = sum F^T F, s = sum F^T 1.
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(dim + 1, dim + 1);
  Eigen::VectorXd rhs = Eigen::VectorXd::Zero(dim + 1);
  double rows = 0;
  for (int i : labelled) {
    const Eigen::MatrixXd f = features_[i].patches.cast<double>();
    const Eigen::VectorXd y = targets_[i].cast<double>();
    a.topLeftCorner(dim, dim).noalias() += f.transpose() * f;
    const Eigen::VectorXd s = f.colwise().sum().transpose();
    a.topRightCorner(dim, 1) += s;
    a.bottomLeftCorner(1, dim) += s.transpose();
    a(dim, dim) += static_cast<double>(f.rows());
    rhs.head(dim).noalias() += f.transpose() * y;
    rhs(dim) += y.sum();
    rows += static_cast<double>(f.rows());
  }
  // Ridge on the weights only; a tiny floor keeps the solve defined when
  // alpha = 0 and the features are rank deficient.
  const double alpha = std::max(options_.ridge * rows, 1e-9 * rows);
  a.topLeftCorner(dim, dim).diagonal().array() += alpha;
  const Eigen::VectorXd w = a.ldlt().solve(rhs);
  if (!w.allFinite()) {
    return absl::InternalError("depth student: ridge solve failed");
  }
  const Eigen::VectorXf wf = w.head(dim).cast<float>();
  const float bias = static_cast<float>(w(dim));
  std::vector<float> e(features_.size());
  nn::ParallelFor(
      static_cast<int64_t>(features_.size()), 2, 4,
      [&](int64_t begin, int64_t end) {
        for (int64_t i = begin; i < end; ++i) {
          const Eigen::VectorXf d = (features_[i].patches * wf).array() + bias;
          double sum = 0.0;
          for (int64_t p = 0; p < d.size(); ++p) {
            const double ds = std::clamp(d(p), 0.0f, 1.0f);
            sum +=
                std::abs(std::log1p(ds) - std::log1p(double{targets_[i](p)}));
          }
          e[i] = static_cast<float>(sum / d.size());
        }
      });
  return e;
}

absl::StatusOr<double> LabelUncertainty(const nn::RowMatrix& probabilities,
                                        LabelUncertaintyMeasure measure) {
  if (probabilities.cols() < 1) {
    return absl::InvalidArgumentError("label uncertainty: no classes");
  }
  double total = 0.0;
  int64_t counted = 0;
  for (int64_t r = 0; r < probabilities.rows(); ++r) {
    const auto row = probabilities.row(r);
    if (!row.allFinite() || (row.array() < 0).any()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "label uncertainty: row ", r, " has a negative or non-finite value"));
    }
    const double sum = row.cast<double>().sum();
    if (sum <= 0) continue;  // Void position.
    if (measure == LabelUncertaintyMeasure::kEntropy) {
      double h = 0.0;
      for (int64_t c = 0; c < row.size(); ++c) {
        const double p = row(c) / sum;
        if (p > 0) h -= p * std::log(p);
      }
      total += h;
    } else {
      double top1 = 0.0, top2 = 0.0;
      for (int64_t c = 0; c < row.size(); ++c) {
        const double p = row(c) / sum;
        if (p > top1) {
          top2 = top1;
          top1 = p;
        } else if (p > top2) {
          top2 = p;
        }
      }
      total += 1.0 - (top1 - top2);
    }
    ++counted;
  }
  if (counted == 0) {
    return absl::InvalidArgumentError("label uncertainty: every row is void");
  }
  return total / static_cast<double>(counted);
}

absl::StatusOr<std::vector<float>> LabelEntropyStudent::TrainAndScore(
    absl::Span<const int> labelled) {
  if (labelled.empty()) {
    return absl::InvalidArgumentError("student: no labelled frame to train on");
  }
  TRANSEG_ASSIGN_OR_RETURN(std::vector<nn::RowMatrix> maps,
                           propagate_(labelled));
  TRANSEG_RETURN_IF_ERROR(CheckRows(labelled, maps.size()));
  std::vector<float> e(maps.size());
  for (size_t i = 0; i < maps.size(); ++i) {
    absl::StatusOr<double> u = LabelUncertainty(maps[i], measure_);
    if (!u.ok()) {
      return absl::Status(
          u.status().code(),
          absl::StrCat("frame ", i, ": ", u.status().message()));
    }
    e[i] = static_cast<float>(*u);
  }
  return e;
}

absl::StatusOr<RoundsResult> SelectInRounds(const nn::RowMatrix& descriptors,
                                            Student* student,
                                            const RoundsOptions& options) {
  if (options.schedule.empty()) {
    return absl::InvalidArgumentError("rounds: empty budget schedule");
  }
  for (size_t r = 1; r < options.schedule.size(); ++r) {
    if (options.schedule[r] <= options.schedule[r - 1]) {
      return absl::InvalidArgumentError(absl::StrCat(
          "rounds: budget schedule must increase (round ", r, ": ",
          options.schedule[r], " after ", options.schedule[r - 1], ")"));
    }
  }
  RoundsResult result;
  FpsOptions fps;
  fps.first = options.first;
  fps.num_threads = options.num_threads;
  // Round 0: eq. 2 (Hoyer's initial IFP set, lambda 0).
  TRANSEG_ASSIGN_OR_RETURN(
      result.picks,
      FarthestPointSampling(descriptors, {}, options.schedule[0], fps));
  for (size_t r = 1; r < options.schedule.size(); ++r) {
    fps.selected.clear();
    for (const Pick& p : result.picks) fps.selected.push_back(p.index);
    std::vector<float> e;
    if (student != nullptr) {
      absl::StatusOr<std::vector<float>> scored =
          student->TrainAndScore(fps.selected);
      if (!scored.ok()) {
        return absl::Status(
            scored.status().code(),
            absl::StrCat("round ", r, ": ", scored.status().message()));
      }
      e = std::move(*scored);
      fps.lambda = options.lambda;
    }
    absl::StatusOr<std::vector<Pick>> picks =
        FarthestPointSampling(descriptors, e, options.schedule[r], fps);
    if (!picks.ok()) {
      return absl::Status(
          picks.status().code(),
          absl::StrCat("round ", r, ": ", picks.status().message()));
    }
    // The seeds come back first with zero scores: keep their old entries.
    for (size_t k = result.picks.size(); k < picks->size(); ++k) {
      result.picks.push_back((*picks)[k]);
    }
    result.uncertainty.push_back(std::move(e));
  }
  return result;
}

}  // namespace transeg::selection
