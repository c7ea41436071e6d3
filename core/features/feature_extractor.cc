// File: core/features/feature_extractor.cc
#include "core/features/feature_extractor.h"

#include "core/features/builtin_feature_extractor.h"
#include "core/features/vit_feature_extractor.h"
#include "core/util/status_macros.h"

namespace transeg::features {

absl::StatusOr<std::unique_ptr<FeatureExtractor>> CreateFeatureExtractor(
    const std::string& model, int num_threads) {
  if (model.empty() || model == "builtin") {
    TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<BuiltinFeatureExtractor> builtin,
                             BuiltinFeatureExtractor::Create());
    return std::unique_ptr<FeatureExtractor>(std::move(builtin));
  }
  VitFeatureOptions options;
  options.num_threads = num_threads;
  TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<VitFeatureExtractor> vit,
                           VitFeatureExtractor::Load(model, options));
  return std::unique_ptr<FeatureExtractor>(std::move(vit));
}

}  // namespace transeg::features
