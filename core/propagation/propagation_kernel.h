// File: core/propagation/propagation_kernel.h
//
// The numerical steps of DINO's label propagation (eval_video_segmentation.py,
// ../shared/docs/research/dino.md §3; design.md §1.3), on patch grids:
//
//   1. DownsampleLabels: the keyframe's label map to the feature grid with
//      PIL's nearest rule, src = floor((dst + 0.5) * in / out).
//   2. OneHot: ids -> soft labels [N, C] over a list of class ids.
//   3. PropagateSoftLabels: for each target patch, cosine similarities to the
//      sources inside a (2r+1)^2 window of every context frame, the top-k
//      jointly over all context frames (ties with the k-th value kept), weights
//      exp(cos / temperature) normalised to sum 1, soft labels = weighted sum.
//      Only the window is computed (at most (2r+1)^2 sources per target and
//      frame, never N x N), on several threads.
//   4. DecodeSoftLabels: bilinear upsampling by the patch size (PyTorch
//      align_corners=False), per-channel min-max normalisation over the
//      upsampled map, argmax, PIL-nearest resize to the output size.
//
// All functions are pure and thread-safe.
#ifndef TRANSEG_CORE_PROPAGATION_PROPAGATION_KERNEL_H_
#define TRANSEG_CORE_PROPAGATION_PROPAGATION_KERNEL_H_

#include <vector>

#include "absl/status/statusor.h"
#include "core/nn/matrix.h"
#include "opencv2/core.hpp"

namespace transeg::propagation {

struct PropagationOptions {
  // Sources kept per target position, jointly over all context frames.
  int topk = 5;
  // Previous frames (with their soft labels) kept in the context besides the
  // keyframe.
  int n_last_frames = 7;
  // Window radius r in patches: sources with |dy| <= r and |dx| <= r. 0
  // means no restriction (the whole frame), as DINO's
  // size_mask_neighborhood = 0.
  int neighborhood = 12;
  // Softmax temperature of the affinity exp(cos / temperature).
  float temperature = 0.1f;
  // Worker threads for propagation and decoding.
  int num_threads = 1;
};

// Errors: INVALID_ARGUMENT naming the field for topk < 1, n_last_frames < 0,
// neighborhood < 0, temperature <= 0 or num_threads < 1.
absl::Status ValidatePropagationOptions(const PropagationOptions& options);

// One frame of the context: L2-normalised features and its soft labels, on
// the same grid as the target.
struct ContextFrame {
  // [N, D], rows of unit length (or zero).
  nn::RowMatrix features;
  // [N, C] soft labels (one-hot for a keyframe).
  nn::RowMatrix soft;
};

// Rows divided by their L2 norm (F.normalize(dim=1), eps 1e-12).
nn::RowMatrix L2NormalizeRows(const nn::RowMatrix& features);

// PIL-nearest resize of an 8-bit label map (CV_8UC1) to `size`.
cv::Mat ResizeLabelsNearest(const cv::Mat& labels, cv::Size size);

// [grid_h * grid_w, class_ids.size()] one-hot rows of `grid_labels`
// (CV_8UC1 on the grid); a pixel whose id is not in class_ids (void) gets an
// all-zero row.
nn::RowMatrix OneHot(const cv::Mat& grid_labels,
                     const std::vector<int>& class_ids);

// Soft labels [N, C] of the target (L2-normalised features [N, D] on a
// grid_h x grid_w grid) propagated from `context` (all on the same grid,
// same D and C). See the file comment, step 3.
// Errors: INVALID_ARGUMENT for an empty context, mismatched shapes or bad
// options.
absl::StatusOr<nn::RowMatrix> PropagateSoftLabels(
    const nn::RowMatrix& target, int grid_h, int grid_w,
    const std::vector<const ContextFrame*>& context,
    const PropagationOptions& options);

// Label map of `output_size` (CV_8UC1 holding class_ids[argmax]) from soft
// labels [grid_h * grid_w, C]: step 4 of the file comment, the image the
// features were computed on being grid * patch_size pixels.
// Preconditions: soft.cols() == class_ids.size() >= 1, ids 0..255.
cv::Mat DecodeSoftLabels(const nn::RowMatrix& soft, int grid_h, int grid_w,
                         int patch_size, cv::Size output_size,
                         const std::vector<int>& class_ids, int num_threads);

// Mean over positions of the largest soft label (0 for an empty map).
float MeanMaxProbability(const nn::RowMatrix& soft);

}  // namespace transeg::propagation

#endif  // TRANSEG_CORE_PROPAGATION_PROPAGATION_KERNEL_H_
