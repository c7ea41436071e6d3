// File: core/propagation/flow_guided_pass.cc
#include "core/propagation/flow_guided_pass.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/propagation/propagation_kernel.h"
#include "core/util/status_macros.h"
#include "opencv2/imgproc.hpp"
#include "opencv2/video/tracking.hpp"

namespace transeg::propagation {

static_assert(static_cast<int>(FlowPreset::kUltrafast) ==
              cv::DISOpticalFlow::PRESET_ULTRAFAST);
static_assert(static_cast<int>(FlowPreset::kFast) ==
              cv::DISOpticalFlow::PRESET_FAST);
static_assert(static_cast<int>(FlowPreset::kMedium) ==
              cv::DISOpticalFlow::PRESET_MEDIUM);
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

// The sampling map x + u(x) of a flow (CV_32FC2, in cells).
cv::Mat FlowMap(const cv::Mat& flow) {
  cv::Mat map(flow.size(), CV_32FC2);
  for (int y = 0; y < map.rows; ++y) {
    const cv::Point2f* u = flow.ptr<cv::Point2f>(y);
    cv::Point2f* m = map.ptr<cv::Point2f>(y);
    for (int x = 0; x < map.cols; ++x) {
      m[x] = cv::Point2f(x + u[x].x, y + u[x].y);
    }
  }
  return map;
}

// The patch along one axis (of `size` patches) that fine-grid coordinate
// `cell` lies in, on a grid of `cells_per_patch` cells per patch (the patch
// size over the stride): the patch under the cell's centre, clamped.
int PatchOfCell(float cell, float cells_per_patch, int size) {
  const int p = static_cast<int>(std::floor((cell + 0.5f) / cells_per_patch));
  return std::clamp(p, 0, size - 1);
}

// The sums of `fine_rows` [fine.area(), C] over each patch's fine cells on
// a grid_h x grid_w patch grid of `patch_size` px (fine cell (x, y) in patch
// (PatchOfCell(x), PatchOfCell(y)) at `stride` px), and how many cells each
// patch has (0 for a patch that no cell's centre falls in).
struct PatchSums {
  nn::RowMatrix sums;
  Eigen::VectorXf cells;
};

PatchSums SumOverPatches(const nn::RowMatrix& fine_rows, cv::Size fine,
                         int grid_h, int grid_w, int patch_size, int stride) {
  const Eigen::Index patches = static_cast<Eigen::Index>(grid_h) * grid_w;
  const float cells_per_patch = static_cast<float>(patch_size) / stride;
  PatchSums out{nn::RowMatrix::Zero(patches, fine_rows.cols()),
                Eigen::VectorXf::Zero(patches)};
  for (int y = 0; y < fine.height; ++y) {
    const Eigen::Index row =
        static_cast<Eigen::Index>(PatchOfCell(y, cells_per_patch, grid_h)) *
        grid_w;
    for (int x = 0; x < fine.width; ++x) {
      const Eigen::Index p = row + PatchOfCell(x, cells_per_patch, grid_w);
      out.sums.row(p) +=
          fine_rows.row(static_cast<Eigen::Index>(y) * fine.width + x);
      out.cells[p] += 1.0f;
    }
  }
  return out;
}

// Bilinear sampling positions of PyTorch's interpolate(align_corners=False)
// from `in` cells to `out` pixels along one axis: pixel i reads cells lo[i]
// and hi[i] with weight w[i] on hi (src = (i + 0.5) in / out - 0.5, clamped
// at 0 below and at the last cell above).
struct AxisSamples {
  std::vector<int> lo, hi;
  std::vector<float> w;
};

AxisSamples LinearSamples(int in, int out) {
  AxisSamples s;
  s.lo.resize(out);
  s.hi.resize(out);
  s.w.resize(out);
  const double ratio = static_cast<double>(in) / out;
  for (int i = 0; i < out; ++i) {
    const double src = std::max(0.0, (i + 0.5) * ratio - 0.5);
    const int lo = std::min(static_cast<int>(src), in - 1);
    s.lo[i] = lo;
    s.hi[i] = std::min(lo + 1, in - 1);
    s.w[i] = static_cast<float>(src - lo);
  }
  return s;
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
  if (!(options.consistency_sigma >= 0.0f)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "flow consistency sigma ", options.consistency_sigma, " must be >= 0"));
  }
  if (!(options.fused_context_share >= 0.0f &&
        options.fused_context_share <= 1.0f)) {
    return absl::InvalidArgumentError(
        absl::StrCat("fused context share ", options.fused_context_share,
                     " must be in [0, 1] (0 = off)"));
  }
  if (options.flow_finest_scale < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "flow finest scale ", options.flow_finest_scale, " must be >= 0"));
  }
  if (options.flow_refinement_iterations < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("flow refinement iterations ",
                     options.flow_refinement_iterations, " must be >= 0"));
  }
  if (!(options.motion_weight >= 0.0f)) {
    return absl::InvalidArgumentError(
        absl::StrCat("motion weight ", options.motion_weight, " must be >= 0"));
  }
  const int preset = static_cast<int>(options.flow_preset);
  if (preset < 0 || preset > 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("flow preset ", preset,
                     " must be ultrafast (0), fast (1) or medium (2)"));
  }
  if (options.flow_scale < 1 || options.flow_scale > 8) {
    return absl::InvalidArgumentError(
        absl::StrCat("flow scale ", options.flow_scale, " must be in [1, 8]"));
  }
  return absl::OkStatus();
}

absl::StatusOr<nn::RowMatrix> WithMotionChannels(const nn::RowMatrix& patches,
                                                 int grid_h, int grid_w,
                                                 int patch_size, int stride,
                                                 const cv::Mat& flow,
                                                 float weight) {
  const Eigen::Index n = static_cast<Eigen::Index>(grid_h) * grid_w;
  if (grid_h < 1 || grid_w < 1 || patch_size < 1 || stride < 1 ||
      patches.rows() != n || flow.type() != CV_32FC2 ||
      flow.size() != FineGridSize(grid_h, grid_w, patch_size, stride)) {
    return absl::InvalidArgumentError(
        absl::StrCat("motion channels: ", patches.rows(), " patches on a ",
                     grid_w, "x", grid_h, " grid of ", patch_size, " px and a ",
                     flow.cols, "x", flow.rows, " flow (type ", flow.type(),
                     ") do not fit at stride ", stride));
  }
  if (!(weight >= 0.0f)) {
    return absl::InvalidArgumentError(
        absl::StrCat("motion channels: weight ", weight, " must be >= 0"));
  }
  // m(p): the mean flow over each patch's fine cells.
  PatchSums motion = SumOverPatches(FromImage(flow), flow.size(), grid_h,
                                    grid_w, patch_size, stride);
  std::vector<float> xs(n), ys(n);
  for (Eigen::Index p = 0; p < n; ++p) {
    if (motion.cells[p] > 0.0f) motion.sums.row(p) /= motion.cells[p];
    xs[p] = motion.sums(p, 0);
    ys[p] = motion.sums(p, 1);
  }
  // Against the frame's median motion (per component), in units of the
  // residual's spread, not below one cell.
  std::nth_element(xs.begin(), xs.begin() + n / 2, xs.end());
  std::nth_element(ys.begin(), ys.begin() + n / 2, ys.end());
  const Eigen::RowVector2f median(xs[n / 2], ys[n / 2]);
  motion.sums.rowwise() -= median;
  double squares = 0.0;
  for (Eigen::Index p = 0; p < n; ++p) {
    squares += motion.sums.row(p).squaredNorm();
  }
  const float spread = std::max(
      1.0f, static_cast<float>(std::sqrt(squares / static_cast<double>(n))));
  const float scale = weight / spread;
  const Eigen::Index d = patches.cols();
  nn::RowMatrix out(n, d + 2);
  for (Eigen::Index p = 0; p < n; ++p) {
    const float norm = patches.row(p).norm();
    out.row(p).head(d) = patches.row(p) / (norm > 0.0f ? norm : 1.0f);
    out(p, d) = scale * motion.sums(p, 0);
    out(p, d + 1) = scale * motion.sums(p, 1);
  }
  return out;
}

absl::StatusOr<nn::RowMatrix> FusedContextLabels(const nn::RowMatrix& fine_soft,
                                                 cv::Size fine,
                                                 const nn::RowMatrix& dino_soft,
                                                 int grid_h, int grid_w,
                                                 int patch_size, int stride,
                                                 float share) {
  const Eigen::Index patches = static_cast<Eigen::Index>(grid_h) * grid_w;
  if (grid_h < 1 || grid_w < 1 || patch_size < 1 || stride < 1 ||
      fine_soft.rows() != static_cast<Eigen::Index>(fine.area()) ||
      dino_soft.rows() != patches || fine_soft.cols() != dino_soft.cols()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "fused context: fine map [", fine_soft.rows(), ", ", fine_soft.cols(),
        "] on ", fine.width, "x", fine.height, " cells and DINO's [",
        dino_soft.rows(), ", ", dino_soft.cols(), "] on ", grid_w, "x", grid_h,
        " patches disagree"));
  }
  if (!(share > 0.0f && share <= 1.0f)) {
    return absl::InvalidArgumentError(
        absl::StrCat("fused context: share ", share, " must be in (0, 1]"));
  }
  const PatchSums sum =
      SumOverPatches(fine_soft, fine, grid_h, grid_w, patch_size, stride);
  nn::RowMatrix out = dino_soft;
  for (Eigen::Index p = 0; p < patches; ++p) {
    if (sum.cells[p] == 0.0f) continue;
    Eigen::Index best = 0;
    const float top = sum.sums.row(p).maxCoeff(&best) / sum.cells[p];
    if (top >= share) {
      out.row(p).setZero();
      out(p, best) = 1.0f;
    }
  }
  return out;
}

cv::Size FineGridSize(int grid_h, int grid_w, int patch_size, int stride) {
  return cv::Size((grid_w * patch_size + stride - 1) / stride,
                  (grid_h * patch_size + stride - 1) / stride);
}

cv::Mat FrameGuide(const cv::Mat& resized_bgr, cv::Size fine, int flow_scale) {
  cv::Mat grey, sized;
  cv::cvtColor(resized_bgr, grey, cv::COLOR_BGR2GRAY);
  const cv::Size size(fine.width * flow_scale, fine.height * flow_scale);
  if (grey.size() == size) {
    sized = grey;
  } else {
    cv::resize(grey, sized, size, 0, 0, cv::INTER_AREA);
  }
  cv::Mat out;
  sized.convertTo(out, CV_32F, 1.0 / 255.0);
  return out;
}

cv::Mat FlowConsistencyWeight(const cv::Mat& flow, const cv::Mat& back, float a,
                              float sigma) {
  cv::Mat map = FlowMap(flow), back_at;
  cv::remap(back, back_at, map, cv::noArray(), cv::INTER_LINEAR,
            cv::BORDER_REPLICATE);
  cv::Mat weight(flow.size(), CV_32F);
  const float inv = -1.0f / (2.0f * sigma * sigma);
  for (int y = 0; y < flow.rows; ++y) {
    const cv::Point2f* u = flow.ptr<cv::Point2f>(y);
    const cv::Point2f* v = back_at.ptr<cv::Point2f>(y);
    float* w = weight.ptr<float>(y);
    for (int x = 0; x < flow.cols; ++x) {
      const cv::Point2f e = u[x] + v[x];
      w[x] = a * std::exp(inv * e.dot(e));
    }
  }
  return weight;
}

cv::Mat ConfidenceFusionWeight(const cv::Mat& weight,
                               const std::vector<cv::Mat>& voted,
                               const std::vector<cv::Mat>& warped) {
  cv::Mat c_vote = voted[0].clone(), c_warp = warped[0].clone();
  for (size_t c = 1; c < voted.size(); ++c) {
    cv::max(c_vote, voted[c], c_vote);
    cv::max(c_warp, warped[c], c_warp);
  }
  cv::Mat out(weight.size(), CV_32F);
  for (int y = 0; y < out.rows; ++y) {
    const float* w = weight.ptr<float>(y);
    const float* vote_row = c_vote.ptr<float>(y);
    const float* warp_row = c_warp.ptr<float>(y);
    float* o = out.ptr<float>(y);
    for (int x = 0; x < out.cols; ++x) {
      const float flow_side = w[x] * std::max(warp_row[x], 0.0f);
      const float total =
          flow_side + (1.0f - w[x]) * std::max(vote_row[x], 0.0f);
      o[x] = total > 0.0f ? flow_side / total : w[x];
    }
  }
  return out;
}

FlowGuidedPass::FlowGuidedPass(const FlowGuidedOptions& options,
                               int num_classes)
    : options_(options),
      num_classes_(num_classes),
      flow_(cv::DISOpticalFlow::create(static_cast<int>(options.flow_preset))) {
  flow_->setFinestScale(options.flow_finest_scale);
  flow_->setVariationalRefinementIterations(options.flow_refinement_iterations);
}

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
  const int scale = options_.flow_scale;
  if (guide.type() != CV_32FC1 || guide.empty() || guide.cols % scale != 0 ||
      guide.rows % scale != 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "flow pass: keyframe guide ", guide.cols, "x", guide.rows,
        " is not a grey image of a multiple of the flow scale ", scale));
  }
  const cv::Size fine(guide.cols / scale, guide.rows / scale);
  if (onehot.rows() != static_cast<Eigen::Index>(fine.area()) ||
      onehot.cols() != num_classes_) {
    return absl::InvalidArgumentError(
        absl::StrCat("flow pass: keyframe labels [", onehot.rows(), ", ",
                     onehot.cols(), "] do not match its ", fine.width, "x",
                     fine.height, " fine grid and ", num_classes_, " classes"));
  }
  fine_size_ = fine;
  guide.convertTo(previous_u8_, CV_8U, 255.0);
  previous_ = std::move(onehot);
  flow_guide_.release();
  flow_field_.release();
  dis_flow_.release();
  grid_h_ = grid_w_ = patch_size_ = 0;
  return absl::OkStatus();
}

absl::Status FlowGuidedPass::StartTracking(const ContextFrame& keyframe,
                                           int grid_h, int grid_w,
                                           int patch_size) {
  if (!options_.track_keyframe) return absl::OkStatus();
  if (previous_u8_.empty()) {
    return absl::FailedPreconditionError(
        "flow pass: StartTracking before Start");
  }
  const Eigen::Index n = static_cast<Eigen::Index>(grid_h) * grid_w;
  if (patch_size < 1 || keyframe.features.rows() != n ||
      keyframe.soft.rows() != n || keyframe.soft.cols() != num_classes_ ||
      FineGridSize(grid_h, grid_w, patch_size, options_.stride) != fine_size_) {
    return absl::InvalidArgumentError(absl::StrCat(
        "flow pass: keyframe context of ", keyframe.features.rows(),
        " patches / ", keyframe.soft.cols(), " classes on a ", grid_w, "x",
        grid_h, " grid of ", patch_size, " px does not give the ",
        fine_size_.width, "x", fine_size_.height, " fine grid and ",
        num_classes_, " classes"));
  }
  keyframe_ = keyframe;
  grid_h_ = grid_h;
  grid_w_ = grid_w;
  patch_size_ = patch_size;
  track_.create(fine_size_, CV_32FC2);
  for (int y = 0; y < track_.rows; ++y) {
    cv::Point2f* t = track_.ptr<cv::Point2f>(y);
    for (int x = 0; x < track_.cols; ++x) t[x] = cv::Point2f(x, y);
  }
  return absl::OkStatus();
}

absl::Status FlowGuidedPass::ComputeFlow(const cv::Mat& guide) {
  if (previous_u8_.empty()) {
    return absl::FailedPreconditionError("flow pass: Step before Start");
  }
  if (guide.size() != previous_u8_.size() || guide.type() != CV_32FC1) {
    return absl::InvalidArgumentError(
        absl::StrCat("flow pass: frame guide ", guide.cols, "x", guide.rows,
                     " differs from the keyframe's ", previous_u8_.cols, "x",
                     previous_u8_.rows));
  }
  // Already computed for this guide (by FlowToPrevious or Track; Step
  // forgets it), which holds the guide's buffer until then.
  if (!flow_guide_.empty() && flow_guide_.data == guide.data) {
    return absl::OkStatus();
  }
  guide.convertTo(current_u8_, CV_8U, 255.0);
  if (!options_.warm_start_flow) dis_flow_.release();
  flow_->calc(current_u8_, previous_u8_, dis_flow_);
  flow_field_ = OnFineGrid(dis_flow_);
  flow_guide_ = guide;
  return absl::OkStatus();
}

cv::Mat FlowGuidedPass::OnFineGrid(const cv::Mat& dis_flow) const {
  if (options_.flow_scale == 1) return dis_flow;
  // The mean displacement over each cell's flow_scale^2 input pixels,
  // in cells.
  cv::Mat fine;
  cv::resize(dis_flow, fine, fine_size_, 0, 0, cv::INTER_AREA);
  return fine * (1.0 / options_.flow_scale);
}

absl::StatusOr<const ContextFrame*> FlowGuidedPass::Track(
    const cv::Mat& guide) {
  if (!options_.track_keyframe) return nullptr;
  if (patch_size_ == 0) {
    return absl::FailedPreconditionError(
        "flow pass: Track before Start and StartTracking");
  }
  TRANSEG_RETURN_IF_ERROR(ComputeFlow(guide));
  cv::remap(track_, track_, FlowMap(flow_field_), cv::noArray(),
            cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  const Eigen::Index n = keyframe_.features.rows();
  tracked_.features.resize(n, keyframe_.features.cols());
  tracked_.soft.resize(n, keyframe_.soft.cols());
  const float cells_per_patch =
      static_cast<float>(patch_size_) / options_.stride;
  auto fine_cell = [&](int p, int size) {
    const int f =
        static_cast<int>(std::lround((p + 0.5f) * cells_per_patch - 0.5f));
    return std::clamp(f, 0, size - 1);
  };
  for (int py = 0; py < grid_h_; ++py) {
    const cv::Point2f* row =
        track_.ptr<cv::Point2f>(fine_cell(py, track_.rows));
    for (int px = 0; px < grid_w_; ++px) {
      const cv::Point2f k = row[fine_cell(px, track_.cols)];
      const Eigen::Index src = static_cast<Eigen::Index>(
                                   PatchOfCell(k.y, cells_per_patch, grid_h_)) *
                                   grid_w_ +
                               PatchOfCell(k.x, cells_per_patch, grid_w_);
      const Eigen::Index dst = static_cast<Eigen::Index>(py) * grid_w_ + px;
      tracked_.features.row(dst) = keyframe_.features.row(src);
      tracked_.soft.row(dst) = keyframe_.soft.row(src);
    }
  }
  return &tracked_;
}

absl::StatusOr<cv::Mat> FlowGuidedPass::FlowToPrevious(const cv::Mat& guide) {
  TRANSEG_RETURN_IF_ERROR(ComputeFlow(guide));
  return flow_field_;
}

absl::StatusOr<nn::RowMatrix> FlowGuidedPass::Step(const cv::Mat& guide,
                                                   const nn::RowMatrix& vote,
                                                   int grid_h, int grid_w) {
  if (previous_u8_.empty()) {
    return absl::FailedPreconditionError("flow pass: Step before Start");
  }
  if (guide.size() != previous_u8_.size() || guide.type() != CV_32FC1 ||
      vote.cols() != num_classes_ || vote.rows() != grid_h * grid_w) {
    return absl::InvalidArgumentError(
        absl::StrCat("flow pass: frame guide ", guide.cols, "x", guide.rows,
                     " / vote [", vote.rows(), ", ", vote.cols(),
                     "] differ from the keyframe's ", previous_u8_.cols, "x",
                     previous_u8_.rows, " / ", num_classes_, " classes"));
  }
  const float a = options_.flow_weight;
  // 1-2: the previous labels warped along the flow from this frame to it
  // (computed by FlowToPrevious or Track for this guide, or now).
  TRANSEG_RETURN_IF_ERROR(ComputeFlow(guide));
  flow_guide_.release();
  const cv::Mat& flow = flow_field_;
  const cv::Mat& current_u8 = current_u8_;
  const cv::Mat& previous_u8 = previous_u8_;
  const cv::Mat map = FlowMap(flow);
  std::vector<cv::Mat> warped;
  cv::split(AsImage(previous_, fine_size_), warped);
  for (cv::Mat& channel : warped) {
    cv::remap(channel, channel, map, cv::noArray(), cv::INTER_LINEAR,
              cv::BORDER_REPLICATE);
  }
  // 2b: the per-cell flow weight, lowered where the flow is inconsistent
  // (empty: a everywhere).
  cv::Mat weight;
  if (options_.consistency_sigma > 0.0f) {
    cv::Mat back;
    flow_->calc(previous_u8, current_u8, back);
    weight = FlowConsistencyWeight(flow, OnFineGrid(back), a,
                                   options_.consistency_sigma);
  }
  // 3: the vote upsampled (cv::resize's half-pixel centres are PyTorch's
  // align_corners = false).
  nn::RowMatrix vote_copy = vote;
  std::vector<cv::Mat> voted;
  cv::split(AsImage(vote_copy, cv::Size(grid_w, grid_h)), voted);
  // 4-5: fused, then refined against the guide.
  cv::Mat mean_i, var_i, fine_guide = guide;
  const int r = options_.guide_radius;
  if (r > 0 && options_.flow_scale > 1) {
    cv::resize(guide, fine_guide, fine_size_, 0, 0, cv::INTER_AREA);
  }
  if (r > 0) {
    const cv::Size box(2 * r + 1, 2 * r + 1);
    cv::boxFilter(fine_guide, mean_i, CV_32F, box, cv::Point(-1, -1), true,
                  cv::BORDER_REFLECT);
    cv::boxFilter(fine_guide.mul(fine_guide), var_i, CV_32F, box,
                  cv::Point(-1, -1), true, cv::BORDER_REFLECT);
    var_i -= mean_i.mul(mean_i);
  }
  std::vector<cv::Mat> fused(num_classes_), refined(num_classes_),
      up(num_classes_);
  for (int c = 0; c < num_classes_; ++c) {
    cv::resize(voted[c], up[c], fine_size_, 0, 0, cv::INTER_LINEAR);
  }
  if (options_.confidence_fusion) {
    if (weight.empty()) weight = cv::Mat(fine_size_, CV_32F, cv::Scalar(a));
    weight = ConfidenceFusionWeight(weight, up, warped);
  }
  for (int c = 0; c < num_classes_; ++c) {
    if (weight.empty()) {
      fused[c] = (1.0f - a) * up[c] + a * warped[c];
    } else {
      fused[c] = up[c] + weight.mul(warped[c] - up[c]);
    }
    refined[c] = r > 0 ? GuidedFilter(fine_guide, mean_i, var_i, fused[c], r,
                                      options_.guide_eps)
                       : fused[c];
    cv::max(refined[c], 0.0f, refined[c]);
  }
  cv::Mat merged;
  cv::merge(fused, merged);
  // This frame's 8-bit guide, converted by ComputeFlow, is the next
  // frame's previous one.
  cv::swap(previous_u8_, current_u8_);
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
  const Eigen::Index num_classes = soft.cols();
  Eigen::RowVectorXf scale(num_classes), offset(num_classes);
  for (Eigen::Index c = 0; c < num_classes; ++c) {
    const bool spread = hi[c] > 0.0f && hi[c] > lo[c];
    scale[c] = spread ? 1.0f / (hi[c] - lo[c]) : 0.0f;
    offset[c] = spread ? lo[c] : 0.0f;
  }
  const nn::RowMatrix normalised =
      (soft.rowwise() - offset).array().rowwise() * scale.array();
  // The normalised map upsampled bilinearly to the output, then the argmax
  // per pixel (the first maximum), as DINO decodes its patch grid: a
  // boundary falls where the two classes' interpolated scores cross, not
  // on the 4 px cells. Where the four cells a pixel reads share their
  // argmax, it is the pixel's too (a convex combination of rows whose first
  // maximum is c keeps c first), so only pixels next to a boundary are
  // interpolated, and no upsampled channel is ever held.
  std::vector<int> cell_best(fine.area());
  for (int i = 0; i < fine.area(); ++i) {
    Eigen::Index best = 0;
    normalised.row(i).maxCoeff(&best);
    cell_best[i] = static_cast<int>(best);
  }
  const AxisSamples xs = LinearSamples(fine.width, output_size.width);
  const AxisSamples ys = LinearSamples(fine.height, output_size.height);
  cv::Mat ids(output_size, CV_8UC1);
  for (int y = 0; y < output_size.height; ++y) {
    const float wy = ys.w[y];
    const int row0 = ys.lo[y] * fine.width;
    const int row1 = ys.hi[y] * fine.width;
    uint8_t* out = ids.ptr<uint8_t>(y);
    for (int x = 0; x < output_size.width; ++x) {
      const int cells[4] = {row0 + xs.lo[x], row0 + xs.hi[x], row1 + xs.lo[x],
                            row1 + xs.hi[x]};
      const int first = cell_best[cells[0]];
      int best = first;
      if (cell_best[cells[1]] != first || cell_best[cells[2]] != first ||
          cell_best[cells[3]] != first) {
        const float wx = xs.w[x];
        const float weights[4] = {(1.0f - wy) * (1.0f - wx), (1.0f - wy) * wx,
                                  wy * (1.0f - wx), wy * wx};
        float top = -1.0f;
        for (Eigen::Index c = 0; c < num_classes; ++c) {
          float v = 0.0f;
          for (int k = 0; k < 4; ++k) v += weights[k] * normalised(cells[k], c);
          if (v > top) {
            top = v;
            best = static_cast<int>(c);
          }
        }
      }
      out[x] = static_cast<uint8_t>(class_ids[best]);
    }
  }
  return ids;
}

}  // namespace transeg::propagation
