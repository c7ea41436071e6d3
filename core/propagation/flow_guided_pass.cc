// File: core/propagation/flow_guided_pass.cc
#include "core/propagation/flow_guided_pass.h"

#include <algorithm>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/propagation/propagation_kernel.h"
#include "opencv2/imgproc.hpp"
#include "opencv2/video/tracking.hpp"

namespace transeg::propagation {
namespace {

// A [rows * cols, C] row-major map seen as a rows x cols C-channel image
// (the same bytes: channel c of cell i is soft(i, c)).
cv::Mat AsImage(nn::RowMatrix& soft, cv::Size size) {
  return cv::Mat(size, CV_32FC(static_cast<int>(soft.cols())), soft.data());
}

nn::RowMatrix FromImage(const cv::Mat& image) {
  nn::RowMatrix out(static_cast<Eigen::Index>(image.total()), image.channels());
  cv::Mat view(image.size(), image.type(), out.data());
  image.copyTo(view);
  return out;
}

// The guided filter of He et al. on one channel `p` with grey guide `I`
// (both CV_32F): q = mean(a) I + mean(b), a = cov(I, p) / (var(I) + eps),
// b = mean(p) - a mean(I), means over (2r+1)^2 boxes. `mean_i` and `var_i`
// are shared by every channel.
cv::Mat GuidedFilter(const cv::Mat& guide, const cv::Mat& mean_i,
                     const cv::Mat& var_i, const cv::Mat& p, int r, float eps) {
  const cv::Size box(2 * r + 1, 2 * r + 1);
  cv::Mat mean_p, corr_ip;
  cv::boxFilter(p, mean_p, CV_32F, box, cv::Point(-1, -1), true,
                cv::BORDER_REFLECT);
  cv::boxFilter(guide.mul(p), corr_ip, CV_32F, box, cv::Point(-1, -1), true,
                cv::BORDER_REFLECT);
  cv::Mat a = (corr_ip - mean_i.mul(mean_p)) / (var_i + eps);
  cv::Mat b = mean_p - a.mul(mean_i);
  cv::boxFilter(a, a, CV_32F, box, cv::Point(-1, -1), true, cv::BORDER_REFLECT);
  cv::boxFilter(b, b, CV_32F, box, cv::Point(-1, -1), true, cv::BORDER_REFLECT);
  return a.mul(guide) + b;
}

}  // namespace

absl::Status ValidateFlowGuidedOptions(const FlowGuidedOptions& options) {
  if (options.stride < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("flow stride ", options.stride, " must be >= 1"));
  }
  if (!(options.flow_weight >= 0.0f && options.flow_weight <= 1.0f)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "flow weight ", options.flow_weight, " must be in [0, 1]"));
  }
  if (options.guide_radius < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("guide radius ", options.guide_radius, " must be >= 0"));
  }
  if (!(options.guide_eps > 0.0f)) {
    return absl::InvalidArgumentError(
        absl::StrCat("guide eps ", options.guide_eps, " must be > 0"));
  }
  return absl::OkStatus();
}

cv::Size FineGridSize(int grid_h, int grid_w, int patch_size, int stride) {
  return cv::Size((grid_w * patch_size + stride - 1) / stride,
                  (grid_h * patch_size + stride - 1) / stride);
}

cv::Mat FineGuide(const cv::Mat& resized_bgr, cv::Size fine) {
  cv::Mat grey, small;
  cv::cvtColor(resized_bgr, grey, cv::COLOR_BGR2GRAY);
  cv::resize(grey, small, fine, 0, 0, cv::INTER_AREA);
  cv::Mat out;
  small.convertTo(out, CV_32F, 1.0 / 255.0);
  return out;
}

FlowGuidedPass::FlowGuidedPass(const FlowGuidedOptions& options,
                               int num_classes)
    : options_(options),
      num_classes_(num_classes),
      // PRESET_MEDIUM: at the fine grid (120 x 208 for 480p at stride 4)
      // it costs a few milliseconds, small beside the features.
      flow_(cv::DISOpticalFlow::create(cv::DISOpticalFlow::PRESET_MEDIUM)) {}

FlowGuidedPass::~FlowGuidedPass() = default;

absl::StatusOr<std::unique_ptr<FlowGuidedPass>> FlowGuidedPass::Create(
    const FlowGuidedOptions& options, int num_classes) {
  if (absl::Status s = ValidateFlowGuidedOptions(options); !s.ok()) return s;
  if (num_classes < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("flow pass: ", num_classes, " classes, need >= 1"));
  }
  return std::unique_ptr<FlowGuidedPass>(
      new FlowGuidedPass(options, num_classes));
}

absl::Status FlowGuidedPass::Start(const cv::Mat& guide, nn::RowMatrix onehot) {
  if (guide.type() != CV_32FC1 || guide.empty() ||
      onehot.rows() != static_cast<Eigen::Index>(guide.total()) ||
      onehot.cols() != num_classes_) {
    return absl::InvalidArgumentError(
        absl::StrCat("flow pass: keyframe labels [", onehot.rows(), ", ",
                     onehot.cols(), "] do not match its ", guide.cols, "x",
                     guide.rows, " guide and ", num_classes_, " classes"));
  }
  fine_size_ = guide.size();
  previous_guide_ = guide.clone();
  previous_ = std::move(onehot);
  return absl::OkStatus();
}

absl::StatusOr<nn::RowMatrix> FlowGuidedPass::Step(const cv::Mat& guide,
                                                   const nn::RowMatrix& vote,
                                                   int grid_h, int grid_w) {
  if (previous_guide_.empty()) {
    return absl::FailedPreconditionError("flow pass: Step before Start");
  }
  if (guide.size() != fine_size_ || guide.type() != CV_32FC1 ||
      vote.cols() != num_classes_ || vote.rows() != grid_h * grid_w) {
    return absl::InvalidArgumentError(
        absl::StrCat("flow pass: frame guide ", guide.cols, "x", guide.rows,
                     " / vote [", vote.rows(), ", ", vote.cols(),
                     "] differ from the keyframe's ", fine_size_.width, "x",
                     fine_size_.height, " / ", num_classes_, " classes"));
  }
  const float a = options_.flow_weight;
  // 1-2: the previous labels warped along the flow from this frame to it.
  cv::Mat current_u8, previous_u8, flow;
  guide.convertTo(current_u8, CV_8U, 255.0);
  previous_guide_.convertTo(previous_u8, CV_8U, 255.0);
  flow_->calc(current_u8, previous_u8, flow);
  cv::Mat map(fine_size_, CV_32FC2);
  for (int y = 0; y < map.rows; ++y) {
    const cv::Point2f* u = flow.ptr<cv::Point2f>(y);
    cv::Point2f* m = map.ptr<cv::Point2f>(y);
    for (int x = 0; x < map.cols; ++x) {
      m[x] = cv::Point2f(x + u[x].x, y + u[x].y);
    }
  }
  std::vector<cv::Mat> warped;
  cv::split(AsImage(previous_, fine_size_), warped);
  for (cv::Mat& channel : warped) {
    cv::remap(channel, channel, map, cv::noArray(), cv::INTER_LINEAR,
              cv::BORDER_REPLICATE);
  }
  // 3: the vote upsampled (cv::resize's half-pixel centres are PyTorch's
  // align_corners = false).
  nn::RowMatrix vote_copy = vote;
  std::vector<cv::Mat> voted;
  cv::split(AsImage(vote_copy, cv::Size(grid_w, grid_h)), voted);
  // 4-5: fused, then refined against the guide.
  cv::Mat mean_i, var_i;
  const int r = options_.guide_radius;
  if (r > 0) {
    const cv::Size box(2 * r + 1, 2 * r + 1);
    cv::boxFilter(guide, mean_i, CV_32F, box, cv::Point(-1, -1), true,
                  cv::BORDER_REFLECT);
    cv::boxFilter(guide.mul(guide), var_i, CV_32F, box, cv::Point(-1, -1), true,
                  cv::BORDER_REFLECT);
    var_i -= mean_i.mul(mean_i);
  }
  std::vector<cv::Mat> fused(num_classes_), refined(num_classes_);
  for (int c = 0; c < num_classes_; ++c) {
    cv::Mat up;
    cv::resize(voted[c], up, fine_size_, 0, 0, cv::INTER_LINEAR);
    fused[c] = (1.0f - a) * up + a * warped[c];
    refined[c] = r > 0 ? GuidedFilter(guide, mean_i, var_i, fused[c], r,
                                      options_.guide_eps)
                       : fused[c];
    cv::max(refined[c], 0.0f, refined[c]);
  }
  cv::Mat merged;
  cv::merge(fused, merged);
  previous_guide_ = guide.clone();
  previous_ = FromImage(merged);
  cv::merge(refined, merged);
  nn::RowMatrix out = FromImage(merged);
  const Eigen::VectorXf sums = out.rowwise().sum();
  for (Eigen::Index i = 0; i < out.rows(); ++i) {
    if (sums[i] > 0.0f) out.row(i) /= sums[i];
  }
  return out;
}

cv::Mat DecodeFineLabels(const nn::RowMatrix& soft, cv::Size fine,
                         const std::vector<int>& class_ids,
                         cv::Size output_size) {
  // DINO's norm_mask: each channel whose max is > 0 min-max normalised over
  // the map, so that a small object's channel competes at its own scale.
  const Eigen::RowVectorXf lo = soft.colwise().minCoeff();
  const Eigen::RowVectorXf hi = soft.colwise().maxCoeff();
  Eigen::RowVectorXf scale(soft.cols()), offset(soft.cols());
  for (Eigen::Index c = 0; c < soft.cols(); ++c) {
    const bool spread = hi[c] > 0.0f && hi[c] > lo[c];
    scale[c] = spread ? 1.0f / (hi[c] - lo[c]) : 0.0f;
    offset[c] = spread ? lo[c] : 0.0f;
  }
  cv::Mat ids(fine, CV_8UC1);
  for (int y = 0; y < fine.height; ++y) {
    uint8_t* row = ids.ptr<uint8_t>(y);
    for (int x = 0; x < fine.width; ++x) {
      Eigen::Index best = 0;
      ((soft.row(static_cast<Eigen::Index>(y) * fine.width + x) - offset)
           .cwiseProduct(scale))
          .maxCoeff(&best);
      row[x] = static_cast<uint8_t>(class_ids[best]);
    }
  }
  return ResizeLabelsNearest(ids, output_size);
}

}  // namespace transeg::propagation
