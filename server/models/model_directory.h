// File: server/models/model_directory.h
//
// The models a server offers. ServedModels is one immutable snapshot of them:
// "builtin" (or ""), the weight-free extractor (core/features), always
// there, plus the models of the model directory, each at one version: DINO
// ViTs (core/vit, kind "vit") and self-supervised depth networks (core/sde,
// kind "sde"). A ModelCatalog (server/models/model_catalog.h) owns the current
// snapshot and swaps in new ones when versions change; every request works
// on the snapshot it started with.
//
// Model directory layout (docs/model-formats.md, "Model directory"):
//   <dir>/<name>.safetensors | <dir>/<name>.pth    unversioned model <name>
//   <dir>/<name>/<version>/<weights>.safetensors|.pth  version <version>
//   <dir>/<name>/<version>/model.json   optional for a ViT: {"kind": "vit",
//                                       "patch": 8}; checked against the
//                                       weights; "interpolate_offset" (a
//                                       number in [0, 1)) and
//                                       "interpolate_antialias" (a bool)
//                                       override what the weights imply
//                                       for the position-embedding
//                                       interpolation (docs/vit.md)
//   <dir>/<name>/<version>/model.json   {"kind": "sde"}: the version is a
//   <dir>/<name>/<version>/sde.json     depth network, sde.json its
//                                       DepthNetworkConfig (naming the ONNX
//                                       file, relative to the folder)
//   <dir>/<name>/ACTIVE                 optional: the version to serve;
//                                       default the highest (numeric
//                                       versions compare as numbers)
// Results name the model as its label: "<name>@<version>", or "<name>" for
// an unversioned file, or "builtin".
#ifndef TRANSEG_SERVER_MODELS_MODEL_DIRECTORY_H_
#define TRANSEG_SERVER_MODELS_MODEL_DIRECTORY_H_

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/features/builtin_feature_extractor.h"
#include "core/sde/depth_network.h"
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

// One self-supervised depth network at one version, as a snapshot serves
// it.
struct ServedSde {
  std::string name;
  std::string version;
  // "<name>@<version>": what results name.
  std::string label;
  // The DepthNetworkConfig JSON (sde.json).
  std::filesystem::path file;
  // Shared between snapshots that serve the same version.
  std::shared_ptr<const sde::DepthNetwork> network;
};

// What a model name is.
enum class ModelKind { kVit, kSde };

// "vit" or "sde", as model.json and ListModels spell it.
const char* ModelKindName(ModelKind kind);

// Where the active version of one model lives, from a directory scan.
struct ModelSource {
  std::string name;
  std::string version;
  // The weights of a ViT; the sde.json of a depth network.
  std::filesystem::path file;
  // The patch size model.json declares; 0 when absent.
  int declared_patch = 0;
  // How a ViT's weights load: model.json's interpolate_offset and
  // interpolate_antialias, when stated.
  vit::VitLoadOptions load;
  ModelKind kind = ModelKind::kVit;
};

// Scans `model_dir` for the active version of every model (see the file
// comment). An empty path gives no models.
// Errors: NOT_FOUND when `model_dir` is not a directory; INVALID_ARGUMENT
// (the path named) for a model called "builtin", two files giving one
// name, a ViT version folder without exactly one weights file, an sde
// version folder without sde.json, an ACTIVE file naming a missing
// version, or a model.json that does not parse, has a kind other than
// "vit" and "sde", an interpolate_offset that is no number in [0, 1), an
// interpolate_antialias that is no bool, or either on an sde model.
absl::StatusOr<std::vector<ModelSource>> ScanModelDirectory(
    const std::filesystem::path& model_dir);

// Loads the weights of `source` with its load options (model.json's
// interpolation settings) and checks them on a self-check image: the
// forward pass must succeed, give the declared patch size and only finite
// values. Errors: those of VitModel::Load (the file named; INVALID_ARGUMENT
// for interpolation settings CheckInterpolationSettings refuses), and
// FAILED_PRECONDITION naming the file for a failed self-check.
absl::StatusOr<std::shared_ptr<const vit::VitModel>> LoadAndCheck(
    const ModelSource& source);

// Loads the depth network of an sde `source` (DepthNetwork::Load of its
// sde.json) and checks it on a colour ramp at the configured input size:
// the forward pass must succeed and give finite decoder features of at
// least 4 x 8 cells (the DEPTH descriptor's grid) and a finite one-channel
// disparity at the configured input size.
// Errors: FAILED_PRECONDITION naming the file (sde.json, or the ONNX file
// when that is what fails to load) for a failed load or self-check.
absl::StatusOr<std::shared_ptr<const sde::DepthNetwork>> LoadAndCheckDepth(
    const ModelSource& source);

// `source` served by `model`, with its label.
ServedVit MakeServedVit(const ModelSource& source,
                        std::shared_ptr<const vit::VitModel> model);
ServedSde MakeServedSde(const ModelSource& source,
                        std::shared_ptr<const sde::DepthNetwork> network);

// Immutable; safe to share between threads.
class ServedModels {
 public:
  // The name of the weight-free extractor.
  static constexpr char kBuiltin[] = "builtin";

  // A snapshot of `vits` and `sdes` (keyed by name; a name is in one map
  // at most). `loading` marks the snapshot a server serves before its first
  // load has finished: FindVit and FindSde then answer UNAVAILABLE instead
  // of NOT_FOUND.
  static absl::StatusOr<std::shared_ptr<const ServedModels>> Create(
      std::map<std::string, ServedVit> vits,
      std::map<std::string, ServedSde> sdes = {}, bool loading = false);

  // True for "builtin" and "".
  static bool IsBuiltin(const std::string& name);

  // The ViT named `name`. Lives as long as the registry.
  // Errors: NOT_FOUND naming `name` and listing Names() (also for the
  // builtin extractor, which is no ViT: check IsBuiltin first);
  // INVALID_ARGUMENT naming `name` and its kind when it is an sde model;
  // UNAVAILABLE while the server is still loading its models.
  absl::StatusOr<const ServedVit*> FindVit(const std::string& name) const;

  // The sde model named `name`. Lives as long as the registry.
  // Errors: NOT_FOUND naming `name` and listing SdeNames();
  // INVALID_ARGUMENT naming `name` and its kind when it is a ViT or the
  // builtin extractor; UNAVAILABLE while the server is still loading.
  absl::StatusOr<const ServedSde*> FindSde(const std::string& name) const;

  // The builtin extractor (default options).
  const features::BuiltinFeatureExtractor& builtin() const { return *builtin_; }

  // "builtin" followed by the ViT names in ascending order.
  std::vector<std::string> Names() const;
  // The sde model names in ascending order.
  std::vector<std::string> SdeNames() const;
  // True for the snapshot served before the first load has finished.
  bool loading() const { return loading_; }

  const std::map<std::string, ServedVit>& vits() const { return vits_; }
  const std::map<std::string, ServedSde>& sdes() const { return sdes_; }

 private:
  ServedModels(std::shared_ptr<const features::BuiltinFeatureExtractor> builtin,
               std::map<std::string, ServedVit> vits,
               std::map<std::string, ServedSde> sdes, bool loading)
      : builtin_(std::move(builtin)),
        vits_(std::move(vits)),
        sdes_(std::move(sdes)),
        loading_(loading) {}

  // UNAVAILABLE while loading, else NOT_FOUND; `what` names the kind
  // looked for, `available` the names that would have been found.
  absl::Status Missing(const std::string& name, const std::string& what,
                       const std::vector<std::string>& available) const;

  std::shared_ptr<const features::BuiltinFeatureExtractor> builtin_;
  std::map<std::string, ServedVit> vits_;
  std::map<std::string, ServedSde> sdes_;
  bool loading_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_MODELS_MODEL_DIRECTORY_H_
