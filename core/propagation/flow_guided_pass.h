// File: core/propagation/flow_guided_pass.h
//
// The weight-free "flow" propagation method (issue 19): DINO's affinity vote
// (propagation_kernel.h, unchanged) fused with the previous frame's labels
// warped by dense optical flow, and refined to the image's edges, on a fine
// grid of `stride` pixels of the feature image (4 px: 2x the patch grid of
// ViT-S/8 and the builtin extractor, 4x that of /16).
//
// One pass = one keyframe propagated frame by frame in one direction. For
// frame t with its fine grey image g_t and DINO's vote v_t on the patch grid:
//
//   1. flow    u = DIS(g_t -> g_{t-1}) (OpenCV's DISOpticalFlow, Kroeger et
//              al. ECCV 2016): g_t(x) ~ g_{t-1}(x + u(x));
//   2. prior   W(x) = S_{t-1}(x + u(x)) (bilinear, borders replicated): the
//              labels move with the pixels, as in classical flow propagation
//              (OFL, Tsai et al. CVPR 2016, without its graph);
//   3. vote    V = v_t upsampled bilinearly (align_corners = false) to the
//              fine grid;
//   4. fuse    F = (1 - a) V + a W, a = flow_weight: the vote re-anchors to
//              the keyframe and the FIFO (it fixes occlusions and flow drift),
//              the prior keeps boundaries where the patches are too coarse;
//   5. refine  S_t = guided filter of each channel of F with g_t as guide
//              (He, Sun and Tang, ECCV 2010 / TPAMI 2013): labels follow the
//              image's edges at the fine resolution; clamped at 0 and rows
//              renormalised to sum 1. Off by default (guide_radius 0): on
//              DAVIS it cost J&F at stride 4 and gained 0.003 at stride 2
//              for 2x the time. (OpenCV's ximgproc guided filter comes with
//              libopencv-contrib-dev, 148 MB installed plus highgui, viz
//              and VTK; the filter is 20 lines of box filters here.)
//
// The fused map F (before refinement) goes on to frame t+1 as S_{t-1}'s
// successor; DINO's FIFO keeps DINO's own soft labels, untouched. Feeding
// F (area-averaged to the patch grid) back into the FIFO, or carrying the
// refined map forward, measured worse (DAVIS J&F 0.821 and 0.553 against
// 0.851, docs/benchmarks.md "Flow-guided propagation"): both blur the
// labels a little more every frame. Decoding is DINO's per-channel min-max
// normalisation, then the argmax on the fine grid, then PIL-nearest to the
// frame's size.
//
// Memory: one fine map and one grey image per pass, whatever the sequence
// length.
#ifndef TRANSEG_CORE_PROPAGATION_FLOW_GUIDED_PASS_H_
#define TRANSEG_CORE_PROPAGATION_FLOW_GUIDED_PASS_H_

#include <memory>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/nn/matrix.h"
#include "opencv2/core.hpp"

namespace cv {
class DISOpticalFlow;
}  // namespace cv

namespace transeg::propagation {

struct FlowGuidedOptions {
  // Pixels of the feature image per fine-grid cell.
  int stride = 4;
  // Weight a of the flow-warped previous labels in the fusion (0 = DINO's
  // vote upsampled and refined, 1 = flow warping alone after the keyframe).
  float flow_weight = 0.5f;
  // Guided filter window radius in fine cells (0 = no refinement, the
  // measured best at stride 4) and its regulariser eps on a grey guide in
  // [0, 1].
  int guide_radius = 0;
  float guide_eps = 1e-3f;
};

// Errors: INVALID_ARGUMENT naming the field for stride < 1, flow_weight
// outside [0, 1], guide_radius < 0 or guide_eps <= 0.
absl::Status ValidateFlowGuidedOptions(const FlowGuidedOptions& options);

// The fine grid of a feature image of grid_h x grid_w patches of
// `patch_size` pixels: ceil(grid * patch_size / stride) cells each way.
cv::Size FineGridSize(int grid_h, int grid_w, int patch_size, int stride);

// The guide of a frame: its grey image (CV_32F in [0, 1]) area-resized to
// `fine` from the feature image `resized_bgr` (8-bit BGR).
cv::Mat FineGuide(const cv::Mat& resized_bgr, cv::Size fine);

class FlowGuidedPass {
 public:
  // `num_classes` channels (>= 1). Errors: those of
  // ValidateFlowGuidedOptions, INVALID_ARGUMENT for num_classes < 1.
  static absl::StatusOr<std::unique_ptr<FlowGuidedPass>> Create(
      const FlowGuidedOptions& options, int num_classes);
  ~FlowGuidedPass();

  // Starts a pass at a keyframe: its guide (FineGuide) and its labels as
  // one-hot rows on the fine grid ([fine cells, C], OneHot of the mask
  // PIL-nearest resized to the fine grid).
  // Errors: INVALID_ARGUMENT when the shapes disagree.
  absl::Status Start(const cv::Mat& guide, nn::RowMatrix onehot);

  // Steps 1-5 of the file comment for the next frame of the pass: its guide
  // and DINO's vote [grid_h * grid_w, C]. Returns S_t [fine cells, C].
  // Errors: FAILED_PRECONDITION before Start; INVALID_ARGUMENT when the
  // guide's size or the vote's channels differ from the keyframe's.
  absl::StatusOr<nn::RowMatrix> Step(const cv::Mat& guide,
                                     const nn::RowMatrix& vote, int grid_h,
                                     int grid_w);

  cv::Size fine_size() const { return fine_size_; }

 private:
  FlowGuidedPass(const FlowGuidedOptions& options, int num_classes);

  FlowGuidedOptions options_;
  int num_classes_;
  cv::Ptr<cv::DISOpticalFlow> flow_;
  cv::Size fine_size_;
  cv::Mat previous_guide_;
  nn::RowMatrix previous_;
};

// Label map at `output_size` from a fine map [fine.area(), C]: argmax (the
// first maximum, ids class_ids[c]) on the fine grid, then PIL-nearest.
cv::Mat DecodeFineLabels(const nn::RowMatrix& soft, cv::Size fine,
                         const std::vector<int>& class_ids,
                         cv::Size output_size);

}  // namespace transeg::propagation

#endif  // TRANSEG_CORE_PROPAGATION_FLOW_GUIDED_PASS_H_
