#include "server/model_registry.h"

#include <algorithm>
#include <system_error>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/util/status_macros.h"

namespace transeg::server {

namespace fs = std::filesystem;

absl::StatusOr<std::unique_ptr<ModelRegistry>> ModelRegistry::Load(
    const fs::path& model_dir) {
  TRANSEG_ASSIGN_OR_RETURN(
      std::unique_ptr<features::BuiltinFeatureExtractor> builtin,
      features::BuiltinFeatureExtractor::Create());
  std::map<std::string, std::unique_ptr<vit::VitModel>> vits;
  if (model_dir.empty()) {
    return std::unique_ptr<ModelRegistry>(
        new ModelRegistry(std::move(builtin), std::move(vits)));
  }
  std::error_code error;
  if (!fs::is_directory(model_dir, error)) {
    return absl::NotFoundError(absl::StrCat(
        "model directory ", model_dir.string(), " does not exist"));
  }
  // Sorted, so that the file named in a duplicate-name error is stable.
  std::vector<fs::path> files;
  for (const fs::directory_entry& entry : fs::directory_iterator(model_dir)) {
    const std::string ext = entry.path().extension().string();
    if (entry.is_regular_file() && (ext == ".safetensors" || ext == ".pth")) {
      files.push_back(entry.path());
    }
  }
  std::sort(files.begin(), files.end());
  std::map<std::string, fs::path> file_of;
  for (const fs::path& file : files) {
    const std::string name = file.stem().string();
    if (IsBuiltin(name)) {
      return absl::InvalidArgumentError(absl::StrCat(
          file.string(), ": the name \"", name,
          "\" is reserved for the builtin extractor; rename the file"));
    }
    if (auto [it, inserted] = file_of.emplace(name, file); !inserted) {
      return absl::InvalidArgumentError(
          absl::StrCat(it->second.string(), " and ", file.string(),
                       " both give the model name \"", name, "\""));
    }
    TRANSEG_ASSIGN_OR_RETURN(vits[name], vit::VitModel::Load(file, {}));
  }
  return std::unique_ptr<ModelRegistry>(
      new ModelRegistry(std::move(builtin), std::move(vits)));
}

bool ModelRegistry::IsBuiltin(const std::string& name) {
  return name.empty() || name == kBuiltin;
}

absl::StatusOr<const vit::VitModel*> ModelRegistry::FindVit(
    const std::string& name) const {
  auto it = vits_.find(name);
  if (it == vits_.end()) {
    return absl::NotFoundError(
        absl::StrCat("no ViT model \"", name,
                     "\"; available: ", absl::StrJoin(Names(), ", ")));
  }
  return it->second.get();
}

std::vector<std::string> ModelRegistry::Names() const {
  std::vector<std::string> names = {kBuiltin};
  for (const auto& [name, model] : vits_) names.push_back(name);
  return names;
}

}  // namespace transeg::server
