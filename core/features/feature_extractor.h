// File: core/features/feature_extractor.h
//
// The seam between what computes per-patch features of a frame and what uses
// them (label propagation, frame descriptors for selection). Two
// implementations: the DINO ViT (core/vit) and the builtin weight-free
// extractor, the embedded default that needs no downloaded weights.
#ifndef TRANSEG_CORE_FEATURES_FEATURE_EXTRACTOR_H_
#define TRANSEG_CORE_FEATURES_FEATURE_EXTRACTOR_H_

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "core/nn/matrix.h"
#include "opencv2/core.hpp"

namespace transeg::features {

// Features of one frame on a grid of square patches.
struct FeatureMap {
  // Patch grid: the image the features were computed on is
  // grid_h * patch_size by grid_w * patch_size pixels (after any crop).
  int grid_h = 0;
  int grid_w = 0;
  int patch_size = 0;
  // [grid_h * grid_w, dim], row y * grid_w + x is patch (y, x). Not
  // normalised: consumers normalise as their algorithm requires.
  nn::RowMatrix patches;
  // [dim'] one descriptor of the whole frame (the ViT's CLS token; the
  // builtin extractor's pooled statistics).
  nn::Vector global;
};

class FeatureExtractor {
 public:
  virtual ~FeatureExtractor() = default;

  // Names the model in every result ("builtin", or the weight file's arch).
  virtual std::string name() const = 0;
  // Pixels per patch side.
  virtual int patch_size() const = 0;
  // Columns of FeatureMap::patches.
  virtual int dim() const = 0;

  // Features of an 8-bit 3-channel BGR image, used at its own size; pixels
  // beyond a multiple of patch_size are cropped (right and bottom).
  // Errors: INVALID_ARGUMENT for an empty, non-8-bit-BGR image or one
  // smaller than a patch. Thread-safe.
  virtual absl::StatusOr<FeatureMap> Extract(const cv::Mat& bgr) const = 0;
};

// "builtin" or "" gives the BuiltinFeatureExtractor with default options;
// anything else is a ViT weight file for VitFeatureExtractor::Load (DINO's
// video-segmentation normalisation, `num_threads` threads per frame).
// Errors: those of the chosen factory (NOT_FOUND for a missing file,
// INVALID_ARGUMENT / DATA_LOSS for a bad one).
absl::StatusOr<std::unique_ptr<FeatureExtractor>> CreateFeatureExtractor(
    const std::string& model, int num_threads = 1);

}  // namespace transeg::features

#endif  // TRANSEG_CORE_FEATURES_FEATURE_EXTRACTOR_H_
