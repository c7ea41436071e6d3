// File: tests/core/nn/gelu_test.cc
#include "core/nn/gelu.h"

#include <cmath>

#include "gtest/gtest.h"

namespace transeg::nn {
namespace {

TEST(GeluTest, ExactErfFormOverWideRange) {
  RowMatrix x(3, 2001);
  for (int i = 0; i < x.size(); ++i)
    x.data()[i] = -12.0f + 24.0f * i / (x.size() - 1);
  RowMatrix y = x;
  GeluInPlace(y);
  for (int i = 0; i < x.size(); ++i) {
    const double v = x.data()[i];
    const double ref = 0.5 * v * (1.0 + std::erf(v / std::sqrt(2.0)));
    EXPECT_NEAR(y.data()[i], ref, 1e-6 + 1e-6 * std::abs(ref)) << "x=" << v;
  }
}

TEST(GeluTest, DiffersFromTanhApproximation) {
  // The tanh form differs by up to 4.7e-4 near x = -2.7 (dino.md §1): the
  // kernel must be the erf one, so it must be measurably closer to it.
  RowMatrix x = RowMatrix::Constant(1, 1, -2.7f);
  GeluInPlace(x);
  const double v = -2.7;
  const double tanh_form =
      0.5 * v *
      (1 + std::tanh(std::sqrt(2 / M_PI) * (v + 0.044715 * v * v * v)));
  const double erf_form = 0.5 * v * (1 + std::erf(v / std::sqrt(2.0)));
  EXPECT_GT(std::abs(tanh_form - erf_form), 4e-4);
  EXPECT_NEAR(x(0, 0), erf_form, 1e-6);
}

}  // namespace
}  // namespace transeg::nn
