// `transeg attention IMG --model FILE --out DIR`: the last block's CLS
// attention of a DINO or DINOv2 ViT over one image, per head and averaged,
// as heatmaps and DINO's keep-60%-of-the-mass masks
// (core/vit/attention_maps.h). Runs locally (local_vit.h) on a local weight
// file, as `transeg features`.
#include "client/commands/command_support.h"
#include "client/commands/commands.h"
#include "client/commands/local_vit.h"
#include "core/util/status_macros.h"

namespace transeg::client {
namespace {

absl::Status Attention(const CommandLine& line) {
  if (line.positional().size() != 1) {
    return absl::InvalidArgumentError(
        "attention takes one image: transeg attention IMG --model FILE "
        "--out DIR");
  }
  TRANSEG_ASSIGN_OR_RETURN(const std::string model, line.Require("model"));
  TRANSEG_ASSIGN_OR_RETURN(const std::string out, line.Require("out"));
  vit::AttentionMapsOptions options;
  if (line.Has("resize")) {
    TRANSEG_RETURN_IF_ERROR(
        ParseResizeArgument(line.Get("resize"), &options.features));
  }
  TRANSEG_ASSIGN_OR_RETURN(options.features.num_threads, ThreadsFlag(line));
  return RunAttentionCommand(model, line.positional().front(), out, options);
}

}  // namespace

int RunAttention(const std::vector<std::string>& args) {
  const CommandSpec spec{
      "attention",
      "IMG --model FILE --out DIR [--resize HxW] [--threads N]",
      {
          {"model", "FILE",
           "ViT weights (DINO or DINOv2; .safetensors or .pth, "
           "docs/vit.md)"},
          {"out", "DIR",
           "writes head<k>.png, mean.png (heatmaps with a colour bar), "
           "head<k>_mask.png, mean_mask.png (60% of the mass) and "
           "cls_attention.npy"},
          {"resize", "HxW",
           "run the network on a bilinear H x W resize (maps stay at the "
           "image's size)"},
          ThreadsFlagSpec("threads for the forward pass"),
      }};
  return RunCommand(spec, args, Attention);
}

}  // namespace transeg::client
