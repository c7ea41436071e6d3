// File: server/model_registry.h
//
// The models a server offers, loaded once at start: every
// <model_dir>/<name>.safetensors or <model_dir>/<name>.pth is a DINO ViT
// named <name> (core/vit), and "builtin" (or "") is the weight-free
// extractor (core/features), always available.
#ifndef TRANSEG_SERVER_MODEL_REGISTRY_H_
#define TRANSEG_SERVER_MODEL_REGISTRY_H_

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/features/builtin_feature_extractor.h"
#include "core/vit/vit_model.h"

namespace transeg::server {

// Immutable after Load; safe to share between threads.
class ModelRegistry {
 public:
  // The name of the weight-free extractor.
  static constexpr char kBuiltin[] = "builtin";

  // Loads every .safetensors / .pth file directly in `model_dir` (other
  // files and sub-folders are ignored). An empty path gives the builtin
  // extractor only.
  // Errors: NOT_FOUND when `model_dir` is not a directory; INVALID_ARGUMENT
  // when two files give one name or a file is named "builtin"; those of
  // VitModel::Load (the message names the file) for a file that does not
  // load.
  static absl::StatusOr<std::unique_ptr<ModelRegistry>> Load(
      const std::filesystem::path& model_dir);

  // True for "builtin" and "".
  static bool IsBuiltin(const std::string& name);

  // The ViT named `name`. Not owned; lives as long as the registry.
  // Errors: NOT_FOUND naming `name` and listing Names() (also for the
  // builtin extractor, which is no ViT: check IsBuiltin first).
  absl::StatusOr<const vit::VitModel*> FindVit(const std::string& name) const;

  // The builtin extractor (default options).
  const features::BuiltinFeatureExtractor& builtin() const { return *builtin_; }

  // "builtin" followed by the ViT names in ascending order.
  std::vector<std::string> Names() const;

 private:
  ModelRegistry(std::unique_ptr<features::BuiltinFeatureExtractor> builtin,
                std::map<std::string, std::unique_ptr<vit::VitModel>> vits)
      : builtin_(std::move(builtin)), vits_(std::move(vits)) {}

  std::unique_ptr<features::BuiltinFeatureExtractor> builtin_;
  std::map<std::string, std::unique_ptr<vit::VitModel>> vits_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_MODEL_REGISTRY_H_
