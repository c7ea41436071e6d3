// `transeg features`: DINO ViT features of one image as .npy files
// (docs/cli-contract.md). Runs locally (local_vit.h) on a local weight
// file; --server is not needed (the ExtractFeatures RPC serves the models of
// a server's --model_dir instead).
#include "client/commands/command_support.h"
#include "client/commands/commands.h"
#include "client/commands/local_vit.h"
#include "core/util/status_macros.h"

namespace transeg::client {
namespace {

absl::Status Features(const CommandLine& line) {
  TRANSEG_ASSIGN_OR_RETURN(const std::string model, line.Require("model"));
  TRANSEG_ASSIGN_OR_RETURN(const std::string image, line.Require("image"));
  TRANSEG_ASSIGN_OR_RETURN(const std::string out, line.Require("out"));
  vit::FeaturesOptions options;
  options.attention = line.Has("attention");
  if (line.Has("resize")) {
    TRANSEG_RETURN_IF_ERROR(ParseResizeArgument(line.Get("resize"), &options));
  }
  TRANSEG_ASSIGN_OR_RETURN(options.num_threads, ThreadsFlag(line));
  return RunFeaturesCommand(model, image, out, options);
}

}  // namespace

int RunFeatures(const std::vector<std::string>& args) {
  const CommandSpec spec{
      "features",
      "--model FILE --image IMG --out DIR [--attention] [--resize HxW] "
      "[--threads N]",
      {
          {"model", "FILE",
           "ViT weights: .safetensors (DINO or HF names) or DINO .pth"},
          {"image", "IMG",
           "JPEG/PNG image, used at its size cropped to the patch grid"},
          {"out", "DIR",
           "writes patch_tokens.npy, cls_token.npy, register_tokens.npy "
           "(DINOv2 with registers) and with --attention attention.npy"},
          {"attention", "",
           "also write the last block's attention [heads, T, T], T = 1+R+N "
           "tokens [CLS, registers, patches]"},
          {"resize", "HxW", "resize bilinearly to H x W first"},
          ThreadsFlagSpec("threads for the forward pass"),
      }};
  return RunCommand(spec, args, Features);
}

}  // namespace transeg::client
