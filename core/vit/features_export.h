// File: core/vit/features_export.h
//
// A ViT's features of one image as .npy files, the layout `transeg
// features` writes (../shared/docs/cli-contract.md; the command itself is
// client/commands/local_vit.h), and the forward options it runs with, which
// the ExtractFeatures RPC and the attention maps share.
#ifndef TRANSEG_CORE_VIT_FEATURES_EXPORT_H_
#define TRANSEG_CORE_VIT_FEATURES_EXPORT_H_

#include <filesystem>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/vit/vit_model.h"
#include "opencv2/core.hpp"

namespace transeg::vit {

struct FeaturesOptions {
  // Also write attention.npy (--attention).
  bool attention = false;
  // Resize bilinearly to resize_height x resize_width first (--resize HxW);
  // 0 x 0 uses the image at its own size, cropped to a multiple of the
  // patch.
  int resize_height = 0;
  int resize_width = 0;
  // Threads for the forward pass.
  int num_threads = 1;
};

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

}  // namespace transeg::vit

#endif  // TRANSEG_CORE_VIT_FEATURES_EXPORT_H_
