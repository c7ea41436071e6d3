// File: server/model_registry.h
//
// The models a server offers. A ModelRegistry is one immutable snapshot:
// "builtin" (or ""), the weight-free extractor (core/features), always
// there, plus the DINO ViTs (core/vit) of the model directory, each at one
// version. A ModelCatalog (server/model_catalog.h) owns the current
// snapshot and swaps in new ones when versions change; every request works
// on the snapshot it started with.
//
// Model directory layout (docs/model-formats.md, "Model directory"):
//   <dir>/<name>.safetensors | <dir>/<name>.pth    unversioned model <name>
//   <dir>/<name>/<version>/<weights>.safetensors|.pth  version <version>
//   <dir>/<name>/<version>/model.json   optional: {"kind": "vit",
//                                       "patch": 8}; checked against the
//                                       weights
//   <dir>/<name>/ACTIVE                 optional: the version to serve;
//                                       default the highest (numeric
//                                       versions compare as numbers)
// Results name the model as its label: "<name>@<version>", or "<name>" for
// an unversioned file, or "builtin".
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

// One ViT at one version, as a snapshot serves it.
struct ServedVit {
  std::string name;
  // Empty for an unversioned <dir>/<name>.<ext> file.
  std::string version;
  // "<name>@<version>" or "<name>": what results name.
  std::string label;
  std::filesystem::path file;
  // Shared between snapshots that serve the same version.
  std::shared_ptr<const vit::VitModel> model;
};

// Where the active version of one model lives, from a directory scan.
struct ModelSource {
  std::string name;
  std::string version;
  std::filesystem::path file;
  // The patch size model.json declares; 0 when absent.
  int declared_patch = 0;
};

// Scans `model_dir` for the active version of every model (see the file
// comment). An empty path gives no models.
// Errors: NOT_FOUND when `model_dir` is not a directory; INVALID_ARGUMENT
// (the path named) for a model called "builtin", two files giving one
// name, a version folder without exactly one weights file, an ACTIVE file
// naming a missing version, or a model.json that does not parse or has a
// kind other than "vit".
absl::StatusOr<std::vector<ModelSource>> ScanModelDirectory(
    const std::filesystem::path& model_dir);

// Loads the weights of `source` and checks them on a self-check image: the
// forward pass must succeed, give the declared patch size and only finite
// values. Errors: those of VitModel::Load (the file named), and
// FAILED_PRECONDITION naming the file for a failed self-check.
absl::StatusOr<std::shared_ptr<const vit::VitModel>> LoadAndCheck(
    const ModelSource& source);

// `source` served by `model`, with its label.
ServedVit MakeServedVit(const ModelSource& source,
                        std::shared_ptr<const vit::VitModel> model);

// Immutable; safe to share between threads.
class ModelRegistry {
 public:
  // The name of the weight-free extractor.
  static constexpr char kBuiltin[] = "builtin";

  // A snapshot of `vits` (keyed by name). `loading` marks the snapshot a
  // server serves before its first load has finished: FindVit then answers
  // UNAVAILABLE instead of NOT_FOUND.
  static absl::StatusOr<std::shared_ptr<const ModelRegistry>> Create(
      std::map<std::string, ServedVit> vits, bool loading = false);

  // ScanModelDirectory + LoadAndCheck of every model: the synchronous load.
  // Errors: those of both.
  static absl::StatusOr<std::shared_ptr<const ModelRegistry>> Load(
      const std::filesystem::path& model_dir);

  // True for "builtin" and "".
  static bool IsBuiltin(const std::string& name);

  // The ViT named `name`. Lives as long as the registry.
  // Errors: NOT_FOUND naming `name` and listing Names() (also for the
  // builtin extractor, which is no ViT: check IsBuiltin first);
  // UNAVAILABLE while the server is still loading its models.
  absl::StatusOr<const ServedVit*> FindVit(const std::string& name) const;

  // The builtin extractor (default options).
  const features::BuiltinFeatureExtractor& builtin() const { return *builtin_; }

  // "builtin" followed by the ViT names in ascending order.
  std::vector<std::string> Names() const;

  const std::map<std::string, ServedVit>& vits() const { return vits_; }

 private:
  ModelRegistry(
      std::shared_ptr<const features::BuiltinFeatureExtractor> builtin,
      std::map<std::string, ServedVit> vits, bool loading)
      : builtin_(std::move(builtin)),
        vits_(std::move(vits)),
        loading_(loading) {}

  std::shared_ptr<const features::BuiltinFeatureExtractor> builtin_;
  std::map<std::string, ServedVit> vits_;
  bool loading_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_MODEL_REGISTRY_H_
