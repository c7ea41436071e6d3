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

TEST(BicubicResizeTest, IdentityAndConstant) {
  const RowMatrix grid = RowMatrix::Random(12, 2);
  RowMatrix out;
  BicubicResizeScaleFactor(grid, 3, 4, 3, 4, 1.0, 1.0, &out);
  EXPECT_LT((out - grid).cwiseAbs().maxCoeff(), 1e-7);
  // Keys weights sum to one: a constant field stays constant.
  BicubicResizeScaleFactor(RowMatrix::Constant(9, 1, 2.5f), 3, 3, 8, 5, 8.1 / 3,
                           5.1 / 3, &out);
  EXPECT_LT((out.array() - 2.5f).abs().maxCoeff(), 1e-5);
}

}  // namespace
}  // namespace transeg::nn
