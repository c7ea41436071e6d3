#include "server/models/model_directory.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <system_error>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/util/status_macros.h"
#include "nlohmann/json.hpp"
#include "opencv2/core.hpp"

namespace transeg::server {
namespace {

namespace fs = std::filesystem;

bool IsWeightsFile(const fs::directory_entry& entry) {
  const std::string ext = entry.path().extension().string();
  return entry.is_regular_file() && (ext == ".safetensors" || ext == ".pth");
}

bool AllDigits(const std::string& s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](char c) {
    return absl::ascii_isdigit(static_cast<unsigned char>(c));
  });
}

// Version order: numbers as numbers (2 < 10), below any other name, which
// compare as text.
bool VersionLess(const std::string& a, const std::string& b) {
  const bool na = AllDigits(a), nb = AllDigits(b);
  if (na != nb) return na;
  if (na) {
    const std::string ta =
        a.substr(std::min(a.find_first_not_of('0'), a.size() - 1));
    const std::string tb =
        b.substr(std::min(b.find_first_not_of('0'), b.size() - 1));
    if (ta.size() != tb.size()) return ta.size() < tb.size();
    return ta < tb;
  }
  return a < b;
}

std::string ReadSmallFile(const fs::path& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// model.json's optional "interpolate_offset" and "interpolate_antialias"
// into source.load (ViTs only).
absl::Status ReadInterpolationSettings(const nlohmann::json& json,
                                       const fs::path& config,
                                       ModelSource& source) {
  for (const char* key : {"interpolate_offset", "interpolate_antialias"}) {
    if (json.contains(key) && source.kind != ModelKind::kVit) {
      return absl::InvalidArgumentError(
          absl::StrCat(config.string(), ": \"", key,
                       "\" applies to ViT models only, not kind \"",
                       ModelKindName(source.kind), "\""));
    }
  }
  if (json.contains("interpolate_offset")) {
    const nlohmann::json& offset = json["interpolate_offset"];
    if (!offset.is_number() ||
        !(offset.get<double>() >= 0.0 && offset.get<double>() < 1.0)) {
      return absl::InvalidArgumentError(
          absl::StrCat(config.string(),
                       ": \"interpolate_offset\" must be a "
                       "number in [0, 1), not ",
                       offset.dump()));
    }
    source.load.interpolate_offset = offset.get<double>();
  }
  if (json.contains("interpolate_antialias")) {
    const nlohmann::json& antialias = json["interpolate_antialias"];
    if (!antialias.is_boolean()) {
      return absl::InvalidArgumentError(
          absl::StrCat(config.string(),
                       ": \"interpolate_antialias\" must "
                       "be true or false, not ",
                       antialias.dump()));
    }
    source.load.interpolate_antialias = antialias.get<bool>();
  }
  return absl::OkStatus();
}

// The active version folder of <dir>/<name>/ as a source.
absl::StatusOr<ModelSource> VersionedSource(const fs::path& folder) {
  const std::string name = folder.filename().string();
  std::vector<std::string> versions;
  for (const fs::directory_entry& entry : fs::directory_iterator(folder)) {
    if (entry.is_directory())
      versions.push_back(entry.path().filename().string());
  }
  if (versions.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(folder.string(), ": no version folder"));
  }
  std::sort(versions.begin(), versions.end(), VersionLess);
  std::string active = versions.back();
  if (const fs::path marker = folder / "ACTIVE"; fs::exists(marker)) {
    active = std::string(absl::StripAsciiWhitespace(ReadSmallFile(marker)));
    if (std::find(versions.begin(), versions.end(), active) == versions.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat(marker.string(), " names version \"", active,
                       "\", which has no folder; versions: ",
                       absl::StrJoin(versions, ", ")));
    }
  }
  const fs::path version_dir = folder / active;
  ModelSource source{.name = name,
                     .version = active,
                     .file = fs::path(),
                     .declared_patch = 0,
                     .load = {},
                     .kind = ModelKind::kVit};
  if (const fs::path config = version_dir / "model.json"; fs::exists(config)) {
    const nlohmann::json json =
        nlohmann::json::parse(ReadSmallFile(config), nullptr, false);
    if (json.is_discarded() || !json.is_object()) {
      return absl::InvalidArgumentError(
          absl::StrCat(config.string(), " is not a JSON object"));
    }
    const std::string kind = json.value("kind", "vit");
    if (kind == ModelKindName(ModelKind::kSde)) {
      source.kind = ModelKind::kSde;
    } else if (kind != ModelKindName(ModelKind::kVit)) {
      return absl::InvalidArgumentError(absl::StrCat(
          config.string(), ": kind \"", kind,
          "\" is not served (the server serves kinds \"vit\" and \"sde\")"));
    }
    if (json.contains("patch")) {
      if (!json["patch"].is_number_integer() || json["patch"].get<int>() < 1) {
        return absl::InvalidArgumentError(absl::StrCat(
            config.string(), ": \"patch\" must be an integer >= 1"));
      }
      source.declared_patch = json["patch"].get<int>();
    }
    TRANSEG_RETURN_IF_ERROR(ReadInterpolationSettings(json, config, source));
  }
  if (source.kind == ModelKind::kSde) {
    source.file = version_dir / "sde.json";
    if (!fs::is_regular_file(source.file)) {
      return absl::InvalidArgumentError(
          absl::StrCat(version_dir.string(),
                       " is an sde version (model.json) without sde.json, "
                       "its depth network config"));
    }
    return source;
  }
  std::vector<fs::path> weights;
  for (const fs::directory_entry& entry : fs::directory_iterator(version_dir)) {
    if (IsWeightsFile(entry)) weights.push_back(entry.path());
  }
  if (weights.size() != 1) {
    return absl::InvalidArgumentError(
        absl::StrCat(version_dir.string(), " holds ", weights.size(),
                     " weight files (.safetensors/.pth); a version holds one"));
  }
  source.file = weights.front();
  return source;
}

// A deterministic colour ramp, `width` x `height`: every patch or
// receptive field sees a different input, so NaN or Inf anywhere in the
// weights reaches the output.
cv::Mat RampImage(int width, int height) {
  cv::Mat image(height, width, CV_8UC3);
  for (int y = 0; y < image.rows; ++y) {
    for (int x = 0; x < image.cols; ++x) {
      image.at<cv::Vec3b>(y, x) =
          cv::Vec3b(static_cast<uchar>(7 * x), static_cast<uchar>(11 * y),
                    static_cast<uchar>(5 * (x + y)));
    }
  }
  return image;
}

std::string Label(const ModelSource& source) {
  return source.version.empty()
             ? source.name
             : absl::StrCat(source.name, "@", source.version);
}

// The refusal of a version that loaded but fails its self-check.
absl::Status SelfCheckRefusal(const ModelSource& source,
                              const std::string& why) {
  return absl::FailedPreconditionError(absl::StrCat(
      source.file.string(), ": self-check failed, not served: ", why));
}

}  // namespace

absl::StatusOr<std::vector<ModelSource>> ScanModelDirectory(
    const fs::path& model_dir) {
  std::vector<ModelSource> sources;
  if (model_dir.empty()) return sources;
  std::error_code error;
  if (!fs::is_directory(model_dir, error)) {
    return absl::NotFoundError(absl::StrCat(
        "model directory ", model_dir.string(), " does not exist"));
  }
  // Sorted, so that the path named in a duplicate-name error is stable.
  std::vector<fs::directory_entry> entries{fs::directory_iterator(model_dir),
                                           fs::directory_iterator()};
  std::sort(entries.begin(), entries.end());
  std::map<std::string, fs::path> path_of;
  for (const fs::directory_entry& entry : entries) {
    ModelSource source;
    if (entry.is_directory()) {
      TRANSEG_ASSIGN_OR_RETURN(source, VersionedSource(entry.path()));
    } else if (IsWeightsFile(entry)) {
      source = {.name = entry.path().stem().string(),
                .version = "",
                .file = entry.path(),
                .declared_patch = 0,
                .load = {},
                .kind = ModelKind::kVit};
    } else {
      continue;
    }
    if (ServedModels::IsBuiltin(source.name)) {
      return absl::InvalidArgumentError(
          absl::StrCat(entry.path().string(), ": the name \"", source.name,
                       "\" is reserved for the builtin extractor; rename it"));
    }
    if (auto [it, inserted] = path_of.emplace(source.name, entry.path());
        !inserted) {
      return absl::InvalidArgumentError(
          absl::StrCat(it->second.string(), " and ", entry.path().string(),
                       " both give the model name \"", source.name, "\""));
    }
    sources.push_back(std::move(source));
  }
  return sources;
}

absl::StatusOr<std::shared_ptr<const vit::VitModel>> LoadAndCheck(
    const ModelSource& source) {
  TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<vit::VitModel> model,
                           vit::VitModel::Load(source.file, source.load));
  const vit::VitConfig& config = model->config();
  auto refused = [&source](const std::string& why) {
    return SelfCheckRefusal(source, why);
  };
  if (source.declared_patch != 0 &&
      source.declared_patch != config.patch_size) {
    return refused(absl::StrCat("model.json declares patch ",
                                source.declared_patch, ", the weights have ",
                                config.patch_size));
  }
  // 4 x 3 patches.
  const cv::Mat image = RampImage(4 * config.patch_size, 3 * config.patch_size);
  absl::StatusOr<vit::VitOutput> out = model->Forward(image, {});
  if (!out.ok()) return refused(std::string(out.status().message()));
  if (out->grid_h != 3 || out->grid_w != 4 ||
      out->patch_tokens.cols() != config.embed_dim) {
    return refused("the forward pass gave an unexpected shape");
  }
  if (!out->patch_tokens.allFinite() || !out->cls_token.allFinite()) {
    return refused("the forward pass gave non-finite values");
  }
  return std::shared_ptr<const vit::VitModel>(std::move(model));
}

absl::StatusOr<std::shared_ptr<const sde::DepthNetwork>> LoadAndCheckDepth(
    const ModelSource& source) {
  auto refused = [&source](const std::string& why) {
    return SelfCheckRefusal(source, why);
  };
  // DepthNetwork's own errors name the ONNX file (or sde.json for a bad
  // config); both are kept in the message.
  absl::StatusOr<std::unique_ptr<sde::DepthNetwork>> loaded =
      sde::DepthNetwork::Load(source.file);
  if (!loaded.ok()) return refused(std::string(loaded.status().message()));
  std::unique_ptr<sde::DepthNetwork> network = *std::move(loaded);
  const sde::DepthNetworkConfig& config = network->config();
  absl::StatusOr<sde::DepthOutput> out =
      network->Run(RampImage(config.input_width, config.input_height));
  if (!out.ok()) return refused(std::string(out.status().message()));
  // The DEPTH descriptor pools the features to 4 x 8 cells (Hoyer).
  if (out->channels < 1 || out->height < 4 || out->width < 8) {
    return refused(absl::StrCat("decoder features \"", config.feature_output,
                                "\" are ", out->channels, " x ", out->height,
                                " x ", out->width,
                                "; the descriptor needs at least 4 x 8 cells"));
  }
  if (out->disparity.type() != CV_32FC1 ||
      out->disparity.rows != config.input_height ||
      out->disparity.cols != config.input_width) {
    return refused(absl::StrCat(
        "disparity \"", config.disparity_output, "\" is ", out->disparity.cols,
        " x ", out->disparity.rows, " with ", out->disparity.channels(),
        " channel(s), not one channel at the input "
        "size ",
        config.input_width, " x ", config.input_height));
  }
  const bool finite_features =
      std::all_of(out->features.begin(), out->features.end(),
                  [](float v) { return std::isfinite(v); });
  if (!finite_features || !cv::checkRange(out->disparity)) {
    return refused("the forward pass gave non-finite values");
  }
  return std::shared_ptr<const sde::DepthNetwork>(std::move(network));
}

const char* ModelKindName(ModelKind kind) {
  return kind == ModelKind::kSde ? "sde" : "vit";
}

ServedVit MakeServedVit(const ModelSource& source,
                        std::shared_ptr<const vit::VitModel> model) {
  return {.name = source.name,
          .version = source.version,
          .label = Label(source),
          .file = source.file,
          .model = std::move(model)};
}

ServedSde MakeServedSde(const ModelSource& source,
                        std::shared_ptr<const sde::DepthNetwork> network) {
  return {.name = source.name,
          .version = source.version,
          .label = Label(source),
          .file = source.file,
          .network = std::move(network)};
}

absl::StatusOr<std::shared_ptr<const ServedModels>> ServedModels::Create(
    std::map<std::string, ServedVit> vits,
    std::map<std::string, ServedSde> sdes, bool loading) {
  TRANSEG_ASSIGN_OR_RETURN(
      std::unique_ptr<features::BuiltinFeatureExtractor> builtin,
      features::BuiltinFeatureExtractor::Create());
  return std::shared_ptr<const ServedModels>(new ServedModels(
      std::move(builtin), std::move(vits), std::move(sdes), loading));
}

bool ServedModels::IsBuiltin(const std::string& name) {
  return name.empty() || name == kBuiltin;
}

absl::Status ServedModels::Missing(
    const std::string& name, const std::string& what,
    const std::vector<std::string>& available) const {
  if (loading_) {
    return absl::UnavailableError(absl::StrCat(
        "the server is still loading its models; retry \"", name, "\" later"));
  }
  return absl::NotFoundError(absl::StrCat(
      "no ", what, " model \"", name, "\"; available: ",
      available.empty() ? "none" : absl::StrJoin(available, ", ")));
}

absl::StatusOr<const ServedVit*> ServedModels::FindVit(
    const std::string& name) const {
  auto it = vits_.find(name);
  if (it != vits_.end()) return &it->second;
  if (sdes_.count(name)) {
    std::vector<std::string> vits;
    for (const auto& [vit_name, vit] : vits_) vits.push_back(vit_name);
    return absl::InvalidArgumentError(absl::StrCat(
        "model \"", name,
        "\" is of kind \"sde\" (a depth network), not a ViT; ViTs: ",
        vits.empty() ? "none" : absl::StrJoin(vits, ", ")));
  }
  return Missing(name, "ViT", Names());
}

absl::StatusOr<const ServedSde*> ServedModels::FindSde(
    const std::string& name) const {
  auto it = sdes_.find(name);
  if (it != sdes_.end()) return &it->second;
  if (IsBuiltin(name) || vits_.count(name)) {
    const std::string available =
        SdeNames().empty() ? "none" : absl::StrJoin(SdeNames(), ", ");
    return absl::InvalidArgumentError(absl::StrCat(
        "model \"", name, "\" is of kind \"",
        IsBuiltin(name) ? "builtin" : "vit",
        "\", not a depth network (kind \"sde\"); sde models: ", available));
  }
  return Missing(name, "sde", SdeNames());
}

std::vector<std::string> ServedModels::Names() const {
  std::vector<std::string> names = {kBuiltin};
  for (const auto& [name, model] : vits_) names.push_back(name);
  return names;
}

std::vector<std::string> ServedModels::SdeNames() const {
  std::vector<std::string> names;
  for (const auto& [name, model] : sdes_) names.push_back(name);
  return names;
}

}  // namespace transeg::server
