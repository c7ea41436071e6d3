// File: core/nn/resize.cc
#include "core/nn/resize.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

namespace transeg::nn {

namespace {

// The four taps of one output coordinate: source indices (clamped) and Keys
// weights, computed in float32 as PyTorch's upsample_bicubic2d CPU kernel.
struct Taps {
  std::array<int, 4> index;
  std::array<float, 4> weight;
};

// Keys kernel for |t| <= 1: ((A + 2)|t| - (A + 3)) t^2 + 1.
float CubicNear(float t) {
  return ((kCubicA + 2.0f) * t - (kCubicA + 3.0f)) * t * t + 1.0f;
}
// Keys kernel for 1 < |t| < 2: ((A|t| - 5A)|t| + 8A)|t| - 4A.
float CubicFar(float t) {
  return ((kCubicA * t - 5.0f * kCubicA) * t + 8.0f * kCubicA) * t -
         4.0f * kCubicA;
}

std::vector<Taps> ComputeTaps(int in_size, int out_size, double scale) {
  // PyTorch passes 1/scale to the kernel as the source step (cast to float).
  const float step = static_cast<float>(1.0 / scale);
  std::vector<Taps> taps(out_size);
  for (int o = 0; o < out_size; ++o) {
    const float src = step * (static_cast<float>(o) + 0.5f) - 0.5f;
    const float floor_src = std::floor(src);
    const int base = static_cast<int>(floor_src);
    const float t = src - floor_src;
    taps[o].weight = {CubicFar(t + 1.0f), CubicNear(t), CubicNear(1.0f - t),
                      CubicFar(2.0f - t)};
    for (int k = 0; k < 4; ++k) {
      taps[o].index[k] = std::clamp(base - 1 + k, 0, in_size - 1);
    }
  }
  return taps;
}

}  // namespace

void BicubicResizeScaleFactor(const RowMatrix& src, int in_h, int in_w,
                              int out_h, int out_w, double scale_h,
                              double scale_w, RowMatrix* dst) {
  const std::vector<Taps> taps_y = ComputeTaps(in_h, out_h, scale_h);
  const std::vector<Taps> taps_x = ComputeTaps(in_w, out_w, scale_w);
  const Eigen::Index channels = src.cols();
  // Rows first: [in_h * in_w, C] -> [in_h * out_w, C], then columns.
  RowMatrix horizontal(static_cast<Eigen::Index>(in_h) * out_w, channels);
  for (int y = 0; y < in_h; ++y) {
    for (int x = 0; x < out_w; ++x) {
      const Taps& t = taps_x[x];
      auto row = horizontal.row(static_cast<Eigen::Index>(y) * out_w + x);
      row.setZero();
      for (int k = 0; k < 4; ++k) {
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
      for (int k = 0; k < 4; ++k) {
        row +=
            t.weight[k] *
            horizontal.row(static_cast<Eigen::Index>(t.index[k]) * out_w + x);
      }
    }
  }
}

}  // namespace transeg::nn
