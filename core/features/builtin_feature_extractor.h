// File: core/features/builtin_feature_extractor.h
//
// The weight-free default extractor: per-patch colour, colour context,
// colour spread and gradient-orientation statistics computed with OpenCV, so
// that label propagation runs with no downloaded weights. Position-free (no
// coordinate enters a feature), deterministic, and cheap enough to run twice
// per frame (the bidirectional pass re-extracts instead of keeping features).
#ifndef TRANSEG_CORE_FEATURES_BUILTIN_FEATURE_EXTRACTOR_H_
#define TRANSEG_CORE_FEATURES_BUILTIN_FEATURE_EXTRACTOR_H_

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "core/features/feature_extractor.h"

namespace transeg::features {

struct BuiltinFeatureOptions {
  // Pixels per patch side (DINO's ViT-S/8 grid at 8).
  int patch_size = 8;
  // Weight of the patch's own mean Lab colour.
  float colour_weight = 1.0f;
  // Scale of the L channel against a and b before every group is computed
  // (1 = Lab as is). Shading and shadows change lightness far more than
  // chromaticity: a car that drives into a shadow keeps most of its hue
  // and loses half its L. At 0.5, DAVIS J&F (1 keyframe) rose on car-shadow
  // (+0.027) and cows (+0.008), RUGD creek mIoU on every row (+0.004 to
  // +0.012), with DINO's propagation and the flow-guided one alike; the
  // synthetic world, whose classes differ in lightness under flat light,
  // lost 0.001-0.022 (docs/benchmarks.md "Issue 19: lightness and the
  // fused context").
  float lightness_weight = 0.5f;
  // Weight of the mean Lab colour of the 3x3 and 7x7 patch neighbourhoods
  // (context, as a ViT's receptive field; each of the two gets this weight).
  float context_weight = 0.6f;
  // Weight of the per-patch Lab standard deviation (texture strength).
  float spread_weight = 0.5f;
  // Weight of the 8-bin gradient-orientation histogram (texture direction).
  float orientation_weight = 0.5f;
  // A constant component appended before L2 normalisation, so that the
  // cosine keeps magnitude information (two colours on one ray from the
  // centre stay apart).
  float bias = 0.5f;
};

class BuiltinFeatureExtractor : public FeatureExtractor {
 public:
  // Feature layout (dim() = 21): [L,a,b mean | 3x3 context L,a,b | 7x7
  // context L,a,b | L,a,b std | 8 orientation bins | bias], each group
  // scaled by its weight, the whole vector L2-normalised.
  static constexpr int kOrientationBins = 8;
  static constexpr int kDim = 3 + 3 + 3 + 3 + kOrientationBins + 1;

  // Errors: INVALID_ARGUMENT for patch_size < 2 or a negative weight.
  static absl::StatusOr<std::unique_ptr<BuiltinFeatureExtractor>> Create(
      const BuiltinFeatureOptions& options = {});

  std::string name() const override { return "builtin"; }
  int patch_size() const override { return options_.patch_size; }
  int dim() const override { return kDim; }
  // global = mean of the patch features, L2-normalised (dim() entries).
  absl::StatusOr<FeatureMap> Extract(const cv::Mat& bgr) const override;

 private:
  explicit BuiltinFeatureExtractor(const BuiltinFeatureOptions& options)
      : options_(options) {}

  BuiltinFeatureOptions options_;
};

}  // namespace transeg::features

#endif  // TRANSEG_CORE_FEATURES_BUILTIN_FEATURE_EXTRACTOR_H_
