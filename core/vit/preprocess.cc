// File: core/vit/preprocess.cc
#include "core/vit/preprocess.h"

#include <algorithm>
#include <cmath>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "opencv2/imgproc.hpp"

namespace transeg::vit {

cv::Size DavisResizeTarget(int h, int w, int short_side, int patch) {
  // eval_video_segmentation.py read_frame: th = int(((S * h / w) // 64) * 64)
  // for portrait frames, tw likewise for landscape ones.
  const int short_aligned = short_side - short_side % patch;
  const int long_side =
      static_cast<int>(std::floor(static_cast<double>(short_side) *
                                  std::max(h, w) / std::min(h, w) / 64.0) *
                       64);
  const int long_aligned = long_side - long_side % patch;
  if (h > w) return cv::Size(short_aligned, long_aligned);
  return cv::Size(long_aligned, short_aligned);
}

absl::StatusOr<ImageTensor> PreprocessImage(const cv::Mat& image,
                                            int patch_size,
                                            const PreprocessOptions& options) {
  if (image.empty()) return absl::InvalidArgumentError("empty image");
  if (image.type() != CV_8UC3) {
    return absl::InvalidArgumentError(absl::StrCat(
        "expected an 8-bit image with 3 channels, got ", image.channels(),
        " channel(s) of depth code ", image.depth()));
  }
  if (patch_size <= 0) {
    return absl::InvalidArgumentError(absl::StrCat("patch size ", patch_size));
  }
  cv::Mat resized = image;
  try {
    switch (options.resize) {
      case ResizePolicy::kNone:
        break;
      case ResizePolicy::kBilinear:
        if (options.height <= 0 || options.width <= 0) {
          return absl::InvalidArgumentError(absl::StrCat(
              "bilinear resize to ", options.height, "x", options.width));
        }
        cv::resize(image, resized, cv::Size(options.width, options.height), 0,
                   0, cv::INTER_LINEAR);
        break;
      case ResizePolicy::kDavisShortSide: {
        if (options.short_side <= 0) {
          return absl::InvalidArgumentError(
              absl::StrCat("short side ", options.short_side));
        }
        const cv::Size target = DavisResizeTarget(
            image.rows, image.cols, options.short_side, patch_size);
        if (target.width <= 0 || target.height <= 0) {
          return absl::InvalidArgumentError(absl::StrCat(
              "DAVIS resize of ", image.rows, "x", image.cols,
              " to short side ", options.short_side, " leaves no pixels"));
        }
        cv::resize(image, resized, target, 0, 0, cv::INTER_LINEAR);
        break;
      }
    }
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("resize failed: ", e.what()));
  }
  const int h = resized.rows - resized.rows % patch_size;
  const int w = resized.cols - resized.cols % patch_size;
  if (h == 0 || w == 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "image of ", resized.rows, "x", resized.cols,
        " pixels is smaller than one ", patch_size, "x", patch_size, " patch"));
  }
  ImageTensor out;
  out.height = h;
  out.width = w;
  out.values.resize(static_cast<size_t>(3) * h * w);
  const size_t plane = static_cast<size_t>(h) * w;
  for (int y = 0; y < h; ++y) {
    const cv::Vec3b* row = resized.ptr<cv::Vec3b>(y);
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) {
        const int src_channel = options.input_is_bgr ? 2 - c : c;
        const float v = static_cast<float>(row[x][src_channel]) / 255.0f;
        out.values[c * plane + static_cast<size_t>(y) * w + x] =
            (v - options.mean[c]) / options.std[c];
      }
    }
  }
  return out;
}

}  // namespace transeg::vit
