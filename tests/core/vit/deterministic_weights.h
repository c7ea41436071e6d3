// File: tests/core/vit/deterministic_weights.h
//
// The weights and images of tests/testdata/vit/make_fixtures.py, computed bit
// for bit in C++: element i of tensor `name` is lowbias32(i * 0x85EBCA6B +
// (fnv1a(name) ^ seed * 0x9E3779B9)), its top 24 bits mapped to [-1, 1) and
// scaled by a power of two, all in float32. The golden outputs are stored;
// these full-depth weights are regenerated here instead of being committed.
#ifndef TRANSEG_TESTS_CORE_VIT_DETERMINISTIC_WEIGHTS_H_
#define TRANSEG_TESTS_CORE_VIT_DETERMINISTIC_WEIGHTS_H_

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "core/io/tensor.h"
#include "opencv2/core.hpp"

namespace transeg::vit::testing {

inline uint32_t LowBias32(uint32_t x) {
  x ^= x >> 16;
  x *= 0x7FEB352Du;
  x ^= x >> 15;
  x *= 0x846CA68Bu;
  x ^= x >> 16;
  return x;
}

inline uint32_t Fnv1a(const std::string& s) {
  uint32_t h = 0x811C9DC5u;
  for (unsigned char c : s) h = (h ^ c) * 0x01000193u;
  return h;
}

// make_fixtures.py uniform(): `count` float32 values in [-1, 1).
inline std::vector<float> Uniform(uint32_t seed, const std::string& name,
                                  int64_t count) {
  const uint32_t key = Fnv1a(name) ^ (seed * 0x9E3779B9u);
  std::vector<float> v(count);
  for (int64_t i = 0; i < count; ++i) {
    const uint32_t x = LowBias32(static_cast<uint32_t>(i) * 0x85EBCA6Bu + key);
    const float u = static_cast<float>(x >> 8) * 0x1p-24f;
    v[i] = 2.0f * u - 1.0f;
  }
  return v;
}

inline float Pow2Scale(int fan_in) {
  return std::ldexp(
      1.0f, -static_cast<int>(std::lround(std::log2(std::sqrt(fan_in)))));
}

// make_fixtures.py put(): w[name] = uniform(seed, name) * scale + offset.
inline void PutUniform(uint32_t seed, const std::string& name,
                       std::vector<int64_t> shape, float scale, float offset,
                       io::TensorMap* w) {
  io::Tensor t;
  t.shape = std::move(shape);
  t.values = Uniform(seed, name, t.NumElements());
  for (float& v : t.values) {
    v = v * scale;
    if (offset != 0.0f) v = v + offset;
  }
  (*w)[name] = std::move(t);
}

// make_fixtures.py deterministic_weights(): DINO-named tensors.
inline io::TensorMap DeterministicWeights(uint32_t seed, int dim, int depth,
                                          int patch, int grid) {
  const int hidden = 4 * dim;
  io::TensorMap w;
  auto put = [&](const std::string& name, std::vector<int64_t> shape,
                 float scale, float offset = 0.0f) {
    PutUniform(seed, name, std::move(shape), scale, offset, &w);
  };
  put("cls_token", {1, 1, dim}, 0.5f);
  put("pos_embed", {1, 1 + grid * grid, dim}, 0.5f);
  put("patch_embed.proj.weight", {dim, 3, patch, patch},
      Pow2Scale(3 * patch * patch));
  put("patch_embed.proj.bias", {dim}, 0x1p-4f);
  for (int b = 0; b < depth; ++b) {
    const std::string p = "blocks." + std::to_string(b) + ".";
    for (const char* norm : {"norm1", "norm2"}) {
      put(p + norm + ".weight", {dim}, 0.25f, 1.0f);
      put(p + norm + ".bias", {dim}, 0.125f);
    }
    put(p + "attn.qkv.weight", {3 * dim, dim}, 2 * Pow2Scale(dim));
    put(p + "attn.qkv.bias", {3 * dim}, 0x1p-4f);
    put(p + "attn.proj.weight", {dim, dim}, Pow2Scale(dim));
    put(p + "attn.proj.bias", {dim}, 0x1p-4f);
    put(p + "mlp.fc1.weight", {hidden, dim}, Pow2Scale(dim));
    put(p + "mlp.fc1.bias", {hidden}, 0x1p-4f);
    put(p + "mlp.fc2.weight", {dim, hidden}, Pow2Scale(hidden));
    put(p + "mlp.fc2.bias", {dim}, 0x1p-4f);
  }
  put("norm.weight", {dim}, 0.25f, 1.0f);
  put("norm.bias", {dim}, 0.125f);
  return w;
}

// make_dinov2_fixtures.py dinov2_weights(): DINOv2 hub names, DINO's tensors
// plus blocks.N.ls1/ls2.gamma, register_tokens (when registers > 0) and
// mask_token.
inline io::TensorMap DeterministicDinov2Weights(uint32_t seed, int dim,
                                                int depth, int patch, int grid,
                                                int registers) {
  io::TensorMap w = DeterministicWeights(seed, dim, depth, patch, grid);
  auto put = [&](const std::string& name, std::vector<int64_t> shape,
                 float scale, float offset = 0.0f) {
    PutUniform(seed, name, std::move(shape), scale, offset, &w);
  };
  for (int b = 0; b < depth; ++b) {
    const std::string p = "blocks." + std::to_string(b) + ".";
    put(p + "ls1.gamma", {dim}, 0.25f, 0.5f);
    put(p + "ls2.gamma", {dim}, 0.25f, 0.5f);
  }
  if (registers > 0) put("register_tokens", {1, registers, dim}, 0.5f);
  put("mask_token", {1, dim}, 0.5f);
  return w;
}

// make_fixtures.py deterministic_image(), as an OpenCV BGR image.
inline cv::Mat DeterministicImageBgr(uint32_t seed, int h, int w) {
  const std::vector<float> v = Uniform(seed, "image", int64_t{3} * h * w);
  cv::Mat bgr(h, w, CV_8UC3);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) {
        const double u =
            (static_cast<double>(v[(int64_t{y} * w + x) * 3 + c]) + 1.0) *
            128.0;
        bgr.at<cv::Vec3b>(y, x)[2 - c] = static_cast<uint8_t>(std::floor(u));
      }
    }
  }
  return bgr;
}

}  // namespace transeg::vit::testing

#endif  // TRANSEG_TESTS_CORE_VIT_DETERMINISTIC_WEIGHTS_H_
