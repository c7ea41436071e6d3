// File: core/vit/vit_config.h
//
// The hyper-parameters of a DINO or DINOv2 vision transformer (design.md
// §1.1, ../shared/docs/research/dino.md §1, docs/vit.md), inferred from the
// weight tensors so a file is self-describing: DINO's vit_tiny/small/base
// with patch 8 or 16, DINOv2's ViT-S/B/L with patch 14 (with or without
// registers), and any depth or width that is a multiple of the head size 64
// (the test fixtures use shallow models).
#ifndef TRANSEG_CORE_VIT_VIT_CONFIG_H_
#define TRANSEG_CORE_VIT_VIT_CONFIG_H_

#include <array>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/io/tensor.h"

namespace transeg::vit {

struct VitConfig {
  // Token width D (192 tiny, 384 small, 768 base).
  int embed_dim = 384;
  // Number of transformer blocks (12 for every official model).
  int depth = 12;
  // Channels per head; DINO fixes it at 64, so num_heads = D / 64.
  int head_dim = 64;
  // D / head_dim.
  int num_heads = 6;
  // Hidden width of the MLP (4 D officially).
  int mlp_hidden = 1536;
  // Patch side p (kernel and stride of the patch embedding).
  int patch_size = 8;
  // Side of the square position-embedding grid learnt at training
  // (224 / p): pos_embed holds 1 + pos_grid^2 rows.
  int pos_grid = 28;
  // LayerNorm epsilon of norm1, norm2 and the final norm. DINO's factories
  // set 1e-6; the Hugging Face hub configs' 1e-12 is not used.
  float layer_norm_eps = 1e-6f;
  // DINOv2's LayerScale: x += ls1 * attn(...), x += ls2 * mlp(...), from
  // blocks.N.ls1.gamma / ls2.gamma. Its presence marks a DINOv2 model.
  bool layer_scale = false;
  // DINOv2's register tokens (register_tokens [1,R,D]): inserted after CLS,
  // after the position embedding was added (they get none).
  int num_register_tokens = 0;
  // interpolate_pos_encoding's settings (dinov2/hub/backbones.py). Without
  // antialias the scale factor is (grid + offset) / pos_grid (DINO and
  // DINOv2 without registers: offset 0.1); with antialias (DINOv2 with
  // registers, whose offset is 0) the target size is given and PyTorch's
  // antialiased bicubic used.
  double interpolate_offset = 0.1;
  bool interpolate_antialias = false;

  // The normalisation std (RGB) the model family evaluates with on video:
  // DINO's eval_video_segmentation.py 0.228 quirk (kDavisStd) for DINO,
  // ImageNet's 0.229 (kImageNetStd) for DINOv2.
  std::array<float, 3> VideoStd() const;

  // "vit_small/8" for DINO's official widths at depth 12, "dinov2_vits14" or
  // "dinov2_vitb14_reg" for DINOv2's hub models, otherwise e.g.
  // "vit(dim=64,depth=2,heads=1)/8" or
  // "dinov2(dim=64,depth=2,heads=1,registers=4)/14".
  std::string Name() const;
};

// Infers the configuration from tensors named as DINO names them
// (vit_weights.h maps the other namings first): D from cls_token [1,1,D], p
// from patch_embed.proj.weight [D,3,p,p], the grid from pos_embed
// [1,1+g^2,D], depth from the block indices blocks.0 .. blocks.(depth-1), the
// MLP width from blocks.0.mlp.fc1.weight [H,D], LayerScale from the presence
// of blocks.0.ls1.gamma, the registers from register_tokens [1,R,D] (and with
// them the interpolation settings above).
// Errors: INVALID_ARGUMENT naming the tensor when one of those is missing or
// has a shape that fits no ViT (D not a multiple of 64, a non-square kernel,
// a non-square position grid, no blocks).
absl::StatusOr<VitConfig> InferVitConfig(const io::TensorMap& dino_named);

// Checks the interpolation settings of `config` are ones this engine
// computes as the official interpolate_pos_encoding does.
// Errors: INVALID_ARGUMENT naming the setting when interpolate_offset is not
// in [0, 1), or when interpolate_antialias is combined with a nonzero
// offset (the official code would then resize by scale factor with
// antialias, which is not implemented; every hub model with antialias has
// offset 0).
absl::Status CheckInterpolationSettings(const VitConfig& config);

}  // namespace transeg::vit

#endif  // TRANSEG_CORE_VIT_VIT_CONFIG_H_
