// File: client/commands/local_vit.h
//
// The bodies of the commands that run a local ViT weight file on one image
// file (../shared/docs/cli-contract.md): `transeg features` (the .npy files
// of core/vit/features_export.h) and `transeg attention` (the maps of
// core/vit/attention_maps.h). features_command.cc and attention_command.cc
// read their flags; --server is not needed.
#ifndef TRANSEG_CLIENT_COMMANDS_LOCAL_VIT_H_
#define TRANSEG_CLIENT_COMMANDS_LOCAL_VIT_H_

#include <filesystem>
#include <functional>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "core/vit/attention_maps.h"
#include "core/vit/features_export.h"
#include "core/vit/vit_model.h"
#include "opencv2/core.hpp"

namespace transeg::client {

// Parses the --resize argument "HxW" (e.g. "480x832") into options.
// Errors: INVALID_ARGUMENT unless it is two positive integers joined by 'x'.
absl::Status ParseResizeArgument(absl::string_view text,
                                 vit::FeaturesOptions* options);

// A command on one image file: vit::VitModel::Load(model_path),
// io::ReadImageFile(image_path), then `write`.
// Errors: those of the three steps, each naming its file.
absl::Status RunOnImageFile(
    const std::filesystem::path& model_path,
    const std::filesystem::path& image_path,
    const std::function<absl::Status(const vit::VitModel&, const cv::Mat&)>&
        write);

// `transeg features`: RunOnImageFile with vit::WriteFeatures into out_dir.
absl::Status RunFeaturesCommand(const std::filesystem::path& model_path,
                                const std::filesystem::path& image_path,
                                const std::filesystem::path& out_dir,
                                const vit::FeaturesOptions& options);

// `transeg attention`: RunOnImageFile with vit::WriteAttentionMaps into
// out_dir.
absl::Status RunAttentionCommand(const std::filesystem::path& model_path,
                                 const std::filesystem::path& image_path,
                                 const std::filesystem::path& out_dir,
                                 const vit::AttentionMapsOptions& options);

}  // namespace transeg::client

#endif  // TRANSEG_CLIENT_COMMANDS_LOCAL_VIT_H_
