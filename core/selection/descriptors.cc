// File: core/selection/descriptors.cc
#include "core/selection/descriptors.h"

#include <cmath>
#include <mutex>

#include "absl/strings/str_cat.h"
#include "core/nn/parallel.h"
#include "core/selection/fps.h"
#include "core/util/status_macros.h"

namespace transeg::selection {
namespace {

nn::Vector ToVector(const std::vector<float>& v) {
  return Eigen::Map<const nn::Vector>(v.data(), static_cast<int64_t>(v.size()));
}

class DepthDescriber : public FrameDescriber {
 public:
  DepthDescriber(const sde::DepthNetwork* net, int gh, int gw)
      : net_(net), gh_(gh), gw_(gw) {}
  int cells_per_channel() const override { return gh_ * gw_; }
  absl::StatusOr<nn::Vector> Describe(const cv::Mat& bgr) const override {
    TRANSEG_ASSIGN_OR_RETURN(sde::DepthOutput out, net_->Run(bgr));
    TRANSEG_ASSIGN_OR_RETURN(std::vector<float> pooled,
                             sde::PoolFeatures(out, gh_, gw_));
    return ToVector(pooled);
  }

 private:
  const sde::DepthNetwork* net_;
  int gh_, gw_;
};

class GlobalDescriber : public FrameDescriber {
 public:
  explicit GlobalDescriber(const features::FeatureExtractor* e) : e_(e) {}
  int cells_per_channel() const override { return 1; }
  absl::StatusOr<nn::Vector> Describe(const cv::Mat& bgr) const override {
    TRANSEG_ASSIGN_OR_RETURN(features::FeatureMap map, e_->Extract(bgr));
    return map.global;
  }

 private:
  const features::FeatureExtractor* e_;
};

class PooledPatchDescriber : public FrameDescriber {
 public:
  PooledPatchDescriber(const features::FeatureExtractor* e, int gh, int gw)
      : e_(e), gh_(gh), gw_(gw) {}
  int cells_per_channel() const override { return gh_ * gw_; }
  absl::StatusOr<nn::Vector> Describe(const cv::Mat& bgr) const override {
    TRANSEG_ASSIGN_OR_RETURN(features::FeatureMap map, e_->Extract(bgr));
    // patches is [grid_h * grid_w, dim] row-major: channel stride 1, pixel
    // stride dim.
    const int dim = static_cast<int>(map.patches.cols());
    TRANSEG_ASSIGN_OR_RETURN(
        std::vector<float> pooled,
        sde::AdaptiveAveragePool(map.patches.data(), dim, map.grid_h,
                                 map.grid_w, 1, dim, gh_, gw_));
    return ToVector(pooled);
  }

 private:
  const features::FeatureExtractor* e_;
  int gh_, gw_;
};

}  // namespace

absl::StatusOr<DescriptorKind> ParseDescriptorKind(const std::string& text) {
  if (text == "depth") return DescriptorKind::kDepthFeatures;
  if (text == "global" || text == "cls") return DescriptorKind::kGlobal;
  if (text == "patches") return DescriptorKind::kPooledPatches;
  return absl::InvalidArgumentError(
      absl::StrCat("unknown descriptor '", text,
                   "' (expected depth, global, cls or patches)"));
}

absl::StatusOr<std::unique_ptr<FrameDescriber>> CreateFrameDescriber(
    const DescriptorOptions& options, const sde::DepthNetwork* depth,
    const features::FeatureExtractor* extractor) {
  if (options.grid_h < 1 || options.grid_w < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "descriptor grid ", options.grid_h, "x", options.grid_w, " is empty"));
  }
  switch (options.kind) {
    case DescriptorKind::kDepthFeatures:
      if (depth == nullptr) {
        return absl::InvalidArgumentError(
            "depth descriptors need a depth network");
      }
      return std::make_unique<DepthDescriber>(depth, options.grid_h,
                                              options.grid_w);
    case DescriptorKind::kGlobal:
    case DescriptorKind::kPooledPatches:
      if (extractor == nullptr) {
        return absl::InvalidArgumentError(
            "global and patch descriptors need a feature extractor");
      }
      if (options.kind == DescriptorKind::kGlobal) {
        return std::make_unique<GlobalDescriber>(extractor);
      }
      return std::make_unique<PooledPatchDescriber>(extractor, options.grid_h,
                                                    options.grid_w);
  }
  return absl::InvalidArgumentError("unknown descriptor kind");
}

absl::StatusOr<nn::RowMatrix> DescribeFrames(const FrameDescriber& describer,
                                             const std::vector<cv::Mat>& frames,
                                             int num_threads) {
  std::vector<nn::Vector> phi(frames.size());
  std::vector<absl::Status> errors(frames.size());
  nn::ParallelFor(static_cast<int64_t>(frames.size()), num_threads, 1,
                  [&](int64_t begin, int64_t end) {
                    for (int64_t i = begin; i < end; ++i) {
                      absl::StatusOr<nn::Vector> v =
                          describer.Describe(frames[i]);
                      if (v.ok()) {
                        phi[i] = std::move(*v);
                      } else {
                        errors[i] = v.status();
                      }
                    }
                  });
  for (size_t i = 0; i < errors.size(); ++i) {
    if (!errors[i].ok()) {
      return absl::Status(errors[i].code(),
                          absl::StrCat("frame ", i, ": ", errors[i].message()));
    }
  }
  return StackDescriptors(phi);
}

absl::Status StandardisePerChannel(int cells_per_channel,
                                   nn::RowMatrix* descriptors) {
  const int64_t cols = descriptors->cols();
  if (cells_per_channel < 1 || cols % cells_per_channel != 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("descriptor of ", cols, " values is not channels x ",
                     cells_per_channel, " cells"));
  }
  const int64_t n = descriptors->rows() * cells_per_channel;
  for (int64_t c0 = 0; c0 < cols; c0 += cells_per_channel) {
    auto block = descriptors->middleCols(c0, cells_per_channel);
    const double mean = block.cast<double>().mean();
    const double ss = (block.cast<double>().array() - mean).square().sum();
    const double sd = n > 1 ? std::sqrt(ss / static_cast<double>(n - 1)) : 0.0;
    const double scale = sd > 0 ? 1.0 / sd : 1.0;
    block = ((block.cast<double>().array() - mean) * scale).cast<float>();
  }
  return absl::OkStatus();
}

}  // namespace transeg::selection
