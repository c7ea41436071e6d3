// File: core/vit/features_export.cc
#include "core/vit/features_export.h"

#include <vector>

#include "core/io/file.h"
#include "core/io/npy.h"
#include "core/util/status_macros.h"

namespace transeg::vit {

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

}  // namespace transeg::vit
