// File: tests/core/nn/resize_test.cc
#include "core/nn/resize.h"

#include "core/io/npy.h"
#include "gtest/gtest.h"

namespace transeg::nn {
namespace {

TEST(BicubicResizeTest, MatchesTorchScaleFactorSemantics) {
  // make_fixtures.py: F.interpolate(x, scale_factor=(7.1/5, 4.1/5),
  // mode='bicubic') on a [1,3,5,5] grid, stored channels-last.
  auto src = io::ReadNpy("tests/testdata/vit/bicubic_5x5x3.npy");
  auto expected = io::ReadNpy("tests/testdata/vit/bicubic_7x4x3.npy");
  ASSERT_TRUE(src.ok()) << src.status();
  ASSERT_TRUE(expected.ok()) << expected.status();
  const RowMatrix grid = Eigen::Map<const RowMatrix>(src->values.data(), 25, 3);
  RowMatrix out;
  BicubicResizeScaleFactor(grid, 5, 5, 7, 4, 7.1 / 5, 4.1 / 5, &out);
  ASSERT_EQ(out.rows(), 28);
  for (int i = 0; i < 28 * 3; ++i) {
    EXPECT_NEAR(out.data()[i], expected->values[i], 1e-6) << i;
  }
  // The size-based scale (in/out) samples elsewhere: the test can tell.
  RowMatrix by_size;
  BicubicResizeScaleFactor(grid, 5, 5, 7, 4, 7.0 / 5, 4.0 / 5, &by_size);
  EXPECT_GT((by_size - out).cwiseAbs().maxCoeff(), 1e-3);
}

TEST(BicubicResizeTest, MatchesTorchAntialiasedSizeSemantics) {
  // make_dinov2_fixtures.py: F.interpolate(x, size=(9, 3), mode='bicubic',
  // antialias=True) on a [1,3,6,5] grid: up in height, down in width.
  auto src = io::ReadNpy("tests/testdata/vit/bicubic_aa_6x5x3.npy");
  auto expected = io::ReadNpy("tests/testdata/vit/bicubic_aa_9x3x3.npy");
  ASSERT_TRUE(src.ok()) << src.status();
  ASSERT_TRUE(expected.ok()) << expected.status();
  const RowMatrix grid = Eigen::Map<const RowMatrix>(src->values.data(), 30, 3);
  RowMatrix out;
  BicubicResizeAntialias(grid, 6, 5, 9, 3, &out);
  ASSERT_EQ(out.rows(), 27);
  for (int i = 0; i < 27 * 3; ++i) {
    EXPECT_NEAR(out.data()[i], expected->values[i], 1e-6) << i;
  }
  // Without antialias (Keys A = -0.75, clamped taps) the values differ.
  RowMatrix plain;
  BicubicResizeScaleFactor(grid, 6, 5, 9, 3, 9.0 / 6, 3.0 / 5, &plain);
  EXPECT_GT((plain - out).cwiseAbs().maxCoeff(), 1e-3);
}

TEST(BicubicResizeTest, IdentityAndConstant) {
  const RowMatrix grid = RowMatrix::Random(12, 2);
  RowMatrix out;
  BicubicResizeScaleFactor(grid, 3, 4, 3, 4, 1.0, 1.0, &out);
  EXPECT_LT((out - grid).cwiseAbs().maxCoeff(), 1e-7);
  // Keys weights sum to one: a constant field stays constant.
  BicubicResizeScaleFactor(RowMatrix::Constant(9, 1, 2.5f), 3, 3, 8, 5, 8.1 / 3,
                           5.1 / 3, &out);
  EXPECT_LT((out.array() - 2.5f).abs().maxCoeff(), 1e-5);
  // The antialiased weights are normalised: the same holds down and up.
  BicubicResizeAntialias(RowMatrix::Constant(37 * 37, 1, 2.5f), 37, 37, 9, 40,
                         &out);
  EXPECT_LT((out.array() - 2.5f).abs().maxCoeff(), 1e-5);
  BicubicResizeAntialias(grid, 3, 4, 3, 4, &out);
  EXPECT_LT((out - grid).cwiseAbs().maxCoeff(), 1e-7);
}

}  // namespace
}  // namespace transeg::nn
