// File: tests/core/nn/layer_norm_test.cc
#include "core/nn/layer_norm.h"

#include <cmath>

#include "gtest/gtest.h"

namespace transeg::nn {
namespace {

TEST(LayerNormTest, MatchesDoubleReference) {
  // An offset of 100 makes E[x^2] - E[x]^2 in float lose digits; the
  // two-pass form must not.
  const RowMatrix x =
      (RowMatrix::Random(7, 384).array() * 3.0f + 100.0f).matrix();
  const LayerNormWeights w{Vector::Random(384), Vector::Random(384)};
  RowMatrix y(7, 384);
  LayerNorm(x, w, 1e-6f, y);
  for (int r = 0; r < 7; ++r) {
    double mean = 0, var = 0;
    for (int c = 0; c < 384; ++c) mean += x(r, c);
    mean /= 384;
    for (int c = 0; c < 384; ++c) var += (x(r, c) - mean) * (x(r, c) - mean);
    var /= 384;
    for (int c = 0; c < 384; ++c) {
      const double ref =
          (x(r, c) - mean) / std::sqrt(var + 1e-6) * w.gamma[c] + w.beta[c];
      EXPECT_NEAR(y(r, c), ref, 2e-5) << r << "," << c;
    }
  }
}

TEST(LayerNormTest, InPlaceEqualsOutOfPlace) {
  RowMatrix x = RowMatrix::Random(5, 64);
  const LayerNormWeights w{Vector::Random(64), Vector::Random(64)};
  RowMatrix y(5, 64);
  LayerNorm(x, w, 1e-6f, y);
  LayerNorm(x, w, 1e-6f, x);
  EXPECT_EQ(x, y);
}

TEST(LayerNormTest, ConstantRowGivesBeta) {
  // var = 0: the epsilon keeps the result finite and equal to beta.
  const RowMatrix x = RowMatrix::Constant(1, 8, 3.0f);
  const LayerNormWeights w{Vector::Ones(8), Vector::LinSpaced(8, 0.0f, 7.0f)};
  RowMatrix y(1, 8);
  LayerNorm(x, w, 1e-6f, y);
  for (int c = 0; c < 8; ++c) EXPECT_FLOAT_EQ(y(0, c), static_cast<float>(c));
}

}  // namespace
}  // namespace transeg::nn
