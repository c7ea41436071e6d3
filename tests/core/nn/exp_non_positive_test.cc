// File: tests/core/nn/exp_non_positive_test.cc
#include "core/nn/exp_non_positive.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>

#include "gtest/gtest.h"

namespace transeg::nn {
namespace {

// Every 31st float from -0 down to -86.6 (36 million values) against
// std::exp in double: within (|t| + 2) * 2^-24 relative, t = x log2(e), and
// 1.5e-7 for x in [-1, 0] (where a softmax's largest terms lie).
TEST(ExpNonPositiveTest, WithinTheBoundFromZeroToMinus86) {
  const uint32_t last = std::bit_cast<uint32_t>(-86.6f);
  double worst_ratio = 0, worst_near_zero = 0;
  float worst_x = 0;
  for (uint32_t bits = 0x80000000u; bits <= last; bits += 31) {
    const float x = std::bit_cast<float>(bits);
    const double exact = std::exp(double{x});
    const double relative = std::abs(ExpNonPositive(x) - exact) / exact;
    const double bound =
        (std::abs(double{x}) * 1.4426950408889634 + 2) * std::ldexp(1.0, -24);
    if (relative / bound > worst_ratio) {
      worst_ratio = relative / bound;
      worst_x = x;
    }
    if (x >= -1.0f) worst_near_zero = std::max(worst_near_zero, relative);
  }
  EXPECT_LE(worst_ratio, 1.0) << "at x = " << worst_x;
  EXPECT_LE(worst_near_zero, 1.5e-7);
}

TEST(ExpNonPositiveTest, ZeroIsOneAndUnderflowIsTwoToMinus125) {
  EXPECT_EQ(ExpNonPositive(0.0f), 1.0f);
  EXPECT_EQ(ExpNonPositive(-0.0f), 1.0f);
  const float floor = std::ldexp(1.0f, -125);
  for (float x : {-86.7f, -100.0f, -1e30f, -INFINITY}) {
    EXPECT_EQ(ExpNonPositive(x), floor) << "x = " << x;
  }
}

}  // namespace
}  // namespace transeg::nn
