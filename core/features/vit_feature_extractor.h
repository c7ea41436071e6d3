// File: core/features/vit_feature_extractor.h
//
// FeatureExtractor over the DINO / DINOv2 ViT (core/vit): patches are the
// last block's patch tokens after the final norm (DINOv2's registers are not
// patches and are left out), global is the CLS token, as DINO's
// eval_video_segmentation.py and eval_knn.py take them.
#ifndef TRANSEG_CORE_FEATURES_VIT_FEATURE_EXTRACTOR_H_
#define TRANSEG_CORE_FEATURES_VIT_FEATURE_EXTRACTOR_H_

#include <array>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "core/features/feature_extractor.h"
#include "core/vit/preprocess.h"
#include "core/vit/vit_model.h"

namespace transeg::features {

struct VitFeatureOptions {
  // Normalisation std, RGB order. Unset: the model family's
  // (VitConfig::VideoStd): DINO's video segmentation 0.228 for red (dino.md
  // §3) so that its DAVIS numbers reproduce, ImageNet's 0.229 for DINOv2.
  std::optional<std::array<float, 3>> std;
  // Normalisation mean, RGB order.
  std::array<float, 3> mean = vit::kImageNetMean;
  // Threads per Extract call.
  int num_threads = 1;
};

class VitFeatureExtractor : public FeatureExtractor {
 public:
  // Loads a weight file (VitModel::Load). Errors: those of VitModel::Load.
  static absl::StatusOr<std::unique_ptr<VitFeatureExtractor>> Load(
      const std::filesystem::path& path, const VitFeatureOptions& options = {});
  // Takes ownership of a built model. Errors: INVALID_ARGUMENT for null.
  static absl::StatusOr<std::unique_ptr<VitFeatureExtractor>> FromModel(
      std::unique_ptr<vit::VitModel> model,
      const VitFeatureOptions& options = {});
  // Borrows a model owned elsewhere (e.g. a server's model registry), which
  // must outlive the extractor. Errors: INVALID_ARGUMENT for null.
  static absl::StatusOr<std::unique_ptr<VitFeatureExtractor>> FromBorrowedModel(
      const vit::VitModel* model, const VitFeatureOptions& options = {});

  // The architecture, e.g. "vit_small/8".
  std::string name() const override { return model_->config().Name(); }
  int patch_size() const override { return model_->config().patch_size; }
  int dim() const override { return model_->config().embed_dim; }
  // Runs the network on `bgr` at its own size (no resize; the crop to a
  // multiple of the patch size as DINO). Errors: those of VitModel::Forward.
  absl::StatusOr<FeatureMap> Extract(const cv::Mat& bgr) const override;

 private:
  VitFeatureExtractor(std::unique_ptr<vit::VitModel> owned,
                      const vit::VitModel* model,
                      const VitFeatureOptions& options)
      : owned_(std::move(owned)), model_(model), options_(options) {}

  // Null for a borrowed model.
  std::unique_ptr<vit::VitModel> owned_;
  // owned_.get(), or the borrowed model.
  const vit::VitModel* model_;
  VitFeatureOptions options_;
};

}  // namespace transeg::features

#endif  // TRANSEG_CORE_FEATURES_VIT_FEATURE_EXTRACTOR_H_
