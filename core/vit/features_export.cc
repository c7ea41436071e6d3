// File: core/vit/features_export.cc
#include "core/vit/features_export.h"

#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "core/io/file.h"
#include "core/io/image.h"
#include "core/io/npy.h"
#include "core/util/status_macros.h"

namespace transeg::vit {

absl::Status ParseResizeArgument(absl::string_view text,
                                 FeaturesOptions* options) {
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

ForwardOptions FeaturesForwardOptions(const FeaturesOptions& options) {
  ForwardOptions forward;
  forward.attention = options.attention;
  forward.num_threads = options.num_threads;
  if (options.resize_height > 0 || options.resize_width > 0) {
    forward.preprocess.resize = ResizePolicy::kBilinear;
    forward.preprocess.height = options.resize_height;
    forward.preprocess.width = options.resize_width;
  }
  return forward;
}

absl::Status WriteFeatures(const VitModel& model, const cv::Mat& bgr_image,
                           const FeaturesOptions& options,
                           const std::filesystem::path& out_dir) {
  TRANSEG_ASSIGN_OR_RETURN(
      VitOutput out, model.Forward(bgr_image, FeaturesForwardOptions(options)));
  TRANSEG_RETURN_IF_ERROR(io::CreateDirectories(out_dir));
  TRANSEG_RETURN_IF_ERROR(
      io::WriteNpy(out_dir / "patch_tokens.npy",
                   {out.patch_tokens.rows(), out.patch_tokens.cols()},
                   out.patch_tokens.data()));
  TRANSEG_RETURN_IF_ERROR(io::WriteNpy(
      out_dir / "cls_token.npy", {out.cls_token.size()}, out.cls_token.data()));
  if (out.register_tokens.rows() > 0) {
    TRANSEG_RETURN_IF_ERROR(
        io::WriteNpy(out_dir / "register_tokens.npy",
                     {out.register_tokens.rows(), out.register_tokens.cols()},
                     out.register_tokens.data()));
  }
  if (out.attention) {
    const AttentionMaps& a = *out.attention;
    TRANSEG_RETURN_IF_ERROR(io::WriteNpy(
        out_dir / "attention.npy", {a.num_heads, a.num_tokens, a.num_tokens},
        a.values.data()));
  }
  return absl::OkStatus();
}

absl::Status RunOnImageFile(
    const std::filesystem::path& model_path,
    const std::filesystem::path& image_path,
    const std::function<absl::Status(const VitModel&, const cv::Mat&)>& write) {
  TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<VitModel> model,
                           VitModel::Load(model_path, VitLoadOptions()));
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
                                const FeaturesOptions& options) {
  return RunOnImageFile(model_path, image_path,
                        [&](const VitModel& model, const cv::Mat& image) {
                          return WriteFeatures(model, image, options, out_dir);
                        });
}

}  // namespace transeg::vit
