// File: core/vit/vit_model.h
//
// DINO's vision transformer (Caron et al. 2021; design.md §1.1) and DINOv2's
// (Oquab et al. 2023, with the registers of Darcet et al. 2023: LayerScale,
// register tokens, its pos-embed interpolation; docs/vit.md), forward pass
// only, on Eigen. Produces what transeg uses: the last block's patch tokens
// after the final LayerNorm (label propagation), the CLS token (frame
// descriptor for selection), the last block's self-attention (maps shown to
// users) and the last n blocks' outputs (get_intermediate_layers).
//
// Example:
//   TRANSEG_ASSIGN_OR_RETURN(auto model, vit::VitModel::Load(path, {}));
//   TRANSEG_ASSIGN_OR_RETURN(vit::VitOutput out, model->Forward(bgr, {}));
//   // out.patch_tokens.row(y * out.grid_w + x) is the feature of patch (y, x).
#ifndef TRANSEG_CORE_VIT_VIT_MODEL_H_
#define TRANSEG_CORE_VIT_VIT_MODEL_H_

#include <filesystem>
#include <memory>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "core/io/tensor.h"
#include "core/nn/matrix.h"
#include "core/vit/preprocess.h"
#include "core/vit/vit_config.h"
#include "core/vit/vit_weights.h"
#include "opencv2/core.hpp"

namespace transeg::vit {

struct ForwardOptions {
  // Resize policy, channel order and normalisation of the input image.
  PreprocessOptions preprocess;
  // Also return the last block's softmaxed attention [heads, T, T] over the
  // T = 1 + R + N tokens (R registers, N = grid_h * grid_w patches). This
  // costs heads * T^2 floats; without it no N x N matrix is ever built.
  bool attention = false;
  // Also return the outputs of the last n blocks (0 <= n <= depth), each
  // through the final LayerNorm, as DINO's get_intermediate_layers(x, n).
  int num_intermediate_layers = 0;
  // Threads for this call: each owns a range of token rows for every step
  // of every block (one barrier per block, before attention).
  int num_threads = 1;
};

// Softmaxed self-attention of one block, C order [num_heads, tokens, tokens];
// token 0 is CLS, tokens 1 .. R the registers, token 1 + R + y * grid_w + x
// the patch (y, x).
struct AttentionMaps {
  int num_heads = 0;
  int num_tokens = 0;
  std::vector<float> values;
};

struct VitOutput {
  // Patch grid: the (cropped) input is grid_h * p by grid_w * p pixels.
  int grid_h = 0;
  int grid_w = 0;
  // [grid_h * grid_w, D], row y * grid_w + x: the last block's output after
  // the final norm, CLS removed (DINO's get_intermediate_layers(x, 1)[0][1:]).
  nn::RowMatrix patch_tokens;
  // [D]: the CLS token of the same layer (DINO's forward(x)).
  nn::Vector cls_token;
  // [R, D]: DINOv2's register tokens of the same layer (forward_features'
  // x_norm_regtokens); 0 rows without registers.
  nn::RowMatrix register_tokens;
  // The last block's attention, when ForwardOptions::attention.
  std::optional<AttentionMaps> attention;
  // ForwardOptions::num_intermediate_layers entries, oldest block first, each
  // [1 + R + N, D] in token order, all through the final norm; the last one
  // equals [cls_token; register_tokens; patch_tokens].
  std::vector<nn::RowMatrix> intermediate_layers;
};

class VitModel {
 public:
  // Reads a weight file (ReadWeightFile: .safetensors with DINO or Hugging
  // Face names, torch .pth state_dict or full checkpoint) and builds the
  // model, with the interpolation overrides of `options` applied to the
  // inferred config.
  // Errors: those of ReadWeightFile, VitWeightsFromTensors and FromWeights,
  // each message prefixed with the path.
  static absl::StatusOr<std::unique_ptr<VitModel>> Load(
      const std::filesystem::path& path, const VitLoadOptions& options);

  // Builds the model from tensors in any accepted naming.
  // Errors: those of VitWeightsFromTensors.
  static absl::StatusOr<std::unique_ptr<VitModel>> FromTensors(
      io::TensorMap tensors);

  // Builds the model from weights whose config may have been edited (e.g.
  // its interpolation settings).
  // Errors: those of CheckInterpolationSettings.
  static absl::StatusOr<std::unique_ptr<VitModel>> FromWeights(
      VitWeights weights);

  // Preprocesses `image` (8-bit, 3 channels, BGR unless
  // options.preprocess.input_is_bgr is false) and runs the network.
  // Errors: INVALID_ARGUMENT for a bad image (PreprocessImage) or options.
  // Thread-safe: const, so concurrent calls on one model are fine.
  absl::StatusOr<VitOutput> Forward(const cv::Mat& image,
                                    const ForwardOptions& options) const;

  // Runs the network on an already preprocessed image whose sides are
  // multiples of the patch size (options.preprocess is ignored).
  // Errors: INVALID_ARGUMENT for a mis-sized tensor or bad options.
  absl::StatusOr<VitOutput> ForwardTensor(const ImageTensor& image,
                                          const ForwardOptions& options) const;

  // Forward on each image, frames spread over options.num_threads threads
  // (one frame per thread at a time: better scaling than splitting one
  // frame's GEMMs). The first error wins.
  absl::StatusOr<std::vector<VitOutput>> ForwardBatch(
      const std::vector<cv::Mat>& images, const ForwardOptions& options) const;

  const VitConfig& config() const { return weights_.config; }

 private:
  explicit VitModel(VitWeights weights) : weights_(std::move(weights)) {}

  // interpolate_pos_encoding for a grid_h x grid_w input, with the config's
  // offset and antialias (DINO's, DINOv2's): [1 + N, D].
  nn::RowMatrix PositionEmbedding(int grid_h, int grid_w) const;

  VitWeights weights_;
};

}  // namespace transeg::vit

#endif  // TRANSEG_CORE_VIT_VIT_MODEL_H_
