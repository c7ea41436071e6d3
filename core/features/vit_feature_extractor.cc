// File: core/features/vit_feature_extractor.cc
#include "core/features/vit_feature_extractor.h"

#include <utility>

#include "absl/status/status.h"
#include "core/util/status_macros.h"

namespace transeg::features {

absl::StatusOr<std::unique_ptr<VitFeatureExtractor>> VitFeatureExtractor::Load(
    const std::filesystem::path& path, const VitFeatureOptions& options) {
  TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<vit::VitModel> model,
                           vit::VitModel::Load(path, vit::VitLoadOptions{}));
  return FromModel(std::move(model), options);
}

absl::StatusOr<std::unique_ptr<VitFeatureExtractor>>
VitFeatureExtractor::FromModel(std::unique_ptr<vit::VitModel> model,
                               const VitFeatureOptions& options) {
  if (model == nullptr) {
    return absl::InvalidArgumentError("VitFeatureExtractor: null model");
  }
  const vit::VitModel* raw = model.get();
  return std::unique_ptr<VitFeatureExtractor>(
      new VitFeatureExtractor(std::move(model), raw, options));
}

absl::StatusOr<std::unique_ptr<VitFeatureExtractor>>
VitFeatureExtractor::FromBorrowedModel(const vit::VitModel* model,
                                       const VitFeatureOptions& options) {
  if (model == nullptr) {
    return absl::InvalidArgumentError("VitFeatureExtractor: null model");
  }
  return std::unique_ptr<VitFeatureExtractor>(
      new VitFeatureExtractor(nullptr, model, options));
}

absl::StatusOr<FeatureMap> VitFeatureExtractor::Extract(
    const cv::Mat& bgr) const {
  vit::ForwardOptions forward;
  forward.preprocess.resize = vit::ResizePolicy::kNone;
  forward.preprocess.mean = options_.mean;
  forward.preprocess.std = options_.std.value_or(model_->config().VideoStd());
  forward.num_threads = options_.num_threads;
  TRANSEG_ASSIGN_OR_RETURN(vit::VitOutput out, model_->Forward(bgr, forward));
  FeatureMap map;
  map.grid_h = out.grid_h;
  map.grid_w = out.grid_w;
  map.patch_size = patch_size();
  map.patches = std::move(out.patch_tokens);
  map.global = std::move(out.cls_token);
  return map;
}

}  // namespace transeg::features
