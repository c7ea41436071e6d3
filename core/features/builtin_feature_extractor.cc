// File: core/features/builtin_feature_extractor.cc
//
// Per patch of p x p pixels (CIE Lab from OpenCV's float conversion, L in
// [0,100], a and b in about [-100,100], scaled by 1/50 to about [-2, 2],
// then L by lightness_weight):
//   mean Lab of the patch                       (3)
//   mean Lab of the 3x3 and 7x7 patch neighbourhoods (3 + 3; borders
//     reflected, so no position enters)
//   standard deviation of L, a, b in the patch  (3)
//   magnitude-weighted histogram of unsigned gradient orientation of L
//     over 8 bins of 22.5 degrees, divided by (sum of magnitudes + 1)   (8)
//   a constant                                  (1)
// then the vector is L2-normalised. Means are INTER_AREA resizes by the
// integer factor p (exact block means); the neighbourhoods are box filters
// on the patch-mean grid.
#include "core/features/builtin_feature_extractor.h"

#include <cmath>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "opencv2/imgproc.hpp"

namespace transeg::features {
namespace {

constexpr int kOrientationBins = BuiltinFeatureExtractor::kOrientationBins;
// Lab units -> feature units.
constexpr float kLabScale = 1.0f / 50.0f;

// Block means of a float image by the integer factor p: out is (h/p, w/p).
cv::Mat BlockMean(const cv::Mat& image, int grid_h, int grid_w) {
  cv::Mat out;
  cv::resize(image, out, cv::Size(grid_w, grid_h), 0, 0, cv::INTER_AREA);
  return out;
}

// The full-resolution images of one Extract (about 36 MB at 854x480), kept
// per thread and reused: a live session's worker, the CLI and the
// benchmarks extract frame after frame on one thread, and fresh buffers
// each frame made the kernel fault in and zero their pages again whenever
// glibc had returned them between frames (a server worker's arena does; the
// overhead of SegmentLive, docs/benchmarks.md "Live"). Same operations on
// the same values: the features are unchanged.
struct ExtractScratch {
  cv::Mat bgr_f;
  cv::Mat lab;
  cv::Mat lab_sq;
  std::vector<cv::Mat> lab_planes;
  cv::Mat gx;
  cv::Mat gy;
  cv::Mat bins;
};

}  // namespace

absl::StatusOr<std::unique_ptr<BuiltinFeatureExtractor>>
BuiltinFeatureExtractor::Create(const BuiltinFeatureOptions& options) {
  if (options.patch_size < 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("builtin features: patch_size ", options.patch_size,
                     " must be at least 2"));
  }
  for (float w :
       {options.colour_weight, options.lightness_weight, options.context_weight,
        options.spread_weight, options.orientation_weight, options.bias}) {
    if (!(w >= 0.0f)) {
      return absl::InvalidArgumentError(
          "builtin features: weights must be non-negative");
    }
  }
  return std::unique_ptr<BuiltinFeatureExtractor>(
      new BuiltinFeatureExtractor(options));
}

absl::StatusOr<FeatureMap> BuiltinFeatureExtractor::Extract(
    const cv::Mat& bgr) const {
  const int p = options_.patch_size;
  if (bgr.empty() || bgr.type() != CV_8UC3) {
    return absl::InvalidArgumentError(
        "builtin features: expected a non-empty 8-bit BGR image");
  }
  const int grid_h = bgr.rows / p;
  const int grid_w = bgr.cols / p;
  if (grid_h < 1 || grid_w < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("builtin features: image ", bgr.cols, "x", bgr.rows,
                     " is smaller than one ", p, "x", p, " patch"));
  }
  try {
    thread_local ExtractScratch scratch;
    const cv::Mat cropped = bgr(cv::Rect(0, 0, grid_w * p, grid_h * p));
    cv::Mat& bgr_f = scratch.bgr_f;
    cropped.convertTo(bgr_f, CV_32FC3, 1.0 / 255.0);
    cv::Mat& lab = scratch.lab;
    cv::cvtColor(bgr_f, lab, cv::COLOR_BGR2Lab);
    cv::multiply(
        lab,
        cv::Scalar(kLabScale * options_.lightness_weight, kLabScale, kLabScale),
        lab);

    // Colour mean and spread: E[x] and sqrt(E[x^2] - E[x]^2) per block.
    const cv::Mat mean = BlockMean(lab, grid_h, grid_w);
    cv::multiply(lab, lab, scratch.lab_sq);
    const cv::Mat mean_sq = BlockMean(scratch.lab_sq, grid_h, grid_w);
    cv::Mat context3, context7;
    cv::blur(mean, context3, cv::Size(3, 3), cv::Point(-1, -1),
             cv::BORDER_REFLECT);
    cv::blur(mean, context7, cv::Size(7, 7), cv::Point(-1, -1),
             cv::BORDER_REFLECT);

    // Gradient orientation histogram of L (Sobel), hard-binned.
    std::vector<cv::Mat>& lab_planes = scratch.lab_planes;
    cv::split(lab, lab_planes);
    cv::Mat& gx = scratch.gx;
    cv::Mat& gy = scratch.gy;
    cv::Sobel(lab_planes[0], gx, CV_32F, 1, 0, 3, 1.0, 0.0, cv::BORDER_REFLECT);
    cv::Sobel(lab_planes[0], gy, CV_32F, 0, 1, 3, 1.0, 0.0, cv::BORDER_REFLECT);
    cv::Mat& bins = scratch.bins;
    bins.create(lab.size(), CV_32FC(kOrientationBins));
    bins = cv::Scalar::all(0);
    for (int y = 0; y < lab.rows; ++y) {
      const float* rx = gx.ptr<float>(y);
      const float* ry = gy.ptr<float>(y);
      float* out = bins.ptr<float>(y);
      for (int x = 0; x < lab.cols; ++x) {
        const float magnitude = std::sqrt(rx[x] * rx[x] + ry[x] * ry[x]);
        // Unsigned orientation in [0, pi).
        float angle = std::atan2(ry[x], rx[x]);
        if (angle < 0) angle += static_cast<float>(M_PI);
        int bin = static_cast<int>(angle * (kOrientationBins / M_PI));
        if (bin >= kOrientationBins) bin = kOrientationBins - 1;
        out[x * kOrientationBins + bin] = magnitude;
      }
    }
    const cv::Mat hist = BlockMean(bins, grid_h, grid_w);

    FeatureMap map;
    map.grid_h = grid_h;
    map.grid_w = grid_w;
    map.patch_size = p;
    map.patches.resize(static_cast<Eigen::Index>(grid_h) * grid_w, kDim);
    for (int y = 0; y < grid_h; ++y) {
      const float* m = mean.ptr<float>(y);
      const float* m2 = mean_sq.ptr<float>(y);
      const float* c3 = context3.ptr<float>(y);
      const float* c7 = context7.ptr<float>(y);
      const float* h = hist.ptr<float>(y);
      for (int x = 0; x < grid_w; ++x) {
        float* f =
            map.patches.row(static_cast<Eigen::Index>(y) * grid_w + x).data();
        int k = 0;
        for (int c = 0; c < 3; ++c)
          f[k++] = options_.colour_weight * m[3 * x + c];
        for (int c = 0; c < 3; ++c)
          f[k++] = options_.context_weight * c3[3 * x + c];
        for (int c = 0; c < 3; ++c)
          f[k++] = options_.context_weight * c7[3 * x + c];
        for (int c = 0; c < 3; ++c) {
          const float var = m2[3 * x + c] - m[3 * x + c] * m[3 * x + c];
          f[k++] = options_.spread_weight * std::sqrt(std::max(var, 0.0f));
        }
        float total = 1.0f;
        for (int b = 0; b < kOrientationBins; ++b) {
          total += h[kOrientationBins * x + b];
        }
        for (int b = 0; b < kOrientationBins; ++b) {
          f[k++] =
              options_.orientation_weight * h[kOrientationBins * x + b] / total;
        }
        f[k++] = options_.bias;
        float norm = 0.0f;
        for (int i = 0; i < kDim; ++i) norm += f[i] * f[i];
        norm = std::sqrt(norm);
        if (norm > 0.0f) {
          for (int i = 0; i < kDim; ++i) f[i] /= norm;
        }
      }
    }
    map.global = map.patches.colwise().mean().transpose();
    const float global_norm = map.global.norm();
    if (global_norm > 0.0f) map.global /= global_norm;
    return map;
  } catch (const cv::Exception& e) {
    return absl::InternalError(
        absl::StrCat("builtin features: OpenCV error: ", e.what()));
  }
}

}  // namespace transeg::features
