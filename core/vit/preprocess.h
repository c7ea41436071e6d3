// File: core/vit/preprocess.h
//
// Image preprocessing for the DINO ViT: optional resize, RGB in [0, 1],
// per-channel (x - mean) / std, and the crop to a multiple of the patch size
// that DINO applies before the patch embedding (pixels beyond it are dropped;
// the crop keeps the top-left corner, as `img[:, :H - H % p, :W - W % p]`).
#ifndef TRANSEG_CORE_VIT_PREPROCESS_H_
#define TRANSEG_CORE_VIT_PREPROCESS_H_

#include <array>
#include <vector>

#include "absl/status/statusor.h"
#include "opencv2/core.hpp"

namespace transeg::vit {

// ImageNet statistics used by DINO's feature extraction and visualisation.
inline constexpr std::array<float, 3> kImageNetMean = {0.485f, 0.456f, 0.406f};
inline constexpr std::array<float, 3> kImageNetStd = {0.229f, 0.224f, 0.225f};
// eval_video_segmentation.py's std, with its 0.228 quirk (dino.md §3); the
// propagation path passes it to reproduce DINO's DAVIS numbers.
inline constexpr std::array<float, 3> kDavisStd = {0.228f, 0.224f, 0.225f};

enum class ResizePolicy {
  // Use the image at its own size (then crop to the patch multiple).
  kNone,
  // cv::resize(INTER_LINEAR) on the 8-bit image to height x width.
  kBilinear,
  // DINO's DAVIS rule: the short side becomes short_side, the long side
  // floor(short_side * long / short / 64) * 64, each then rounded down to a
  // multiple of the patch (DavisResizeTarget); INTER_LINEAR on 8-bit pixels.
  kDavisShortSide,
};

struct PreprocessOptions {
  // How to resize before normalising.
  ResizePolicy resize = ResizePolicy::kNone;
  // Target height for kBilinear.
  int height = 0;
  // Target width for kBilinear.
  int width = 0;
  // Short side for kDavisShortSide.
  int short_side = 480;
  // Channel order of the 8-bit input: true for OpenCV's BGR (io::DecodeImage),
  // false when the caller already holds RGB.
  bool input_is_bgr = true;
  // Per-channel mean, RGB order.
  std::array<float, 3> mean = kImageNetMean;
  // Per-channel standard deviation, RGB order.
  std::array<float, 3> std = kImageNetStd;
};

// A normalised image, planar RGB: values[(c * height + y) * width + x].
struct ImageTensor {
  int height = 0;
  int width = 0;
  std::vector<float> values;
};

// The size the DAVIS policy gives an image of (h, w), each side rounded down
// to a multiple of `patch` so that the patch grid covers the whole resized
// image (nothing is cropped): p = 8 and 16 leave DINO's 480 x 64k as it is,
// DINOv2's p = 14 turns a 16:9 frame's 480 x 832 into 476 x 826.
cv::Size DavisResizeTarget(int h, int w, int short_side, int patch = 1);

// Resizes, converts and normalises `image` (CV_8UC3) and crops it to a
// multiple of `patch_size`: v = (u8 / 255 - mean[c]) / std[c] in float32,
// the order of torchvision's ToTensor + Normalize.
// Errors: INVALID_ARGUMENT for an empty image, a type other than 8-bit with
// 3 channels, bad resize parameters, or a (resized) image smaller than one
// patch in either direction.
absl::StatusOr<ImageTensor> PreprocessImage(const cv::Mat& image,
                                            int patch_size,
                                            const PreprocessOptions& options);

}  // namespace transeg::vit

#endif  // TRANSEG_CORE_VIT_PREPROCESS_H_
