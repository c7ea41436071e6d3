// File: client/commands/local_selection.cc
#include "client/commands/local_selection.h"

#include <algorithm>
#include <fstream>
#include <memory>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "core/features/feature_extractor.h"
#include "core/io/image.h"
#include "core/io/npy.h"
#include "core/sde/depth_network.h"
#include "core/selection/descriptors.h"
#include "core/selection/propagation_keyframes.h"
#include "core/util/status_macros.h"
#include "nlohmann/json.hpp"

namespace transeg::client {
namespace {

using selection::CreateFrameDescriber;
using selection::DescribeFrames;
using selection::DescriptorKind;
using selection::DescriptorOptions;
using selection::FarthestPointSampling;
using selection::FpsOptions;
using selection::FrameDescriber;
using selection::Pick;
using selection::StandardisePerChannel;

absl::StatusOr<std::vector<std::filesystem::path>> ListFrames(
    const std::filesystem::path& dir) {
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) {
    return absl::NotFoundError(
        absl::StrCat("select: frames folder not found: ", dir.string()));
  }
  std::vector<std::filesystem::path> out;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    std::string ext = entry.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
    if (entry.is_regular_file() &&
        (ext == ".jpg" || ext == ".jpeg" || ext == ".png")) {
      out.push_back(entry.path());
    }
  }
  std::sort(out.begin(), out.end());
  if (out.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("select: no .jpg/.jpeg/.png frames in ", dir.string()));
  }
  return out;
}

// Form 2: descriptors of every frame, standardised per channel (Hoyer).
absl::StatusOr<nn::RowMatrix> DescribeFolder(
    const SelectCommandOptions& options) {
  TRANSEG_ASSIGN_OR_RETURN(std::vector<std::filesystem::path> paths,
                           ListFrames(options.frames));
  std::vector<cv::Mat> frames;
  for (const auto& p : paths) {
    TRANSEG_ASSIGN_OR_RETURN(cv::Mat image, io::ReadImageFile(p));
    frames.push_back(std::move(image));
  }
  std::unique_ptr<sde::DepthNetwork> depth;
  std::unique_ptr<features::FeatureExtractor> extractor;
  DescriptorOptions d;
  if (std::filesystem::path(options.model).extension() == ".json") {
    TRANSEG_ASSIGN_OR_RETURN(depth, sde::DepthNetwork::Load(options.model));
    d.kind = DescriptorKind::kDepthFeatures;
  } else {
    TRANSEG_ASSIGN_OR_RETURN(
        extractor, features::CreateFeatureExtractor(options.model, 1));
    d.kind = DescriptorKind::kGlobal;
  }
  TRANSEG_ASSIGN_OR_RETURN(
      std::unique_ptr<FrameDescriber> describer,
      CreateFrameDescriber(d, depth.get(), extractor.get()));
  TRANSEG_ASSIGN_OR_RETURN(
      nn::RowMatrix phi,
      DescribeFrames(*describer, frames, options.num_threads));
  TRANSEG_RETURN_IF_ERROR(
      StandardisePerChannel(describer->cells_per_channel(), &phi));
  return phi;
}

absl::StatusOr<nn::RowMatrix> ReadDescriptors(const std::filesystem::path& p) {
  TRANSEG_ASSIGN_OR_RETURN(io::Tensor t, io::ReadNpy(p));
  if (t.shape.size() != 2) {
    return absl::InvalidArgumentError(absl::StrCat(
        "select: ", p.string(), " must be a 2-D [N, d] array, it has ",
        t.shape.size(), " dimensions"));
  }
  return nn::RowMatrix(
      Eigen::Map<const nn::RowMatrix>(t.values.data(), t.shape[0], t.shape[1]));
}

// The K keyframes of least predicted propagation error, ascending, each
// scored with the predicted error of the set.
absl::StatusOr<std::vector<Pick>> PropagationPicks(
    const nn::RowMatrix& phi, const SelectCommandOptions& options) {
  if (options.budget > phi.rows()) {
    return absl::InvalidArgumentError(
        absl::StrCat("select: budget ", options.budget, " exceeds the ",
                     phi.rows(), " frames"));
  }
  selection::PropagationKeyframeOptions dp;
  dp.first_new = options.first.value_or(-1);
  TRANSEG_ASSIGN_OR_RETURN(
      const selection::PropagationKeyframes keys,
      selection::SelectPropagationKeyframes(phi, options.budget, dp));
  std::vector<Pick> picks;
  for (int k : keys.added) {
    picks.push_back({.index = k,
                     .diversity = 0.0,
                     .uncertainty = 0.0,
                     .score = keys.predicted_error.back()});
  }
  return picks;
}

}  // namespace

absl::StatusOr<SelectStrategy> ParseSelectStrategy(const std::string& text) {
  if (text == "propagation") return SelectStrategy::kPropagation;
  if (text == "diversity") return SelectStrategy::kDiversity;
  if (text == "diversity_uncertainty") {
    return SelectStrategy::kDiversityUncertainty;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("select: --strategy must be propagation, diversity or "
                   "diversity_uncertainty, got '",
                   text, "'"));
}

absl::StatusOr<std::vector<Pick>> RunSelectCommand(
    const SelectCommandOptions& options) {
  const bool form1 = !options.features.empty();
  const bool form2 = !options.model.empty() || !options.frames.empty();
  if (form1 == form2) {
    return absl::InvalidArgumentError(
        "select: give either --features FILE.npy or --model M --frames DIR");
  }
  if (form2 && (options.model.empty() || options.frames.empty())) {
    return absl::InvalidArgumentError(
        "select: --model and --frames go together");
  }
  if (options.json_out.empty()) {
    return absl::InvalidArgumentError("select: --json OUT is required");
  }
  nn::RowMatrix phi;
  std::vector<float> e;
  if (form1) {
    TRANSEG_ASSIGN_OR_RETURN(phi, ReadDescriptors(options.features));
    if (!options.uncertainty.empty()) {
      TRANSEG_ASSIGN_OR_RETURN(io::Tensor u, io::ReadNpy(options.uncertainty));
      if (u.shape.size() != 1) {
        return absl::InvalidArgumentError(
            absl::StrCat("select: ", options.uncertainty.string(),
                         " must be a 1-D [N] array"));
      }
      e = std::move(u.values);
    }
  } else {
    if (!options.uncertainty.empty()) {
      return absl::InvalidArgumentError(
          "select: --uncertainty goes with --features");
    }
    TRANSEG_ASSIGN_OR_RETURN(phi, DescribeFolder(options));
  }
  if (options.lambda > 0 && e.empty()) {
    return absl::InvalidArgumentError(
        "select: --lambda needs --uncertainty FILE.npy");
  }
  // The defaults are the CLI contract's (../shared/docs/cli-contract.md):
  // eq. 2, or eq. 3 with --uncertainty; the DP is asked for by name.
  const SelectStrategy strategy = options.strategy.value_or(
      e.empty() ? SelectStrategy::kDiversity
                : SelectStrategy::kDiversityUncertainty);
  if (strategy == SelectStrategy::kDiversityUncertainty && e.empty()) {
    return absl::InvalidArgumentError(
        "select: --strategy diversity_uncertainty needs --uncertainty "
        "FILE.npy");
  }
  if (strategy != SelectStrategy::kDiversityUncertainty && !e.empty()) {
    return absl::InvalidArgumentError(
        "select: --uncertainty and --lambda are eq. 3's: they go with "
        "--strategy diversity_uncertainty");
  }
  std::vector<Pick> picks;
  if (strategy == SelectStrategy::kPropagation) {
    TRANSEG_ASSIGN_OR_RETURN(picks, PropagationPicks(phi, options));
  } else {
    FpsOptions fps;
    fps.first = options.first.value_or(0);
    fps.lambda = options.lambda;
    fps.num_threads = options.num_threads;
    TRANSEG_ASSIGN_OR_RETURN(
        picks, FarthestPointSampling(phi, e, options.budget, fps));
  }
  nlohmann::json out;
  out["picks"] = nlohmann::json::array();
  out["scores"] = nlohmann::json::array();
  for (const Pick& p : picks) {
    out["picks"].push_back(p.index);
    out["scores"].push_back(p.score);
  }
  std::ofstream file(options.json_out, std::ios::trunc);
  file << out.dump(2) << "\n";
  if (!file.good()) {
    return absl::InternalError(
        absl::StrCat("select: cannot write ", options.json_out.string()));
  }
  return picks;
}

}  // namespace transeg::client
