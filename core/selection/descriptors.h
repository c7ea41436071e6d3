// File: core/selection/descriptors.h
//
// Frame descriptors Phi for selection (design.md §1.2), one kind per
// request:
//   kDepthFeatures  the SDE network's decoder features (core/sde), pooled to
//                   grid_h x grid_w and flattened: Hoyer et al.'s descriptor.
//   kGlobal         FeatureMap::global of a FeatureExtractor: the CLS token
//                   of the ViT, the pooled patch statistics of the builtin
//                   weight-free extractor.
//   kPooledPatches  a FeatureExtractor's patch tokens pooled to
//                   grid_h x grid_w and flattened.
// Every kind is laid out channel-major [channels, cells] (cells = 1 for
// kGlobal) so StandardisePerChannel applies Hoyer's per-channel
// standardisation over the pool to all of them.
#ifndef TRANSEG_CORE_SELECTION_DESCRIPTORS_H_
#define TRANSEG_CORE_SELECTION_DESCRIPTORS_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/features/feature_extractor.h"
#include "core/nn/matrix.h"
#include "core/sde/depth_network.h"
#include "opencv2/core.hpp"

namespace transeg::selection {

enum class DescriptorKind { kDepthFeatures, kGlobal, kPooledPatches };

// "depth", "global" (also "cls"), "patches".
// Errors: INVALID_ARGUMENT naming the accepted words.
absl::StatusOr<DescriptorKind> ParseDescriptorKind(const std::string& text);

struct DescriptorOptions {
  DescriptorKind kind = DescriptorKind::kDepthFeatures;
  // Pooling grid for kDepthFeatures and kPooledPatches (Hoyer: 4 x 8).
  int grid_h = 4;
  int grid_w = 8;
};

// Computes the (unstandardised) descriptor of one frame.
class FrameDescriber {
 public:
  virtual ~FrameDescriber() = default;
  // Values per channel in the layout [channels, cells].
  virtual int cells_per_channel() const = 0;
  // Phi of an 8-bit BGR frame. Errors: those of the underlying network or
  // extractor, INVALID_ARGUMENT for a frame smaller than the pooling grid.
  // Thread-safe when the underlying network / extractor is.
  virtual absl::StatusOr<nn::Vector> Describe(const cv::Mat& bgr) const = 0;
};

// The describer for options.kind. kDepthFeatures needs `depth`, the others
// `extractor`; both are borrowed and must outlive the describer.
// Errors: INVALID_ARGUMENT for a missing source or a grid < 1.
absl::StatusOr<std::unique_ptr<FrameDescriber>> CreateFrameDescriber(
    const DescriptorOptions& options, const sde::DepthNetwork* depth,
    const features::FeatureExtractor* extractor);

// Phi for every frame, [frames, d], frames spread over `num_threads`
// threads. Errors: the first frame's error (frame index named), and those of
// StackDescriptors.
absl::StatusOr<nn::RowMatrix> DescribeFrames(const FrameDescriber& describer,
                                             const std::vector<cv::Mat>& frames,
                                             int num_threads);

// Hoyer's normalisation: each channel c (columns c*cells .. c*cells+cells-1)
// minus its mean over all frames and cells, divided by its unbiased standard
// deviation (torch.std). A constant channel is only centred.
// Errors: INVALID_ARGUMENT when cells_per_channel < 1 or does not divide the
// columns.
absl::Status StandardisePerChannel(int cells_per_channel,
                                   nn::RowMatrix* descriptors);

}  // namespace transeg::selection

#endif  // TRANSEG_CORE_SELECTION_DESCRIPTORS_H_
