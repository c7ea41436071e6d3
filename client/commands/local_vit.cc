// File: client/commands/local_vit.cc
#include "client/commands/local_vit.h"

#include <memory>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "core/io/image.h"
#include "core/util/status_macros.h"

namespace transeg::client {

absl::Status ParseResizeArgument(absl::string_view text,
                                 vit::FeaturesOptions* options) {
  const std::vector<std::string> parts = absl::StrSplit(text, 'x');
  int h = 0, w = 0;
  if (parts.size() != 2 || !absl::SimpleAtoi(parts[0], &h) ||
      !absl::SimpleAtoi(parts[1], &w) || h <= 0 || w <= 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--resize expects HxW with positive integers, got \"", text, "\""));
  }
  options->resize_height = h;
  options->resize_width = w;
  return absl::OkStatus();
}

absl::Status RunOnImageFile(
    const std::filesystem::path& model_path,
    const std::filesystem::path& image_path,
    const std::function<absl::Status(const vit::VitModel&, const cv::Mat&)>&
        write) {
  TRANSEG_ASSIGN_OR_RETURN(
      std::unique_ptr<vit::VitModel> model,
      vit::VitModel::Load(model_path, vit::VitLoadOptions()));
  TRANSEG_ASSIGN_OR_RETURN(cv::Mat image, io::ReadImageFile(image_path));
  absl::Status status = write(*model, image);
  if (!status.ok()) {
    return absl::Status(status.code(), absl::StrCat(image_path.string(), ": ",
                                                    status.message()));
  }
  return absl::OkStatus();
}

absl::Status RunFeaturesCommand(const std::filesystem::path& model_path,
                                const std::filesystem::path& image_path,
                                const std::filesystem::path& out_dir,
                                const vit::FeaturesOptions& options) {
  return RunOnImageFile(model_path, image_path,
                        [&](const vit::VitModel& model, const cv::Mat& image) {
                          return vit::WriteFeatures(model, image, options,
                                                    out_dir);
                        });
}

absl::Status RunAttentionCommand(const std::filesystem::path& model_path,
                                 const std::filesystem::path& image_path,
                                 const std::filesystem::path& out_dir,
                                 const vit::AttentionMapsOptions& options) {
  return RunOnImageFile(model_path, image_path,
                        [&](const vit::VitModel& model, const cv::Mat& image) {
                          return vit::WriteAttentionMaps(model, image, options,
                                                         out_dir);
                        });
}

}  // namespace transeg::client
