// File: core/nn/resize.cc
#include "core/nn/resize.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace transeg::nn {

namespace {

// The taps of one output coordinate: source indices and weights, computed in
// float32 as PyTorch's CPU kernels compute them.
struct Taps {
  std::vector<int> index;
  std::vector<float> weight;
};

// Keys kernel for |t| <= 1: ((A + 2)|t| - (A + 3)) t^2 + 1.
float CubicNear(float t, float a) {
  return ((a + 2.0f) * t - (a + 3.0f)) * t * t + 1.0f;
}
// Keys kernel for 1 < |t| < 2: ((A|t| - 5A)|t| + 8A)|t| - 4A.
float CubicFar(float t, float a) {
  return ((a * t - 5.0f * a) * t + 8.0f * a) * t - 4.0f * a;
}

// upsample_bicubic2d: four taps around the source coordinate, clamped.
std::vector<Taps> ScaleFactorTaps(int in_size, int out_size, double scale) {
  // PyTorch passes 1/scale to the kernel as the source step (cast to float).
  const float step = static_cast<float>(1.0 / scale);
  std::vector<Taps> taps(out_size);
  for (int o = 0; o < out_size; ++o) {
    const float src = step * (static_cast<float>(o) + 0.5f) - 0.5f;
    const float floor_src = std::floor(src);
    const int base = static_cast<int>(floor_src);
    const float t = src - floor_src;
    taps[o].weight = {CubicFar(t + 1.0f, kCubicA), CubicNear(t, kCubicA),
                      CubicNear(1.0f - t, kCubicA),
                      CubicFar(2.0f - t, kCubicA)};
    for (int k = 0; k < 4; ++k) {
      taps[o].index.push_back(std::clamp(base - 1 + k, 0, in_size - 1));
    }
  }
  return taps;
}

// PIL's bicubic filter as _upsample_bicubic2d_aa evaluates it.
float AntialiasFilter(float x) {
  x = std::abs(x);
  if (x < 1.0f) return CubicNear(x, kCubicAntialiasA);
  if (x < 2.0f) return CubicFar(x, kCubicAntialiasA);
  return 0.0f;
}

// _upsample_bicubic2d_aa's _compute_weights_aa for align_corners=False.
std::vector<Taps> AntialiasTaps(int in_size, int out_size) {
  const float scale = static_cast<float>(in_size) / out_size;
  const float stretch = scale >= 1.0f ? scale : 1.0f;
  const float support = 2.0f * stretch;
  std::vector<Taps> taps(out_size);
  for (int o = 0; o < out_size; ++o) {
    const float center = scale * (static_cast<float>(o) + 0.5f);
    const int first = std::max(static_cast<int>(center - support + 0.5f), 0);
    const int end =
        std::min(static_cast<int>(center + support + 0.5f), in_size);
    float total = 0.0f;
    for (int j = first; j < end; ++j) {
      const float w =
          AntialiasFilter((static_cast<float>(j) - center + 0.5f) / stretch);
      taps[o].index.push_back(j);
      taps[o].weight.push_back(w);
      total += w;
    }
    if (total != 0.0f) {
      for (float& w : taps[o].weight) w /= total;
    }
  }
  return taps;
}

// Applies `taps_x` along the width, then `taps_y` along the height.
void Separable(const RowMatrix& src, int in_h, int in_w,
               const std::vector<Taps>& taps_y, const std::vector<Taps>& taps_x,
               RowMatrix* dst) {
  const int out_h = static_cast<int>(taps_y.size());
  const int out_w = static_cast<int>(taps_x.size());
  const Eigen::Index channels = src.cols();
  // Rows first: [in_h * in_w, C] -> [in_h * out_w, C], then columns.
  RowMatrix horizontal(static_cast<Eigen::Index>(in_h) * out_w, channels);
  for (int y = 0; y < in_h; ++y) {
    for (int x = 0; x < out_w; ++x) {
      const Taps& t = taps_x[x];
      auto row = horizontal.row(static_cast<Eigen::Index>(y) * out_w + x);
      row.setZero();
      for (size_t k = 0; k < t.index.size(); ++k) {
        row += t.weight[k] *
               src.row(static_cast<Eigen::Index>(y) * in_w + t.index[k]);
      }
    }
  }
  dst->resize(static_cast<Eigen::Index>(out_h) * out_w, channels);
  for (int y = 0; y < out_h; ++y) {
    const Taps& t = taps_y[y];
    for (int x = 0; x < out_w; ++x) {
      auto row = dst->row(static_cast<Eigen::Index>(y) * out_w + x);
      row.setZero();
      for (size_t k = 0; k < t.index.size(); ++k) {
        row +=
            t.weight[k] *
            horizontal.row(static_cast<Eigen::Index>(t.index[k]) * out_w + x);
      }
    }
  }
}

}  // namespace

void BicubicResizeScaleFactor(const RowMatrix& src, int in_h, int in_w,
                              int out_h, int out_w, double scale_h,
                              double scale_w, RowMatrix* dst) {
  Separable(src, in_h, in_w, ScaleFactorTaps(in_h, out_h, scale_h),
            ScaleFactorTaps(in_w, out_w, scale_w), dst);
}

void BicubicResizeAntialias(const RowMatrix& src, int in_h, int in_w, int out_h,
                            int out_w, RowMatrix* dst) {
  Separable(src, in_h, in_w, AntialiasTaps(in_h, out_h),
            AntialiasTaps(in_w, out_w), dst);
}

}  // namespace transeg::nn
