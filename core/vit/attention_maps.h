// File: core/vit/attention_maps.h
//
// The paper's attention figures (DINO's visualize_attention.py): the last
// block's attention of the CLS query over the patches, per head and averaged
// over heads, as heatmaps over the image, and DINO's "keep 60% of the mass"
// masks: what `transeg attention IMG --model FILE --out DIR` writes (the
// command itself is client/commands/local_vit.h) and ExtractFeatures'
// attention_maps return.
#ifndef TRANSEG_CORE_VIT_ATTENTION_MAPS_H_
#define TRANSEG_CORE_VIT_ATTENTION_MAPS_H_

#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/vit/features_export.h"
#include "core/vit/vit_config.h"
#include "core/vit/vit_model.h"
#include "opencv2/core.hpp"

namespace transeg::vit {

// CLS -> patch attention of the last block.
struct ClsAttention {
  int grid_h = 0;
  int grid_w = 0;
  // num_heads maps of grid_h * grid_w, row y * grid_w + x, then their mean
  // over heads as the last entry: out.attention's row 0 at the patch columns
  // 1 + R + y * grid_w + x (registers and CLS itself left out).
  std::vector<std::vector<float>> maps;
};

// Takes the CLS row of `out.attention`.
// Errors: INVALID_ARGUMENT when `out` holds no attention or its token count
// is not 1 + num_register_tokens + grid_h * grid_w.
absl::StatusOr<ClsAttention> ClsAttentionOf(const VitOutput& out,
                                            int num_register_tokens);

// DINO's threshold (visualize_attention.py, --threshold keep): sorts the
// values ascending, normalises them to sum 1 and keeps those whose cumulative
// sum exceeds 1 - keep, i.e. the largest values that together hold `keep` of
// the mass. 1 where kept, 0 elsewhere, in the order of `values`.
std::vector<uint8_t> KeepMassMask(const std::vector<float>& values,
                                  double keep);

struct AttentionMapsOptions {
  // Preprocessing and threads, as `transeg features` (its attention is
  // forced on).
  FeaturesOptions features;
  // DINO's --threshold.
  double keep_mass = 0.6;
};

// One figure of one map (a head's or the mean), encoded as PNG at the
// image's own size (each patch a block, nearest as DINO upsamples; the strip
// the patch crop dropped repeats the last patch).
struct AttentionFigure {
  // "head<k>" for head k (0-based), or "mean" for the mean over heads: the
  // file stem WriteAttentionMaps uses.
  std::string name;
  // k for head k, -1 for the mean.
  int head = -1;
  // The map, min..max of the map onto viridis, blended half and half over
  // the image, with a colour bar at the right edge (top: max, bottom: min,
  // both printed).
  std::string heatmap_png;
  // KeepMassMask(map, keep_mass) as 255/0, one channel.
  std::string mask_png;
};

struct AttentionFigures {
  ClsAttention cls;
  // One per entry of cls.maps, in its order: the heads, then "mean".
  std::vector<AttentionFigure> figures;
};

// Renders the figures of `out`, a forward pass with attention of a model
// configured as `config` on `bgr_image` with the preprocessing of
// `options.features` (its resize, if any, is the network's input size; the
// figures stay at the image's size). The one rendering `transeg attention`
// and the ExtractFeatures RPC share.
// Errors: those of ClsAttentionOf; INTERNAL when a PNG cannot be encoded.
absl::StatusOr<AttentionFigures> RenderAttentionFigures(
    const VitOutput& out, const VitConfig& config, const cv::Mat& bgr_image,
    const AttentionMapsOptions& options);

// Runs `model` on `bgr_image` as WriteFeatures does (attention forced on),
// renders its figures (RenderAttentionFigures) and writes into `out_dir`
// (created if missing):
//   cls_attention.npy  float32 [heads + 1, grid_h, grid_w]: ClsAttention
//                      (heads, then the mean);
//   <name>.png, <name>_mask.png: each figure's heatmap_png and mask_png
//                      bytes (head<k>.png, head<k>_mask.png, mean.png,
//                      mean_mask.png).
// Errors: those of Forward and RenderAttentionFigures; INTERNAL when a file
// cannot be written.
absl::Status WriteAttentionMaps(const VitModel& model, const cv::Mat& bgr_image,
                                const AttentionMapsOptions& options,
                                const std::filesystem::path& out_dir);

}  // namespace transeg::vit

#endif  // TRANSEG_CORE_VIT_ATTENTION_MAPS_H_
