// File: core/vit/features_export.h
//
// The contract of `transeg features` (../shared/docs/cli-contract.md): run
// the ViT on one image and write its features as .npy files, so the CLI (and
// the ExtractFeatures RPC's tests) are a thin call into core.
#ifndef TRANSEG_CORE_VIT_FEATURES_EXPORT_H_
#define TRANSEG_CORE_VIT_FEATURES_EXPORT_H_

#include <filesystem>
#include <functional>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/vit/vit_model.h"
#include "opencv2/core.hpp"

namespace transeg::vit {

struct FeaturesOptions {
  // --attention: also write attention.npy.
  bool attention = false;
  // --resize HxW (bilinear); 0 x 0 uses the image at its own size, cropped
  // to a multiple of the patch.
  int resize_height = 0;
  // Width for --resize.
  int resize_width = 0;
  // Threads for the forward pass.
  int num_threads = 1;
};

// Parses the --resize argument "HxW" (e.g. "480x832") into options.
// Errors: INVALID_ARGUMENT unless it is two positive integers joined by 'x'.
absl::Status ParseResizeArgument(absl::string_view text,
                                 FeaturesOptions* options);

// The forward options of `transeg features`: ImageNet normalisation, the
// optional bilinear resize, options.attention and options.num_threads.
ForwardOptions FeaturesForwardOptions(const FeaturesOptions& options);

// Runs `model` on `bgr_image` (8-bit, 3 channels, BGR as io::DecodeImage
// returns) with ImageNet normalisation and writes into `out_dir` (created if
// missing): patch_tokens.npy float32 [h*w, D], cls_token.npy float32 [D],
// for a model with R registers register_tokens.npy float32 [R, D], and with
// options.attention attention.npy float32 [heads, T, T] over the T = 1+R+h*w
// tokens [CLS, registers, patches].
// Errors: those of VitModel::Forward; INTERNAL when a file or the directory
// cannot be written.
absl::Status WriteFeatures(const VitModel& model, const cv::Mat& bgr_image,
                           const FeaturesOptions& options,
                           const std::filesystem::path& out_dir);

// A command on one image file: VitModel::Load(model_path),
// io::ReadImageFile(image_path), then `write`.
// Errors: those of the three steps, each naming its file.
absl::Status RunOnImageFile(
    const std::filesystem::path& model_path,
    const std::filesystem::path& image_path,
    const std::function<absl::Status(const VitModel&, const cv::Mat&)>& write);

// The whole command: RunOnImageFile with WriteFeatures.
absl::Status RunFeaturesCommand(const std::filesystem::path& model_path,
                                const std::filesystem::path& image_path,
                                const std::filesystem::path& out_dir,
                                const FeaturesOptions& options);

}  // namespace transeg::vit

#endif  // TRANSEG_CORE_VIT_FEATURES_EXPORT_H_
