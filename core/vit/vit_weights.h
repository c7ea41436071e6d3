// File: core/vit/vit_weights.h
//
// The parameters of a DINO or DINOv2 ViT, one struct per layer, and the
// single loader that turns a weight file's tensors into them. Accepted
// namings (../shared/docs/research/dino.md §2, docs/model-formats.md):
//   - DINO's own state_dict names (cls_token, pos_embed, patch_embed.proj.*,
//     blocks.N.{norm1,attn.qkv,attn.proj,norm2,mlp.fc1,mlp.fc2}.*, norm.*);
//   - DINOv2's hub names: DINO's plus blocks.N.ls1.gamma / ls2.gamma
//     (LayerScale), register_tokens and mask_token (checked, then dropped:
//     it only replaces masked patches in training);
//   - the same behind the prefixes of full checkpoints ("module.",
//     "backbone."), whose DINO projection head ("head.*") is ignored as DINO's
//     load_pretrained_weights ignores it;
//   - Hugging Face ViTModel names (embeddings.*, encoder.layer.N.*,
//     layernorm.*), with or without the "vit." prefix of
//     ViTForImageClassification (whose "classifier.*" and "pooler.*" are
//     ignored), query/key/value merged into DINO's [q|k|v] rows;
//   - Hugging Face Dinov2Model / Dinov2WithRegistersModel names
//     (embeddings.{mask_token,register_tokens}, encoder.layer.N.{norm1,norm2,
//     mlp.fc1,mlp.fc2,layer_scale1.lambda1,layer_scale2.lambda1}.*), with or
//     without the "dinov2." / "dinov2_with_registers." prefix of their
//     *ForImageClassification.
// DINOv2 ViT-g's SwiGLU feed-forward (mlp.w12/w3, HF mlp.weights_in/out) is
// refused (UNIMPLEMENTED). Every tensor is checked against the inferred
// architecture before use.
#ifndef TRANSEG_CORE_VIT_VIT_WEIGHTS_H_
#define TRANSEG_CORE_VIT_VIT_WEIGHTS_H_

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/io/tensor.h"
#include "core/nn/matrix.h"
#include "core/vit/vit_config.h"

namespace transeg::vit {

// One pre-norm transformer block: x += proj(attn(norm1(x))); x +=
// fc2(gelu(fc1(norm2(x)))).
struct BlockWeights {
  nn::LayerNormWeights norm1;
  // [3D, D]: rows [q (all heads) | k | v].
  nn::LinearWeights qkv;
  // [D, D].
  nn::LinearWeights proj;
  nn::LayerNormWeights norm2;
  // [H, D].
  nn::LinearWeights fc1;
  // [D, H].
  nn::LinearWeights fc2;
  // DINOv2's LayerScale gammas [D] after attention and MLP; empty when
  // !config.layer_scale.
  nn::Vector ls1;
  nn::Vector ls2;
};

struct VitWeights {
  VitConfig config;
  // The patch convolution as a linear map: weight [D, 3*p*p] with columns in
  // (channel, ky, kx) order, the flattening of torch's [D, 3, p, p].
  nn::LinearWeights patch_embed;
  // [D].
  nn::Vector cls_token;
  // [1 + pos_grid^2, D]: row 0 for the CLS token, then the grid row-major.
  nn::RowMatrix pos_embed;
  // [num_register_tokens, D] (DINOv2 with registers), else 0 rows.
  nn::RowMatrix register_tokens;
  // config.depth blocks, input side first.
  std::vector<BlockWeights> blocks;
  // The final LayerNorm.
  nn::LayerNormWeights norm;
};

// Renames `tensors` to DINO's names: strips "module.", "backbone.", "vit.",
// "dinov2." and "dinov2_with_registers." prefixes, drops the heads listed
// above, maps Hugging Face names and merges their query/key/value into attn.qkv
// (after checking each part's shape against the width given by the CLS token).
// Errors: INVALID_ARGUMENT naming the file's tensor for an unknown name, a
// missing or mis-shaped query/key/value part, or two names that map to the
// same DINO name; UNIMPLEMENTED naming the tensor for a SwiGLU MLP.
absl::StatusOr<io::TensorMap> ToDinoNames(io::TensorMap tensors);

// Builds the weights from tensors in any accepted naming: ToDinoNames, then
// InferVitConfig, then a check of every expected tensor's presence, dtype
// (floating point) and shape, then the copy into the structs. Consumes
// `tensors` (the values are moved, not copied, where possible).
// Errors: INVALID_ARGUMENT naming the tensor for a missing, unknown or
// mis-shaped tensor (with both shapes) or a non-float dtype; DATA_LOSS when a
// tensor holds fewer or more values than its shape says; UNIMPLEMENTED for a
// SwiGLU MLP (ToDinoNames).
absl::StatusOr<VitWeights> VitWeightsFromTensors(io::TensorMap tensors);

struct VitLoadOptions {
  // For a full DINO training checkpoint (a dict of state_dicts): which one to
  // load, e.g. "student". Empty: the torch reader's default, the top-level
  // dict of a bare state_dict, else "teacher" (DINO's default for evaluation).
  // Ignored for safetensors.
  std::string checkpoint_key;
  // Overrides of the interpolate_pos_encoding settings InferVitConfig infers
  // (a model directory's model.json may state them); unset keeps the
  // inferred value. VitModel::Load checks the result
  // (CheckInterpolationSettings).
  std::optional<double> interpolate_offset;
  std::optional<bool> interpolate_antialias;
};

// Reads a weight file, choosing the reader by its first bytes: a zip archive
// ("PK\x03\x04", torch.save since 1.6) or a bare pickle (0x80, torch's legacy
// format, refused by that reader with UNIMPLEMENTED) goes to the torch
// checkpoint reader, anything else to the safetensors reader.
// Errors: NOT_FOUND for a missing file; those of the readers (DATA_LOSS for
// truncated data, INVALID_ARGUMENT for malformed content).
absl::StatusOr<io::TensorMap> ReadWeightFile(const std::filesystem::path& path,
                                             const VitLoadOptions& options);

}  // namespace transeg::vit

#endif  // TRANSEG_CORE_VIT_VIT_WEIGHTS_H_
